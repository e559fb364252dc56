r"""The "conventional method": discrete LQR with input saturation (the paper's refs [13], [14]).

Sign convention: **u = −K x**, saturated at ±u_max.  K minimises, on the discrete design model,

.. math::  J = \tfrac12 \sum_{k \ge 0} x(k)^\top C^\top Q C\, x(k) + u(k)^\top R\, u(k) = \tfrac12 x_0^\top P x_0

with the OfMPC's output weight Q = diag(1.5, 0.1, 1.5, 0.1) moved onto the state and R = 0.05 I.

**Cancelling the estimated push** (``cancel_disturbance=True``, with ``observer="disturbance"``): the observer's
d̂ enters like the input, x(k+1) = A x + B (u + d), so x = 0 is a steady state only with u = −d; the law
u = −K x̂ − d̂ makes the LQR offset-free under constant pushes and model errors that d̂ absorbs.  Without it
(the default, the paper's law) d̂ is estimated and never used, and a push leaves an offset.

**With an input delay** (``delay`` = (d + f) T_s, `pdip_mj.controllers.delay`): K is the DARE's gain on the
augmented model (A_ξ, B_ξ), ξ = [x; u(k−1); …; u(k−n_q)], with the weight on x alone (blkdiag(CᵀQC, 0)), and
u = −K ξ̂, the queue part of ξ̂ the inputs the controller issued.  This is the LQR of the delayed plant: its
unconstrained closed loop has the undelayed poles and the queue's at 0 (it acts on the state predicted to when
u(k) arrives).  Cancelling d̂ then holds ξ at its steady state ξ_s = [0; u_s; …; u_s], u_s = −d̂:
u = u_s − K (ξ̂ − ξ_s).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike

from pdip_mj.controllers import design
from pdip_mj.controllers.base import CLOSED_FORM, Controller, ControllerOptions, DelayOptions, Diagnostics
from pdip_mj.controllers.design import N_INPUTS, N_OUTPUTS
from pdip_mj.controllers.observers import DisturbanceEKF, DisturbanceKalman
from pdip_mj.controllers.options import matrix, option
from pdip_mj.errors import InputError

__all__ = ["LQR", "LQROptions"]

#: The observers that estimate the push d̂ that ``cancel_disturbance`` subtracts.
_ESTIMATING = (DisturbanceKalman.name, DisturbanceEKF.name)


@dataclasses.dataclass(frozen=True)
class LQROptions(DelayOptions):
    """The saturated LQR's options."""

    IN_EFFECT = {**ControllerOptions.IN_EFFECT, "Q": design.Q_PAPER, "R": design.R_PAPER}

    Q: ArrayLike | None = option(None, "4×4 output weight, moved onto the state as CᵀQC (None: the paper's diag(1.5, "
                                       "0.1, 1.5, 0.1))")
    R: ArrayLike | None = option(None, "2×2 input weight (None: the paper's 0.05 I)")
    cancel_disturbance: bool = option(False, "subtract the observer's estimated push d̂ from the input, u = −K x̂ − d̂ "
                                             "(needs observer 'disturbance' or 'disturbance-ekf')")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.Q is not None:
            self._put("Q", matrix("Q", self.Q, N_OUTPUTS, definite=False))
        if self.R is not None:
            self._put("R", matrix("R", self.R, N_INPUTS, definite=True))
        if not isinstance(self.cancel_disturbance, bool):
            raise InputError(f"cancel_disturbance must be True or False, got {self.cancel_disturbance!r}")
        if self.cancel_disturbance and self.observer not in _ESTIMATING:
            raise InputError(f"cancel_disturbance=True needs an observer that estimates the push d̂ "
                             f"(observer='disturbance' or 'disturbance-ekf'), not {self.observer or 'full'!r}")


class LQR(Controller):
    """Saturated discrete LQR, u = clip(−K x̂, ±u_max).

    Options: `LQROptions` (the design model, the period, Q, R, the observer and ``cancel_disturbance``).
    """

    name = "lqr"
    title = "LQR"
    Options = LQROptions
    options: LQROptions

    def _design(self) -> None:
        super()._design()
        self.cancel_disturbance = self.options.cancel_disturbance
        self.Q, self.R = design.weights(self.options.Q, self.options.R)
        self.K, self.P = design.output_lqr(self.design_plant, self.Q, self.R)

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        if self._delayed:
            xi = self.augmented_state(x_hat)
            if self.cancel_disturbance:  # about ξ_s = [0; u_s; …; u_s], u_s = −d̂
                u_s = -self.observer.disturbance
                xi[len(x_hat):] -= np.tile(u_s, self.delay_model.n_q)
                return u_s - self.K @ xi, Diagnostics(0.0, 0, CLOSED_FORM)
            return -self.K @ xi, Diagnostics(0.0, 0, CLOSED_FORM)
        u = -self.K @ x_hat
        if self.cancel_disturbance:
            u -= self.observer.disturbance
        return u, Diagnostics(0.0, 0, CLOSED_FORM)
