"""Controllers: design facts on the linear model, QP accuracy and exactness, fallbacks, the registry."""

import importlib.metadata

import numpy as np
import pytest

import controllers
import pdip_mj
from controllers import design
from controllers.lqr import LQR
from controllers.ofmpc import OfMPC
from pdip_mj import paper


def test_printed_terminal_weight_is_unstable_riccati_is_stable():
    """ERRATA 10: S = Q gives closed-loop spectral radius ≈ 1.19 at N = 10; the Riccati weight ≈ 0.93."""
    for terminal, low, high in (("output", 1.15, 1.25), ("riccati", 0.9, 0.95)):
        c = OfMPC(terminal=terminal)
        rho = design.spectral_radius(design.velocity_closed_loop(c.plant, c.K_mpc))
        assert low < rho < high, (terminal, rho)


def test_velocity_form_has_two_unreachable_unit_modes():
    """Why the minimal realisation is used: on the 12-state form any gain leaves 2 eigenvalues at 1."""
    c = OfMPC()
    eig = np.linalg.eigvals(c.At - c.Bt @ c.K_mpc)
    assert np.sum(np.isclose(eig, 1.0, atol=1e-8)) == 2


def test_velocity_form_is_eq21():
    """x̃(k+1) = Ã x̃(k) + B̃ Δu(k) and y(k) = C̃ x̃(k) along the plant x(k+1) = A_d x(k) + B_d u(k)."""
    plant = design.Plant.from_params()
    At, Bt, Ct = design.velocity_form(plant)
    rng = np.random.default_rng(0)
    x_prev, u_prev, du = rng.normal(size=8), rng.normal(size=2), rng.normal(size=2)
    x = plant.A @ x_prev + plant.B @ u_prev
    x_next = plant.A @ x + plant.B @ (u_prev + du)
    xt = np.concatenate([x - x_prev, plant.C @ x_prev])
    np.testing.assert_allclose(At @ xt + Bt @ du, np.concatenate([x_next - x, plant.C @ x]), atol=1e-12)
    np.testing.assert_allclose(Ct @ xt, plant.C @ x, atol=1e-12)


def _closed_loop_qps(controller, x0, steps=200):
    """Run ``controller`` on the MuJoCo plant; yield (x̃, u(k−1), the controller's plan z, diagnostics)."""
    env = pdip_mj.load(task_kwargs={"initial_state": x0})
    ts = env.reset()
    for _ in range(steps):
        u_prev = controller.u_prev.copy()
        u = controller(ts)
        yield controller._s[:-3].copy(), u_prev, controller._plan, controller.diagnostics
        ts = env.step(u)


@pytest.mark.parametrize("x0", [paper.X_BAR, paper.X_BARBAR], ids=["xbar", "xbarbar"])
def test_osqp_moves_agree_with_exact_active_set_solution(x0, hard_qp):
    """Along the paper's runs, Δu from OSQP agrees with DAQP's exact solution to 1e-5 at every step."""
    c = OfMPC()
    worst, saturated = 0.0, 0
    for x_tilde, u_prev, plan, diag in _closed_loop_qps(c, x0):
        z, _ = hard_qp(c, x_tilde, u_prev)
        assert diag.status == "solved" and diag.fallback is None and z is not None
        worst = max(worst, np.abs(plan - z).max())
        planned = u_prev + np.cumsum(plan.reshape(-1, 2), axis=0)  # u(k), u(k+1), u(k+2)
        saturated += np.isclose(np.abs(planned), 5.0, atol=1e-9).any()
    assert worst <= 1e-5
    if x0 is paper.X_BARBAR:
        assert saturated >= 1  # the input constraints really were active


def test_first_move_equals_unconstrained_gain_when_nothing_is_active():
    c = OfMPC()
    for x_tilde, _, plan, _ in _closed_loop_qps(c, paper.X_BAR, steps=40):
        np.testing.assert_allclose(plan[:2], -c.K_mpc @ x_tilde, atol=1e-8)


