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

from pdip_mj import lagrangian
from pdip_mj.errors import InputError
from pdip_mj.params import CONTROL_TIMESTEP, Params, as_params

#: Output map: the four measured positions (ERRATA 8).
C_OUT = np.hstack([np.eye(4), np.zeros((4, 4))])

#: Section IV weights: Q on the outputs, R on the input moves (MPC) or inputs (LQR).
Q_PAPER = np.diag([1.5, 0.1, 1.5, 0.1])
R_PAPER = 0.05 * np.eye(2)


def weights(Q=None, R=None) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R): the paper's weights where None; else checked: Q 4×4 symmetric PSD, R 2×2 symmetric PD, finite."""
    return (_weight("Q", Q_PAPER if Q is None else Q, 4, definite=False),
            _weight("R", R_PAPER if R is None else R, 2, definite=True))


def _weight(name: str, value, n: int, definite: bool) -> np.ndarray:
    try:
        W = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a {n}x{n} matrix of numbers, got {value!r}") from None
    if W.shape != (n, n):
        raise InputError(f"{name} must be {n}x{n}, got shape {W.shape}")
    if not np.isfinite(W).all():
        raise InputError(f"{name} must be finite, got {W.tolist()}")
    if not np.allclose(W, W.T, rtol=1e-12, atol=0):
        raise InputError(f"{name} must be symmetric, got {W.tolist()}")
    lowest = np.linalg.eigvalsh(W).min()
    if (lowest <= 0) if definite else (lowest < -1e-12 * max(1.0, np.abs(W).max())):
        raise InputError(f"{name} must be positive {'definite' if definite else 'semi-definite'}; "
                         f"its smallest eigenvalue is {lowest:.3g}")
    return W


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


def riccati_terminal_weight(A, B, Qx, R, tol: float = 1e-10, max_iter: int = 500) -> tuple[np.ndarray, int]:
    r"""Terminal state weight P from the Riccati recursion, iterated until its gain converges.

    .. math::  P_{i+1} = Q_x + A^\top P_i A - A^\top P_i B (R + B^\top P_i B)^{-1} B^\top P_i A,
               \quad P_0 = Q_x, \quad K_i = (R + B^\top P_i B)^{-1} B^\top P_i A

    On the velocity form a stabilising DARE solution does not exist (2 inputs, 4 output integrators leave
    modes on the unit circle that no input reaches), but the gain K_i converges; P keeps growing along the
    unreachable directions, which the inputs cannot affect (ERRATA 10).  Returns (P, iterations).
    """
    P = Qx.copy()
    K = np.zeros((B.shape[1], A.shape[0]))
    for i in range(1, max_iter + 1):
        K_next = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Qx + A.T @ P @ (A - B @ K_next)
        P = 0.5 * (P + P.T)
        if np.abs(K_next - K).max() <= tol * max(1.0, np.abs(K_next).max()):
            return P, i
        K = K_next
    raise RuntimeError(f"Riccati recursion gain did not converge in {max_iter} iterations")


@dataclasses.dataclass(frozen=True)
class Prediction:
    r"""Condensed predictions over the horizon: :math:`\tilde X = \Phi \tilde x(k) + \Gamma z`,
    :math:`z = [\Delta u(k); \dots; \Delta u(k+N_u-1)]`, :math:`\tilde X = [\tilde x(k+1); \dots; \tilde x(k+N)]`,
    and the quadratic cost :math:`\tfrac12 z^\top H z + \tilde x(k)^\top F z` (eq. 23) with
    :math:`H = \Gamma^\top \bar Q \Gamma + \bar R`, :math:`F = \Phi^\top \bar Q \Gamma`,
    :math:`\bar Q = \mathrm{blkdiag}(\tilde C^\top Q \tilde C, \dots, \tilde C^\top Q \tilde C, P_N)`.
    ``Y_*`` are the predicted outputs y(k+1..k+N): rows ``Y_Phi x̃ + Y_Gamma z``.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    Y_Phi: np.ndarray
    Y_Gamma: np.ndarray
    H: np.ndarray
    F: np.ndarray


def prediction(At, Bt, Ct, Q, R, P_N, N: int, Nu: int) -> Prediction:
    nx, m = Bt.shape
    powers = [np.eye(nx)]
    for _ in range(N):
        powers.append(At @ powers[-1])
    Phi = np.vstack(powers[1:])
    Gamma = np.zeros((N * nx, Nu * m))
    for i in range(1, N + 1):
        for j in range(min(i, Nu)):
            Gamma[(i - 1) * nx:i * nx, j * m:(j + 1) * m] = powers[i - 1 - j] @ Bt
    Qbar = scipy.linalg.block_diag(*([Ct.T @ Q @ Ct] * (N - 1) + [P_N]))
    Rbar = scipy.linalg.block_diag(*([R] * Nu))
    Cbar = scipy.linalg.block_diag(*([Ct] * N))
    H = Gamma.T @ Qbar @ Gamma + Rbar
    return Prediction(Phi, Gamma, Cbar @ Phi, Cbar @ Gamma, 0.5 * (H + H.T), Phi.T @ Qbar @ Gamma)


def unconstrained_gain(pred: Prediction, m: int) -> np.ndarray:
    """K_mpc with Δu(k) = −K_mpc x̃(k): the first block of −H⁻¹Fᵀ."""
    return np.linalg.solve(pred.H, pred.F.T)[:m]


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
    return float(np.abs(np.linalg.eigvals(M)).max())


def dlqr(A, B, Qx, R) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR: (K, P) for u = −K x minimising Σ xᵀQx x + uᵀRu = x₀ᵀPx₀ (DARE solution P)."""
    P = scipy.linalg.solve_discrete_are(A, B, Qx, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return K, P


def output_lqr(plant: Plant, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """`dlqr` of ``plant`` with the output weight moved onto the state: Q_x = Cᵀ Q C."""
    return dlqr(plant.A, plant.B, plant.C.T @ Q @ plant.C, R)


def kalman_gains(plant: Plant, Qn=None, Rn=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
