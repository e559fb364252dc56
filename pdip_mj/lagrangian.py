r"""The analytic Lagrangian model of the paper (eqs. 1–18), the reference MuJoCo is checked against.

Generalised coordinates ``q = [x1, θ1, x2, θ2]``; conventions in `pdip_mj.params`.  One Lagrangian
``L = T − V`` gives everything here:

.. math::

   T = \tfrac12 \dot q^\top M(q)\,\dot q, \qquad
   V = \sum_j m_j g l_j \cos\theta_j + \tfrac12 k_s (l_d - l_o)^2,

   M(q)\ddot q + C(q,\dot q)\dot q + K(q) = H u, \qquad K = \partial V / \partial q  \quad\text{(eq. 17)}

with ``M`` the paper's mass matrix (pivot inertia ``J_j + m_j l_j² = 7/3 m_j l_j²``), ``C q̇`` the
centripetal terms ``m_j l_j θ̇_j² sin θ_j`` plus the viscous friction ``diag(μ1, v1, μ2, v2) q̇`` (eq. 10)
and ``H`` the input map of the cart forces.

The spring runs from A = (x1 − h sin θ1, −d/2, h cos θ1) to B = (x2 − h sin θ2, d/2, h cos θ2), relative
to the pivots' mid-point, so with ``w = x2 − x1 − h sin θ2 + h sin θ1``

* ``geometry="exact"``: ``l_d = |B − A| = √(w² + d² + h²(cos θ2 − cos θ1)²)``, what MuJoCo's tendon measures;
* ``geometry="paper"``: ``l_d = √(d² + w²)``, the paper's form, which drops the vertical separation
  (ERRATA 6).  Both share the linearisation at the upright (the dropped term is 4th order).

The paper's printed eq. (13) has a sign slip; the ``K`` below is eq. (17)'s, which is right (ERRATA 5).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from pdip_mj.params import Params, as_params

__all__ = ["GEOMETRIES", "H", "coriolis_matrix", "discretize", "dynamics", "energy", "friction_matrix", "jacobian",
           "linearize", "mass_matrix", "potential", "qacc", "spring_length", "stiffness_jacobian",
           "stiffness_vector"]

#: The ``geometry`` names: ``exact``, the 3-D length MuJoCo's tendon measures, and ``paper``, the paper's planar form.
GEOMETRIES = ("exact", "paper")

#: H of eq. (17): u1 pushes cart 1, u2 pushes cart 2.
H = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.0, 0.0]])


def _check_geometry(geometry: str) -> bool:
    """True for the exact geometry; a ValueError for an unknown name."""
    if geometry not in GEOMETRIES:
        raise ValueError(f"geometry must be one of {GEOMETRIES}, got {geometry!r}")
    return geometry == "exact"


def _vec(name: str, value: ArrayLike, n: int) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {array.shape}")
    return array


def mass_matrix(q: ArrayLike, params: Params | None = None) -> np.ndarray:
    """M(q) of eq. (17), 4×4, kg and kg·m."""
    p = as_params(params)
    x1, t1, x2, t2 = _vec("q", q, 4)
    M = np.zeros((4, 4))
    for i, (Mc, m, l, J, t) in enumerate(((p.M1, p.m1, p.l1, p.J1, t1), (p.M2, p.m2, p.l2, p.J2, t2))):
        k = 2 * i
        assert J is not None  # Params fills in J1, J2
        M[k, k] = Mc + m
        M[k, k + 1] = M[k + 1, k] = -m * l * np.cos(t)
        M[k + 1, k + 1] = J + m * l**2
    return M


def friction_matrix(params: Params | None = None) -> np.ndarray:
    """D = diag(μ1, v1, μ2, v2): the viscous friction of eq. (10), the constant part of C."""
    p = as_params(params)
    return np.diag([p.mu1, p.v1, p.mu2, p.v2])


def coriolis_matrix(q: ArrayLike, qdot: ArrayLike, params: Params | None = None) -> np.ndarray:
    """C(q, q̇) of eq. (17): friction on the diagonal, ``m_j l_j θ̇_j sin θ_j`` coupling θ̇_j into cart j."""
    p = as_params(params)
    _, t1, _, t2 = _vec("q", q, 4)
    _, w1, _, w2 = _vec("qdot", qdot, 4)
    C = friction_matrix(p)
    C[0, 1] = p.m1 * p.l1 * w1 * np.sin(t1)
    C[2, 3] = p.m2 * p.l2 * w2 * np.sin(t2)
    return C


def _spring(q: np.ndarray, p: Params, exact: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The spring vector r = B − A, its Jacobian ∂r/∂q (3×4) and second derivatives ∂²r_i/∂q² (3×4×4)."""
    x1, t1, x2, t2 = q
    s1, c1, s2, c2 = np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2)
    h = p.h
    r = np.array([x2 - x1 - h * s2 + h * s1, p.d, h * (c2 - c1) if exact else 0.0])
    Jr = np.zeros((3, 4))
    Jr[0] = [-1.0, h * c1, 1.0, -h * c2]
    Hr = np.zeros((3, 4, 4))
    Hr[0, 1, 1], Hr[0, 3, 3] = -h * s1, h * s2
    if exact:
        Jr[2] = [0.0, h * s1, 0.0, -h * s2]
        Hr[2, 1, 1], Hr[2, 3, 3] = h * c1, -h * c2
    return r, Jr, Hr


