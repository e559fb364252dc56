"""The nonlinear offset-free MPC (`controllers.make("nmpc")`, and ``"nmpc-rti"``, its real-time-iteration split)
on the MuJoCo plant, and its upright design.

Every QP the NMPC solves in these tests is checked against the construction it replaced (`reference_qp`:
`lagrangian.jacobian`, `lagrangian.discretize`, `design.velocity_form`, `design.prediction`,
`mpc_qp.build_qp`, at the point the controller linearised at): H, q, A, l and u to 1e-9 of each one's largest
entry, the infinite bounds exactly (the autouse fixture `every_qp_is_the_reference`).
"""

import daqp
import dm_env
import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, controllers, lagrangian, paper, scenarios
from pdip_mj.cli import main
from pdip_mj.controllers import design
from pdip_mj.controllers.design import N_INPUTS
from pdip_mj.controllers.mpc_qp import MAX_PARAMETER, build_qp
from pdip_mj.controllers.nmpc import INFEASIBLE, NMPC, PREDICTION_SUBSTEPS, TAIL_LIMITS_DROPPED
from pdip_mj.controllers.qp import INFINITY
from pdip_mj.sweep import Sweep

#: How close the condensed QP is to the reference construction: 1e-9 of the largest entry of each array.
QP_TOLERANCE = 1e-9


def reference_qp(c: NMPC, x, u, s) -> dict:
    """The NMPC's QP at the linearisation point (x, u) and parameter s as it was built before the condensing
    by recursion: the array Jacobian, ZOH, the velocity form, `design.prediction` and `build_qp`."""
    A, B = lagrangian.jacobian(x, u, c.params)
    Ad, Bd = lagrangian.discretize(A, B, c.Ts)
    At, Bt, Ct = design.velocity_form(design.Plant(Ad, Bd, design.C_OUT, c.Ts, c.params))
    pred = design.prediction(At, Bt, Ct, c.Q, c.R, c.P_N, c.N, c.Nu, c.pred.K)
    qp, rows = build_qp(pred, c.tail, u_max=c.u_max, x_max=c.params.x_max, soft_penalty=c.soft_penalty,
                        slack_weight=c.slack_weight)
    q, l, u_bound = qp.data(s)
    return {"H": qp.H, "q": q, "A": qp.A, "l": l, "u": u_bound, "rows": rows}


def assert_same_qp(c: NMPC, s) -> float:
    """The workspace's QP (after its solve at s) against `reference_qp`; returns the largest relative gap."""
    ws = c.workspace
    x, u = ws.point
    ref = reference_qp(c, x, u, s)
    assert ws.rows == ref["rows"]
    if ws.relaxed:  # solved without the input rows of the tail's moves, where the QP is infeasible
        flag = daqp.solve(ref["H"], ref["q"], ref["A"], ref["u"], ref["l"])[2]
        assert flag == INFEASIBLE, flag
        tail = slice(N_INPUTS * c.Nu, ref["rows"]["input"].stop)
        ref["l"][tail], ref["u"][tail] = -INFINITY, INFINITY
    worst = 0.0
    for key, fast in {"H": ws.H, "q": ws.q, "A": ws.A, "l": ws.l, "u": ws.u}.items():
        expected = ref[key]
        assert fast.shape == expected.shape, key
        infinite = np.abs(expected) >= INFINITY
        np.testing.assert_array_equal(fast[infinite], expected[infinite], err_msg=key)
        scale = max(1.0, np.abs(expected[~infinite]).max())
        gap = np.abs(fast[~infinite] - expected[~infinite]).max() / scale
        assert gap <= QP_TOLERANCE, (key, gap)
        worst = max(worst, gap)
    return worst


@pytest.fixture(autouse=True)
def every_qp_is_the_reference(monkeypatch):
    """Checks each NMPC solve of the test (`assert_same_qp`); yields the list of the steps' gaps."""
    gaps = []
    solve = NMPC._solve

    def checked(self, s, s_scale, x_hat):
        result = solve(self, s, s_scale, x_hat)
        if np.abs(x_hat).max() <= MAX_PARAMETER:  # else no QP was built
            gaps.append(assert_same_qp(self, s))
        return result

    monkeypatch.setattr(NMPC, "_solve", checked)
    yield gaps


