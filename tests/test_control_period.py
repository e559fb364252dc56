"""The control period T_s has one home, the controller's ``Ts``: the loop, the files, the video and Gymnasium
follow it, and an environment stepped at another period refuses the controller's action."""

import csv
import json
import warnings

import numpy as np
import pytest

import pdip_mj
from pdip_mj import InputError, controllers, paper, render
from pdip_mj.cli import main
from pdip_mj.gym import make_env
from pdip_mj.sweep import Sweep
from tests.stepping import step_by_hand

PERIODS = (0.01, 0.025, 0.05, 0.1, 0.2)


@pytest.mark.parametrize("name", ["ofmpc", "lqr"])
@pytest.mark.parametrize("x0", [paper.X_BAR, paper.X_BARBAR], ids=["xbar", "xbarbar"])
def test_each_period_runs_at_its_own_rate_and_settles(name, x0):
    """Designed at T_s and run at T_s, both controllers settle within 1 cm / 0.01 rad in under 5 s from both
    paper starts (measured from x̿: OfMPC 1.65-4.30 s, LQR 3.09-3.40 s)."""
    settled = {}
    for Ts in PERIODS:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            c = controllers.make(name, Ts=Ts)
        # at 0.2 s, N = 10 spans 2 s (> 1 s): the paper's law (Δu = 0 after Nu moves) is ill-conditioned there, so
        # the OfMPC takes the LQR tail and says so
        assert [str(w.message)[:39] for w in caught] == (["OfMPC N=10, Nu=3: a horizon of N·Ts = 2"] if
                                                         (name, Ts) == ("ofmpc", 0.2) else [])
        tr = pdip_mj.simulate(c, x0, 6.0)
        assert tr.Ts == Ts and tr.summary()["control_timestep_s"] == Ts
        assert len(tr.t) == round(6.0 / Ts) + 1
        np.testing.assert_allclose(np.diff(tr.t), Ts, rtol=0, atol=1e-12)
        settled[Ts] = tr.settling_time()
    assert all(t is not None and t < 5.0 for t in settled.values()), settled


def test_a_period_other_than_the_design_is_not_what_runs():
    """The 200 ms design run every 50 ms (what a loop that ignored Ts did) falls; at its own rate it settles."""
    with pytest.warns(UserWarning, match="pre-stabilised"):
        c = controllers.make("ofmpc", Ts=0.2)
    own = pdip_mj.simulate(c, paper.X_BARBAR, 6.0)
    assert own.settling_time() is not None
    env = pdip_mj.load(task_kwargs={"initial_state": paper.X_BARBAR})
    ts = env.reset()
    with pytest.raises(InputError, match=r"designed for Ts = 0.2 s, but this environment steps every 0.05 s"):
        env.step(c(ts))
    assert env.physics.data.time == 0.0  # refused on the first step, before any physics


def test_stepping_by_hand_at_the_controllers_period_equals_simulate():
    c = controllers.make("lqr", Ts=0.1)
    env = pdip_mj.load(task_kwargs={"initial_state": paper.X_BARBAR, "time_limit": 2.0},
                       environment_kwargs={"control_timestep": 0.1})
    assert env.control_timestep() == pytest.approx(0.1)
    _, states = step_by_hand(env, c)
    assert len(states) == 21
    tr = pdip_mj.simulate(controllers.make("lqr", Ts=0.1), paper.X_BARBAR, 2.0)
    np.testing.assert_array_equal(tr.x, states)


def test_a_plain_function_runs_at_the_tasks_default():
    tr = pdip_mj.simulate(lambda ts: np.zeros(2), paper.X_BAR, 0.5)
    assert tr.Ts == pdip_mj.CONTROL_TIMESTEP and len(tr.t) == 11


@pytest.mark.parametrize("build, match", [
    (lambda: pdip_mj.load(environment_kwargs={"control_timestep": 0.004}),
     r"control_timestep = 0.004 s is not a whole number of physics steps of 0.0025"),
    (lambda: pdip_mj.simulate(controllers.make("lqr", Ts=0.1), paper.X_BAR, 1.05),
     r"duration must be a whole number of control periods Ts = 0.1 s"),
])
def test_a_period_that_is_not_whole_physics_steps_is_refused(build, match):
    with pytest.raises(InputError, match=match):
        build()


def test_the_files_and_the_cli_follow_the_period(tmp_path, capsys):
    assert main(["simulate", "--controller", "lqr", "--option", "Ts=0.1", "--duration", "1", "--out",
                 str(tmp_path), "--quiet"]) == 0
    rows = list(csv.DictReader((tmp_path / "trajectory.csv").open()))
    assert [float(r["t"]) for r in rows] == pytest.approx(np.arange(11) * 0.1, abs=1e-9)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["control_timestep_s"] == 0.1 and summary["run"]["options"] == {"Ts": 0.1}


def test_a_sweep_runs_each_controller_at_its_period(tmp_path):
    sweep = Sweep.build("lqr", ["theta1=-0.05:0.05:2"], duration=2.0, options={"Ts": 0.1})
    rows = sweep.runs()
    assert all(r["run"].Ts == 0.1 for r in rows)
    summary = sweep.run(tmp_path, progress=False)
    assert summary["controllers"]["lqr"]["runs"] == 2


def test_gymnasium_render_fps_follows_the_period():
    assert make_env().metadata["render_fps"] == pytest.approx(20.0)
    env = make_env(environment_kwargs={"control_timestep": 0.025})
    assert env.metadata["render_fps"] == pytest.approx(40.0)


def test_the_video_time_base_follows_the_period(tmp_path):
    """The overlay's u(k) is the input held at the frame's time, whatever the period."""
    tr = pdip_mj.simulate(controllers.make("lqr", Ts=0.1), paper.X_BARBAR, 1.0)
    t, q = render.frame_positions(tr, fps=20)
    assert len(t) == 20
    np.testing.assert_allclose(q[::2], tr.x[:10, :4], atol=1e-9)