def spring_length(q: ArrayLike, params: Params | None = None, geometry: str = "exact") -> float:
    """l_d, the distance from A to B, m."""
    r, _, _ = _spring(_vec("q", q, 4), as_params(params), _check_geometry(geometry))
    return float(np.linalg.norm(r))


def potential(q: ArrayLike, params: Params | None = None, geometry: str = "exact") -> float:
    """V(q) = Σ m_j g l_j cos θ_j + ½ k_s (l_d − l_o)², J (zero height at the pivots)."""
    p = as_params(params)
    q = _vec("q", q, 4)
    stretch = spring_length(q, p, geometry) - p.lo
    return p.m1 * p.g * p.l1 * np.cos(q[1]) + p.m2 * p.g * p.l2 * np.cos(q[3]) + 0.5 * p.ks * stretch**2


def stiffness_vector(q: ArrayLike, params: Params | None = None, geometry: str = "exact") -> np.ndarray:
    """K(q) = ∂V/∂q of eq. (17): ``k_s (1 − l_o/l_d) (∂r/∂q)ᵀ r`` plus gravity ``−m_j g l_j sin θ_j``."""
    p = as_params(params)
    q = _vec("q", q, 4)
    r, Jr, _ = _spring(q, p, _check_geometry(geometry))
    K = p.ks * (1.0 - p.lo / np.linalg.norm(r)) * (Jr.T @ r)
    K[1] -= p.m1 * p.g * p.l1 * np.sin(q[1])
    K[3] -= p.m2 * p.g * p.l2 * np.sin(q[3])
    return K


def stiffness_jacobian(q: ArrayLike, params: Params | None = None, geometry: str = "exact") -> np.ndarray:
    r"""∂K/∂q = ∂²V/∂q², analytic:  ``k_s[(1 − l_o/l_d)(JᵀJ + Σ r_i ∇²r_i) + l_o/l_d³ (Jᵀr)(Jᵀr)ᵀ]`` + gravity."""
    p = as_params(params)
    q = _vec("q", q, 4)
    r, Jr, Hr = _spring(q, p, _check_geometry(geometry))
    L = np.linalg.norm(r)
    g = Jr.T @ r
    dK = p.ks * ((1.0 - p.lo / L) * (Jr.T @ Jr + np.tensordot(r, Hr, axes=1)) + p.lo / L**3 * np.outer(g, g))
    dK[1, 1] -= p.m1 * p.g * p.l1 * np.cos(q[1])
    dK[3, 3] -= p.m2 * p.g * p.l2 * np.cos(q[3])
    return dK


def qacc(q: ArrayLike, qdot: ArrayLike, u: ArrayLike, params: Params | None = None,
         geometry: str = "exact") -> np.ndarray:
    """q̈ = M(q)⁻¹ (H u − C(q, q̇) q̇ − K(q)) for cart forces ``u`` (N): eq. (18)."""
    p = as_params(params)
    q, qdot, u = _vec("q", q, 4), _vec("qdot", qdot, 4), _vec("u", u, 2)
    rhs = H @ u - coriolis_matrix(q, qdot, p) @ qdot - stiffness_vector(q, p, geometry)
    return np.linalg.solve(mass_matrix(q, p), rhs)


def energy(q: ArrayLike, qdot: ArrayLike, params: Params | None = None, geometry: str = "exact") -> float:
    """Total energy T + V = ½ q̇ᵀ M(q) q̇ + V(q), J."""
    p = as_params(params)
    qdot = _vec("qdot", qdot, 4)
    return 0.5 * qdot @ mass_matrix(q, p) @ qdot + potential(q, p, geometry)