def test_soft_constraints_are_an_exact_penalty(hard_qp):
    """From a feasible start with the cart limit active, the soft QP returns the hard QP's solution (ε = 0)."""
    c = OfMPC()
    x = np.array([0.9, 0.0, 0.9, 0.0, 0.6, 0.0, 0.6, 0.0])  # carts near +1 m, heading out
    x_prev = x - c.Ts * np.r_[x[4:], np.zeros(4)]
    x_tilde = np.concatenate([x - x_prev, x_prev[:4]])
    z, lam = hard_qp(c, x_tilde, np.zeros(2))
    assert z is not None
    cart_multipliers = np.abs(lam[2 * c.Nu:]).sum()
    assert cart_multipliers > 1e-3  # a cart row is active in the hard QP
    assert c.soft_penalty > 4 * cart_multipliers  # the exactness condition ρ > Σλ, with margin
    P, q, A, l, u = c.qp_data(x_tilde, np.zeros(2))
    c.solver.update(q=q, l=l, u=u)
    result = c.solver.solve(raise_error=False)
    c._buf[:] = np.concatenate([q, l, u])
    exact = c._refine(result.y)
    assert exact is not None
    np.testing.assert_allclose(exact[:-1], z, atol=1e-8)
    assert abs(exact[-1]) < 1e-9  # no slack used


def test_soft_qp_stays_feasible_where_hard_is_not(hard_qp):
    c = OfMPC()
    x = np.array([0.99, 0.0, 0.99, 0.0, 3.0, 0.0, 3.0, 0.0])  # no force stops this before the rail end
    x_tilde = np.concatenate([x * 0 + np.r_[x[4:] * c.Ts, np.zeros(4)], x[:4]])
    assert hard_qp(c, x_tilde, np.zeros(2))[0] is None
    P, q, A, l, u = c.qp_data(x_tilde, np.zeros(2))
    c.solver.update(q=q, l=l, u=u)
    result = c.solver.solve(raise_error=False)
    assert result.info.status == "solved" and result.x[-1] > 0


class _Step:
    """A minimal dm_env.TimeStep stand-in."""

    def __init__(self, x, first=False):
        self.observation = {"position": x[:4], "velocity": x[4:], "measured": x[:4]}
        self._first = first

    def first(self):
        return self._first


def test_fallbacks_never_apply_a_non_solution():
    """A solver that cannot finish (max_iter = 1): shifted plan, then saturated LQR; always finite, within ±5."""
    good = OfMPC()
    x = paper.X_BARBAR.copy()
    u = good(_Step(x, first=True))
    c = OfMPC(solver_settings={"max_iter": 1})
    c._plan, c._shift, c.u_prev = good._plan.copy(), 0, u.copy()
    c._x_prev, c._y_prev = good._x_prev, good._y_prev
    kinds = []
    for k in range(4):
        u_prev = c.u_prev.copy()
        u = c(_Step(x))
        kinds.append(c.diagnostics.fallback)
        assert c.diagnostics.status != "solved"
        assert np.isfinite(u).all() and np.abs(u).max() <= 5.0
        np.testing.assert_array_equal(c.u_prev, u)  # u(k−1) is what was applied
        if kinds[-1] == "shifted_plan":
            np.testing.assert_allclose(u, np.clip(u_prev + good._plan[2 * (k + 1):2 * (k + 2)], -5, 5))
    assert kinds == ["shifted_plan", "shifted_plan", "lqr", "lqr"]
    np.testing.assert_allclose(u, np.clip(-c.lqr_K @ x, -5, 5))


@pytest.mark.parametrize("name", ["ofmpc", "lqr"])
def test_non_finite_observation_gives_zero_not_nan(name):
    c = controllers.make(name)
    u = c(_Step(np.full(8, np.nan), first=True))
    np.testing.assert_array_equal(u, [0.0, 0.0])
    assert c.diagnostics.fallback == "zero"


