r"""The disturbance-model offset-free MPC, beside the paper's velocity form (`pdip_mj.controllers.velocity_form`),
on the same QP machinery (`pdip_mj.controllers.mpc_qp`): ``controllers.make("ofmpc", form="disturbance")`` builds
a `DisturbanceMPC`.  Its two observers are `pdip_mj.controllers.observers.disturbance_models`.

**Disturbance model** (Pannocchia & Rawlings 2003).  The design model (A, B, C) of `controllers.design`
(A = A_d, B = B_d of eq. 20, y the four positions) with n_d integrating disturbances d:

.. math::  x(k+1) = A x(k) + B u(k) + B_d d(k), \qquad d(k+1) = d(k), \qquad y(k) = C x(k) + C_d d(k).

An observer of the augmented model removes the offset only if the model is detectable: with (A, C)
detectable, :math:`\operatorname{rank}\begin{bmatrix} I - A & -B_d \\ C & C_d \end{bmatrix} = n + n_d`;
with n_d = n_y its steady state reproduces the measurements exactly.  The two observers (``observer``):

* ``"full"`` (default, `DeadbeatDisturbance`): the state is measured (y = x, C = I₈ in the rank condition),
  C_d = 0, and d̂ is deadbeat, from the model's one-step residual r(k) = x(k) − A x(k−1) − B u(k−1).  Its
  ``model``: ``"input"`` (default), a constant force on each cart, B_d = B, d̂ = B⁺ r (n_d = 2, rank 10); or
  ``"state"``, a disturbance on every state, B_d = I₈, d̂ = r (n_d = 8, rank 16): the velocity form's (below).
* ``"disturbance"`` (`AugmentedKalman`): the four positions, measured with noise; d = [F₁, F₂, b_θ1, b_θ2],
  a constant force on each cart entering like the input and a constant offset of each angle sensor:
  B_d = [B, 0], C_d = [0, E_θ], n_d = n_y = 4, rank 12.  (Offsets of the cart sensors instead fail the
  rank condition, rank 11: the carts' common translation is then indistinguishable from the offsets.)
  The steady-state Kalman filter of the augmented model, in filter form, as `pdip_mj.controllers.observers.Kalman`.

**Target** (Muske & Badgwell 2002; Maeder & Morari 2007; Maeder, Borrelli & Morari 2009).  Two inputs hold
at most two outputs at a set point, so the controlled variables are the cart positions z = H y (H selects
x₁, x₂), with r = 0:

.. math::  \begin{bmatrix} A - I & B \\ H C & 0 \end{bmatrix} \begin{bmatrix} x_s \\ u_s \end{bmatrix} =
           \begin{bmatrix} -B_d \hat d \\ r - H C_d \hat d \end{bmatrix}, \qquad y_s = C x_s + C_d \hat d.

The matrix is nonsingular (condition number 177 on the Table I model), so (x_s, u_s) is a fixed linear map
of d̂.  For the cart-force models (``"disturbance"``, and ``"full"`` with ``model="input"``) H C_d = 0 and
the target is x_s = 0, u_s = −[F̂₁, F̂₂]: the pushes are cancelled, and the angle offsets are read off the
measurements rather than held.  For ``model="state"`` the map has norm 66: the target follows every
residual of the model, which makes the target cost fall on the MuJoCo plant from x̄ (it is no default).

**Costs** (``cost``).  ``"target"`` (default), the standard form: in the deviations δx = x − x_s,
δu = u − u_s, for which δx(k+1) = A δx + B δu exactly, with the moves δu(k+i) = −K δx(k+i) + c_i
(`controllers.design.prediction` on (A, B, C)),

.. math::  \min_{c,\ ε \ge 0}\ \sum_{i=1}^{N-1} \lVert C δx(k+i) \rVert_Q^2 + δx(k+N)^\top P\, δx(k+N)
           + \sum_{i=0}^{N-1} \lVert δu(k+i) \rVert_R^2 + ρ ε + \tfrac12 w ε^2

s.t. |u_s + δu(k+j)| ≤ u_max for j < J and |y_s + C δx(k+i)| ≤ x_max + ε on the carts, i = 1..N.  P is the
DARE solution of (A, B, CᵀQC, R) (``terminal="riccati"``; K its gain for the LQR tail) or CᵀQC
(``"output"``).  The QP is `build_target_qp`, in s = [δx(k); u_s; y_s; 1].  R weighs u − u_s here, not
the moves: its default is `R_TARGET`, not the paper's 0.05 I.

``"moves"``: the velocity form's cost on this model.  With ξ = [x; d; u(k−1)],

.. math::  ξ(k+1) = Φ ξ(k) + Γ Δu(k), \quad y = C_ξ ξ, \qquad
           Φ = \begin{bmatrix} A & B_d & B \\ 0 & I & 0 \\ 0 & 0 & I \end{bmatrix},\
           Γ = \begin{bmatrix} B \\ 0 \\ I \end{bmatrix},\ C_ξ = [C\ \ C_d\ \ 0],

the QP of `pdip_mj.controllers.mpc_qp` (outputs and moves, soft cart limits, input limits over J moves, the tails)
with ξ in place of x̃: `pdip_mj.controllers.mpc_qp.build_qp` in s = [ξ; u(k−1); 1], and P_N the Riccati-recursion
weight of (Φ, Γ, C_ξᵀ Q C_ξ, R).

**The velocity form is a disturbance model** (Pannocchia, Gabiccini & Artoni 2015).  Take B_d = I, C_d = 0
(``observer="full"``, ``observer_options={"model": "state"}``) and, since A = e^{A_c T_s} is invertible,
the map T: ξ ↦ x̃ that runs the model one step back, x(k−1) = A⁻¹(x − B u(k−1) − d):

.. math::  T ξ = \begin{bmatrix} x - x(k-1) \\ C x(k-1) \end{bmatrix}, \qquad
           T = \begin{bmatrix} I - A^{-1} & A^{-1} & A^{-1} B \\ C A^{-1} & -C A^{-1} & -C A^{-1} B \end{bmatrix}.

Then T Φ = Ã T, T Γ = B̃ and C_ξ = C̃ T: T carries the disturbance model's predictions onto the velocity
form's (eq. 21).  The Riccati recursions follow, P_i^ξ = Tᵀ P_i T and K^ξ = K T, so the moves-cost QP at ξ
is the velocity form's QP at x̃ = T ξ: the same H, the same linear term, the same rows.  With the deadbeat
observer, A⁻¹(x(k) − B u(k−1) − d̂(k)) is exactly the measured x(k−1), so T ξ(k) = [x(k) − x(k−1); y(k−1)]
is the velocity form's x̃(k) (at the first step both take x(−1) = x(0), u(−1) = 0).  The two controllers
solve one QP each step and apply the same u(k).  So the velocity form is the disturbance-model MPC whose
disturbance model puts a disturbance on every state (n_d = 8 > n_y = 4), whose observer is deadbeat (the
last residual of the model, unfiltered) and whose cost is on the moves Δu.  `tests/controllers/test_disturbance_form.py`
finds the closed loops on the MuJoCo plant, the input limits active, equal to round-off.  (With an estimator
of noisy outputs, x̃ = [x̂(k) − x̂(k−1); y(k−1)] adds the raw y(k−1): B_d = [I, 0], C_d = [0, I], n_d = 12, with
d̂ = [x̂(k) − A x̂(k−1) − B u(k−1); y(k−1) − C x̂(k−1)] by the same algebra.)

**With an input delay** (``delay``, `pdip_mj.controllers.delay`): the target is unchanged (at a steady state the
inputs in flight all equal u_s, and Γ_0 u_s + Γ_1 u_s = B u_s), and the deviations of the augmented state
δξ = [x − x_s; u(k−1) − u_s; …; u(k−n_q) − u_s] obey δξ(k+1) = A_ξ δξ + B_ξ δu exactly, so the target cost's
predictions, terminal weight and tail are those of (A_ξ, B_ξ, C_ξ), in s = [δξ(k); u_s; y_s; 1].  The moves
cost runs on [ξ; d; u(k−1)] (u(k−1) is then also ξ's first queue block: a redundant state, harmless to the
Riccati recursion and the QP).  A push is not delayed: B_d acts on x alone.  The observers predict through the
inputs in flight (`pdip_mj.controllers.observers.disturbance_models`).  The horizons stay 10, 3 with a delay
(from x̿ this form holds every delay the prototype tried up to 200 ms with them).

**When a solve fails**, as the OfMPC: never applied; the shifted last plan while it has moves left, then the
saturated LQR about the target, u = u_s − K (ξ̂ − ξ_s); `Diagnostics.fallback` says which.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pdip_mj.controllers import design
from pdip_mj.controllers.base import Controller, Diagnostics
from pdip_mj.controllers.design import N_INPUTS, N_OUTPUTS, N_STATES
from pdip_mj.controllers.mpc_qp import MAX_PARAMETER, build_qp, choose_tail, input_rows, output_maps, soft_qp
from pdip_mj.controllers.observers.disturbance_models import DISTURBANCE_MODEL_OBSERVERS
from pdip_mj.controllers.options import option
from pdip_mj.controllers.qp import SOLVERS, ParametricQP
from pdip_mj.controllers.velocity_form import SolvedMPCOptions
from pdip_mj.errors import InputError
from pdip_mj.params import CART_OUTPUTS

__all__ = ["R_TARGET", "DisturbanceMPC", "DisturbanceMPCOptions", "build_target_qp", "target_map"]

#: The target cost's default R on u − u_s: its full-state loop on the linear model then has the velocity form's
#: spectral radius (0.930 against 0.929; the paper's R = 0.05 I, meant for the moves, gives 0.981 and 1.021
#: on 1.2x masses).
R_TARGET = 1e-3 * np.eye(N_INPUTS)


@dataclasses.dataclass(frozen=True)
class DisturbanceMPCOptions(SolvedMPCOptions):
    """The disturbance form's options: the OfMPC's (`SolvedMPCOptions`), with its own observers (``"full"``:
    `DeadbeatDisturbance`, the default; ``"disturbance"``: `AugmentedKalman`) and its own cost, whose R default
    is the cost's: `R_TARGET` on u − u_s (``"target"``), the paper's 0.05 I on Δu (``"moves"``)."""

    OBSERVER_REGISTRY = DISTURBANCE_MODEL_OBSERVERS

    form: str = option("disturbance", "'disturbance': the disturbance-model form (this one)")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.form != "disturbance":
            raise InputError("DisturbanceMPC is the disturbance form (form='disturbance'); the velocity form is "
                             "controllers.make('ofmpc')")


def target_map(plant: design.Plant, Bd: np.ndarray, Cd: np.ndarray) -> np.ndarray:
    """S with [x_s; u_s] = S d̂: the target of the module docstring for the cart positions, r = 0."""
    n, m = plant.B.shape
    H = np.eye(N_OUTPUTS)[list(CART_OUTPUTS)]
    M = np.block([[plant.A - np.eye(n), plant.B], [H @ plant.C, np.zeros((len(H), m))]])
    return np.linalg.solve(M, np.vstack([-Bd, -H @ Cd]))


def build_target_qp(pred: design.Prediction, J: int, *, u_max: float, x_max: float, soft_penalty: float,
                    slack_weight: float) -> tuple[ParametricQP, dict[str, slice]]:
    """The target-cost QP of the module docstring on the deviation predictions ``pred`` (of (A, B, C)), in
    v = [c; ε] with s = [δx(k); u_s; y_s; 1], the input limits over J moves; its outputs are [u(k); y(k+1..k+N)]
    (as `pdip_mj.controllers.mpc_qp.build_qp`, whose ``rows`` it has)."""
    m, N, p = N_INPUTS, pred.N, N_OUTPUTS
    tiles_u = np.kron(np.ones((J, 1)), np.eye(m))
    tiles_y = np.kron(np.ones((N, 1)), np.eye(p))
    cart = [i * p + c for i in range(N) for c in CART_OUTPUTS]

    def of_s(dx: np.ndarray, u_s: np.ndarray | None = None, y_s: np.ndarray | None = None) -> np.ndarray:
        """A map of s = [δx; u_s; y_s; 1] from its parts."""
        rows = len(dx)
        return np.hstack([dx, np.zeros((rows, m)) if u_s is None else u_s,
                          np.zeros((rows, p)) if y_s is None else y_s, np.zeros((rows, 1))])

    Ox, Oc = output_maps(pred)  # [δu(k); y(k+1..k+N) − y_s]
    outputs = of_s(Ox, np.vstack([np.eye(m), np.zeros((N * p, m))]), np.vstack([np.zeros((m, p)), tiles_y]))
    return soft_qp(pred.H, of_s(pred.F.T), (of_s(pred.U_x[:m * J], tiles_u), pred.U_c[:m * J]),
                   (of_s(pred.Y_x[cart], y_s=tiles_y[cart]), pred.Y_c[cart]), (outputs, Oc), u_max=u_max,
                   x_max=x_max, soft_penalty=soft_penalty, slack_weight=slack_weight)


class DisturbanceMPC(Controller):
    """Disturbance-model offset-free MPC (integrating disturbances, a steady-state target); see the module.

    Options: `DisturbanceMPCOptions`, the OfMPC's with the form's observers and cost.

    Design (fixed after construction): the ``estimator`` (the observer, with its ``d_hat``) and its disturbance
    model ``Bd``, ``Cd``; the target map ``S`` ([x_s; u_s] = S d̂); the predictions ``pred`` of the ``tail`` law
    and their Hessian's ``condition_number``; the terminal weight ``P_N``; the QP ``qp``; the LQR fallback's
    gain ``lqr_K``.
    """

    name = "ofmpc"
    title = "OfMPC (disturbance model)"

    Options = DisturbanceMPCOptions
    options: DisturbanceMPCOptions
    RESOLVED = ("N", "Nu", "Q", "R", "tail")

    def _make_observer(self) -> Any:
        """Its own observers, of the state and the disturbance (`DISTURBANCE_MODEL_OBSERVERS`)."""
        return DISTURBANCE_MODEL_OBSERVERS.make(self.options.observer, self.plant, self.options.observer_options,
                                                self.observer_delay)

    def _design(self) -> None:
        super()._design()
        options = self.options
        self.cost = "target" if options.cost is None else options.cost
        R = R_TARGET if options.R is None and self.cost == "target" else options.R
        self.estimator = self.observer  # x̂ and d̂; the base calls it
        (self.N, self.Nu), self.terminal = options.horizons, options.terminal
        self.Q, self.R = design.weights(options.Q, R)
        self.input_horizon = options.input_horizon
        self.soft_penalty, self.slack_weight = options.soft_penalty, options.slack_weight
        A, B, C = self.design_plant.A, self.design_plant.B, self.design_plant.C  # (A_ξ, B_ξ, C_ξ) with a delay
        self.Bd, self.Cd = self.estimator.Bd, self.estimator.Cd
        self.S = target_map(self.plant, self.Bd, self.Cd)
        self.lqr_K, P_lqr = design.output_lqr(self.design_plant, self.Q, self.R)
        limits = {"u_max": self.u_max, "x_max": self.params.x_max, "soft_penalty": self.soft_penalty,
                  "slack_weight": self.slack_weight}
        if self.cost == "target":
            self.P_N = P_lqr if self.terminal == "riccati" else C.T @ self.Q @ C
            self.tail, self.pred, self.condition_number = self._choose_tail(options.tail, A, B, C, self.lqr_K)
            J = input_rows(self.N, self.Nu, self.tail, self.input_horizon)
            self.qp, self.rows = build_target_qp(self.pred, J, **limits)
        else:
            nd, m, n_xi = self.Bd.shape[1], N_INPUTS, len(A)
            Bd = self.Bd if n_xi == N_STATES else np.vstack([self.Bd, np.zeros((n_xi - N_STATES, nd))])  # undelayed
            self.Phi = np.block([[A, Bd, B], [np.zeros((nd, n_xi)), np.eye(nd), np.zeros((nd, m))],
                                 [np.zeros((m, n_xi + nd)), np.eye(m)]])
            self.Gamma = np.vstack([B, np.zeros((nd, m)), np.eye(m)])
            self.C_xi = np.hstack([C, self.Cd, np.zeros((N_OUTPUTS, m))])
            Q_xi = self.C_xi.T @ self.Q @ self.C_xi
            P_riccati, K_riccati = design.riccati_terminal_weight(self.Phi, self.Gamma, Q_xi, self.R,
                                                                  min_steps=self.delay_model.riccati_steps)
            self.P_N = P_riccati if self.terminal == "riccati" else Q_xi
            self.tail, self.pred, self.condition_number = self._choose_tail(options.tail, self.Phi, self.Gamma,
                                                                            self.C_xi, K_riccati)
            self.qp, self.rows = build_qp(self.pred, self.tail, input_horizon=self.input_horizon, **limits)
        self._s = np.zeros(self.qp.Gq.shape[1])
        self._s[-1] = 1.0
        self.backend = SOLVERS[options.solver](self.qp, options.solver_settings)
        self.reset()

    def _choose_tail(self, tail: str | None, A: np.ndarray, B: np.ndarray, C: np.ndarray, K_tail: np.ndarray
                     ) -> tuple[str, design.Prediction, float]:
        """`pdip_mj.controllers.mpc_qp.choose_tail` on the predictions of (A, B, C) with this controller's weights."""
        def predict(K: np.ndarray | None) -> design.Prediction:
            return design.prediction(A, B, C, self.Q, self.R, self.P_N, self.N, self.Nu, K)

        return choose_tail(tail, predict, K_tail, self.N * self.Ts, self.title, f"N={self.N}, Nu={self.Nu}",
                           stacklevel=5)  # to the code that made the controller

    def reset(self) -> None:
        super().reset()
        self.backend.reset()
        self._plan: np.ndarray | None = None
        self._shift = 0

    def target(self, d_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x_s, u_s) for the disturbance estimate d̂ (the module docstring's target)."""
        xu = self.S @ d_hat
        return xu[:N_STATES], xu[N_STATES:]

    def _deviation(self, x_hat: np.ndarray, x_s: np.ndarray, u_s: np.ndarray) -> np.ndarray:
        """δξ = ξ̂ − ξ_s: x̂ − x_s, and with a delay the inputs in flight less u_s."""
        if not self._delayed:
            return x_hat - x_s
        return np.concatenate([x_hat - x_s, self.delay_model.known(self.history) - np.tile(u_s, self.delay_model.n_q)])

    def _parameter(self, x_hat: np.ndarray, x_s: np.ndarray, u_s: np.ndarray, d_hat: np.ndarray) -> np.ndarray:
        """s, written in place: [δx(k); u_s; y_s; 1] (cost ``"target"``) or [ξ(k); u(k−1); 1] (``"moves"``), with
        a delay δξ and ξ in place of δx and x (the inputs in flight appended)."""
        s, m = self._s, N_INPUTS
        if self._delayed:
            n = len(self.design_plant.A)
            if self.cost == "target":
                s[:n], s[n:n + m] = self._deviation(x_hat, x_s, u_s), u_s
                s[n + m:-1] = self.plant.C @ x_s + self.Cd @ d_hat
            else:
                nd = len(d_hat)
                s[:n], s[n:n + nd] = self.augmented_state(x_hat), d_hat
                s[n + nd:n + nd + m], s[n + nd + m:-1] = self.u_prev, self.u_prev
            return s
        n = N_STATES
        if self.cost == "target":
            s[:n], s[n:n + m] = x_hat - x_s, u_s
            s[n + m:-1] = self.plant.C @ x_s + self.Cd @ d_hat
        else:
            nd = len(d_hat)
            s[:n], s[n:n + nd], s[n + nd:n + nd + m], s[n + nd + m:-1] = x_hat, d_hat, self.u_prev, self.u_prev
        return s

    def _applied(self, out: np.ndarray) -> np.ndarray:
        """u(k) from the QP's first output: u(k) itself (``"target"``), or Δu(k) on u(k−1) (``"moves"``)."""
        return out[:N_INPUTS] if self.cost == "target" else self.u_prev + out[:N_INPUTS]

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        d_hat = self.estimator.d_hat
        x_s, u_s = self.target(d_hat)
        s = self._parameter(x_hat, x_s, u_s, d_hat)
        s_scale = max(map(abs, s.tolist()))
        if s_scale > MAX_PARAMETER:
            diag = Diagnostics(0.0, 0, f"state beyond the QP's range (|s| > {MAX_PARAMETER:.0e})")
            return self._fall_back(diag, s, x_hat, x_s, u_s)
        solution = self.backend.solve(s, s_scale)
        diag = Diagnostics(0.0, solution.iterations, solution.status)
        if solution.v is None or solution.outputs is None:
            return self._fall_back(diag, s, x_hat, x_s, u_s)
        self._plan, self._shift = solution.v[:-1], 0
        diag.predicted_outputs = solution.outputs[N_INPUTS:].reshape(self.N, N_OUTPUTS)
        return self._applied(solution.outputs), diag

    def _fall_back(self, diag: Diagnostics, s: np.ndarray, x_hat: np.ndarray, x_s: np.ndarray, u_s: np.ndarray
                   ) -> tuple[np.ndarray, Diagnostics]:
        """After a failed solve: the shifted last plan while it has moves left, else the saturated LQR about the
        target."""
        if self._plan is not None and self._shift + 1 < self.Nu:
            self._shift += 1
            m = N_INPUTS * self._shift
            v = np.concatenate([self._plan[m:], np.zeros(m + 1)])  # [shifted c; ε = 0]
            out = self.qp.outputs_of(v, s)
            diag.fallback = "shifted_plan"
            diag.predicted_outputs = out[N_INPUTS:].reshape(self.N, N_OUTPUTS)
            return self._applied(out), diag
        self._plan = None
        diag.fallback = "lqr"
        return u_s - self.lqr_K @ self._deviation(x_hat, x_s, u_s), diag
