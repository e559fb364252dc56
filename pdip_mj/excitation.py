"""The excitation of an identification run: a documented signal added to a stabilising controller's command.

`Excitation` is the signal, in two modes of the rig: a **common mode** (the same force on both carts: the carts
and pendulums move together, the spring barely stretches) of amplitude ``common`` and a **differential mode**
(opposite forces: the pendulums lean apart, the spring works) of amplitude ``differential``,

    e(k) = common · a(k) [1, 1] + differential · b(k) [1, −1]   (N),

held over each control period.  ``kind="prbs"``: a(k), b(k) are independent random binary sequences of ±1, each
level held a random whole number of periods in 1 … ``hold`` (50–150 ms at 20 Hz with the default 3), from
``seed``.  ``kind="chirp"``: a(k) = sin φ(t), b(k) = cos φ(t), the frequency sweeping logarithmically from ``f0``
to ``f1`` Hz over ``sweep`` s, then again.

Why the split: the antisymmetric mode meets the spring, whose lateral stiffness at the upright is only its
pre-tension but hardens steeply with the spread of its ends; pushed past about 0.1 rad there, the loop falls into
a large spring-held oscillation and is lost.  So the differential part is kept small and the common mode carries
the bulk.  The defaults (±1.0 N common, ±0.3 N differential, PRBS held 1–3 periods) are what the identification
floors were recorded with (60 s, 50 s of it fitted; see `pdip_mj.identify`).

A `pdip_mj.Run`'s ``excitation`` (``pdip-mj simulate --excite``): `pdip_mj.simulate` wraps the controller in
`Excited`, which adds it to the controller's command (``u = clip(controller(time_step) + e(k), ±u_max)``), and pauses it
(e = 0) while a measured cart is beyond ``x_guard`` m or a measured pendulum beyond ``theta_guard`` rad, until
both are back within half of that: the rig stays inside ±5 N and ±1 m.  The controller is not told of the
excitation (as on a rig where the signal is added after the controller): its observer sees it as a disturbance.
The command the trajectory records (``u1``, ``u2`` of trajectory.csv), and a rig logs, is the sum.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from pdip_mj.controllers.base import Action
from pdip_mj.errors import InputError, checked_arguments, integer, real
from pdip_mj.params import CART_OUTPUTS, CONTROL_TIMESTEP, POLE_OUTPUTS

__all__ = ["KINDS", "Excitation", "Excited", "parse_excitation"]

#: The excitation signals.
KINDS = ("prbs", "chirp")


@dataclasses.dataclass(frozen=True)
class Excitation:
    """The signal (module docstring), checked.  common, differential: N, each ≥ 0, their sum at most 5 N.
    hold: PRBS, the longest hold, control periods.  f0, f1: chirp, Hz.  sweep: chirp, s.  seed: PRBS.  x_guard
    (m), theta_guard (rad): the pause."""

    kind: str = "prbs"
    common: float = 1.0
    differential: float = 0.3
    hold: int = 3
    f0: float = 0.2
    f1: float = 4.0
    sweep: float = 20.0
    seed: int = 0
    x_guard: float = 0.6
    theta_guard: float = 0.1

    def __new__(cls, *args: Any, **kwargs: Any) -> Excitation:
        """Unknown or repeated arguments are an `InputError`, not a TypeError."""
        checked_arguments(cls, args, kwargs)
        return super().__new__(cls)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"excitation kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        put = object.__setattr__
        put(self, "common", real("excitation common", self.common, low=0.0, high=5.0, unit="N"))
        put(self, "differential", real("excitation differential", self.differential, low=0.0, high=5.0, unit="N"))
        if self.common + self.differential > 5.0:
            raise InputError(f"excitation common + differential must be <= 5 N (the input limit), got "
                             f"{self.common:g} + {self.differential:g}")
        put(self, "hold", integer("excitation hold", self.hold, low=1))
        put(self, "f0", real("excitation f0", self.f0, low=0.0, strict_low=True, unit="Hz"))
        put(self, "f1", real("excitation f1", self.f1, low=self.f0, high=0.5 / CONTROL_TIMESTEP, unit="Hz"))
        put(self, "sweep", real("excitation sweep", self.sweep, low=0.0, strict_low=True, unit="s"))
        put(self, "seed", integer("excitation seed", self.seed, low=0))
        put(self, "x_guard", real("excitation x_guard", self.x_guard, low=0.0, strict_low=True, high=1.0, unit="m"))
        put(self, "theta_guard", real("excitation theta_guard", self.theta_guard, low=0.0, strict_low=True,
                                      high=math.pi / 2, unit="rad"))

    def as_dict(self) -> dict[str, Any]:
        """The excitation as JSON data (its fields)."""
        return dataclasses.asdict(self)

    def signal(self, steps: int, Ts: float = CONTROL_TIMESTEP) -> np.ndarray:
        """e(k) for k = 0 … steps − 1 at the period ``Ts`` (s), (steps, 2) N."""
        if self.kind == "prbs":
            rng = np.random.default_rng(self.seed)
            a, b = _binary(steps, self.hold, rng), _binary(steps, self.hold, rng)
        else:
            t = np.arange(steps) * Ts
            phase = _chirp_phase(np.mod(t, self.sweep), self.f0, self.f1, self.sweep)
            a, b = np.sin(phase), np.cos(phase)
        return np.column_stack([self.common * a + self.differential * b, self.common * a - self.differential * b])


def _binary(steps: int, hold: int, rng: np.random.Generator) -> np.ndarray:
    """±1, each level held a random whole number of samples in [1, hold]."""
    out = np.empty(steps)
    k, level = 0, float(rng.choice([-1.0, 1.0]))
    while k < steps:
        length = int(rng.integers(1, hold + 1))
        out[k:k + length] = level
        level = -level
        k += length
    return out


def _chirp_phase(t: np.ndarray, f0: float, f1: float, T: float) -> np.ndarray:
    """Phase of a logarithmic sweep from f0 to f1 Hz over T s."""
    if f1 == f0:
        return 2 * math.pi * f0 * t
    k = math.log(f1 / f0) / T
    return 2 * math.pi * f0 * (np.exp(k * t) - 1.0) / k


class Excited:
    """A controller with an `Excitation` added to its command (module docstring), as `pdip_mj.simulate` runs a
    `pdip_mj.Run` with one.  Its ``settings`` are the controller's (the run records the excitation);
    ``paused`` counts the control steps the guard held the excitation at 0."""

    def __init__(self, controller: Any, excitation: Excitation, u_max: float = 5.0,
                 Ts: float | None = None) -> None:
        if not isinstance(excitation, Excitation):
            raise InputError(f"excitation must be a pdip_mj.identification.Excitation, got {type(excitation).__name__}")
        self.controller, self.excitation, self.u_max = controller, excitation, float(u_max)
        self.Ts = getattr(controller, "Ts", None) if Ts is None else Ts
        self.name = str(getattr(controller, "name", "controller"))
        self.label = f"{getattr(controller, 'label', self.name)}, excited"
        self._signal = np.zeros((0, 2))
        self.reset()

    @property
    def settings(self) -> dict[str, Any] | None:
        """The wrapped controller's settings (None if it has none)."""
        inner = getattr(self.controller, "settings", None)
        return dict(inner) if isinstance(inner, Mapping) else None

    @property
    def diagnostics(self) -> Any:
        """The wrapped controller's diagnostics (None if it has none)."""
        return getattr(self.controller, "diagnostics", None)

    def reset(self) -> None:
        """Reset the wrapped controller and the excitation sequence to its start."""
        getattr(self.controller, "reset", lambda: None)()
        self.k = 0
        self.paused = 0
        self._holding = False

    def __call__(self, time_step: Any) -> np.ndarray:
        """The wrapped controller's force plus the excitation at this step, clipped to ±u_max, N."""
        if time_step.first():
            self.reset()
        u = np.asarray(self.controller(time_step), dtype=float)
        if self.k >= len(self._signal):  # drawn in blocks: the same sequence, whatever the run's length
            length = max(1024, 2 * len(self._signal))
            self._signal = self.excitation.signal(length, self.Ts or CONTROL_TIMESTEP)
        e = self._signal[self.k]
        self.k += 1
        y = np.asarray(time_step.observation["measured"], dtype=float)
        carts, poles = np.abs(y[list(CART_OUTPUTS)]).max(), np.abs(y[list(POLE_OUTPUTS)]).max()
        ex = self.excitation
        if carts > ex.x_guard or poles > ex.theta_guard:
            self._holding = True
        elif carts <= ex.x_guard / 2 and poles <= ex.theta_guard / 2:
            self._holding = False
        if self._holding:
            self.paused += 1
            e = np.zeros(2)
        out = np.clip(u + e, -self.u_max, self.u_max)
        return out if self.Ts is None else Action.of(out, self.Ts)


def parse_excitation(text: str, seed: int = 0) -> Excitation:
    """``KIND[:NAME=VALUE,...]`` (``--excite``): ``prbs``, ``prbs:common=0.5,differential=0.1``,
    ``chirp:f0=0.1,f1=3``; the seed is the run's unless given.  An `InputError` names what is wrong."""
    kind, _, rest = text.partition(":")
    values: dict[str, Any] = {"kind": kind.strip(), "seed": seed}
    names = {f.name for f in dataclasses.fields(Excitation)} - {"kind"}
    for pair in filter(None, (p.strip() for p in rest.split(","))):
        key, sep, value = pair.partition("=")
        key = key.strip()
        if not sep or key not in names:
            raise InputError(f"--excite {text!r}: {pair!r} is not NAME=VALUE with NAME one of "
                             f"{', '.join(sorted(names))}")
        try:
            number: float = float(value)
        except ValueError:
            raise InputError(f"--excite {text!r}: {key}={value!r} is not a number") from None
        values[key] = int(number) if key in ("hold", "seed") and number.is_integer() else number
    return Excitation(**values)
