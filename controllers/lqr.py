r"""The "conventional method": discrete LQR with input saturation (the paper's refs [13], [14]).

Sign convention: **u = −K x**, saturated at ±u_max.  K minimises, on the discrete design model,

.. math::  J = \tfrac12 \sum_{k \ge 0} x(k)^\top C^\top Q C\, x(k) + u(k)^\top R\, u(k) = \tfrac12 x_0^\top P x_0

with the OfMPC's output weight Q = diag(1.5, 0.1, 1.5, 0.1) moved onto the state and R = 0.05 I.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pdip_mj.controllers import design
from pdip_mj.controllers.base import CLOSED_FORM, Controller, Diagnostics
from pdip_mj.params import Params

__all__ = ["LQR"]


class LQR(Controller):
    """Saturated discrete LQR, u = clip(−K x̂, ±u_max).

    Args:
      params: design model `Params` (default: nominal Table I); the plant may differ.
      Ts: sampling period, s (default `pdip_mj.params.CONTROL_TIMESTEP`).
      Q: 4×4 output weight (default the paper's); R: 2×2 input weight (default 0.05 I).
      observer: ``"full"`` (default, true state), ``"kalman"`` or ``"disturbance"`` (noisy ``measured``
        positions); observer_options: its covariances (`pdip_mj.controllers.observer`).
    """

    name = "lqr"
    title = "LQR"

    def __init__(self, *, params: Params | None = None, Ts: float | None = None, Q: ArrayLike | None = None,
                 R: ArrayLike | None = None, observer: str | None = None,
                 observer_options: Mapping[str, Any] | None = None) -> None:
        super().__init__(params, Ts, observer, observer_options)
        self.Q, self.R = design.weights(Q, R)
        self.K, self.P = design.output_lqr(self.plant, self.Q, self.R)

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        return -self.K @ x_hat, Diagnostics(0.0, 0, CLOSED_FORM)
