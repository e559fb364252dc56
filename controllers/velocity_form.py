r"""The paper's velocity-form offset-free MPC (Section III-B, slips fixed per ERRATA 9–11), solved exactly:
`OfMPC`, on `VelocityMPC`, the design on the upright model that it shares with the NMPC (`pdip_mj.controllers.nmpc`).
Its QP, tail laws and soft cart limits: `pdip_mj.controllers.mpc_qp`.

**Solvers** (`controllers.qp`): ``"exact"`` (default) answers from the last certified active set, else
DAQP; ``"osqp"`` is OSQP with its active set certified.  The QP data is one affine map of
s = [x̃; u(k−1); 1] (`build_qp`, a function of the `controllers.design.Prediction` alone).

**When a solve fails** (any status but ``solved``, or a state beyond the QP's range), the controller never
applies the non-solution and never folds it into u(k−1).  It falls back, and records which in
`Diagnostics.fallback`:

1. ``"shifted_plan"``: the next move of the last solved plan, while that plan has moves left;
2. ``"lqr"``: the saturated LQR of `controllers.lqr` on the same model and weights.

**Two forms** (``form``).  ``"velocity"`` (default) is this module's, the paper's.  ``"disturbance"`` is the
standard disturbance-model offset-free MPC on the same QP machinery: an observer of integrating
disturbances and a steady-state target (`pdip_mj.controllers.disturbance_form`, which also shows that the
velocity form is one particular disturbance model and observer); ``controllers.make("ofmpc",
form="disturbance")`` builds it.  ``cost`` is the form's: the velocity form's is ``"moves"`` (outputs and Δu);
the disturbance form's is ``"target"`` (x − x_s and u − u_s) or ``"moves"``.

**With an input delay** (``delay``, `pdip_mj.controllers.delay`): the velocity form is built on the augmented
model ξ = [x; u(k−1); …; u(k−n_q)] (A_ξ, B_ξ, C_ξ = [C 0]) instead of (A_d, B_d, C_d):

.. math::  \tilde x(k) = [ξ(k) - ξ(k-1);\ y(k-1)] = [Δx(k);\ Δu(k-1); …; Δu(k-n_q);\ y(k-1)], \qquad
           \tilde A = \begin{bmatrix} A_ξ & 0 \\ C_ξ & I \end{bmatrix},\ \tilde B = \begin{bmatrix} B_ξ \\ 0
           \end{bmatrix},\ \tilde C = [C_ξ\ \ I],

so the predictions carry the inputs in flight.  Nothing else changes: the moves are still Δu(k+i), so the input
limits on u(k+j) = u(k−1) + Σ Δu are the same rows; the cart limits are on the predicted y(k+i) = C̃ x̃(k+i); the
terminal weight and the LQR tail come from the Riccati recursion on this (Ã, B̃), whose queue modes are
nilpotent beside the output integrators at 1 (its first n_q gains are 0, so it runs at least 2 (n_q + 1) steps:
`pdip_mj.controllers.design.riccati_terminal_weight`).  s = [x̃(k); u(k−1); 1] grows by 2 n_q; at the first step
Δz = 0 (the plant at rest).  The saturated-LQR fallback is the augmented LQR (`pdip_mj.controllers.lqr`).

**Horizons with a delay.**  With the paper's N = 10, N_u = 3 the full-state OfMPC falls from x̿ at a 150 ms delay
(its carts reach the rail ends: the unconstrained loop is stable, at the undelayed spectral radius 0.929, so it is
the saturated transient the 0.5 s horizon does not see); N = 20, N_u = 8 holds every delay to 150 ms (the
prototype's grid, N 10…30 × N_u 3…8 at 100 to 200 ms).  So ``N``, ``Nu`` default to None: `PAPER_HORIZONS`
without a delay, `DELAY_HORIZONS` with one; ``settings`` records the values in effect.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from pdip_mj.controllers import design
from pdip_mj.controllers.base import Controller, ControllerOptions, Diagnostics
from pdip_mj.controllers.delay import InputHistory
from pdip_mj.controllers.design import N_INPUTS, N_OUTPUTS, N_S, N_STATES, S_DX, S_U_PREV, S_X_TILDE, S_Y_PREV
from pdip_mj.controllers.mpc_qp import (
    COSTS,
    FORMS,
    MAX_PARAMETER,
    MPCOptions,
    build_qp,
    choose_tail,
    output_maps,
)
from pdip_mj.controllers.options import option
from pdip_mj.controllers.qp import SOLVERS, ParametricQP
from pdip_mj.errors import InputError
from pdip_mj.frozen import freeze

__all__ = ["DELAY_HORIZONS", "PAPER_HORIZONS", "OfMPC", "OfMPCOptions", "SolvedMPCOptions", "VelocityMPC"]

#: How far up the stack the long-horizon warning points: to the code that made the controller.
_STACKLEVEL = 6
#: The OfMPC's horizons (N, N_u) by default: the paper's, and with an input delay (module docstring).
PAPER_HORIZONS, DELAY_HORIZONS = (10, 3), (20, 8)


@dataclasses.dataclass(frozen=True)
class SolvedMPCOptions(MPCOptions):
    """`MPCOptions` and those of the OfMPC's one QP per controller: its solver, the form and the cost (the
    options of both forms, `OfMPCOptions` and `pdip_mj.controllers.disturbance_form.DisturbanceMPCOptions`)."""

    solver: str = option("exact", "the QP backend: 'exact' (the last certified active set, else DAQP) or 'osqp'")
    solver_settings: Mapping[str, Any] | None = option(None, "that backend's settings (DAQP's or OSQP's)")
    form: str = option("velocity", "'velocity' (the paper's) or 'disturbance' (the disturbance-model form, "
                                   "pdip_mj.controllers.disturbance_form, with its own observers and cost)")
    cost: str | None = option(None, "the form's cost: None for its default; the velocity form's is 'moves' "
                                    "(outputs and Δu), the disturbance form's 'target' (x − x_s and u − u_s) or "
                                    "'moves'")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.solver not in SOLVERS:
            raise InputError(f"solver must be one of {sorted(SOLVERS)}, got {self.solver!r}")
        if self.solver_settings is not None:
            if not isinstance(self.solver_settings, Mapping):
                which = "OSQP" if self.solver == "osqp" else "DAQP"
                raise InputError(f"solver_settings must be a dict of {which} settings, got {self.solver_settings!r}")
            self._put("solver_settings", freeze("solver_settings", self.solver_settings))
        if self.form not in FORMS:
            raise InputError(f"form must be one of {', '.join(map(repr, FORMS))}, got {self.form!r}")
        if self.cost is not None and self.cost not in COSTS:
            raise InputError(f"cost must be one of {', '.join(map(repr, COSTS))} or None, got {self.cost!r}")


@dataclasses.dataclass(frozen=True)
class OfMPCOptions(SolvedMPCOptions):
    """The paper's OfMPC's options: `SolvedMPCOptions` with ``form="velocity"`` and the moves cost, and horizons
    that default by the delay."""

    IN_EFFECT = {**SolvedMPCOptions.IN_EFFECT, "N": PAPER_HORIZONS[0], "Nu": PAPER_HORIZONS[1]}  # without a delay

    N: int | None = option(None, "prediction horizon, control steps (at most MAX_HORIZON = 2000; None: the paper's "
                                 "10, or 20 with a delay)")
    Nu: int | None = option(None, "control horizon: the free moves, 1 <= Nu <= N (None: the paper's 3, or 8 with a "
                                  "delay)")

    @classmethod
    def default_horizons(cls, delay: float, Ts: float) -> tuple[int, int]:
        """`PAPER_HORIZONS`, or `DELAY_HORIZONS` with a delay (module docstring)."""
        return DELAY_HORIZONS if delay > 0.0 else PAPER_HORIZONS

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.form != "velocity":
            raise InputError("OfMPC is the velocity form; the disturbance form is controllers.make('ofmpc', "
                             "form='disturbance') (pdip_mj.controllers.disturbance_form.DisturbanceMPC)")
        if self.cost not in (None, "moves"):
            raise InputError(f"the velocity form's cost is 'moves' (outputs and Δu), got cost={self.cost!r}; "
                             "cost='target' needs form='disturbance'")


class VelocityMPC(Controller):
    """What the OfMPC and the NMPC share: the design on the upright model, the parameter s, the fallbacks.

    The design (never changed after construction): the velocity form ``At, Bt, Ct`` (Ã, B̃, C̃), the terminal
    weight ``P_N``, the ``tail`` law, its predictions ``pred`` and their Hessian's ``condition_number``, the
    unconstrained gain ``K_mpc`` and the QP ``qp`` (`build_qp`).  A subclass implements ``_solve``.
    """

    Options: type[ControllerOptions] = MPCOptions
    options: MPCOptions
    RESOLVED = ("N", "Nu", "Q", "R", "tail")

    def _design(self) -> None:
        super()._design()
        options = self.options
        (self.N, self.Nu), self.terminal = options.horizons, options.terminal
        self.Q, self.R = design.weights(options.Q, options.R)
        self.soft_penalty, self.slack_weight = options.soft_penalty, options.slack_weight
        self.input_horizon = options.input_horizon
        self.At, self.Bt, self.Ct = design.velocity_form(self.design_plant)
        # the parts of s = [Δx; Δz; y(k−1); u(k−1); 1] (z: the inputs in flight, none without delay)
        nz = len(self.design_plant.A) - N_STATES
        self._s_dz = slice(S_DX.stop, S_DX.stop + nz)
        self._s_y = slice(S_Y_PREV.start + nz, S_Y_PREV.stop + nz)
        self._s_u = slice(S_U_PREV.start + nz, S_U_PREV.stop + nz)
        self._s_xt = slice(S_X_TILDE.start, S_X_TILDE.stop + nz)
        Qx = self.Ct.T @ self.Q @ self.Ct
        P_riccati, K_riccati = design.riccati_terminal_weight(self.At, self.Bt, Qx, self.R,
                                                              min_steps=self.delay_model.riccati_steps)
        self.P_N = P_riccati if self.terminal == "riccati" else Qx
        self.tail, self.pred, self.condition_number = self._choose_tail(options.tail, K_riccati)
        self.K_mpc = self.pred.unconstrained_gain()
        self._Ox, self._Oc = output_maps(self.pred)
        self.qp, self.rows = self._build_qp(self.pred)
        self._s = np.zeros(N_S + nz)
        self._s[-1] = 1.0
        self._z_prev: np.ndarray | None = None
        self._lqr_K: np.ndarray | None = None
        self._x_prev: np.ndarray | None = None
        self._y_prev: np.ndarray | None = None
        self._plan: np.ndarray | None = None
        self._shift = 0

    # --- offline -------------------------------------------------------------------------------------
    @property
    def lqr_K(self) -> np.ndarray:
        """Gain of the saturated-LQR fallback (`controllers.lqr`), computed on first use."""
        if self._lqr_K is None:
            self._lqr_K, _ = design.output_lqr(self.design_plant, self.Q, self.R)
        return self._lqr_K

    def _predict(self, At: np.ndarray, Bt: np.ndarray, Ct: np.ndarray, K: np.ndarray | None) -> design.Prediction:
        """The `controllers.design.Prediction` on (Ã, B̃, C̃) with this controller's weights and horizons."""
        return design.prediction(At, Bt, Ct, self.Q, self.R, self.P_N, self.N, self.Nu, K)

    def _build_qp(self, pred: design.Prediction) -> tuple[ParametricQP, dict[str, slice]]:
        """`build_qp` on ``pred`` with this controller's tail, limits and penalties."""
        return build_qp(pred, self.tail, u_max=self.u_max, x_max=self.params.x_max, soft_penalty=self.soft_penalty,
                        slack_weight=self.slack_weight, input_horizon=self.input_horizon)

    def _choose_tail(self, tail: str | None, K_riccati: np.ndarray) -> tuple[str, design.Prediction, float]:
        """(law, its prediction, its Hessian's condition number): the paper's unless too ill-conditioned."""
        return choose_tail(tail, lambda K: self._predict(self.At, self.Bt, self.Ct, K), K_riccati, self.N * self.Ts,
                           self.title, f"N={self.N}, Nu={self.Nu}", stacklevel=_STACKLEVEL)

    def qp_data(self, x_tilde: np.ndarray, u_prev: np.ndarray) -> dict[str, Any]:
        """The design QP (`qp`) for x̃ and u(k−1), for reference solvers: H, q, A, l, u (dense) and the ``rows``
        of each block (``input``, ``cart_upper``, ``cart_lower``, ``slack``); the last variable is the slack ε."""
        q, l, u = self.qp.data(np.concatenate([x_tilde, u_prev, [1.0]]))
        return {"H": self.qp.H, "q": q, "A": self.qp.A, "l": l, "u": u, "rows": dict(self.rows)}

    # --- online --------------------------------------------------------------------------------------
    def reset(self) -> None:
        super().reset()
        self._x_prev = None
        self._y_prev = None
        self._z_prev = None
        self._plan = None
        self._shift = 0

    def prime_inputs(self, history: InputHistory) -> None:
        """As `Controller.prime_inputs`, and the inputs in flight of the step before, z(k−1), for Δz."""
        super().prime_inputs(history)
        if self._delayed:
            self._z_prev = self.delay_model.known_before(self.history)

    def _parameter(self, x_hat: np.ndarray, y: np.ndarray) -> np.ndarray:
        """s = [x̃(k); u(k−1); 1], written in place, with x̃(k) = [x̂(k) − x̂(k−1); y(k−1)] (with a delay
        [x̂(k) − x̂(k−1); z(k) − z(k−1); y(k−1)], z the inputs in flight); at the first step the plant is taken at
        rest: x(−1) = x(0), z(−1) = z(0)."""
        s = self._s
        if self._x_prev is None:
            self._x_prev, self._y_prev = x_hat, y
        np.subtract(x_hat, self._x_prev, out=s[S_DX])
        if self._delayed:
            z = self.delay_model.known(self.history)
            if self._z_prev is None:
                self._z_prev = z
            np.subtract(z, self._z_prev, out=s[self._s_dz])
            self._z_prev = z
            s[self._s_y], s[self._s_u] = self._y_prev, self.u_prev
        else:
            s[S_Y_PREV], s[S_U_PREV] = self._y_prev, self.u_prev
        self._x_prev, self._y_prev = x_hat, y
        return s

    def _prediction_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """The `output_maps` a shifted plan is predicted with: the design's."""
        return self._Ox, self._Oc

    def _fall_back(self, diag: Diagnostics, x_tilde: np.ndarray, x_hat: np.ndarray
                   ) -> tuple[np.ndarray, Diagnostics]:
        """After a failed solve: the shifted last plan while it has moves left, else the saturated LQR."""
        if self._plan is not None and self._shift + 1 < self.Nu:
            self._shift += 1
            m = N_INPUTS * self._shift
            c = np.concatenate([self._plan[m:], np.zeros(m)])
            diag.fallback = "shifted_plan"
            Ox, Oc = self._prediction_maps()
            out = Ox @ x_tilde + Oc @ c
            diag.predicted_outputs = out[N_INPUTS:].reshape(self.N, N_OUTPUTS)
            return self.u_prev + out[:N_INPUTS], diag
        self._plan = None
        diag.fallback = "lqr"
        return -self.lqr_K @ self.augmented_state(x_hat), diag

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        s = self._parameter(x_hat, y)
        x_tilde = s[self._s_xt]
        s_scale = max(map(abs, s.tolist()))  # = max(s.max(), −s.min()), exactly (s is finite)
        if s_scale > MAX_PARAMETER:
            diag = Diagnostics(0.0, 0, f"state beyond the QP's range (|x̃| > {MAX_PARAMETER:.0e})")
            return self._fall_back(diag, x_tilde, x_hat)
        plan, out, diag = self._solve(s, s_scale, x_hat)
        if plan is None or out is None:
            return self._fall_back(diag, x_tilde, x_hat)
        self._plan, self._shift = plan, 0
        diag.predicted_outputs = out[N_INPUTS:].reshape(self.N, N_OUTPUTS)
        return self.u_prev + out[:N_INPUTS], diag

    def _solve(self, s: np.ndarray, s_scale: float, x_hat: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray | None, Diagnostics]:
        """(plan c, [Δu(k); y(k+1..k+N)] of it, diagnostics) for the parameter s (s_scale = max|s|), or (None,
        None, diagnostics)."""
        raise NotImplementedError


