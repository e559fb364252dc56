"""Controllers: design facts on the linear model, QP accuracy and exactness, fallbacks, the registry, the
option checks and the interfaces (`Policy`, `QPSolver`, `Observer`)."""

import importlib.metadata

import numpy as np
import pytest

import pdip_mj
from pdip_mj import InputError, Run, controllers, paper
from pdip_mj.cli import main
from pdip_mj.controllers import design
from pdip_mj.controllers.lqr import LQR
from pdip_mj.controllers.nmpc import NMPC
from pdip_mj.controllers.observers import OBSERVERS, DisturbanceKalman, Observer, describe_observer, make_observer
from pdip_mj.controllers.qp import SOLVERS, QPSolver, Solution
from pdip_mj.controllers.velocity_form import OfMPC
from pdip_mj.sweep import Sweep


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
        x_prev = x if x_prev is None else x_prev  # x(−1) = x(0): the plant is taken at rest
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
    move, as the exact penalty promises (ρ > Σ cart multipliers), without a fallback."""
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

    def solve(self, s, s_scale):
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


@pytest.mark.parametrize("name, options, match", [
    ("mpc", {}, "unknown controller 'mpc'; available: .*lqr.*nmpc.*ofmpc"),
    ("ofmpc", {"horizon": 3}, r"takes no option\(s\) \['horizon'\]; its options: .*Nu"),
    ("nmpc", {"solver": "exact"}, r"takes no option\(s\) \['solver'\]"),
    ("lqr", {"observer": "luenberger"}, "unknown observer 'luenberger'"),
])
def test_registry_errors(name, options, match):
    with pytest.raises(InputError, match=match):
        controllers.make(name, **options)


@pytest.mark.parametrize("name, options, match", [
    ("lqr", {"Q": np.eye(3)}, "Q must be 4x4"),
    ("ofmpc", {"Q": np.diag([1, 1, 1, np.nan])}, "Q must be finite"),
    ("ofmpc", {"Q": np.diag([1, 1, 1, -1])}, "Q must be positive semi-definite"),
    ("ofmpc", {"Q": [[1, 1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "Q must be symmetric"),
    ("lqr", {"R": np.zeros((2, 2))}, "R must be positive definite"),
    ("ofmpc", {"R": 0.05}, "R must be 2x2"),
    ("ofmpc", {"soft_penalty": np.inf}, "soft_penalty must be finite"),
    ("nmpc", {"slack_weight": np.inf}, "slack_weight must be finite"),
    ("ofmpc", {"N": 0}, "N must be an integer >= 1"),
    ("ofmpc", {"N": 10.0}, "N must be an integer"),
    ("nmpc", {"Nu": "3"}, "Nu must be an integer"),
    ("ofmpc", {"N": 3, "Nu": 5}, "1 <= Nu <= N"),
    ("ofmpc", {"terminal": "S"}, "terminal must be"),
    ("nmpc", {"tail": "mpc"}, "tail must be"),
    ("ofmpc", {"solver": "gurobi"}, "solver must be one of"),
    ("ofmpc", {"solver_settings": {"eps": 1e-3}}, "bad solver_settings"),
    ("ofmpc", {"observer": "disturbance", "observer_options": {"Qd": -1}}, "Qd must be > 0"),
    ("ofmpc", {"observer": "kalman", "observer_options": {"Qd": 1.0}}, r"takes no option.*its options: Qn, Rn"),
])
def test_options_are_checked(name, options, match):
    with pytest.raises(InputError, match=match):
        controllers.make(name, **options)


@pytest.mark.parametrize("name", ["ofmpc", "nmpc", "lqr"])
def test_a_period_off_the_physics_step_is_refused(name):
    """The loop holds u(k) over whole physics steps of 2.5 ms: Ts = 0.051 s is refused, naming both."""
    with pytest.raises(InputError, match=r"Ts = 0\.051 s .* 0\.0025 s"):
        controllers.make(name, Ts=0.051)


def test_describe_lists_each_controllers_own_defaults():
    """``pdip-mj controllers`` prints these: the NMPC's defaults are its own, and it has no solver option."""
    _, ofmpc = controllers.describe("ofmpc")
    summary, nmpc = controllers.describe("nmpc")
    assert summary.startswith("Successive-linearisation")
    # horizons left to None depend on the delay option (`default_horizons`): the paper's without one
    assert (ofmpc["N"], ofmpc["Nu"], ofmpc["tail"], ofmpc["delay"]) == (None, None, None, 0.0)
    assert (nmpc["N"], nmpc["Nu"], nmpc["tail"]) == (30, None, "lqr")
    assert (controllers.make("ofmpc").settings["N"], controllers.make("ofmpc").settings["Nu"]) == (10, 3)
    assert controllers.make("nmpc").settings["Nu"] == 8
    assert set(ofmpc) - set(nmpc) == {"solver", "solver_settings", "form", "cost"} and set(nmpc) <= set(ofmpc)


