r"""The "conventional method": discrete LQR with input saturation (the paper's refs [13], [14]).

Sign convention: **u = −K x**, saturated at ±u_max.  K minimises, on the discrete design model,

.. math::  J = \tfrac12 \sum_{k \ge 0} x(k)^\top C^\top Q C\, x(k) + u(k)^\top R\, u(k) = \tfrac12 x_0^\top P x_0

with the OfMPC's output weight Q = diag(1.5, 0.1, 1.5, 0.1) moved onto the state and R = 0.05 I.

**Cancelling the estimated push** (``cancel_disturbance=True``, with ``observer="disturbance"``): the observer's
d̂ enters like the input, x(k+1) = A x + B (u + d), so x = 0 is a steady state only with u = −d; the law
u = −K x̂ − d̂ makes the LQR offset-free under constant pushes and model errors that d̂ absorbs.  Without it
(the default, the paper's law) d̂ is estimated and never used, and a push leaves an offset.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pdip_mj.controllers import design
from pdip_mj.controllers.base import CLOSED_FORM, Controller, Diagnostics
from pdip_mj.controllers.observer import DisturbanceEKF, DisturbanceKalman
from pdip_mj.errors import InputError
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
      cancel_disturbance: subtract the observer's d̂ from the input (module docstring); needs an observer
        that estimates it (``"disturbance"`` or ``"disturbance-ekf"``).

    Raises:
      InputError: ``cancel_disturbance`` with an observer that estimates no disturbance.
    """

    name = "lqr"
    title = "LQR"

    def __init__(self, *, params: Params | None = None, Ts: float | None = None, Q: ArrayLike | None = None,
                 R: ArrayLike | None = None, observer: str | None = None,
                 observer_options: Mapping[str, Any] | None = None, cancel_disturbance: bool = False) -> None:
        super().__init__(params, Ts, observer, observer_options)
        if not isinstance(cancel_disturbance, bool):
            raise InputError(f"cancel_disturbance must be True or False, got {cancel_disturbance!r}")
        if cancel_disturbance and not isinstance(self.observer, (DisturbanceKalman, DisturbanceEKF)):
            raise InputError(f"cancel_disturbance=True needs an observer that estimates the push d̂ "
                             f"(observer='disturbance' or 'disturbance-ekf'), not {self.observer.name!r}")
        self.cancel_disturbance = cancel_disturbance
        self.Q, self.R = design.weights(Q, R)
        self.K, self.P = design.output_lqr(self.plant, self.Q, self.R)

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        u = -self.K @ x_hat
        if self.cancel_disturbance:
            u -= self.observer.disturbance
        return u, Diagnostics(0.0, 0, CLOSED_FORM)