class OfMPC(VelocityMPC):
    """Velocity-form offset-free MPC; see the module docstring for the QP.

    Args:
      params: design model `Params` (default: nominal Table I); the plant may differ.
      Ts: sampling period, s (default `pdip_mj.params.CONTROL_TIMESTEP`).  N, Nu: prediction and control
        horizons (None: the paper's 10, 3; with a delay 20, 8, `DELAY_HORIZONS`).
      Q: 4×4 output weight (default diag(1.5, 0.1, 1.5, 0.1)); R: 2×2 move weight (default 0.05 I).
      terminal: ``"riccati"`` (default) or ``"output"`` (the printed S = Q).
      tail: ``"zero"`` (the paper's law), ``"lqr"`` (pre-stabilised), or None (default: see the module).
      soft_penalty: ρ, the exact penalty on the cart-limit slack; slack_weight: w, its small quadratic.
      solver: ``"exact"`` (default) or ``"osqp"``; solver_settings: that solver's settings.
      observer: ``"full"`` (default), ``"kalman"`` or ``"disturbance"``; observer_options: its covariances.
      form: ``"velocity"`` (this class); ``controllers.make("ofmpc", form="disturbance")`` builds a
        `pdip_mj.controllers.disturbance_form.DisturbanceMPC` with these options instead (its observers are its own).
      cost: None or ``"moves"``, the velocity form's (outputs and Δu).
      delay: the plant's input delay the design and predictions know of, s (module docstring).

    The options are `OfMPCOptions`, checked when the controller is made.
    """

    name = "ofmpc"
    title = "OfMPC"

    Options = OfMPCOptions
    options: OfMPCOptions

    def _design(self) -> None:
        super()._design()
        self.backend = SOLVERS[self.options.solver](self.qp, self.options.solver_settings)

    def reset(self) -> None:
        super().reset()
        self.backend.reset()

    def _solve(self, s: np.ndarray, s_scale: float, x_hat: np.ndarray
               ) -> tuple[np.ndarray | None, np.ndarray | None, Diagnostics]:
        solution = self.backend.solve(s, s_scale)
        diag = Diagnostics(0.0, solution.iterations, solution.status)
        if solution.v is None:
            return None, None, diag
        return solution.v[:-1], solution.outputs, diag
