r"""A nonlinear offset-free MPC: the velocity-form OfMPC re-linearised every step.

At step k the analytic model (`pdip_mj.lagrangian`, checked against MuJoCo) is linearised at a point
(x̄, ū) and discretised (ZOH at T_s): x(k+1) ≈ A_k x + B_k u + c_k.  In the velocity form the affine term
cancels, Δx(k+1) = A_k Δx(k) + B_k Δu(k), so the QP of `pdip_mj.controllers.mpc_qp` (`build_qp`) is built on
(A_k, B_k) and stays offset-free without a disturbance model: at a steady state Δx = 0 and y = 0 whatever
the push.  The weights, the terminal weight P_N and the tail gain are the upright design's.  One QP per
step, solved by DAQP (its Hessian changes every step, so the certified active-set maps of the OfMPC do not
apply).

**Where it linearises.**  `NMPC` (``"nmpc"``, the default) linearises at the measured state, (x̄, ū) =
(x̂(k), u(k−1)), and builds and solves the QP when y(k) arrives.  `RTINMPC` (``"nmpc-rti"``) splits the step
as the real-time iteration of acados' SQP-RTI does: after u(k) is known it *prepares* the next QP at the
model's prediction, (x̄, ū) = (x̂(k+1|k), u(k)) with x̂(k+1|k) from the nonlinear model (RK4,
`PREDICTION_SUBSTEPS`): the linearisation, the condensing and DAQP's factorisation of H and A.  When y(k+1)
arrives, the *feedback* phase forms the QP's vectors (one matrix-vector product) and solves it.
`Diagnostics.feedback_time` is the measurement-to-input latency, ``solve_time`` the whole step (in this
synchronous loop the preparation runs inside the call, after u(k) is fixed).  The split changes the
controller only through the point: on the README's antisymmetric plane it stabilises 401 of 441 starts
(0.0802 m·rad) against 399 (0.0798) at the measured state, 1548 against 1541 of 1681 on a 41 × 41 grid of
it (0.4 %, boundary cells); both settle at the same times from the README's starts, and the whole step costs
~16 % more, so the measured state stays the default; ``bench/bench_control.py`` measures both.

**The QP, condensed by recursion**: `pdip_mj.controllers.condensed_qp`.

Why linearise at all: the upright model underestimates the spring's pull between the pendulum tops, which
the current state's linearisation sees; for the trials behind the method and its settings, see the README.

**An infeasible QP.**  With the LQR tail the input limits hold over all N moves (J = N), and far from upright
no N_u free moves keep the tail's inputs −K x̃ within ±u_max: the QP has no solution (the soft cart rows do
not help).  Such a step is solved again with the input rows of the tail's moves N_u … J−1 dropped;
the free moves, and so the applied u(k), stay within the limits.  It is recorded as
`Diagnostics.fallback` = ``"tail_limits_dropped"`` (`TAIL_LIMITS_DROPPED`), the first of the fallbacks; where
the QP is feasible nothing changes.  A converged NMPC on the same problem (``bench/reference_nmpc.py``) applies
IPOPT's least-infeasible iterate there instead.  On the README's antisymmetric plane this holds 399 of 441
starts against 293 with the shifted plan and the LQR taking such steps (the converged NMPC: 432).

Weights, input limits, soft cart limits, observers, diagnostics and the other fallbacks are the OfMPC's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from pdip_mj import lagrangian
from pdip_mj.controllers.base import Diagnostics
from pdip_mj.controllers.condensed_qp import INFEASIBLE, CondensedQP
from pdip_mj.controllers.design import N_INPUTS, S_X_TILDE
from pdip_mj.controllers.mpc_qp import MAX_PARAMETER, MPCOptions, input_rows
from pdip_mj.controllers.options import option
from pdip_mj.controllers.velocity_form import VelocityMPC

__all__ = ["INFEASIBLE", "PREDICTION_SUBSTEPS", "TAIL_LIMITS_DROPPED", "NMPC", "NMPCOptions", "RTINMPC"]

#: RK4 steps per T_s of the real-time iteration's prediction x̂(k+1|k) (2: ~5e-5 from the exact solution at 50 ms).
PREDICTION_SUBSTEPS = 2
#: `Diagnostics.fallback` of a step whose QP was infeasible and was solved without the tail's input limits.
TAIL_LIMITS_DROPPED = "tail_limits_dropped"


@dataclasses.dataclass(frozen=True)
class NMPCOptions(MPCOptions):
    """The NMPC's options: the velocity-form MPC's (`MPCOptions`), with longer horizons and the LQR tail."""

    N: int = option(30, "prediction horizon, control steps (at most MAX_HORIZON = 2000)")
    Nu: int = option(8, "control horizon: the free moves, 1 <= Nu <= N")
    tail: str | None = option("lqr", "the moves after Nu: 'lqr' (pre-stabilised predictions, the input limits over "
                                     "all N moves), 'zero' (the paper's law), or None: 'zero' while N*Ts <= 1 s, "
                                     "else 'lqr'")


class NMPC(VelocityMPC):
    """Successive-linearisation offset-free MPC, linearised at the measured state; see the module docstring.

    Options: `NMPCOptions`, the OfMPC's QP options (``params`` is the design model it linearises) with the
    horizons N = 30, N_u = 8 and the LQR tail by default; the solver is DAQP.  ``qp``, ``K_mpc`` and
    ``condition_number`` describe the upright design, which the per-step QP (``workspace``, a `CondensedQP`)
    replaces.
    """

    name = "nmpc"
    title = "NMPC"
    #: Where step k's QP is linearised: False at (x̂(k), u(k−1)), True at the prediction made after step k−1.
    real_time_iteration = False

    Options = NMPCOptions
    options: NMPCOptions

    def _design(self) -> None:
        super()._design()
        self.model = lagrangian.ScalarModel(self.params)
        self.workspace = CondensedQP(self.model, self.Ts, self.plant.C, self.Q, self.R, self.P_N, self.pred.K,
                                     self.N, self.Nu, input_rows(self.N, self.Nu, self.tail, self.input_horizon),
                                     u_max=self.u_max,
                                     x_max=self.params.x_max, soft_penalty=self.soft_penalty,
                                     slack_weight=self.slack_weight)
        #: True while the workspace holds the QP prepared for the coming step.
        self._prepared = False
        #: (outputs, x̃, plan) of the step's solution, whose predictions _prepare fills in.
        self._predictions: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        super().reset()
        self.workspace.reset()
        self._prepared = False
        self._predictions = None

    def _prediction_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """The `output_maps` of the last linearised model (a shifted plan is predicted with them)."""
        if self.workspace.point is None:
            return super()._prediction_maps()
        return self.workspace.Ox, self.workspace.Oc

    def _solve(self, s: np.ndarray, s_scale: float, x_hat: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray | None, Diagnostics]:
        if max(map(abs, x_hat.tolist())) > MAX_PARAMETER:  # (finite: checked by the caller)
            return None, None, Diagnostics(0.0, 0, f"state beyond the QP's range (|x̃| > {MAX_PARAMETER:.0e})")
        if not self._prepared:
            self.workspace.prepare(x_hat, self.u_prev)
        self._prepared = False
        v, flag, iterations = self.workspace.solve(s)
        diag = Diagnostics(0.0, iterations, "solved" if flag >= 1 else f"DAQP exit flag {flag}")
        if v is None:
            return None, None, diag
        if self.workspace.relaxed:
            diag.fallback = TAIL_LIMITS_DROPPED
        plan = v[:-1]
        # [Δu(k); y(k+1 … k+N)]: Δu(k) = −K x̃ + c_0 now, the predictions in _prepare, once u(k) is out
        out = np.empty(len(self.workspace.Ox))
        np.add(self.workspace.free_move, plan[:N_INPUTS], out=out[:N_INPUTS])
        self._predictions = (out, s[S_X_TILDE], plan)
        return plan, out, diag

    def _prepare(self, x_hat: np.ndarray, u: np.ndarray) -> None:
        """The predicted outputs of the plan applied; with the real-time iteration, the next QP, at (x̂(k+1|k),
        u(k)), x̂(k+1|k) the model's RK4 prediction (for a state beyond the QP's range, none: the next step
        prepares at its own estimate)."""
        if self._predictions is not None:  # the applied plan's predicted outputs (Diagnostics.predicted_outputs)
            out, x_tilde, plan = self._predictions
            self._predictions = None
            np.matmul(self.workspace.Ox[N_INPUTS:], x_tilde, out=out[N_INPUTS:])
            out[N_INPUTS:] += self.workspace.Oc[N_INPUTS:] @ plan
        self._prepared = False
        if not self.real_time_iteration or not np.abs(x_hat).max() <= MAX_PARAMETER:  # also NaN
            return
        u1, u2 = u.tolist()
        x_next = self.model.step(x_hat.tolist(), u1, u2, self.Ts, PREDICTION_SUBSTEPS)
        if all(map(math.isfinite, x_next)) and max(map(abs, x_next)) <= MAX_PARAMETER:
            self.workspace.prepare(x_next, u)
            self._prepared = True


class RTINMPC(NMPC):
    """Real-time-iteration NMPC: the next QP prepared at the predicted state; see the module docstring.

    Args: as `NMPC`.  `Diagnostics.feedback_time` is the measurement-to-input latency.
    """

    name = "nmpc-rti"
    title = "NMPC-RTI"
    real_time_iteration = True
