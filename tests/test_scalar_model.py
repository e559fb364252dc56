"""`pdip_mj.lagrangian.ScalarModel`, the per-step model of the NMPC: the same dynamics and Jacobian as the
array functions of `pdip_mj.lagrangian`, to round-off, in both geometries."""

import numpy as np
import pytest
import scipy.integrate

from pdip_mj import Params, lagrangian

PLANTS = [Params(), Params(mu1=0.05, v1=0.01, v2=0.02, M2=1.5, l2=0.3, h=0.35, ks=30.0)]


def _states(rng, n=100):
    """States and inputs well beyond the balancing range: angles to ±3 rad, fast motions."""
    scale = np.array([0.3, 1.5, 0.3, 1.5, 1.0, 3.0, 1.0, 3.0])
    return [(rng.normal(size=8) * scale, rng.normal(size=2) * 3.0) for _ in range(n)]


@pytest.mark.parametrize("geometry", lagrangian.GEOMETRIES)
@pytest.mark.parametrize("params", PLANTS, ids=["table1", "asymmetric"])
def test_derivative_and_jacobian_match_the_array_functions(geometry, params):
    """ẋ to 1e-14 and (A, B) to 1e-14 of their largest entry (measured ≤ 4e-15)."""
    model = lagrangian.ScalarModel(params, geometry)
    for x, u in _states(np.random.default_rng(7)):
        xdot = lagrangian.dynamics(x, u, params, geometry)
        np.testing.assert_allclose(model.derivative(x.tolist(), *u.tolist()), xdot, rtol=0,
                                   atol=1e-14 * np.abs(xdot).max())
        A, B = lagrangian.jacobian(x, u, params, geometry)
        A_fast, B_fast = model.jacobian(x, u)
        np.testing.assert_allclose(A_fast, A, rtol=0, atol=1e-14 * np.abs(A).max())
        np.testing.assert_allclose(B_fast, B, rtol=0, atol=1e-14 * np.abs(B).max())
        rows = np.reshape(model.jacobian_rows(x.tolist(), *u.tolist(), scale=0.05), (4, 10))
        np.testing.assert_allclose(rows, 0.05 * np.hstack([A, B])[4:], rtol=0, atol=1e-15 * np.abs(A).max())


def test_step_is_rk4_of_the_dynamics():
    """One control period from a fast-moving state: 2 RK4 steps within 1e-4 of the exact solution (measured
    5e-5), 4 within 1e-5."""
    model = lagrangian.ScalarModel()
    x0, u = [0.05, 0.1, -0.05, -0.08, 0.3, -1.0, -0.2, 0.8], [0.5, -0.3]
    exact = scipy.integrate.solve_ivp(lambda t, x: lagrangian.dynamics(x, u), (0.0, 0.05), x0, method="DOP853",
                                      rtol=1e-12, atol=1e-12).y[:, -1]
    assert np.abs(np.array(model.step(x0, *u, 0.05, 2)) - exact).max() < 1e-4
    assert np.abs(np.array(model.step(x0, *u, 0.05, 4)) - exact).max() < 1e-5
    assert model.step(x0, *u, 0.05, 1) != model.step(x0, *u, 0.05, 2)


def test_an_unknown_geometry_is_refused():
    with pytest.raises(ValueError, match="geometry must be one of"):
        lagrangian.ScalarModel(geometry="planar")
