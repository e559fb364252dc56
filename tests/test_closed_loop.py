"""Runner, noise, disturbances, outputs and the simulate CLI."""

import csv
import json

import numpy as np
import pytest
from dm_control.utils import rewards

import pdip_mj
from pdip_mj import Disturbance, Params, controllers, paper
from pdip_mj.cli import main
from tests.stepping import step_by_hand


def test_noise_definition_and_seed():
    """σ = rms(y(0)) / 10^(SNR/20), one σ for the four channels, reproducible from the seed."""
    env = pdip_mj.load(task_kwargs={"initial_state": paper.X_BARBAR, "noise_snr_db": 35, "random": 5})
    env.reset()
    sigma = np.sqrt(np.mean(paper.X_BARBAR[:4] ** 2)) / 10 ** (35 / 20)
    assert env.task.noise_std == pytest.approx(sigma, rel=1e-12)
    assert sigma == pytest.approx(1.68e-3, abs=1e-5)
    errors = []
    for _ in range(400):
        ts = env.step(np.zeros(2))
        errors.append(ts.observation["measured"] - ts.observation["position"])
    assert np.std(errors) == pytest.approx(sigma, rel=0.06)
    a = pdip_mj.simulate(controllers.make("lqr", observer="kalman"), paper.X_BARBAR, 1.0, noise_snr_db=35, seed=1)
    b = pdip_mj.simulate(controllers.make("lqr", observer="kalman"), paper.X_BARBAR, 1.0, noise_snr_db=35, seed=1)
    c = pdip_mj.simulate(controllers.make("lqr", observer="kalman"), paper.X_BARBAR, 1.0, noise_snr_db=35, seed=2)
    np.testing.assert_array_equal(a.measured, b.measured)
    assert not np.array_equal(a.measured, c.measured)


def test_noise_errors():
    with pytest.raises(ValueError, match="give noise_std instead"):
        pdip_mj.load(task_kwargs={"initial_state": np.zeros(8), "noise_snr_db": 35}).reset()
    with pytest.raises(ValueError, match="not both"):
        pdip_mj.load(task_kwargs={"noise_snr_db": 35, "noise_std": 0.01})


def test_disturbance_profiles():
    gust = Disturbance((1, 0, 0, 0), "gust", start=1.0, duration=2.0)
    assert gust(0.5)[0] == 0 and gust(2.0)[0] == pytest.approx(1.0) and gust(3.5)[0] == 0
    step = Disturbance((0, 0, -2, 0), "step", start=1.0)
    assert step(0.99)[2] == 0 and step(1.0)[2] == -2
    for bad in (dict(magnitude=(1, 2)), dict(magnitude=(1, 0, 0, 0), kind="wind"),
                dict(magnitude=(1, 0, 0, 0), duration=0)):
        with pytest.raises(ValueError, match="disturbance"):
            Disturbance(**bad)


def test_step_disturbance_acts_on_the_physics_at_its_time():
    """A step force on cart 1 changes nothing before its start time and pushes cart 1 towards +x after."""
    x0 = np.zeros(8)
    free = pdip_mj.simulate(lambda ts: np.zeros(2), x0, 2.0)
    pushed = pdip_mj.simulate(lambda ts: np.zeros(2), x0, 2.0, disturbance=Disturbance((1, 0, 0, 0), "step", 1.0))
    before = pushed.t <= 1.0
    np.testing.assert_array_equal(pushed.x[before], free.x[before])
    # A 1 N force on the cart alone accelerates it by ~1/(M + m) at first.
    assert pushed.x[-1, 0] > 0.2 and abs(pushed.x[-1, 2]) < pushed.x[-1, 0]


def test_trajectory_files(tmp_path):
    tr = pdip_mj.simulate(controllers.make("ofmpc"), paper.X_BAR, 1.0)
    paths = tr.save(tmp_path)
    rows = list(csv.DictReader(paths["trajectory"].open()))
    assert len(rows) == 21 and float(rows[-1]["t"]) == pytest.approx(1.0)
    assert {"t", "x1", "theta2_dot", "x1_measured", "u1", "u2", "solve_time_s", "status"} <= set(rows[0])
    assert rows[0]["status"] == "solved"
    summary = json.loads(paths["summary"].read_text())
    for key in ("settling_time_s", "max_abs_u_N", "max_abs_x_m", "input_violations", "cart_limit_violations",
                "iae", "ise", "steady_state_offset", "solve_time_us", "fallback_count", "definitions"):
        assert key in summary
    # the files hold the run: the CSV's inputs and states to their 10 printed digits, the summary's maxima
    np.testing.assert_allclose([[float(r["u1"]), float(r["u2"])] for r in rows[:-1]], tr.u, rtol=1e-9)
    np.testing.assert_allclose([float(r["theta1"]) for r in rows], tr.x[:, 1], rtol=1e-9, atol=1e-15)
    assert summary["max_abs_u_N"] == np.abs(tr.u).max() and summary["max_abs_x_m"] == np.abs(tr.x[:, [0, 2]]).max()
    assert summary["iae"]["x1"] == pytest.approx(np.sum(np.abs(tr.x[:-1, 0])) * 0.05, rel=1e-12)


