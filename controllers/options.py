r"""Controller and observer options as data: each one frozen dataclass, documented field by field, checked once.

A controller's options are a subclass of `pdip_mj.controllers.base.ControllerOptions` (its class's ``Options``);
an observer's, of `ObserverOptions`; both are `CheckedOptions`.  Each field is made with `option`, which records
its documentation beside its default, so `pdip_mj.controllers.describe`, ``pdip-mj controllers``, summary.json's
settings and the documentation's tables are generated from the dataclass, never typed twice.  Making the
dataclass checks every field (each dataclass's ``__post_init__``, a subclass's own checks after its base's): an
unknown name, a bad value or a contradiction is an `InputError` naming it, before any design runs; the
controller then only reads the values.

Values are kept as plain immutable data (numbers, text, tuples of numbers for matrices, a `Params` for a
design model), so options compare, hash and print as what the user gave; a ``None`` field is one whose value the
design resolves (``Q=None``: the paper's weight), and the controller's ``settings`` records the value in effect.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike

from pdip_mj.errors import InputError, checked_arguments, real
from pdip_mj.frozen import plain

__all__ = ["STD_RANGE", "VARIANCE_RANGE", "CheckedOptions", "ObserverOptions", "OptionSpec", "bounded", "covariance",
           "matrix", "option", "option_docs"]


def option(default: Any, doc: str) -> Any:
    """A dataclass field with its default and its documentation (one line, units and meaning)."""
    return dataclasses.field(default=default, metadata={"doc": doc})


@dataclasses.dataclass(frozen=True)
class OptionSpec:
    """One option as the listings show it: its name, default and documentation."""

    name: str
    default: Any
    doc: str


def option_docs(options: type) -> list[OptionSpec]:
    """Every option of an options dataclass, in its order: name, default, documentation."""
    return [OptionSpec(f.name, f.default, f.metadata.get("doc", "")) for f in dataclasses.fields(options) if f.init]


class CheckedOptions:
    """Unknown or repeated option names are an `InputError` naming them (`pdip_mj.errors.checked_arguments`)."""

    def __new__(cls, *args: Any, **kwargs: Any) -> Self:
        """The options, their names checked before the dataclass sets them."""
        checked_arguments(cls, args, kwargs)
        return super().__new__(cls)

    def settings(self) -> dict[str, Any]:
        """The options as JSON data (matrices as lists, a `Params` as its fields)."""
        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    def replace(self, **changes: Any) -> Self:
        """A copy with some options changed, checked again."""
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def _put(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)


@dataclasses.dataclass(frozen=True)
class ObserverOptions(CheckedOptions):
    """An observer's options (none: the full state's)."""


def matrix(name: str, value: ArrayLike, n: int, definite: bool) -> tuple[tuple[float, ...], ...]:
    """An n×n finite symmetric weight, positive definite or (``definite=False``) semi-definite, as tuples, else an
    `InputError` naming it."""
    try:
        W = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a {n}x{n} matrix of numbers, got {value!r}") from None
    if W.shape != (n, n):
        raise InputError(f"{name} must be {n}x{n}, got shape {W.shape}")
    if not np.isfinite(W).all():
        raise InputError(f"{name} must be finite, got {W.tolist()}")
    if not np.allclose(W, W.T, rtol=1e-12, atol=0):
        raise InputError(f"{name} must be symmetric, got {W.tolist()}")
    lowest = np.linalg.eigvalsh(W).min()
    if (lowest <= 0) if definite else (lowest < -1e-12 * max(1.0, np.abs(W).max())):
        raise InputError(f"{name} must be positive {'definite' if definite else 'semi-definite'}; "
                         f"its smallest eigenvalue is {lowest:.3g}")
    return tuple(tuple(row) for row in W.tolist())


#: The range of an observer's covariances' eigenvalues and relative variances: within it every filter's design
#: (its Riccati equation) is solved; beyond it, on either side, the filter trusts one source absolutely.
VARIANCE_RANGE = (1e-8, 1e8)
#: The range of an observer's standard deviations (m, rad, m/s², N: a σ of 1e-6 is a micrometre).
STD_RANGE = (1e-6, 1e3)


def bounded(name: str, value: object, bounds: tuple[float, float], unit: str = "", zero: bool = False) -> float:
    """``value`` as a number within ``bounds`` (inclusive; or 0 where ``zero``), else an `InputError` naming
    observer option ``name``."""
    low, high = bounds
    number = real(f"observer option {name}", value, low=0.0, strict_low=not zero, unit=unit)
    if not (low <= number <= high or (zero and number == 0)):
        raise InputError(f"observer option {name} must be in [{low:g}, {high:g}]{' ' + unit if unit else ''}, "
                         f"got {value!r}")
    return number


def covariance(name: str, value: ArrayLike, n: int) -> tuple[tuple[float, ...], ...]:
    """An n×n symmetric positive definite covariance (a number c means c·I) as tuples, its eigenvalues within
    `VARIANCE_RANGE`, else an `InputError`."""
    if np.ndim(value) == 0:
        value = bounded(name, value, VARIANCE_RANGE) * np.eye(n)
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"observer option {name} must be a {n}x{n} matrix or a positive number") from None
    if M.shape != (n, n) or not np.isfinite(M).all() or not np.allclose(M, M.T):
        raise InputError(f"observer option {name} must be a finite symmetric {n}x{n} matrix, got {M.shape}")
    eigenvalues = np.linalg.eigvalsh(M)
    if eigenvalues.min() <= 0:
        raise InputError(f"observer option {name} must be positive definite")
    if eigenvalues.min() < VARIANCE_RANGE[0] or eigenvalues.max() > VARIANCE_RANGE[1]:
        raise InputError(f"observer option {name}'s eigenvalues must be in [{VARIANCE_RANGE[0]:g}, "
                         f"{VARIANCE_RANGE[1]:g}], got {eigenvalues.min():.3g} to {eigenvalues.max():.3g}")
    return tuple(tuple(row) for row in M.tolist())