def test_observer_options_come_from_the_signatures():
    """`describe_observer` gives each observer's options with their defaults (c stands for c·I); building with
    them spelled out gives the default observer."""
    assert describe_observer(None) == describe_observer("full") == {}
    assert describe_observer("kalman") == {"Qn": 1.0, "Rn": 1.0}
    assert describe_observer("disturbance") == {"Qn": 1.0, "Rn": DisturbanceKalman.DEFAULT_RN,
                                                "Qd": DisturbanceKalman.DEFAULT_QD}
    plant = design.Plant.from_params()
    for name in ("kalman", "disturbance"):
        default, spelled = make_observer(name, plant), make_observer(name, plant, describe_observer(name))
        assert default.options == spelled.options
        np.testing.assert_array_equal(default.L, spelled.L)
    np.testing.assert_array_equal(make_observer("kalman", plant, {"Qn": 2.0}).options["Qn"], 2.0 * np.eye(8))
    with pytest.raises(InputError, match="unknown observer 'luenberger'; observers: full, kalman, disturbance"):
        describe_observer("luenberger")


def test_backends_and_observers_satisfy_their_protocols():
    qp = OfMPC().qp
    for name, backend in SOLVERS.items():
        solver = backend(qp, None)
        assert isinstance(solver, QPSolver) and solver.name == name
        assert solver.solve(np.r_[np.zeros(14), 1.0], 1.0).status == "solved"
    plant = design.Plant.from_params()
    for name in OBSERVERS:
        observer = make_observer(name, plant)
        assert isinstance(observer, Observer) and observer.name == name
    for name in ("ofmpc", "nmpc", "lqr"):
        assert isinstance(controllers.make(name), controllers.Policy)
    assert isinstance(controllers.make("nmpc"), NMPC) and not isinstance(controllers.make("nmpc"), OfMPC)


def test_third_party_entry_point(monkeypatch, tmp_path):
    ep = importlib.metadata.EntryPoint("zero", "tests.zero_controller:Zero", controllers.ENTRY_POINT_GROUP)
    real = importlib.metadata.entry_points
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda group=None: [ep] if group == controllers.ENTRY_POINT_GROUP else real(group=group))
    assert "zero" in controllers.available()
    tr = pdip_mj.simulate(controllers.make("zero"), paper.X_BAR, duration=0.5)
    assert np.all(tr.u == 0) and tr.label == "zero"
    # from the CLI too, where a plug-in without an observer option gets none
    assert main(["simulate", "--controller", "zero", "--duration", "0.5", "--out", str(tmp_path), "--quiet"]) == 0
    assert (tmp_path / "summary.json").exists()


def test_a_module_colon_class_name_runs_unregistered(tmp_path):
    """A plug-in named "module:Class" needs no entry point: simulate, the CLI and a sweep (spawned workers, which
    import it again) run it; an unimportable one is one clear error."""
    name = "tests.zero_controller:Zero"
    tr = pdip_mj.simulate(Run(controller=name, initial_state=paper.X_BAR, duration=0.5))
    assert np.all(tr.u == 0) and tr.label == "zero"
    assert main(["simulate", "--controller", name, "--duration", "0.5", "--out", str(tmp_path / "one"),
                 "--quiet"]) == 0
    summary = Sweep.build(name, ["theta1=-0.05:0.05:2"], duration=0.5).run(tmp_path / "sweep", jobs=2,
                                                                          progress=False)
    assert summary["controllers"][name]["runs"] == 2
    for bad in ("tests.no_such_module:Zero", "tests.zero_controller:NoSuchClass"):
        with pytest.raises(InputError, match="cannot import it"):
            controllers.make(bad)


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


@pytest.mark.parametrize("settings, match", [("abc", "solver_settings must be a dict of OSQP settings"),
                                             ({"max_iter": 0}, r"bad solver_settings \{'max_iter': 0\}: OSQP refused"),
                                             ({"eps_abs": "x"}, "OSQP setting eps_abs must be a number, got 'x'")])
def test_bad_osqp_settings_are_one_clear_error(settings, match):
    with pytest.raises(pdip_mj.InputError, match=match):
        controllers.make("ofmpc", solver="osqp", solver_settings=settings)
