"""The reference NMPCs (`pdip_mj.controllers.reference`, the ``bench`` extra: CasADi, do-mpc): their model is the
package's, their problem is the package NMPC's, and they balance.  Skipped without the extra."""

import types

import numpy as np
import pytest

ca = pytest.importorskip("casadi")
pytest.importorskip("do_mpc")

import pdip_mj  # noqa: E402
from pdip_mj import controllers, lagrangian, paper  # noqa: E402
from pdip_mj.controllers import design  # noqa: E402
from pdip_mj.controllers.reference import problem  # noqa: E402


def time_step(x, first):
    """A dm_env-like time step carrying the full state x as the observation."""
    return types.SimpleNamespace(first=lambda: first, observation={"position": x[:4], "velocity": x[4:]})


def test_casadi_model_is_lagrangian():
    f = problem.continuous_dynamics()
    F = problem.discrete_dynamics(substeps=4)
    scalar = lagrangian.ScalarModel()
    rng = np.random.default_rng(7)
    for _ in range(50):
        x = rng.uniform(-1, 1, 8) * [0.9, 1.5, 0.9, 1.5, 2.0, 6.0, 2.0, 6.0]
        u = rng.uniform(-5, 5, 2)
        expected = lagrangian.dynamics(x, u)
        assert np.abs(np.asarray(f(x, u)).ravel() - expected).max() <= 1e-10 * max(1.0, np.abs(expected).max())
        step = np.array(scalar.step(x.tolist(), *u, 0.05, 4))
        assert np.abs(np.asarray(F(x, u)).ravel() - step).max() <= 1e-12 * max(1.0, np.abs(step).max())


@pytest.fixture(scope="module")
def converged():
    return controllers.make("converged-nmpc", compile=False)


def test_converged_nmpc_solves_the_nmpcs_problem(converged):
    """At the package NMPC's second step (x̂(k−1) known, the model exact), the converged solution is feasible,
    costs no more than the NMPC's plan on the nonlinear model, and agrees with it to second order."""
    nmpc = controllers.make("nmpc")
    ocp = converged.ocp
    x_prev = 0.5 * paper.X_BAR
    u_prev = np.array(nmpc(time_step(x_prev, True)))
    x0 = ocp.simulate(x_prev, u_prev[None])[1]
    u0 = np.array(nmpc(time_step(x0, False)))
    # the NMPC's moves: its QP's plan c on the model linearised at (x0, u(k−1)), in velocity form
    A, B = lagrangian.discretize(*lagrangian.jacobian(x0, u_prev), ocp.Ts)
    At, Bt, Ct = design.velocity_form(design.Plant(A, B, ocp.C, ocp.Ts, ocp.params))
    pred = design.prediction(At, Bt, Ct, ocp.Q, ocp.R, ocp.P_N, ocp.N, ocp.Nu, ocp.K)
    x_tilde = ocp.x_tilde(x0, x_prev)
    moves = (pred.U_x @ x_tilde + pred.U_c @ nmpc._plan).reshape(ocp.N, 2)
    assert np.allclose(moves[0], u0 - u_prev, atol=1e-9)  # the reconstruction is the NMPC's own plan
    _, U_nmpc = ocp.rollout(x0, u_prev, moves[:ocp.Nu])
    assert np.abs(U_nmpc).max() <= ocp.u_max  # a feasible point of the problem
    cost_nmpc = ocp.cost(x0, u_prev, U_nmpc)

    result = converged.solve_ocp(x0, u_prev)
    assert result["status"] == "Solve_Succeeded"
    U, X, eps = result["U"], result["X"], result["eps"]
    assert np.abs(ocp.simulate(x0, U) - X).max() <= 1e-8  # x_{i+1} = F(x_i, u_i)
    for i in range(ocp.Nu, ocp.N):  # the tail law
        assert np.abs(U[i] - U[i - 1] + ocp.K @ ocp.x_tilde(X[i], X[i - 1])).max() <= 1e-8
    # (IPOPT relaxes the bounds by 1e-8, relative: its bound_relax_factor)
    assert np.abs(U).max() <= ocp.u_max * (1 + 1e-8) and eps >= -1e-7
    assert np.abs(X[1:, [0, 2]]).max() <= ocp.x_max + eps + 1e-7
    # the objective at ε = 0 (IPOPT leaves ε ≈ −1e-8 inside its relaxed bound, worth ρε ≈ −1e-4)
    cost = result["cost"] - ocp.rho * eps - 0.5 * ocp.w * eps**2
    assert cost == pytest.approx(ocp.cost(x0, u_prev, U), rel=1e-9, abs=1e-12)
    assert cost <= cost_nmpc
    assert cost_nmpc - cost <= 1e-3 * cost  # near the upright, the QP is nearly the problem
    assert np.abs(U[0] - u0).max() <= 1e-2 * np.abs(u0 - u_prev).max()


def test_converged_nmpc_input_limits_and_cold_start(converged):
    """From 1.5 x̿, cold (the tail law's clipped rollout): converged, the input limit active (to the interior
    point's distance), within ±u_max."""
    result = converged.solve_ocp(1.5 * paper.X_BARBAR, np.zeros(2))
    assert result["status"] == "Solve_Succeeded"
    assert np.abs(result["U"]).max() == pytest.approx(converged.ocp.u_max, rel=1e-5)
    assert np.abs(result["U"]).max() <= converged.ocp.u_max * (1 + 1e-8)


def test_failed_solves_are_counted_and_not_applied():
    controller = controllers.make("converged-nmpc", compile=False, max_iter=2)
    tr = pdip_mj.simulate(controller, paper.X_BAR, duration=0.2)
    assert [status for _, status in controller.failures] == ["Maximum_Iterations_Exceeded"] * 4
    assert list(tr.fallback) == ["iterate", "shifted_plan", "shifted_plan", "shifted_plan"]


@pytest.mark.parametrize("name", ["converged-nmpc", "do-mpc"])
def test_closed_loop_from_xbar(name):
    controller = controllers.make(name, compile=False)
    tr = pdip_mj.simulate(controller, paper.X_BAR, duration=2.0)
    summary = tr.summary()
    assert not summary["fell"] and summary["max_abs_theta_rad"] < 0.05
    assert controller.failures == []
    assert summary["fallback_count"] == 0


def test_iterated_nmpc_is_the_nmpc_at_one_iteration_and_converges():
    one, nmpc = controllers.make("nmpc-iterated", iterations=1), controllers.make("nmpc")
    a, b = pdip_mj.simulate(one, paper.X_BARBAR, duration=1.0), pdip_mj.simulate(nmpc, paper.X_BARBAR, duration=1.0)
    assert np.array_equal(a.u, b.u)
    # from ½x̿ at rest, the first step: the iterations approach the converged NMPC's input
    converged = controllers.make("converged-nmpc", compile=False)
    x0 = 0.5 * paper.X_BARBAR
    u_converged = converged.solve_ocp(x0, np.zeros(2))["U"][0]
    errors = []
    for iterations in (1, 3, 8):
        controller = controllers.make("nmpc-iterated", iterations=iterations, tol=1e-9)
        u = np.array(controller(time_step(x0, True)))
        errors.append(np.abs(u - u_converged).max())
    assert errors[0] > 1.0 and errors[1] < 0.05 and errors[2] < 1e-3