def test_cli_simulate_scenario_with_plots(tmp_path, capsys):
    assert main(["simulate", "--scenario", "fig2-3", "--compare", "lqr", "--plot", "--duration", "2",
                 "--out", str(tmp_path), "--quiet"]) == 0
    for name in ("trajectory.csv", "summary.json", "lqr_trajectory.csv", "lqr_summary.json", "outputs.png",
                 "control.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    out = capsys.readouterr().out
    assert "OfMPC: settling" in out and "LQR: settling" in out


def test_cli_simulate_options(tmp_path):
    assert main(["simulate", "--controller", "lqr", "--observer", "kalman", "--noise-snr", "35",
                 "--initial-state", "0.04,-0.1,0.04,-0.15", "--duration", "1", "--out", str(tmp_path),
                 "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    run = summary["run"]
    assert run["controller"] == "lqr" and run["observer"] == "kalman" and run["noise_snr_db"] == 35
    assert run["initial_state"] == [0.04, -0.1, 0.04, -0.15, 0, 0, 0, 0] and run["duration"] == 1


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--initial-state", "0.1,0.2"], "4 positions"),
    (["simulate", "--initial-state", "3,0,0,0"], "outside the rails"),
    (["simulate", "--scenario", "nope"], "unknown scenario 'nope'; scenarios: fig2-3"),
    (["simulate", "--controller", "pid"], "unknown controller 'pid'"),
    (["simulate", "--out", "/proc/forbidden/x"], "cannot write to output folder"),
])
def test_cli_bad_input_is_one_clear_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv + ["--quiet"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_cli_scenarios_lists_paper_and_beyond(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("fig2-3", "fig4-5-lqr", "fig6-7", "fig8-9-lqr", "push", "gust", "mass+20", "dry-friction-lqr"):
        assert name in out


@pytest.mark.parametrize("kind", ["constant", "step", "gust", None])
def test_simulate_equals_stepping_the_dm_control_environment(kind):
    """Whatever path simulate takes, its trajectory is what env.step gives, bit for bit (noise, observer, and
    each kind of disturbance, whose force changes inside a control step for 'step' and 'gust')."""
    dist = None if kind is None else Disturbance((0.7, 0.01, -0.4, 0.0), kind, start=0.33, duration=0.6)
    kwargs = dict(initial_state=paper.X_BARBAR, duration=1.5, noise_snr_db=35, seed=4, disturbance=dist)
    tr = pdip_mj.simulate(controllers.make("ofmpc", observer="disturbance"), **kwargs)
    c = controllers.make("ofmpc", observer="disturbance")
    inputs, states = step_by_hand(pdip_mj.closed_loop.environment(tr.run), c)
    np.testing.assert_array_equal(tr.u, inputs)
    np.testing.assert_array_equal(tr.x, states)


def test_reward_is_dm_controls_tolerance_written_out():
    env = pdip_mj.load(task_kwargs={"random": 3})
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform(-1, 1, 8) * [0.9, 1.5, 0.9, 1.5, 3, 5, 3, 5]
        env.physics.set_state_vector(x)
        env.physics.set_control(rng.uniform(-5, 5, 2))
        ph = env.physics
        expected = (((np.cos(ph.pole_angles()) + 1) / 2).prod()
                    * (1 + rewards.tolerance(ph.cart_positions(), margin=1.0).prod()) / 2
                    * (4 + rewards.tolerance(ph.control() / 5, margin=1, value_at_margin=0,
                                             sigmoid="quadratic").prod()) / 5
                    * (1 + rewards.tolerance(ph.generalized_velocity(), margin=5).min()) / 2)
        assert env.task.get_reward(ph) == pytest.approx(expected, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("name, options", [("ofmpc", {"observer": "disturbance", "N": 12}), ("lqr", {}),
                                           ("ofmpc", {"solver": "osqp", "Q": np.diag([2.0, 0.1, 2.0, 0.1])})])
def test_summary_json_says_what_ran_and_reruns_to_the_same_trajectory(name, options, tmp_path):
    """summary.json records the plant, every controller setting in effect, the seed and the versions; reloaded
    from disk, `pdip_mj.closed_loop.rerun` repeats the run bit for bit."""
    tr = pdip_mj.simulate(controllers.make(name, **options), paper.X_BARBAR, 1.5, noise_snr_db=35, seed=3,
                          params=Params().scaled_masses(1.1), disturbance=Disturbance((0.5, 0, 0, 0), "step", 0.4))
    path = tr.save(tmp_path)["summary"]
    summary = json.loads(path.read_text())
    assert summary["run"]["params"]["M1"] == pytest.approx(1.1 * 1.096) and summary["run"]["seed"] == 3
    assert summary["controller_settings"]["name"] == name and len(summary["controller_settings"]["Q"]) == 4
    assert {"pdip-mj", "mujoco", "dm-control"} <= set(summary["versions"])
    if "observer" in options:
        assert summary["controller_settings"]["observer_options"]["Qd"] == 3e4
    again = pdip_mj.closed_loop.rerun(path)
    np.testing.assert_array_equal(again.u, tr.u)
    np.testing.assert_array_equal(again.x, tr.x)


def test_a_constant_disturbance_records_no_start_or_duration():
    tr = pdip_mj.simulate(controllers.make("lqr"), paper.X_BAR, 0.5, disturbance=Disturbance((0.2, 0, 0, 0)))
    assert tr.summary()["run"]["disturbance"] == {"magnitude": [0.2, 0.0, 0.0, 0.0], "kind": "constant"}