def dynamics(x: ArrayLike, u: ArrayLike, params: Params | None = None, geometry: str = "exact") -> np.ndarray:
    """ẋ = g(x, u) for the state x = [q, q̇] (eq. 18)."""
    x = _vec("x", x, 8)
    return np.concatenate([x[4:], qacc(x[:4], x[4:], u, params, geometry)])


def linearize(params: Params | None = None, geometry: str = "exact") -> tuple[np.ndarray, np.ndarray]:
    r"""Continuous-time (A, B) of ẋ = A x + B u about the upright, cart-centred equilibrium x = 0.

    .. math::  A = \begin{bmatrix} 0 & I \\ -M_0^{-1} \partial K/\partial q & -M_0^{-1} D \end{bmatrix},
               \quad B = \begin{bmatrix} 0 \\ +M_0^{-1} H \end{bmatrix}

    with the analytic ∂K/∂q; the centripetal terms are quadratic in q̇ and vanish.  (The paper prints
    ``−M(0)⁻¹H`` but its numbers are ``+M(0)⁻¹H``, ERRATA 7.)
    """
    p = as_params(params)
    q0 = np.zeros(4)
    Minv = np.linalg.inv(mass_matrix(q0, p))
    A = np.zeros((8, 8))
    A[:4, 4:] = np.eye(4)
    A[4:, :4] = -Minv @ stiffness_jacobian(q0, p, geometry)
    A[4:, 4:] = -Minv @ friction_matrix(p)
    B = np.vstack([np.zeros((4, 2)), Minv @ H])
    return A, B


def jacobian(x: ArrayLike, u: ArrayLike, params: Params | None = None,
             geometry: str = "exact") -> tuple[np.ndarray, np.ndarray]:
    r"""Continuous-time (A, B) = (∂g/∂x, ∂g/∂u) of ẋ = g(x, u) at any state x = [q, q̇] and input u, analytic.

    With q̈ = M(q)⁻¹ r, r = H u − C(q, q̇) q̇ − K(q):

    .. math::  \frac{\partial \ddot q}{\partial q_i} = M^{-1}\Big(-\frac{\partial M}{\partial q_i}\ddot q
               - \frac{\partial (C \dot q)}{\partial q_i} - \frac{\partial K}{\partial q_i}\Big), \quad
               \frac{\partial \ddot q}{\partial \dot q} = -M^{-1} \frac{\partial (C \dot q)}{\partial \dot q},
               \quad \frac{\partial \ddot q}{\partial u} = M^{-1} H

    where M depends on θ_j only (∂M_{x_j θ_j}/∂θ_j = m_j l_j sin θ_j) and C q̇ adds
    m_j l_j θ̇_j² sin θ_j to cart j's row.  At x = 0, u = 0 it is `linearize`.
    """
    p = as_params(params)
    x, u = _vec("x", x, 8), _vec("u", u, 2)
    q, qdot = x[:4], x[4:]
    M = mass_matrix(q, p)
    qdd = np.linalg.solve(M, H @ u - coriolis_matrix(q, qdot, p) @ qdot - stiffness_vector(q, p, geometry))
    d_rhs_dq = -stiffness_jacobian(q, p, geometry)
    d_rhs_dqdot = -friction_matrix(p)
    for cart, pole, m, l in ((0, 1, p.m1, p.l1), (2, 3, p.m2, p.l2)):
        theta, omega = q[pole], qdot[pole]
        d_rhs_dq[cart, pole] -= m * l * omega**2 * np.cos(theta)  # from C q̇
        d_rhs_dqdot[cart, pole] -= 2.0 * m * l * omega * np.sin(theta)
        dM = np.zeros((4, 4))
        dM[cart, pole] = dM[pole, cart] = m * l * np.sin(theta)
        d_rhs_dq[:, pole] -= dM @ qdd  # −(∂M/∂θ_j) q̈
    A = np.zeros((8, 8))
    A[:4, 4:] = np.eye(4)
    A[4:, :4] = np.linalg.solve(M, d_rhs_dq)
    A[4:, 4:] = np.linalg.solve(M, d_rhs_dqdot)
    B = np.vstack([np.zeros((4, 2)), np.linalg.solve(M, H)])
    return A, B


def discretize(A: ArrayLike, B: ArrayLike, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Zero-order-hold discretisation: ``A_d = e^{A T_s}``, ``B_d = ∫₀^{T_s} e^{A τ} dτ B``."""
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    n, m = B.shape
    if A.shape != (n, n) or not Ts > 0:
        raise ValueError(f"need A ({n}×{n}), B ({n}×{m}) and Ts > 0; got A {A.shape}, Ts {Ts!r}")
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    phi = scipy.linalg.expm(block * Ts)
    return phi[:n, :n], phi[:n, n:]