@pytest.mark.parametrize("a", [0.02, 0.03, 0.05])
def test_opposite_cart_offsets_settle(a):
    """From x0 = [a, 0, −a, 0, …]: inside 2 cm / 0.02 rad within 10 s with 0 fallbacks (measured 1.05, 1.8,
    2.9 s), where the OfMPC falls from a = 0.03 (ERRATA 15)."""
    tr = pdip_mj.simulate(controllers.make("nmpc"), [a, 0, -a, 0, 0, 0, 0, 0], duration=10)
    t = tr.settling_time(np.full(4, 0.02))
    assert t is not None and t < 10.0 and tr.summary()["fallback_count"] == 0, t
    if a == 0.03:
        ofmpc = pdip_mj.simulate(controllers.make("ofmpc"), [a, 0, -a, 0, 0, 0, 0, 0], duration=10)
        assert np.abs(ofmpc.x[:, [1, 3]]).max() > np.pi / 2


@pytest.mark.parametrize("name", ["nmpc", "nmpc-rti"])
@pytest.mark.parametrize("x0", [paper.X_BAR, paper.X_BARBAR], ids=["xbar", "xbarbar"])
def test_the_papers_starts_settle_within_the_1_cm_band(x0, name, every_qp_is_the_reference):
    """Measured: 0.85 s and 2.05 s, the QP's own input within ±5 N (4.75 N from x̿), for both; every step's
    QP is the reference construction's (measured ≤ 2e-14)."""
    c = controllers.make(name)
    env = pdip_mj.load(task_kwargs={"initial_state": x0, "time_limit": 10.0})
    ts, raw = env.reset(), 0.0
    while not ts.last():
        ts = env.step(c(ts))
        raw = max(raw, np.abs(c.diagnostics.raw_action).max())
        assert c.diagnostics.fallback is None
    assert len(every_qp_is_the_reference) == 200
    tr = pdip_mj.simulate(controllers.make(name), x0, duration=10)
    assert tr.settling_time() is not None and tr.settling_time() < 5.0
    assert raw <= 5.0 + 1e-9


@pytest.mark.parametrize("name", ["nmpc", "nmpc-rti"])
def test_an_infeasible_qp_drops_only_the_tails_input_limits(name, every_qp_is_the_reference):
    """From x1 = −x2 = 8 cm, no 8 free moves keep the LQR tail's inputs within ±5 N over all 30 moves: the QP is
    infeasible (checked on the reference construction with DAQP).  Those steps are solved without the tail's
    input rows (fallback ``"tail_limits_dropped"``, the same QP otherwise: the fixture), the QP's own input stays
    within ±5 N, and the run settles in the 1 cm band (measured 1.65 s, 3 such steps; with the shifted plan and
    the LQR instead, it fell), for both splits."""
    c = controllers.make(name)
    env = pdip_mj.load(task_kwargs={"initial_state": [0.08, 0, -0.08, 0, 0, 0, 0, 0], "time_limit": 10.0})
    ts, relaxed, raw = env.reset(), 0, 0.0
    while not ts.last():
        ts = env.step(c(ts))
        d = c.diagnostics
        assert d.status == "solved" and d.fallback in (None, TAIL_LIMITS_DROPPED), (d.status, d.fallback)
        raw = max(raw, np.abs(d.raw_action).max())
        relaxed += d.fallback == TAIL_LIMITS_DROPPED
    assert relaxed >= 1 and raw <= 5.0 + 1e-9, (relaxed, raw)
    tr = pdip_mj.simulate(controllers.make(name), [0.08, 0, -0.08, 0, 0, 0, 0, 0], duration=10)
    assert tr.settling_time() is not None and tr.settling_time() < 5.0, tr.settling_time()


class _RelaxedFails:
    """A DAQP model that fails (iteration limit, flag −4) when set up with the tail's input rows dropped."""

    def __init__(self, tail: slice, model=daqp.Model):
        self._model, self._tail, self._relaxed = model(), tail, False

    def setup(self, H, f, A, bupper, blower, *args):
        self._relaxed = bool(np.all(bupper[self._tail] >= INFINITY))
        return self._model.setup(H, f, A, bupper, blower, *args)

    def update(self, **data):
        return self._model.update(**data)

    def solve(self):
        return (np.zeros(17), 0.0, -4, {"iterations": 3}) if self._relaxed else self._model.solve()


def test_if_the_relaxed_qp_fails_too_the_step_falls_back_as_infeasible(monkeypatch, every_qp_is_the_reference):
    """The step then reports the QP's own failure (infeasible, DAQP flag −1), keeps the QP's own bounds (the
    fixture: the reference construction's), and takes the shifted plan or the LQR."""
    c = controllers.make("nmpc")
    tail = slice(N_INPUTS * c.Nu, N_INPUTS * c.workspace.J)
    monkeypatch.setattr(daqp, "Model", lambda: _RelaxedFails(tail))  # (its default: the real daqp.Model)
    env = pdip_mj.load(task_kwargs={"initial_state": [0.08, 0, -0.08, 0, 0, 0, 0, 0], "time_limit": 1.0})
    ts, failed = env.reset(), []
    while not ts.last():
        ts = env.step(c(ts))
        d = c.diagnostics
        assert d.fallback != TAIL_LIMITS_DROPPED
        if d.status != "solved":
            failed.append((d.status, d.fallback))
    assert failed and all(f == ("DAQP exit flag -1", f[1]) and f[1] in ("shifted_plan", "lqr") for f in failed)


