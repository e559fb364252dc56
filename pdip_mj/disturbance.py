"""External disturbances: generalised forces on q = [x1, θ1, x2, θ2] (N on the carts, N·m on the pendulums).

They are applied through MuJoCo's ``qfrc_applied`` inside the control step, so a gust is resolved finely,
not only at control steps: held over 10 ms stretches at its midpoint value (`pdip_mj.task.Physics.advance`).
Positive values push a cart towards +x and tip a pendulum towards +θ (towards −x), as the conventions in
`pdip_mj.params`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pdip_mj.errors import InputError, real, vector

KINDS = ("constant", "step", "gust")


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """A disturbance profile f(t) = magnitude · s(t).

    kind: ``"constant"`` (s = 1), ``"step"`` (s = 1 for t ≥ start, else 0) or ``"gust"``, the
      "1 − cos" gust ``s = ½(1 − cos(2π (t − start)/duration))`` on [start, start + duration], else 0.
    magnitude: 4 generalised forces [F1 (N), τ1 (N·m), F2 (N), τ2 (N·m)].
    start, duration: s.
    """

    magnitude: tuple
    kind: str = "constant"
    start: float = 0.0
    duration: float = 1.0

    def __post_init__(self):
        magnitude = vector("disturbance magnitude", self.magnitude, 4, "[F1 (N), τ1 (N·m), F2 (N), τ2 (N·m)]")
        if self.kind not in KINDS:
            raise InputError(f"disturbance kind must be one of {KINDS}, got {self.kind!r}")
        object.__setattr__(self, "magnitude", tuple(magnitude.tolist()))
        object.__setattr__(self, "start", real("disturbance start", self.start, low=0.0, unit="s"))
        object.__setattr__(self, "duration", real("disturbance duration", self.duration, low=0.0, strict_low=True,
                                                  unit="s"))

    def as_dict(self) -> dict:
        """The fields that define this profile (a constant one has no start or duration)."""
        fields = {"magnitude": list(self.magnitude), "kind": self.kind}
        if self.kind != "constant":
            fields["start"] = self.start
        if self.kind == "gust":
            fields["duration"] = self.duration
        return fields

    def scale(self, t: float) -> float:
        """s(t) in [0, 1]."""
        if self.kind == "constant":
            return 1.0
        if t < self.start:
            return 0.0
        if self.kind == "step":
            return 1.0
        phase = (t - self.start) / self.duration
        return 0.5 * (1.0 - np.cos(2.0 * np.pi * phase)) if phase <= 1.0 else 0.0

    def __call__(self, t: float) -> np.ndarray:
        return self.scale(t) * np.asarray(self.magnitude)

    def forces(self, times) -> np.ndarray:
        """f(t) at each of ``times``, shape (len(times), 4): `scale` evaluated at once."""
        t = np.asarray(times, dtype=float)
        if self.kind == "constant":
            s = np.ones_like(t)
        elif self.kind == "step":
            s = (t >= self.start).astype(float)
        else:
            phase = (t - self.start) / self.duration
            s = np.where((t >= self.start) & (phase <= 1.0), 0.5 * (1.0 - np.cos(2.0 * np.pi * phase)), 0.0)
        return s[:, None] * np.asarray(self.magnitude)
