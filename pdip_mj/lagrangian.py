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

import math
from collections.abc import Sequence

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from pdip_mj.params import Params, as_params

__all__ = ["GEOMETRIES", "H", "ScalarModel", "coriolis_matrix", "discretize", "dynamics", "energy", "friction_matrix",
           "jacobian", "linearize", "mass_matrix", "potential", "qacc", "spring_length", "stiffness_jacobian",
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


class ScalarModel:
    r"""`dynamics` and `jacobian` of one `Params` and geometry in scalar arithmetic, for work done every control
    step (the NMPC's linearisation, a model prediction).

    The functions above check their arguments and build M, C, K and their derivatives as arrays: ~70 µs a
    Jacobian, most of it numpy's per-call overhead on 4×4 arrays.  Here the same formulas are written out in
    floats: M(q) is block diagonal (cart j with pendulum j), so M⁻¹ is two 2×2 inverses, and
    ∂K/∂q = k_s[(1 − l_o/l_d)(JᵀJ + Σ r_i ∇²r_i) + l_o/l_d³ (Jᵀr)(Jᵀr)ᵀ] + gravity with J's rows
    J₀ = [−1, h cos θ1, 1, −h cos θ2] and (exact geometry) J₂ = [0, h sin θ1, 0, −h sin θ2].  No array is
    allocated per call but the one `jacobian` returns; `jacobian_rows` returns a list.  Agrees with
    `jacobian` and `dynamics` to round-off (tested).
    """

    def __init__(self, params: Params | None = None, geometry: str = "exact") -> None:
        p = as_params(params)
        self.params, self.geometry = p, geometry
        self._exact = _check_geometry(geometry)
        assert p.J1 is not None and p.J2 is not None  # Params fills them in
        self._h, self._d2, self._ks, self._lo = p.h, p.d**2, p.ks, p.lo
        # M = blkdiag([[a_j, −b_j cos θ_j], [−b_j cos θ_j, i_j]]); gravity m_j g l_j; friction μ_j (cart), ν_j (pivot)
        self._a1, self._b1, self._i1, self._g1 = p.M1 + p.m1, p.m1 * p.l1, p.J1 + p.m1 * p.l1**2, p.m1 * p.g * p.l1
        self._a2, self._b2, self._i2, self._g2 = p.M2 + p.m2, p.m2 * p.l2, p.J2 + p.m2 * p.l2**2, p.m2 * p.g * p.l2
        self._mu1, self._mu2, self._nu1, self._nu2 = p.mu1, p.mu2, p.v1, p.v2

    def derivative(self, x: Sequence[float], u1: float, u2: float) -> tuple[float, ...]:
        """ẋ = g(x, u) = [q̇; q̈] at x = [q, q̇] (8 floats) with cart forces (u1, u2), as `dynamics`."""
        _, t1, _, t2, v1, w1, v2, w2 = x
        h = self._h
        s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
        r0 = x[2] - x[0] + h * (s1 - s2)  # the spring vector B − A = [r0, d, r2]
        r2 = h * (c2 - c1) if self._exact else 0.0
        f = self._ks * (1.0 - self._lo / math.sqrt(r0 * r0 + self._d2 + r2 * r2))
        b1, b2 = self._b1, self._b2
        R0 = u1 - self._mu1 * v1 - b1 * w1 * w1 * s1 + f * r0  # r = H u − C q̇ − K, row by row
        R1 = -self._nu1 * w1 - f * h * (c1 * r0 + s1 * r2) + self._g1 * s1
        R2 = u2 - self._mu2 * v2 - b2 * w2 * w2 * s2 - f * r0
        R3 = -self._nu2 * w2 + f * h * (c2 * r0 + s2 * r2) + self._g2 * s2
        bc1, bc2 = b1 * c1, b2 * c2
        det1, det2 = self._a1 * self._i1 - bc1 * bc1, self._a2 * self._i2 - bc2 * bc2
        return (v1, w1, v2, w2, (self._i1 * R0 + bc1 * R1) / det1, (bc1 * R0 + self._a1 * R1) / det1,
                (self._i2 * R2 + bc2 * R3) / det2, (bc2 * R2 + self._a2 * R3) / det2)

    def step(self, x: Sequence[float], u1: float, u2: float, Ts: float, substeps: int = 1) -> list[float]:
        """x(T_s) from x(0) = x under the constant input (u1, u2): classical RK4 in ``substeps`` steps (written
        out in floats: ~10 µs a step)."""
        dt = Ts / substeps
        half, sixth = 0.5 * dt, dt / 6.0
        g = self.derivative
        x0, x1, x2, x3, x4, x5, x6, x7 = x
        for _ in range(substeps):
            _, _, _, _, a4, a5, a6, a7 = g((x0, x1, x2, x3, x4, x5, x6, x7), u1, u2)  # k1 = (x4 … x7, a4 … a7)
            y4, y5, y6, y7 = x4 + half * a4, x5 + half * a5, x6 + half * a6, x7 + half * a7  # k2's velocities
            _, _, _, _, b4, b5, b6, b7 = g((x0 + half * x4, x1 + half * x5, x2 + half * x6, x3 + half * x7,
                                            y4, y5, y6, y7), u1, u2)
            z4, z5, z6, z7 = x4 + half * b4, x5 + half * b5, x6 + half * b6, x7 + half * b7  # k3's velocities
            _, _, _, _, c4, c5, c6, c7 = g((x0 + half * y4, x1 + half * y5, x2 + half * y6, x3 + half * y7,
                                            z4, z5, z6, z7), u1, u2)
            w4, w5, w6, w7 = x4 + dt * c4, x5 + dt * c5, x6 + dt * c6, x7 + dt * c7  # k4's velocities
            _, _, _, _, d4, d5, d6, d7 = g((x0 + dt * z4, x1 + dt * z5, x2 + dt * z6, x3 + dt * z7,
                                            w4, w5, w6, w7), u1, u2)
            x0 += sixth * (x4 + 2.0 * (y4 + z4) + w4)
            x1 += sixth * (x5 + 2.0 * (y5 + z5) + w5)
            x2 += sixth * (x6 + 2.0 * (y6 + z6) + w6)
            x3 += sixth * (x7 + 2.0 * (y7 + z7) + w7)
            x4 += sixth * (a4 + 2.0 * (b4 + c4) + d4)
            x5 += sixth * (a5 + 2.0 * (b5 + c5) + d5)
            x6 += sixth * (a6 + 2.0 * (b6 + c6) + d6)
            x7 += sixth * (a7 + 2.0 * (b7 + c7) + d7)
        return [x0, x1, x2, x3, x4, x5, x6, x7]

    def jacobian_rows(self, x: Sequence[float], u1: float, u2: float, scale: float = 1.0) -> list[float]:
        r"""The lower half of [A B] = [∂g/∂x, ∂g/∂u] (the rows of q̈; the upper half is [0 I 0]) times ``scale``:
        40 floats, row-major 4×10, columns q, q̇, u, as `jacobian`.

        With the rows D of ∂r/∂(q, q̇, u) for r = H u − C(q, q̇) q̇ − K(q) and q̈ = M⁻¹ r:
        ∂q̈/∂q_i = M⁻¹(D_q,i − (∂M/∂q_i) q̈), ∂q̈/∂q̇ = M⁻¹ D_q̇, ∂q̈/∂u = M⁻¹ H.
        """
        x1, t1, x2, t2, v1, w1, v2, w2 = x
        h, b1, b2 = self._h, self._b1, self._b2
        s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
        r0 = x2 - x1 + h * (s1 - s2)
        exact = self._exact
        r2 = h * (c2 - c1) if exact else 0.0
        L = math.sqrt(r0 * r0 + self._d2 + r2 * r2)
        f, e = self._ks * (1.0 - self._lo / L), self._ks * self._lo / (L * L * L)
        hc1, hc2 = h * c1, h * c2
        hs1, hs2 = (h * s1, h * s2) if exact else (0.0, 0.0)  # J₂ = [0, hs1, 0, −hs2]
        G1, G3 = hc1 * r0 + hs1 * r2, -(hc2 * r0 + hs2 * r2)  # G = Jᵀ r = [−r0, G1, r0, G3]
        # q̈ = M⁻¹ r, as `derivative`
        bc1, bc2 = b1 * c1, b2 * c2
        det1, det2 = self._a1 * self._i1 - bc1 * bc1, self._a2 * self._i2 - bc2 * bc2
        R0 = u1 - self._mu1 * v1 - b1 * w1 * w1 * s1 + f * r0
        R1 = -self._nu1 * w1 - f * G1 + self._g1 * s1
        R2 = u2 - self._mu2 * v2 - b2 * w2 * w2 * s2 - f * r0
        R3 = -self._nu2 * w2 - f * G3 + self._g2 * s2
        ax1, at1 = (self._i1 * R0 + bc1 * R1) / det1, (bc1 * R0 + self._a1 * R1) / det1
        ax2, at2 = (self._i2 * R2 + bc2 * R3) / det2, (bc2 * R2 + self._a2 * R3) / det2
        # −∂K/∂q = −f (J₀ᵀJ₀ + J₂ᵀJ₂ + Σ r_i ∇²r_i) − e G Gᵀ − gravity; J₀ = [−1, hc1, 1, −hc2]
        fe_00 = -(f + e * r0 * r0)  # entries (0,0) = (2,2) = −(0,2)
        d01, d03 = f * hc1 + e * r0 * G1, -f * hc2 + e * r0 * G3  # −(∂K/∂q)[0, 1], [0, 3]; [2, j] = −[0, j]
        d11 = -f * (hc1 * hc1 + hs1 * hs1 + h * (c1 * r2 - s1 * r0)) - e * G1 * G1 + self._g1 * c1
        d33 = -f * (hc2 * hc2 + hs2 * hs2 + h * (s2 * r0 - c2 * r2)) - e * G3 * G3 + self._g2 * c2
        d13 = f * (hc1 * hc2 + hs1 * hs2) - e * G1 * G3
        # the rows D of ∂r/∂q (with the centripetal term and −(∂M/∂θ_j) q̈), ∂r/∂q̇ and ∂r/∂u
        D0 = (fe_00, d01 - b1 * (w1 * w1 * c1 + s1 * at1), -fe_00, d03)
        D1 = (d01, d11 - b1 * s1 * ax1, -d01, d13)
        D2 = (-fe_00, -d01, fe_00, -d03 - b2 * (w2 * w2 * c2 + s2 * at2))
        D3 = (d03, d13, -d03, d33 - b2 * s2 * ax2)
        # ∂r/∂q̇: rows 0, 1 (cart 1, pendulum 1) are [v0, w01] and [0, v1] in (ẋ1, θ̇1); rows 2, 3 alike
        v0, v1, w01 = -self._mu1, -self._nu1, -2.0 * b1 * w1 * s1
        v2, v3, w23 = -self._mu2, -self._nu2, -2.0 * b2 * w2 * s2
        # M⁻¹ = blkdiag([[i_j, bc_j], [bc_j, a_j]] / det_j), times the scale
        p00, p01, p11 = self._i1 * scale / det1, bc1 * scale / det1, self._a1 * scale / det1
        q00, q01, q11 = self._i2 * scale / det2, bc2 * scale / det2, self._a2 * scale / det2
        return [p00 * D0[0] + p01 * D1[0], p00 * D0[1] + p01 * D1[1], p00 * D0[2] + p01 * D1[2],
                p00 * D0[3] + p01 * D1[3], p00 * v0, p00 * w01 + p01 * v1, 0.0, 0.0, p00, 0.0,
                p01 * D0[0] + p11 * D1[0], p01 * D0[1] + p11 * D1[1], p01 * D0[2] + p11 * D1[2],
                p01 * D0[3] + p11 * D1[3], p01 * v0, p01 * w01 + p11 * v1, 0.0, 0.0, p01, 0.0,
                q00 * D2[0] + q01 * D3[0], q00 * D2[1] + q01 * D3[1], q00 * D2[2] + q01 * D3[2],
                q00 * D2[3] + q01 * D3[3], 0.0, 0.0, q00 * v2, q00 * w23 + q01 * v3, 0.0, q00,
                q01 * D2[0] + q11 * D3[0], q01 * D2[1] + q11 * D3[1], q01 * D2[2] + q11 * D3[2],
                q01 * D2[3] + q11 * D3[3], 0.0, 0.0, q01 * v2, q01 * w23 + q11 * v3, 0.0, q01]

    def jacobian(self, x: ArrayLike, u: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) = (∂g/∂x, ∂g/∂u) at (x, u), as `jacobian` (new arrays)."""
        x, u = _vec("x", x, 8), _vec("u", u, 2)
        AB = np.zeros((8, 10))
        AB[:4, 4:8] = np.eye(4)
        AB[4:] = np.reshape(self.jacobian_rows(x.tolist(), float(u[0]), float(u[1])), (4, 10))
        return AB[:, :8].copy(), AB[:, 8:].copy()
