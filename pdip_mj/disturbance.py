"""External disturbances: generalised forces on q = [x1, θ1, x2, θ2] (N on the carts, N·m on the pendulums).

They are applied through MuJoCo's ``qfrc_applied`` inside the control step, so a gust is resolved finely,
not only at control steps: held over 10 ms stretches at its midpoint value (`Disturbance.stretches`).
Positive values push a cart towards +x and tip a pendulum towards +θ (towards −x), as the conventions in
`pdip_mj.params`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pdip_mj.errors import InputError, checked_arguments, real, vector

__all__ = ["GUST_SUBSTEPS", "KINDS", "Disturbance"]

KINDS = ("constant", "step", "gust")
#: A gust is held over this many physics steps (10 ms) at a time, at its midpoint value (`Disturbance.stretches`).
GUST_SUBSTEPS = 4


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """A disturbance profile f(t) = magnitude · s(t).

    kind: ``"constant"`` (s = 1), ``"step"`` (s = 1 for t ≥ start, else 0) or ``"gust"``, the
    "1 − cos" gust ``s = ½(1 − cos(2π (t − start)/duration))`` on [start, start + duration], else 0.
    magnitude: 4 generalised forces [F1 (N), τ1 (N·m), F2 (N), τ2 (N·m)].
    start: s (a step or a gust).  duration: s (a gust).  A field the kind does not use is set to its default.
    """

    magnitude: tuple
    kind: str = "constant"
    start: float = 0.0
    duration: float = 1.0

    def __new__(cls, *args: Any, **kwargs: Any) -> Disturbance:
        """Unknown, repeated or missing field names are an `InputError` (`pdip_mj.errors.checked_arguments`)."""
        checked_arguments(cls, args, kwargs)
        return super().__new__(cls)

    def __reduce__(self) -> tuple:
        """Pickled and copied by its fields (so through `__new__`'s check)."""
        return type(self), (self.magnitude, self.kind, self.start, self.duration)

    def __post_init__(self) -> None:
        magnitude = vector("disturbance magnitude", self.magnitude, 4, "[F1 (N), τ1 (N·m), F2 (N), τ2 (N·m)]")
        if self.kind not in KINDS:
            raise InputError(f"disturbance kind must be one of {KINDS}, got {self.kind!r}")
        object.__setattr__(self, "magnitude", tuple(magnitude.tolist()))
        object.__setattr__(self, "start", real("disturbance start", self.start, low=0.0, unit="s"))
        object.__setattr__(self, "duration", real("disturbance duration", self.duration, low=0.0, strict_low=True,
                                                  unit="s"))
        if self.kind != "gust":  # fields the profile does not use take their defaults (as `as_dict` leaves them out)
            object.__setattr__(self, "duration", 1.0)
            if self.kind == "constant":
                object.__setattr__(self, "start", 0.0)

    def as_dict(self) -> dict:
        """The fields that define this profile (a constant one has no start or duration)."""
        fields: dict[str, Any] = {"magnitude": list(self.magnitude), "kind": self.kind}
        if self.kind != "constant":
            fields["start"] = self.start
        if self.kind == "gust":
            fields["duration"] = self.duration
        return fields

    def forces(self, times: ArrayLike) -> np.ndarray:
        """f(t) at each of ``times``, shape (len(times), 4)."""
        t = np.asarray(times, dtype=float)
        if self.kind == "constant":
            s = np.ones_like(t)
        elif self.kind == "step":
            s = (t >= self.start).astype(float)
        else:
            phase = (t - self.start) / self.duration
            s = np.where((t >= self.start) & (phase <= 1.0), 0.5 * (1.0 - np.cos(2.0 * np.pi * phase)), 0.0)
        return s[:, None] * np.asarray(self.magnitude)

    def __call__(self, t: float) -> np.ndarray:
        """f(t), the 4 generalised forces at time t."""
        return self.forces([t])[0]

    def stretches(self, t: float, dt: float, nstep: int) -> list[tuple[int, np.ndarray]]:
        """How ``nstep`` physics steps of ``dt`` from time ``t`` apply this profile: (count, force) pairs, the
        force held over ``count`` steps.  The one schedule of the plant: `pdip_mj.tasks.Physics.advance` steps
        it, and the video's replay steps it too, so they cannot drift apart.

        A constant force is one stretch; a step switches at the physics step where t ≥ start first holds; a
        gust is held over stretches of `GUST_SUBSTEPS` steps at its value at each stretch's midpoint (the
        midpoint rule: its impulse over a stretch is off by ~Δt³ f''/24, 8e-7 of the peak for a 1 s gust at
        Δt = 10 ms, less than holding it from the start of every 2.5 ms step, ~Δt² f'/2 = 1e-5).  Step start
        times accumulate as MuJoCo's ``time`` does (t += dt).
        """
        magnitude = np.asarray(self.magnitude)
        if self.kind == "constant":
            return [(nstep, magnitude)]
        times = []
        for _ in range(nstep):
            times.append(t)
            t += dt
        if self.kind == "step":
            before = sum(1 for t in times if t < self.start)
            return [(count, np.multiply(on, magnitude)) for count, on in ((before, 0.0), (nstep - before, 1.0))
                    if count]
        if t <= self.start or times[0] >= self.start + self.duration:  # wholly outside: no force
            return [(nstep, np.zeros(4))]
        firsts = range(0, nstep, GUST_SUBSTEPS)
        counts = [min(GUST_SUBSTEPS, nstep - first) for first in firsts]
        values = self.forces([times[first] + 0.5 * count * dt for first, count in zip(firsts, counts)])
        return list(zip(counts, values))
