"""Controllers: design facts on the linear model, QP accuracy and exactness, fallbacks, the registry."""

import importlib.metadata

import numpy as np
import pytest

import pdip_mj
from pdip_mj import controllers, paper
from pdip_mj.controllers import design
from pdip_mj.controllers.lqr import LQR
from pdip_mj.controllers.ofmpc import OfMPC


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


class _Step:
    """A minimal dm_env.TimeStep stand-in carrying the full state."""

    def __init__(self, x, first=False):
        x = np.asarray(x, float)
        self.observation = {"position": x[:4], "velocity": x[4:], "measured": x[:4]}
        self._first = first

    def first(self):
        return self._first


def _closed_loop(controller, x0, steps=200):
    """Run ``controller`` on the MuJoCo plant; yield (x̃(k) from the observations, u(k−1), u(k), diagnostics)."""
    env = pdip_mj.load(task_kwargs={"initial_state": x0})
    ts, x_prev, u_prev = env.reset(), None, np.zeros(2)
    for _ in range(steps):
        x = np.concatenate([ts.observation["position"], ts.observation["velocity"]])
        x_prev = x if x_prev is None else x_prev  # the plant is taken at rest before the first step
        x_tilde = np.concatenate([x - x_prev, x_prev[:4]])
        u = controller(ts)
        yield x_tilde, u_prev, u, controller.diagnostics
        ts, x_prev, u_prev = env.step(u), x, u


@pytest.mark.parametrize("x0", [paper.X_BAR, paper.X_BARBAR], ids=["xbar", "xbarbar"])
def test_osqp_moves_agree_with_exact_active_set_solution(x0, hard_qp):
    """Along the paper's runs, Δu(k) = u(k) − u(k−1) agrees with DAQP's exact solution at every step.

    Measured: within 1e-12 (OSQP's active set, refined and KKT-certified); the bound 1e-9 leaves room for round-off.
    """
    c = OfMPC()
    worst, saturated = 0.0, 0
    for x_tilde, u_prev, u, diag in _closed_loop(c, x0):
        z, _ = hard_qp(c, x_tilde, u_prev)
        assert diag.status == "solved" and diag.fallback is None and z is not None
        worst = max(worst, np.abs((u - u_prev) - z[:2]).max())
        saturated += np.isclose(np.abs(diag.raw_action), 5.0, atol=1e-9).any()
    assert worst <= 1e-9, worst
    if x0 is paper.X_BARBAR:
        assert saturated >= 1  # the input constraints really were active


def test_first_move_equals_unconstrained_gain_when_nothing_is_active():
    c = OfMPC()
    for x_tilde, u_prev, u, _ in _closed_loop(c, paper.X_BAR, steps=40):
        np.testing.assert_allclose(u - u_prev, -c.K_mpc @ x_tilde, atol=1e-8)


def test_soft_constraints_are_an_exact_penalty(hard_qp):
    """Carts near +1 m heading out (cart limit active, hard QP feasible): the controller applies the hard QP's
    move, as the exact penalty promises (ρ > Σ cart multipliers), without a fallback.  (OSQP, before the
    exact backend, reached its 4000-iteration limit here and fell back.)"""
    c = OfMPC()
    x = np.array([0.9, 0.0, 0.9, 0.0, 0.6, 0.0, 0.6, 0.0])
    x_prev = x - c.Ts * np.r_[x[4:], np.zeros(4)]
    c(_Step(x_prev, first=True))  # u(k−1) = the move from rest at x_prev
    u_prev = c.u_prev.copy()
    z, lam = hard_qp(c, np.concatenate([x - x_prev, x_prev[:4]]), u_prev)
    assert z is not None and np.abs(lam[2 * c.Nu:]).sum() > 1e-3  # a cart row is active in the hard QP
    assert c.soft_penalty > 4 * np.abs(lam[2 * c.Nu:]).sum()  # the exactness condition ρ > Σλ, with margin
    u = c(_Step(x))
    assert c.diagnostics.fallback is None, c.diagnostics
    np.testing.assert_allclose(u - u_prev, z[:2], atol=1e-8)


@pytest.mark.parametrize("solver", ["exact", "osqp"])
def test_soft_qp_stays_feasible_where_hard_is_not(hard_qp, solver):
    """Carts at 0.99 m racing out at 3 m/s: no force keeps them on the rails, so the hard QP is infeasible;
    the soft QP is solved anyway, and its plan lets the carts past x_max (the slack is used)."""
    c = OfMPC(solver=solver)
    x = np.array([0.99, 0.0, 0.99, 0.0, 3.0, 0.0, 3.0, 0.0])
    x_prev = x - c.Ts * np.r_[x[4:], np.zeros(4)]
    c(_Step(x_prev, first=True))
    assert hard_qp(c, np.concatenate([x - x_prev, x_prev[:4]]), c.u_prev)[0] is None
    c(_Step(x))
    assert c.diagnostics.status == "solved" and c.diagnostics.fallback is None
    assert np.abs(c.diagnostics.predicted_outputs[:, [0, 2]]).max() > 1.0