def test_lqr_sign_convention_poles_and_cost():
    """u = −K x; closed-loop poles inside the unit circle; simulated cost = ½ x₀ᵀ P x₀ (cf. dm_control lqr_test)."""
    c = LQR()
    A, B = c.plant.A, c.plant.B
    assert design.spectral_radius(A - B @ c.K) < 1
    Qx = c.plant.C.T @ c.Q @ c.plant.C
    x = np.array([0.01, 0.005, -0.01, 0.0, 0, 0, 0, 0])
    x0, cost = x.copy(), 0.0
    for _ in range(4000):
        u = c(_Step(x, first=cost == 0.0))
        np.testing.assert_allclose(u, -c.K @ x, atol=1e-12)  # unsaturated: exactly u = −K x
        cost += 0.5 * (x @ Qx @ x + u @ c.R @ u)
        x = A @ x + B @ u
    assert cost == pytest.approx(0.5 * x0 @ c.P @ x0, rel=1e-9)


def test_kalman_gains_beside_the_paper():
    """ERRATA 12: predictor-form L[5,1] ≈ 1.70 as printed; L[0,0] ≈ 0.66 (predictor) / 0.64 (filter) vs printed 0.31."""
    L_f, L_p, _ = design.kalman_gains(design.Plant.from_params())
    assert L_p[5, 1] == pytest.approx(paper.L_KALMAN[5, 1], abs=0.01)
    assert L_p[0, 0] == pytest.approx(0.66, abs=0.01) and L_f[0, 0] == pytest.approx(0.64, abs=0.01)
    assert abs(L_p[0, 0] - paper.L_KALMAN[0, 0]) > 0.3  # the printed L is not reproduced (recorded)


def test_kalman_converges_to_the_true_state_without_noise():
    env = pdip_mj.load(task_kwargs={"initial_state": paper.X_BAR})
    c = controllers.make("lqr", observer="kalman")
    ts = env.reset()
    for _ in range(60):
        ts = env.step(c(ts))
    x_hat = c.observer.make_step(ts.observation, c.u_prev)
    np.testing.assert_allclose(x_hat, env.physics.state(), atol=2e-3)


def test_registry_and_option_errors(monkeypatch):
    assert {"ofmpc", "lqr"} <= set(controllers.available())
    assert isinstance(controllers.make("ofmpc", N=12, Nu=2, observer="kalman"), OfMPC)
    with pytest.raises(ValueError, match="unknown controller 'mpc'; available: .*lqr.*ofmpc"):
        controllers.make("mpc")
    with pytest.raises(TypeError, match=r"takes no option\(s\) \['horizon'\]; its options: .*Nu"):
        controllers.make("ofmpc", horizon=3)
    with pytest.raises(ValueError, match="unknown observer 'luenberger'"):
        controllers.make("lqr", observer="luenberger")
    with pytest.raises(TypeError, match="bad solver_settings"):
        controllers.make("ofmpc", solver_settings={"eps": 1e-3})
    with pytest.raises(ValueError, match="1 <= Nu <= N"):
        controllers.make("ofmpc", N=3, Nu=5)


def test_third_party_entry_point(monkeypatch):
    ep = importlib.metadata.EntryPoint("zero", "tests.zero_controller:Zero", controllers.ENTRY_POINT_GROUP)
    real = importlib.metadata.entry_points
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda group=None: [ep] if group == controllers.ENTRY_POINT_GROUP else real(group=group))
    assert "zero" in controllers.available()
    tr = pdip_mj.simulate(controllers.make("zero"), paper.X_BAR, duration=0.5)
    assert np.all(tr.u == 0)


def test_policy_resets_on_first_step():
    """A controller is a dm_control policy: reused across episodes, it resets at time_step.first()."""
    c = controllers.make("ofmpc")
    a = pdip_mj.simulate(c, paper.X_BARBAR, duration=1.0)
    b = pdip_mj.simulate(c, paper.X_BARBAR, duration=1.0)
    np.testing.assert_array_equal(a.u, b.u)
