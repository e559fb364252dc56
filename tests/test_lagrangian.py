"""The analytic model: equations of motion and energy from one Lagrangian, Jacobians, discretisation."""

import numpy as np
import pytest
import scipy.integrate

from pdip_mj import InputError, Params, lagrangian
from pdip_mj.crosschecks import CHECK_BOX, sample

STATES = list(zip(*sample(np.random.default_rng(3), 20, **CHECK_BOX)))


def _gradient(f, q, eps=1e-6):
    return np.array([(f(q + eps * e) - f(q - eps * e)) / (2 * eps) for e in np.eye(len(q))])


@pytest.mark.parametrize("geometry", lagrangian.GEOMETRIES)
def test_stiffness_vector_is_the_gradient_of_the_potential(geometry):
    """K(q) of the equations of motion is ∂V/∂q of the energy: to 1e-8 (central differences)."""
    for q, _, _ in STATES:
        np.testing.assert_allclose(lagrangian.stiffness_vector(q, geometry=geometry),
                                   _gradient(lambda s: lagrangian.potential(s, geometry=geometry), q), atol=1e-8)


@pytest.mark.parametrize("geometry", lagrangian.GEOMETRIES)
def test_stiffness_jacobian_is_analytic_hessian(geometry):
    for q, _, _ in STATES:
        np.testing.assert_allclose(lagrangian.stiffness_jacobian(q, geometry=geometry),
                                   _gradient(lambda s: lagrangian.stiffness_vector(s, geometry=geometry), q).T,
                                   atol=1e-7)


def test_power_balance_ties_equations_of_motion_to_energy():
    """Along a solution of the equations of motion, dE/dt = q̇ᵀ(H u − D q̇): ∫ of it equals ΔE to 1e-9 J."""
    p = Params(mu1=0.05, v1=0.01, v2=0.02)
    u = np.array([0.7, -1.1])
    D = lagrangian.friction_matrix(p)

    def rhs(t, z):
        x = z[:8]
        power = x[4:] @ (lagrangian.H @ u - D @ x[4:])
        return np.concatenate([lagrangian.dynamics(x, u, p), [power]])

    x0 = np.array([0.1, 0.3, -0.05, -0.2, 0.2, -0.5, 0.1, 0.4])
    sol = scipy.integrate.solve_ivp(rhs, (0, 2.0), np.concatenate([x0, [0]]), method="DOP853", rtol=1e-12, atol=1e-12)
    x1, work = sol.y[:8, -1], sol.y[8, -1]
    dE = lagrangian.energy(x1[:4], x1[4:], p) - lagrangian.energy(x0[:4], x0[4:], p)
    assert abs(work) > 0.01  # the input and friction really exchanged energy
    assert dE == pytest.approx(work, abs=1e-9)


def test_paper_geometry_is_planar_spring():
    q = np.array([0.1, 0.2, -0.1, -0.3])
    p = Params()
    w = q[2] - q[0] - p.h * np.sin(q[3]) + p.h * np.sin(q[1])
    assert lagrangian.spring_length(q, geometry="paper") == pytest.approx(np.hypot(p.d, w), rel=1e-15)
    vertical = p.h * (np.cos(q[3]) - np.cos(q[1]))
    assert lagrangian.spring_length(q) == pytest.approx(np.sqrt(p.d**2 + w**2 + vertical**2), rel=1e-15)


def test_eq17_stiffness_terms_and_errata5_sign():
    """K1 = −k_s(1 − l_o/l_d) w, K2 = −h K1 cos θ1 − m g l sin θ1, K3 = −K1 (paper geometry, eq. 17)."""
    p = Params()
    q = np.array([0.1, 0.2, -0.1, -0.3])
    w = q[2] - q[0] - p.h * np.sin(q[3]) + p.h * np.sin(q[1])
    K1 = -p.ks * (1 - p.lo / np.hypot(p.d, w)) * w
    expected = [K1, -p.h * K1 * np.cos(q[1]) - p.m1 * p.g * p.l1 * np.sin(q[1]), -K1,
                p.h * K1 * np.cos(q[3]) - p.m2 * p.g * p.l2 * np.sin(q[3])]
    np.testing.assert_allclose(lagrangian.stiffness_vector(q, geometry="paper"), expected, rtol=1e-13)


def test_discretize_is_zero_order_hold():
    A, B = lagrangian.linearize()
    Ts = 0.05
    Ad, Bd = lagrangian.discretize(A, B, Ts)
    x0, u = np.array([0.01, 0.02, -0.01, 0.03, 0, 0, 0, 0]), np.array([0.5, -0.3])
    sol = scipy.integrate.solve_ivp(lambda t, x: A @ x + B @ u, (0, Ts), x0, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Ad @ x0 + Bd @ u, sol.y[:, -1], atol=1e-11)
    with pytest.raises(ValueError, match="Ts > 0"):
        lagrangian.discretize(A, B, 0.0)


def test_bad_arguments():
    with pytest.raises(ValueError, match="geometry must be one of"):
        lagrangian.qacc(np.zeros(4), np.zeros(4), np.zeros(2), geometry="planar")
    with pytest.raises(ValueError, match=r"u must have shape \(2,\)"):
        lagrangian.qacc(np.zeros(4), np.zeros(4), np.zeros(3))


def test_params_are_normalised_by_as_params():
    """Every function takes its plant as `pdip_mj.params.as_params` does: None is Table I, a `Params` is used as
    given, anything else is an `InputError` naming ``params``."""
    q = np.array([0.1, 0.2, -0.1, -0.3])
    np.testing.assert_array_equal(lagrangian.mass_matrix(q, None), lagrangian.mass_matrix(q, Params()))
    np.testing.assert_array_equal(lagrangian.linearize(None)[0], lagrangian.linearize(Params())[0])
    heavy = Params(M1=2.0, ks=30.0)
    assert lagrangian.mass_matrix(q, heavy)[0, 0] == pytest.approx(2.0 + heavy.m1)
    for call in (lambda p: lagrangian.mass_matrix(q, p), lambda p: lagrangian.friction_matrix(p),
                 lambda p: lagrangian.linearize(p), lambda p: lagrangian.energy(q, np.zeros(4), p)):
        with pytest.raises(InputError, match="params must be a pdip_mj.Params, got str"):
            call("table1")