def test_a_constant_push_leaves_no_offset():
    """0.5 N on cart 1 from t = 2 s: the mean of every output over the last 2 s of 15 s ≤ 1e-3 (measured 9e-12):
    the velocity form cancels the push and the linearisation's affine term alike."""
    tr = pdip_mj.simulate(controllers.make("nmpc"), paper.X_BAR, duration=15,
                          disturbance=Disturbance((0.5, 0, 0, 0), "step", start=2.0))
    assert np.abs(tr.y[tr.t >= 13.0].mean(axis=0)).max() <= 1e-3
    assert tr.summary()["fallback_count"] == 0


@pytest.mark.parametrize("name", ["nmpc", "nmpc-rti"])
def test_reset_repeats_a_fresh_controller(name):
    """No warm start (DAQP's workspace, a prepared QP) survives a reset."""
    c = controllers.make(name)
    x0 = [0.05, 0, -0.05, 0, 0, 0, 0, 0]
    a, b = pdip_mj.simulate(c, x0, duration=3), pdip_mj.simulate(c, x0, duration=3)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(pdip_mj.simulate(controllers.make(name), x0, duration=3).u, a.u)


def test_the_cli_runs_it(tmp_path, capsys):
    assert main(["simulate", "--controller", "nmpc", "--initial-state", "0.03,0,-0.03,0", "--duration", "5",
                 "--out", str(tmp_path), "--quiet"]) == 0
    assert "NMPC: settling" in capsys.readouterr().out


@pytest.mark.slow
def test_it_stabilises_three_times_the_ofmpcs_antisymmetric_area(tmp_path):
    """The sweep's summary on the antisymmetric plane x1 = −x2 ∈ ±0.1 m × θ1 = −θ2 ∈ ±0.2 rad, 21 × 21, 8 s:
    measured 0.0798 m·rad against 0.0114 (7.0x; 0.0802 with the split); the floor is 3x, for the
    real-time-iteration split too."""
    summary = Sweep.build("ofmpc,nmpc,nmpc-rti", ["x1,-x2=-0.1:0.1:21", "theta1,-theta2=-0.2:0.2:21"],
                          duration=8.0).run(tmp_path, jobs=2, progress=False)
    areas = {name: entry["area_stabilised"] for name, entry in summary["controllers"].items()}
    assert min(areas["nmpc"], areas["nmpc-rti"]) >= 3 * areas["ofmpc"] > 0, areas


@pytest.mark.parametrize("name", ["fig6-7", "fig8-9"])
def test_with_the_papers_observer_it_settles_figs_6_to_9(name):
    """The OfMPC's observer options work here too: with the Kalman filter at 35 dB, inside 2 cm / 0.02 rad
    within 5 s (measured ≤ 1.95 s over seeds 0–4)."""
    for seed in range(2):
        tr = pdip_mj.simulate(scenarios.get(name).replace(controller="nmpc", observer="kalman", seed=seed))
        t = tr.settling_time(np.full(4, 0.02))
        assert t is not None and t < 5.0 and tr.summary()["fallback_count"] == 0, (seed, t)


def test_running_leaves_the_upright_design_as_built():
    """The per-step QP is the NMPC's own: after 20 steps from opposite cart offsets its ``K_mpc``,
    ``condition_number`` and ``qp_data`` are those it was built with, the OfMPC's at the same options."""
    c = controllers.make("nmpc")
    rng = np.random.default_rng(0)
    x_tilde, u_prev = rng.normal(size=12), rng.normal(size=2)
    built = (c.K_mpc.copy(), c.condition_number, c.qp_data(x_tilde, u_prev))
    env = pdip_mj.load(task_kwargs={"initial_state": [0.05, 0, -0.05, 0, 0, 0, 0, 0], "time_limit": 1.0})
    ts = env.reset()
    for _ in range(20):
        ts = env.step(c(ts))
        assert c.diagnostics.status == "solved"
    upright = controllers.make("ofmpc", N=30, Nu=8, tail="lqr")
    for reference in (built, (upright.K_mpc, upright.condition_number, upright.qp_data(x_tilde, u_prev))):
        np.testing.assert_array_equal(c.K_mpc, reference[0])
        assert c.condition_number == reference[1]
        after = c.qp_data(x_tilde, u_prev)
        for key in ("H", "q", "A", "l", "u"):
            np.testing.assert_array_equal(after[key], reference[2][key])
        assert after["rows"] == reference[2]["rows"]


