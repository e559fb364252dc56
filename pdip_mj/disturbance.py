"""External disturbances: generalised forces on q = [x1, θ1, x2, θ2] (N on the carts, N·m on the pendulums).

They are applied through MuJoCo's ``qfrc_applied`` at every physics step, so a gust is resolved at the
physics rate, not only at control steps.  Positive values push a cart towards +x and tip a pendulum
towards +θ (towards −x), as the conventions in `pdip_mj.params`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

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
        magnitude = np.asarray(self.magnitude, dtype=float)
        if magnitude.shape != (4,) or not np.isfinite(magnitude).all():
            raise ValueError(f"disturbance magnitude needs 4 finite values [F1, τ1, F2, τ2], got {self.magnitude!r}")
        if self.kind not in KINDS:
            raise ValueError(f"disturbance kind must be one of {KINDS}, got {self.kind!r}")
        if not (np.isfinite(self.start) and self.start >= 0 and self.duration > 0):
            raise ValueError(f"disturbance needs start >= 0 and duration > 0 s, got {self.start!r}, {self.duration!r}")
        object.__setattr__(self, "magnitude", tuple(magnitude.tolist()))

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
