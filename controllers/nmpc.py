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

**With an input delay** (``delay``, `pdip_mj.controllers.delay`): each step linearises the model at the state
where u(k) starts acting, x̄ = x̂(k) advanced by the nonlinear model (RK4, `PREDICTION_SUBSTEPS` per T_s, at least
one per piece) through the inputs in flight (u(k−d−1) for f T_s, then u(k−d) … u(k−1)), with ū = u(k−1); the
Jacobian is discretised by the split ZOH and put into the augmented velocity form (the affine term still
cancels: Δξ(k+1) = A_ξ Δξ + B_ξ Δu), `pdip_mj.controllers.condensed_qp`.  The real-time iteration prepares after
u(k) at x̂(k+1|k) advanced on through the inputs in flight at k + 1.  With N_u = 8 the NMPC falls from x̿ at a
150 ms delay (the LQR tail's input limits over all 30 moves make 126 of its QPs infeasible), so ``Nu`` defaults
to None: 8 + n_q with n_q periods in flight (the free moves still cover 8 periods after them), 8 without.

Weights, input limits, soft cart limits, observers, diagnostics and the other fallbacks are the OfMPC's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from pdip_mj import lagrangian
from pdip_mj.controllers.base import Diagnostics
from pdip_mj.controllers.condensed_qp import INFEASIBLE, CondensedQP
from pdip_mj.controllers.delay import WHOLE_TOLERANCE
from pdip_mj.controllers.design import N_INPUTS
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

    IN_EFFECT = {**MPCOptions.IN_EFFECT, "Nu": 8}  # without a delay

    N: int | None = option(30, "prediction horizon, control steps (at most MAX_HORIZON = 2000; None: 30)")
    Nu: int | None = option(None, "control horizon: the free moves, 1 <= Nu <= N (None: 8, or 8 + n_q with n_q "
                                  "periods of delay in flight)")
    tail: str | None = option("lqr", "the moves after Nu: 'lqr' (pre-stabilised predictions, the input limits over "
                                     "all N moves), 'zero' (the paper's law), or None: 'zero' while N*Ts <= 1 s, "
                                     "else 'lqr'")

    @classmethod
    def default_horizons(cls, delay: float, Ts: float) -> tuple[int, int]:
        """(30, 8), and with a delay of n_q periods in flight N_u = 8 + n_q (module docstring)."""
        return 30, (8 + math.ceil(delay / Ts - WHOLE_TOLERANCE) if delay > 0.0 else 8)


class NMPC(VelocityMPC):
    """Successive-linearisation offset-free MPC, linearised at the measured state; see the module docstring.

    Options: `NMPCOptions`, the OfMPC's QP options (``params`` is the design model it linearises) with the
    horizons N = 30, N_u = 8 (8 + n_q with a delay) and the LQR tail by default; the solver is DAQP.  ``qp``,
    ``K_mpc`` and ``condition_number`` describe the upright design, which the per-step QP (``workspace``, a
    `CondensedQP`) replaces.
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
                                     slack_weight=self.slack_weight, delay=self.observer_delay)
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
            if self._delayed:  # where u(k) starts acting: x̂ advanced through the inputs in flight
                point = self.advance(x_hat, self.delay_model.segments_in_flight(self.history.past))
                if not (all(map(math.isfinite, point)) and max(map(abs, point)) <= MAX_PARAMETER):
                    return None, None, Diagnostics(0.0, 0, "the prediction through the inputs in flight diverged")
                self.workspace.prepare(point, self.u_prev)
            else:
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
        self._predictions = (out, s[self._s_xt], plan)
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
        if self._delayed:  # x̂(k+1|k), then on through the inputs in flight at k + 1 (u(k) pushed)
            past = self.history.past
            x_next = self.advance(x_hat, self.delay_model.segments_last_period(past)
                                  + self.delay_model.segments_in_flight(past))
        else:
            u1, u2 = u.tolist()
            x_next = self.model.step(x_hat.tolist(), u1, u2, self.Ts, PREDICTION_SUBSTEPS)
        if all(map(math.isfinite, x_next)) and max(map(abs, x_next)) <= MAX_PARAMETER:
            self.workspace.prepare(x_next, u)
            self._prepared = True

    def advance(self, x: np.ndarray, segments: list[tuple[float, np.ndarray]]) -> list[float]:
        """The design model's state after the (duration, command) ``segments`` from x (RK4, `PREDICTION_SUBSTEPS`
        per T_s; `pdip_mj.controllers.delay.DelayModel.flow`): x̂ carried to where the next input acts."""
        return self.delay_model.flow(self.model, x.tolist(), segments, PREDICTION_SUBSTEPS)


class RTINMPC(NMPC):
    """Real-time-iteration NMPC: the next QP prepared at the predicted state; see the module docstring.

    Args: as `NMPC`.  `Diagnostics.feedback_time` is the measurement-to-input latency.
    """

    name = "nmpc-rti"
    title = "NMPC-RTI"
    real_time_iteration = True