class _FailingAfter:
    """Wraps a QP solver: its first ``good`` solves are real, the rest report that the limit was reached."""

    def __init__(self, backend, good):
        self.backend, self.good = backend, good

    def reset(self):
        self.backend.reset()

    def solve(self, s, s_scale=None):
        from pdip_mj.controllers.qp import Solution

        self.good -= 1
        return self.backend.solve(s, s_scale) if self.good >= 0 else Solution(None, "maximum iterations reached", 4000)


def test_fallbacks_never_apply_a_non_solution():
    """After a solver failure: the shifted plan while it lasts, then saturated LQR, never the non-solution."""
    reference, c = OfMPC(), OfMPC()
    c.backend = _FailingAfter(c.backend, good=1)
    x = paper.X_BARBAR.copy()
    first = c(_Step(x, first=True))
    np.testing.assert_array_equal(first, reference(_Step(x, first=True)))
    kinds = []
    for _ in range(4):
        u_prev = c.u_prev.copy()
        u = c(_Step(x))
        kinds.append(c.diagnostics.fallback)
        assert c.diagnostics.status == "maximum iterations reached"
        np.testing.assert_array_equal(c.u_prev, u)  # u(k−1) is what was applied
        if kinds[-1] == "lqr":
            np.testing.assert_allclose(u, np.clip(-c.lqr_K @ x, -5, 5), atol=1e-12)
        else:
            assert np.abs(u - u_prev).max() > 0  # the plan's next move, not a held input
    assert kinds == ["shifted_plan", "shifted_plan", "lqr", "lqr"]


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
    for options, match in [({"name": "mpc"}, "unknown controller 'mpc'; available: .*lqr.*ofmpc"),
                           ({"name": "ofmpc", "horizon": 3}, r"takes no option\(s\) \['horizon'\]; its options: .*Nu"),
                           ({"name": "lqr", "observer": "luenberger"}, "unknown observer 'luenberger'"),
                           ({"name": "ofmpc", "solver_settings": {"eps": 1e-3}}, "bad solver_settings"),
                           ({"name": "ofmpc", "N": 3, "Nu": 5}, "1 <= Nu <= N"),
                           ({"name": "ofmpc", "N": 2.5}, "N must be an integer"),
                           ({"name": "ofmpc", "Ts": "abc"}, "Ts must be a number"),
                           ({"name": "lqr", "Q": np.eye(3)}, "Q must be 4x4"),
                           ({"name": "lqr", "R": np.zeros((2, 2))}, "R must be positive definite"),
                           ({"name": "ofmpc", "Q": [[1, 1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
                            "Q must be symmetric"),
                           ({"name": "ofmpc", "soft_penalty": np.inf}, "soft_penalty must be finite")]:
        with pytest.raises(pdip_mj.InputError, match=match):
            controllers.make(**options)


def test_third_party_entry_point(monkeypatch, tmp_path):
    ep = importlib.metadata.EntryPoint("zero", "tests.zero_controller:Zero", controllers.ENTRY_POINT_GROUP)
    real = importlib.metadata.entry_points
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda group=None: [ep] if group == controllers.ENTRY_POINT_GROUP else real(group=group))
    assert "zero" in controllers.available()
    tr = pdip_mj.simulate(controllers.make("zero"), paper.X_BAR, duration=0.5)
    assert np.all(tr.u == 0) and tr.label == "zero"
    # from the CLI too, where a plug-in without an observer option gets none
    from pdip_mj.cli import main

    assert main(["simulate", "--controller", "zero", "--duration", "0.5", "--out", str(tmp_path), "--quiet"]) == 0
    assert (tmp_path / "summary.json").exists()


def test_a_plain_function_is_a_policy():
    def push(time_step):
        return np.array([1.0, 0.0])

    tr = pdip_mj.simulate(push, np.zeros(8), duration=0.5)
    assert tr.controller == "push" and tr.x[-1, 0] > 0.05  # 1 N on cart 1 moved it towards +x


def test_policy_resets_on_first_step():
    """A controller is a dm_control policy: reused across episodes, it resets at time_step.first()."""
    c = controllers.make("ofmpc")
    a = pdip_mj.simulate(c, paper.X_BARBAR, duration=1.0)
    b = pdip_mj.simulate(c, paper.X_BARBAR, duration=1.0)
    np.testing.assert_array_equal(a.u, b.u)


def test_a_policy_without_diagnostics_runs():
    """`diagnostics` is optional in the Policy protocol: a class with name, label and reset() only."""

    class Still:
        name, label = "still", "Still"

        def reset(self):
            pass

        def __call__(self, time_step):
            return np.zeros(2)

    tr = pdip_mj.simulate(Still(), paper.X_BAR, duration=0.5)
    assert tr.label == "Still" and np.isnan(tr.solve_time).all() and tr.fallback == [None] * 10
