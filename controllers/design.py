r"""Offline design of the paper's controllers: the discrete plant, the velocity form, prediction matrices,
the terminal weight, LQR and Kalman gains.  Everything is computed once; nothing here runs per step.

Discrete plant (ZOH at T_s, eq. 20 with the slip fixed, ERRATA 9):

.. math::  x(k+1) = A_d x(k) + B_d u(k), \qquad y(k) = C_d x(k), \quad y = [x_1, θ_1, x_2, θ_2]

Velocity form (eq. 21): :math:`\tilde x(k) = [x(k) - x(k-1);\ y(k-1)]`,

.. math::  \tilde A = \begin{bmatrix} A_d & 0 \\ C_d & I \end{bmatrix},\quad
           \tilde B = \begin{bmatrix} B_d \\ 0 \end{bmatrix},\quad \tilde C = [C_d\ \ I],\qquad
           \tilde x(k+1) = \tilde A \tilde x(k) + \tilde B \Delta u(k),\ y(k) = \tilde C \tilde x(k).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from pdip_mj import lagrangian
from pdip_mj.controllers.options import matrix
from pdip_mj.params import ACTUATORS, CONTROL_TIMESTEP, OUTPUTS, STATES, Params, as_params

__all__ = ["C_OUT", "N_INPUTS", "N_OUTPUTS", "N_S", "N_STATES", "N_VELOCITY_STATE", "Plant", "Prediction",
           "Q_PAPER", "R_PAPER", "S_DX", "S_U_PREV", "S_X_TILDE", "S_Y_PREV", "dlqr", "kalman_gains",
           "output_lqr", "prediction", "riccati_terminal_weight", "spectral_radius", "velocity_closed_loop",
           "velocity_form", "weights"]

#: Sizes of the state x, the outputs y and the inputs u (`pdip_mj.params`: 8, 4, 2).
N_STATES, N_OUTPUTS, N_INPUTS = len(STATES), len(OUTPUTS), len(ACTUATORS)
#: Size of the velocity-form state x̃ = [x(k) − x(k−1); y(k−1)] (12).
N_VELOCITY_STATE = N_STATES + N_OUTPUTS
#: The MPC's QP parameter s = [x̃(k); u(k−1); 1] = [x(k) − x(k−1); y(k−1); u(k−1); 1], part by part, and its size.
S_DX = slice(0, N_STATES)
S_Y_PREV = slice(N_STATES, N_VELOCITY_STATE)
S_X_TILDE = slice(0, N_VELOCITY_STATE)
S_U_PREV = slice(N_VELOCITY_STATE, N_VELOCITY_STATE + N_INPUTS)
N_S = N_VELOCITY_STATE + N_INPUTS + 1

#: Output map: the four measured positions (ERRATA 8).
C_OUT = np.hstack([np.eye(N_OUTPUTS), np.zeros((N_OUTPUTS, N_STATES - N_OUTPUTS))])

#: Section IV weights: Q on the outputs, R on the input moves (MPC) or inputs (LQR).
Q_PAPER = np.diag([1.5, 0.1, 1.5, 0.1])
R_PAPER = 0.05 * np.eye(N_INPUTS)


def weights(Q: ArrayLike | None = None, R: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R): the paper's weights where None; else checked (`pdip_mj.controllers.options.matrix`): Q 4×4 symmetric
    positive semi-definite, R 2×2 symmetric positive definite, finite."""
    return (np.array(matrix("Q", Q_PAPER if Q is None else Q, N_OUTPUTS, definite=False)),
            np.array(matrix("R", R_PAPER if R is None else R, N_INPUTS, definite=True)))


@dataclasses.dataclass(frozen=True)
class Plant:
    """The discrete linear design model (A_d, B_d, C_d) of `Params` at T_s."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Ts: float
    params: Params

    @classmethod
    def from_params(cls, params: Params | None = None, Ts: float = CONTROL_TIMESTEP) -> Plant:
        params = as_params(params)
        Ad, Bd = lagrangian.discretize(*lagrangian.linearize(params), Ts)
        return cls(Ad, Bd, C_OUT.copy(), Ts, params)


def velocity_form(plant: Plant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ã, B̃, C̃) of eq. (21)."""
    n, m = plant.B.shape
    p = plant.C.shape[0]
    At = np.block([[plant.A, np.zeros((n, p))], [plant.C, np.eye(p)]])
    Bt = np.vstack([plant.B, np.zeros((p, m))])
    Ct = np.hstack([plant.C, np.eye(p)])
    return At, Bt, Ct