def _time_step(x, step_type=dm_env.StepType.MID):
    x = np.asarray(x, float)
    return dm_env.TimeStep(step_type, None, None, {"position": x[:4], "velocity": x[4:], "measured": x[:4]})


@pytest.mark.parametrize("name", ["nmpc", "nmpc-rti"])
def test_where_each_linearises(name):
    """``nmpc`` builds step k's QP at (x̂(k), u(k−1)) when y(k) arrives; ``nmpc-rti`` prepares it after step
    k−1 at the model's prediction (x̂(k|k−1), u(k−1)) = (RK4 of x̂(k−1) under u(k−1), u(k−1)).  Either way the
    QP solved is the reference construction's at that point (the fixture), and the feedback time is part of
    the step's time."""
    c = controllers.make(name)
    tr = pdip_mj.simulate(controllers.make("nmpc"), [0.05, 0.02, -0.05, -0.02, 0, 0, 0, 0], duration=1.0)
    feedback, whole = [], []
    for k in range(len(tr.u)):
        c(_time_step(tr.x[k], dm_env.StepType.FIRST if k == 0 else dm_env.StepType.MID))
        x_lin, u_lin = c.workspace.point
        if name == "nmpc":
            np.testing.assert_array_equal(x_lin, tr.x[k])
            np.testing.assert_array_equal(u_lin, tr.u[k - 1] if k else np.zeros(2))
        else:  # already the next step's QP
            u = c.u_prev
            np.testing.assert_array_equal(u_lin, u)
            np.testing.assert_array_equal(x_lin, c.model.step(tr.x[k].tolist(), *u.tolist(), c.Ts, PREDICTION_SUBSTEPS))
        feedback.append(c.diagnostics.feedback_time)
        whole.append(c.diagnostics.solve_time)
    assert all(0 < f <= w for f, w in zip(feedback, whole))  # (how long: bench/bench_control.py; the fixture
    # checks each QP inside the feedback phase)


def test_other_horizons_and_the_papers_tail_build_the_reference_qp(every_qp_is_the_reference):
    """The condensing for N = N_u, N = 1 and the paper's law (K = 0, input limits over N_u moves) as well."""
    x0 = [0.03, 0.02, -0.03, -0.02, 0, 0, 0, 0]
    for options in ({"N": 7, "Nu": 7}, {"N": 1, "Nu": 1}, {"N": 10, "Nu": 3, "tail": "zero"},
                    {"N": 12, "Nu": 4, "Q": np.diag([2.0, 0.5, 1.0, 0.2]), "R": [[0.1, 0.02], [0.02, 0.08]]}):
        for name in ("nmpc", "nmpc-rti"):
            pdip_mj.simulate(controllers.make(name, **options), x0, duration=0.5)
    assert len(every_qp_is_the_reference) == 8 * 10


class _FailingSolver:
    """A DAQP workspace whose solve fails once (exit flag −3), as a stand-in for a solver failure."""

    def update(self, **data):
        return 0

    def solve(self):
        return np.zeros(17), 0.0, -3, {"iterations": 7}


@pytest.mark.parametrize("name", ["nmpc", "nmpc-rti"])
def test_a_failed_solve_falls_back_and_the_next_step_rebuilds_the_solver(name):
    """A failed DAQP solve is never applied: the step takes the shifted last plan (predicted with the step's own
    linearised model), reports DAQP's flag, and the next step solves again on a fresh workspace."""
    c = controllers.make(name)
    tr = pdip_mj.simulate(controllers.make("nmpc"), [0.05, 0.02, -0.05, -0.02, 0, 0, 0, 0], duration=0.5)
    for k in range(5):
        c(_time_step(tr.x[k], dm_env.StepType.FIRST if k == 0 else dm_env.StepType.MID))
    c.workspace._solver = _FailingSolver()  # (nmpc: the step's prepare hands it H and A; nmpc-rti: prepared)
    c(_time_step(tr.x[5]))
    diag = c.diagnostics
    assert (diag.status, diag.fallback, diag.iterations) == ("DAQP exit flag -3", "shifted_plan", 7)
    assert diag.predicted_outputs.shape == (c.N, 4) and np.isfinite(diag.predicted_outputs).all()
    c(_time_step(tr.x[6]))
    assert (c.diagnostics.status, c.diagnostics.fallback) == ("solved", None)
    assert not isinstance(c.workspace._solver, _FailingSolver)
