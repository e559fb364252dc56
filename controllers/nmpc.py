r"""A nonlinear offset-free MPC: the velocity-form OfMPC re-linearised at the current state every step.

At step k the analytic model (`pdip_mj.lagrangian.jacobian`, checked against MuJoCo) is linearised at
(x̂(k), u(k−1)) and discretised (ZOH at T_s): x(k+1) ≈ A_k x + B_k u + c_k.  In the velocity form the affine
term cancels, Δx(k+1) = A_k Δx(k) + B_k Δu(k), so the QP of `controllers.ofmpc` is built on (A_k, B_k) and
stays offset-free without a disturbance model: at a steady state Δx = 0 and y = 0 whatever the push.  One
QP per step, solved exactly by DAQP (its Hessian changes every step, so the certified active-set maps of
the OfMPC do not apply).

Why this method (measured on the MuJoCo plant, see the README): the OfMPC falls from opposite cart
offsets of 3 cm because its upright model underestimates the spring's pull between the pendulum tops.
Linearising at the current state sees that pull.  With the paper's horizons (N = 10, N_u = 3) that alone
settles a = 3 cm but not 5 cm, where the saturated input cycles; a longer horizon with pre-stabilised
predictions (N = 30, N_u = 8, LQR tail; the nominal tail gain, the upright terminal weight) settles
a = 5 cm and 8 cm, at ~0.7 ms a step.  Recomputing the terminal weight for the local model made it worse
(a = 2 cm no longer settled), and linearising along the whole predicted trajectory would cost N
linearisations per step.

Weights, input limits, soft cart limits, observers, diagnostics and fallbacks are the OfMPC's.
"""

from __future__ import annotations

import numpy as np

from pdip_mj import lagrangian
from pdip_mj.controllers import design
from pdip_mj.controllers.base import Diagnostics
from pdip_mj.controllers.ofmpc import MAX_PARAMETER, OfMPC


class NMPC(OfMPC):
    """Successive-linearisation offset-free MPC; see the module docstring.

    Args: as `OfMPC` (``params`` is the design model it linearises), with the horizons N = 30, N_u = 8 and
    the LQR tail by default; the solver is DAQP.
    """

    name = "nmpc"
    title = "NMPC"

    def __init__(self, *, params=None, Ts: float | None = None, N: int = 30, Nu: int = 8, Q=None, R=None,
                 terminal: str = "riccati", tail: str = "lqr", soft_penalty: float = 1e4, slack_weight: float = 1.0,
                 observer: str | None = None, observer_options: dict | None = None):
        super().__init__(params=params, Ts=Ts, N=N, Nu=Nu, Q=Q, R=R, terminal=terminal, tail=tail,
                         soft_penalty=soft_penalty, slack_weight=slack_weight, solver="exact",
                         observer=observer, observer_options=observer_options)
        import daqp

        self._daqp = daqp
        self._tail_K = self.pred.K if self.tail == "lqr" else None

    def _relinearise(self, x_hat: np.ndarray) -> None:
        """Rebuild the predictions and the QP on the model linearised at (x̂(k), u(k−1))."""
        A, B = lagrangian.jacobian(x_hat, self.u_prev, self.params)
        Ad, Bd = lagrangian.discretize(A, B, self.Ts)
        self.At, self.Bt, self.Ct = design.velocity_form(design.Plant(Ad, Bd, design.C_OUT, self.Ts, self.params))
        self.pred = design.prediction(self.At, self.Bt, self.Ct, self.Q, self.R, self.P_N, self.N, self.Nu,
                                      self._tail_K)
        self._Ox = np.vstack([self.pred.U_x[:2], self.pred.Y_x])
        self._Oc = np.vstack([self.pred.U_c[:2], self.pred.Y_c])
        self.qp = self._build_qp()

    def _control(self, x_hat, y):
        s = self._parameter(x_hat, y)
        x_tilde = s[:12]
        if max(s.max(), -s.min()) > MAX_PARAMETER or np.abs(x_hat).max() > MAX_PARAMETER:
            diag = Diagnostics(0.0, 0, f"state beyond the QP's range (|x̃| > {MAX_PARAMETER:.0e})")
            return self._fall_back(diag, x_tilde, x_hat)
        self._relinearise(x_hat)
        q, l, u = self.qp.data(s)
        v, _, flag, info = self._daqp.solve(self.qp.H, q, self.qp.A, u, l, np.zeros(len(u), dtype=np.int32))
        diag = Diagnostics(0.0, int(info["iterations"]), "solved" if flag >= 1 else f"DAQP exit flag {flag}")
        if flag < 1:
            return self._fall_back(diag, x_tilde, x_hat)
        self._plan, self._shift = np.asarray(v[:-1], float), 0
        out = self._Ox @ x_tilde + self._Oc @ self._plan
        diag.predicted_outputs = out[2:].reshape(self.N, 4)
        return self.u_prev + out[:2], diag