def riccati_terminal_weight(A: np.ndarray, B: np.ndarray, Qx: np.ndarray, R: np.ndarray, tol: float = 1e-10,
                            max_doublings: int = 40, min_steps: int = 0) -> tuple[np.ndarray, np.ndarray]:
    r"""Terminal weight P and gain K of the Riccati recursion, run until the gain converges.

    .. math::  P_{i+1} = Q_x + A^\top P_i A - A^\top P_i B (R + B^\top P_i B)^{-1} B^\top P_i A, \quad P_0 = Q_x,
               \qquad K = (R + B^\top P B)^{-1} B^\top P A

    On the velocity form a stabilising DARE solution does not exist (2 inputs, 4 output integrators leave
    modes on the unit circle that no input reaches), but K_i converges; P keeps growing along the
    unreachable directions, which no move can affect, so the MPC's solution does not depend on it
    (ERRATA 10).  The recursion is evaluated by doubling (the structure-preserving doubling algorithm):
    with G = B R⁻¹ Bᵀ, A₀ = A, G₀ = G, H₀ = Q_x,

    .. math::  A_{j+1} = A_j (I + G_j H_j)^{-1} A_j, \quad G_{j+1} = G_j + A_j (I + G_j H_j)^{-1} G_j A_j^\top,
               \quad H_{j+1} = H_j + A_j^\top H_j (I + G_j H_j)^{-1} A_j

    H_j is P after 2^j − 1 steps, so ~8 doublings replace the ~175 steps that T_s = 0.05 s needs (and
    ~11 the ~1500 of T_s = 0.005 s).  Stops when K changes by less than ``tol`` (relative), once the recursion
    has run at least ``min_steps`` steps (2^{j+1} − 1 ≥ min_steps).  On a model with an input delay of n_q periods
    the first n_q steps' gains are exactly 0 (no input reaches a weighted output sooner), which the test would
    take for convergence: the delayed designs pass min_steps = 2 (n_q + 1)
    (`pdip_mj.controllers.delay.DelayModel.riccati_steps`).  Returns (P, K).
    """
    n = A.shape[0]
    A_j, G_j, H_j = A, B @ np.linalg.solve(R, B.T), Qx
    K = np.zeros((B.shape[1], n))
    for j in range(max_doublings):
        W = np.eye(n) + G_j @ H_j
        WA, WG = np.linalg.solve(W, A_j), np.linalg.solve(W, G_j)
        A_j, G_j, H_j = A_j @ WA, G_j + A_j @ WG @ A_j.T, H_j + A_j.T @ H_j @ WA
        H_j = 0.5 * (H_j + H_j.T)
        K_next = np.linalg.solve(R + B.T @ H_j @ B, B.T @ H_j @ A)
        if np.abs(K_next - K).max() <= tol * max(1.0, np.abs(K_next).max()) and 2**(j + 1) - 1 >= min_steps:
            return H_j, K_next
        K = K_next
    raise RuntimeError(f"Riccati recursion gain did not converge in 2^{max_doublings} steps")


@dataclasses.dataclass(frozen=True)
class Prediction:
    r"""Predictions over the horizon with moves :math:`\Delta u(k+i) = -K \tilde x(k+i) + c_i`, the free
    :math:`c = [c_0; \dots; c_{N_u-1}]` and :math:`c_i = 0` for i ≥ N_u:

    * K = 0: the paper's law, Δu = 0 after the N_u free moves (eq. 22);
    * K = the Riccati gain: pre-stabilised predictions, the moves after N_u follow the LQR ("LQR tail").

    The moves :math:`[\Delta u(k); \dots; \Delta u(k+N-1)] = U_x \tilde x(k) + U_c c`, the outputs
    y(k+1..k+N) = ``Y_x x̃ + Y_c c``, and, with the predicted states
    :math:`[\tilde x(k+1); \dots; \tilde x(k+N)] = X_x \tilde x(k) + X_c c`, the cost (eq. 23)

    .. math::  \sum_{i=1}^{N-1} \tilde x_i^\top \tilde C^\top Q \tilde C \tilde x_i + \tilde x_N^\top P_N \tilde x_N
               + \sum_{i=0}^{N-1} \Delta u_i^\top R \Delta u_i = \tfrac12 c^\top H c + \tilde x^\top F c + \text{const}.
    """

    U_x: np.ndarray
    U_c: np.ndarray
    Y_x: np.ndarray
    Y_c: np.ndarray
    H: np.ndarray
    F: np.ndarray
    K: np.ndarray

    @property
    def N(self) -> int:
        """The prediction horizon."""
        return self.U_x.shape[0] // self.K.shape[0]

    @property
    def Nu(self) -> int:
        """The control horizon: the free moves c_0 … c_{N_u−1}."""
        return self.U_c.shape[1] // self.K.shape[0]

    def unconstrained_gain(self) -> np.ndarray:
        """K_mpc with Δu(k) = −K_mpc x̃(k) when no constraint is active."""
        m = self.K.shape[0]
        return -(self.U_x[:m] - self.U_c[:m] @ np.linalg.solve(self.H, self.F.T))


