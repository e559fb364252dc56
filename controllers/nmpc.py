r"""A nonlinear offset-free MPC: the velocity-form OfMPC re-linearised at the current state every step.

At step k the analytic model (`pdip_mj.lagrangian.jacobian`, checked against MuJoCo) is linearised at
(x̂(k), u(k−1)) and discretised (ZOH at T_s): x(k+1) ≈ A_k x + B_k u + c_k.  In the velocity form the affine
term cancels, Δx(k+1) = A_k Δx(k) + B_k Δu(k), so the QP of `controllers.ofmpc` (`build_qp`) is built on
(A_k, B_k) and stays offset-free without a disturbance model: at a steady state Δx = 0 and y = 0 whatever
the push.  The weights, the terminal weight P_N and the tail gain are the upright design's.  One QP per
step, solved by DAQP (its Hessian changes every step, so the certified active-set maps of the OfMPC do not
apply).

Why: the upright model underestimates the spring's pull between the pendulum tops, which the current
state's linearisation sees; for the trials behind the method and its settings, see the README.

Weights, input limits, soft cart limits, observers, diagnostics and fallbacks are the OfMPC's.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import daqp
import numpy as np
from numpy.typing import ArrayLike

from pdip_mj import lagrangian
from pdip_mj.controllers import design
from pdip_mj.controllers.base import Diagnostics
from pdip_mj.controllers.design import S_X_TILDE
from pdip_mj.controllers.ofmpc import MAX_PARAMETER, MPCOptions, VelocityMPC, output_maps
from pdip_mj.params import Params

__all__ = ["NMPC"]


class NMPC(VelocityMPC):
    """Successive-linearisation offset-free MPC; see the module docstring.

    Args: as `OfMPC` (``params`` is the design model it linearises), with the horizons N = 30, N_u = 8 and
    the LQR tail by default; the solver is DAQP.  ``qp``, ``K_mpc`` and ``condition_number`` describe the
    upright design, which the per-step QP replaces.
    """

    name = "nmpc"
    title = "NMPC"

    def __init__(self, *, params: Params | None = None, Ts: float | None = None, N: int = 30, Nu: int = 8,
                 Q: ArrayLike | None = None, R: ArrayLike | None = None, terminal: str = "riccati",
                 tail: str | None = "lqr", soft_penalty: float = 1e4, slack_weight: float = 1.0,
                 observer: str | None = None, observer_options: Mapping[str, Any] | None = None) -> None:
        options = MPCOptions(N=N, Nu=Nu, Q=Q, R=R, terminal=terminal, tail=tail, soft_penalty=soft_penalty,
                             slack_weight=slack_weight)
        super().__init__(options, params=params, Ts=Ts, observer=observer, observer_options=observer_options)
        #: The `output_maps` of the last linearised model (a shifted plan is predicted with them).
        self._linearised_maps: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        super().reset()
        self._linearised_maps = None

    def _linearised_prediction(self, x_hat: np.ndarray) -> design.Prediction:
        """The predictions on the model linearised at (x̂(k), u(k−1)), with the design's weights and tail gain."""
        A, B = lagrangian.jacobian(x_hat, self.u_prev, self.params)
        Ad, Bd = lagrangian.discretize(A, B, self.Ts)
        At, Bt, Ct = design.velocity_form(design.Plant(Ad, Bd, design.C_OUT, self.Ts, self.params))
        return self._predict(At, Bt, Ct, self.pred.K)

    def _prediction_maps(self) -> tuple[np.ndarray, np.ndarray]:
        return self._linearised_maps or super()._prediction_maps()

    def _solve(self, s: np.ndarray, s_scale: float, x_hat: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray | None, Diagnostics]:
        if np.abs(x_hat).max() > MAX_PARAMETER:
            return None, None, Diagnostics(0.0, 0, f"state beyond the QP's range (|x̃| > {MAX_PARAMETER:.0e})")
        pred = self._linearised_prediction(x_hat)
        qp, _ = self._build_qp(pred)
        self._linearised_maps = Ox, Oc = output_maps(pred)
        q, l, u = qp.data(s)
        v, _, flag, info = daqp.solve(qp.H, q, qp.A, u, l, np.zeros(len(u), dtype=np.int32))
        diag = Diagnostics(0.0, int(info["iterations"]), "solved" if flag >= 1 else f"DAQP exit flag {flag}")
        if flag < 1:
            return None, None, diag
        plan = np.asarray(v[:-1], float)
        return plan, Ox @ s[S_X_TILDE] + Oc @ plan, diag
