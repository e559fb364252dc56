"""Immutable, hashable option values: what a frozen `pdip_mj.Run` holds for a controller's options.

`freeze` turns an option value as a user gives it (numbers, text, lists, arrays, dicts, a `Params` design
model) into plain immutable data: sequences and arrays as (nested) tuples of numbers, mappings as `FrozenDict`.
Anything else (a function, an open file, a set) is refused: an option is data that a summary.json can hold.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from pdip_mj.errors import InputError
from pdip_mj.params import Params

__all__ = ["FrozenDict", "freeze", "plain"]


class FrozenDict(Mapping[str, Any]):
    """A read-only mapping with text keys, hashable when its values are; equal to a dict with the same items."""

    __slots__ = ("_items", "_hash")

    def __init__(self, items: Mapping[str, Any] | None = None) -> None:
        self._items = dict(items or {})
        self._hash: int | None = None

    def __getitem__(self, key: str) -> Any:
        return self._items[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        if self._hash is None:
            self._hash = hash(frozenset(self._items.items()))
        return self._hash

    def __repr__(self) -> str:
        return repr(self._items)

    def __reduce__(self) -> tuple:
        return type(self), (self._items,)


def freeze(name: str, value: Any) -> Any:
    """``value`` as immutable data (module docstring), else an `InputError` naming option ``name``."""
    if value is None or isinstance(value, (bool, str, Params)):
        return value
    if isinstance(value, (int, float, np.integer, np.floating, np.bool_)):
        number = value.item() if isinstance(value, np.generic) else value
        if isinstance(number, float) and not math.isfinite(number):
            raise InputError(f"option {name} must be finite, got {value!r}")
        return number
    if isinstance(value, np.ndarray):
        return freeze(name, value.tolist())
    if isinstance(value, (list, tuple)):
        return tuple(freeze(name, v) for v in value)
    if isinstance(value, Mapping):
        bad = [k for k in value if not isinstance(k, str)]
        if bad:
            raise InputError(f"option {name}: a mapping's keys must be text, got {bad!r}")
        return FrozenDict({k: freeze(f"{name}.{k}", v) for k, v in value.items()})
    raise InputError(f"option {name} must be data (numbers, text, lists, dicts or a pdip_mj.Params), got "
                     f"{type(value).__name__}")


def plain(value: Any) -> Any:
    """JSON types of a frozen value: tuples as lists, mappings as dicts, a `Params` as its fields."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    return value