def prediction(At: np.ndarray, Bt: np.ndarray, Ct: np.ndarray, Q: np.ndarray, R: np.ndarray, P_N: np.ndarray,
               N: int, Nu: int, K: np.ndarray | None = None) -> Prediction:
    """`Prediction` for the velocity form (Ã, B̃, C̃), weights Q, R, P_N, horizons N ≥ N_u, tail gain K (or 0)."""
    nx, m = Bt.shape
    p = Ct.shape[0]
    K = np.zeros((m, nx)) if K is None else np.asarray(K, float)
    closed = At - Bt @ K
    X_x, X_c = np.zeros((N * nx, nx)), np.zeros((N * nx, Nu * m))
    U_x, U_c = np.zeros((N * m, nx)), np.zeros((N * m, Nu * m))
    x_x, x_c = np.eye(nx), np.zeros((nx, Nu * m))  # x̃(k+i) = x_x x̃(k) + x_c c, from i = 0
    for i in range(N):
        free = np.zeros((m, Nu * m))
        if i < Nu:
            free[:, i * m:(i + 1) * m] = np.eye(m)
        U_x[i * m:(i + 1) * m], U_c[i * m:(i + 1) * m] = -K @ x_x, -K @ x_c + free
        x_x, x_c = closed @ x_x, closed @ x_c + Bt @ free
        X_x[i * nx:(i + 1) * nx], X_c[i * nx:(i + 1) * nx] = x_x, x_c
    # Block-diagonal weights applied block by block: Q̄ = blkdiag(C̃ᵀQC̃, …, P_N), R̄ = blkdiag(R, …).
    Qx = Ct.T @ Q @ Ct
    Xx, Xc = X_x.reshape(N, nx, nx), X_c.reshape(N, nx, Nu * m)
    Ux, Uc = U_x.reshape(N, m, nx), U_c.reshape(N, m, Nu * m)
    weights = np.concatenate([np.broadcast_to(Qx, (N - 1, nx, nx)), P_N[None]])
    WXc = weights @ Xc
    RUc = R @ Uc
    H = np.einsum("iac,iad->cd", Xc, WXc) + np.einsum("iac,iad->cd", Uc, RUc)
    F = (np.einsum("iac,iad->cd", WXc, Xx) + np.einsum("iac,iad->cd", RUc, Ux)).T
    Y_x, Y_c = (Ct @ Xx).reshape(N * p, nx), (Ct @ Xc).reshape(N * p, Nu * m)
    return Prediction(U_x, U_c, Y_x, Y_c, 0.5 * (H + H.T), F, K)


def velocity_closed_loop(plant: Plant, K_mpc: np.ndarray) -> np.ndarray:
    r"""Closed-loop matrix of the plant under Δu = −K_mpc x̃ on the minimal state z(k) = [x(k); u(k−1)].

    With :math:`x(k-1) = A_d^{-1}(x(k) - B_d u(k-1))`, :math:`\tilde x = T z`, and
    :math:`z(k+1) = \begin{bmatrix} A_d & B_d \\ 0 & I \end{bmatrix} z + \begin{bmatrix} B_d \\ I \end{bmatrix}
    (-K_{mpc} T z)`.  (The 12-state velocity form adds 2 unreachable modes at 1 that are not motions of the plant.)
    """
    n, m = plant.B.shape
    Ainv = np.linalg.inv(plant.A)
    previous = np.hstack([Ainv, -Ainv @ plant.B])  # x(k−1) from z
    T = np.vstack([np.hstack([np.eye(n), np.zeros((n, m))]) - previous, plant.C @ previous])
    F = np.block([[plant.A, plant.B], [np.zeros((m, n)), np.eye(m)]])
    G = np.vstack([plant.B, np.eye(m)])
    return F - G @ K_mpc @ T


def spectral_radius(M: np.ndarray) -> float:
    """max |λ| over the eigenvalues λ of M."""
    return float(np.abs(np.linalg.eigvals(M)).max())


def dlqr(A: np.ndarray, B: np.ndarray, Qx: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR: (K, P) for u = −K x minimising Σ xᵀQx x + uᵀRu = x₀ᵀPx₀ (DARE solution P)."""
    P = scipy.linalg.solve_discrete_are(A, B, Qx, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return K, P


def output_lqr(plant: Plant, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`dlqr` of ``plant`` with the output weight moved onto the state: Q_x = Cᵀ Q C."""
    return dlqr(plant.A, plant.B, plant.C.T @ Q @ plant.C, R)


def kalman_gains(plant: Plant, Qn: ArrayLike | None = None, Rn: ArrayLike | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Steady-state Kalman gains for x(k+1) = A x + B u + w, y = C x + v, cov(w) = Q_n, cov(v) = R_n.

    P is the a-priori (predicted) error covariance from the filter DARE.  Returns (L_filter, L_predictor, P):

    * filter form:    x̂(k|k) = x̂(k|k−1) + L_f (y(k) − C x̂(k|k−1)),  L_f = P Cᵀ (C P Cᵀ + R_n)⁻¹;
    * predictor form: x̂(k+1|k) = A x̂(k|k−1) + B u(k) + L_p (y(k) − C x̂(k|k−1)),  L_p = A L_f.
    """
    n = plant.A.shape[0]
    Qn = np.eye(n) if Qn is None else np.asarray(Qn, float)
    Rn = np.eye(plant.C.shape[0]) if Rn is None else np.asarray(Rn, float)
    P = scipy.linalg.solve_discrete_are(plant.A.T, plant.C.T, Qn, Rn)
    L_f = P @ plant.C.T @ np.linalg.inv(plant.C @ P @ plant.C.T + Rn)
    return L_f, plant.A @ L_f, P
