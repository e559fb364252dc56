"""`InputError`, and the validators that raise it, so every bad input is named in one clear message.

A validator takes the input's name (as the user wrote it: ``duration``, ``Params.M1``, ``--fps``) and its
value, and returns the value converted (a float, an int, an array) or raises `InputError`.  The CLI turns
an `InputError`, and only it, into one line and exit status 2; any other exception is a bug and keeps
its traceback.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import os
import pathlib
from typing import Any

import numpy as np

__all__ = ["InputError", "checked_arguments", "integer", "json_data", "read_text", "real", "vector"]


class InputError(ValueError):
    """An input the package cannot accept; the message names the input and says what it takes."""


def real(name: str, value: object, *, low: float | None = None, high: float | None = None, strict_low: bool = False,
         unit: str = "") -> float:
    """``value`` as a finite float in [low, high] (``strict_low``: > low), else an `InputError`.

    Strings, ``None`` and booleans are refused rather than coerced (``True`` is not a mass).
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be a number{f' (in {unit})' if unit else ''}, got {value!r}")
    result = float(value)
    if not math.isfinite(result):
        raise InputError(f"{name} must be finite, got {value!r}")
    if low is not None and (result <= low if strict_low else result < low):
        raise InputError(f"{name} must be {'>' if strict_low else '>='} {low:g}{_unit(unit)}, got {value!r}")
    if high is not None and result > high:
        raise InputError(f"{name} must be <= {high:g}{_unit(unit)}, got {value!r}")
    return result


def integer(name: str, value: object, *, low: int | None = None) -> int:
    """``value`` as an int (an integral number, not a bool or string) >= low, else an `InputError`."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise InputError(f"{name} must be an integer, got {value!r}")
    if low is not None and value < low:
        raise InputError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def vector(name: str, value: object, size: int, what: str) -> np.ndarray:
    """``value`` as a flat float array of ``size`` finite numbers, else an `InputError` saying ``what`` it holds."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} needs {size} numbers {what}, got {value!r}") from None
    if array.shape != (size,):
        raise InputError(f"{name} needs {size} numbers {what}, got shape {array.shape}: {value!r}")
    if not np.isfinite(array).all():
        raise InputError(f"{name} must be finite, got {array.tolist()}")
    return array


def read_text(path: str | os.PathLike[str], what: str = "") -> str:
    """The text of the file at ``path``, else an `InputError` naming it (``what``: e.g. ``"log "``) and why."""
    path = pathlib.Path(path)
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"cannot read {what}{str(path)!r}: {getattr(error, 'strerror', None) or error}") from None


def json_data(text: str | bytes, what: str) -> Any:
    """The JSON ``text`` as data, else an `InputError` saying that ``what`` is not JSON and where it breaks
    (nested too deep for Python, too)."""
    try:
        return json.loads(text)
    except (TypeError, ValueError) as error:
        raise InputError(f"{what} is not JSON ({error})") from None
    except RecursionError:
        raise InputError(f"{what} is nested too deep to read") from None


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def checked_arguments(cls: type, args: tuple, kwargs: dict[str, Any]) -> None:
    """An `InputError` unless ``cls(*args, **kwargs)`` names only fields of the dataclass ``cls``, at most once
    each, and every required one: what Python's own ``TypeError`` would say, as the one error of bad input.
    A dataclass calls it from ``__new__``, before its generated ``__init__`` sees the arguments."""
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = [f.name for f in fields]
    what = cls.__name__
    if len(args) > len(fields):
        raise InputError(f"{what} takes at most {len(fields)} values, got {len(args)}; its fields: {', '.join(names)}")
    unknown = sorted(set(kwargs) - set(names))
    if unknown:
        raise InputError(f"unknown {what} field(s) {unknown}; its fields: {', '.join(names)}")
    twice = sorted(set(names[:len(args)]) & set(kwargs))
    if twice:
        raise InputError(f"{what} field(s) {twice} given twice")
    given = set(names[:len(args)]) | set(kwargs)
    missing = [f.name for f in fields if f.name not in given and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise InputError(f"{what} needs {', '.join(missing)}")
