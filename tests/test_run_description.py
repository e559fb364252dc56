"""`pdip_mj.Run`: one checked value for every fact of a run, exact through JSON, and what every entry point runs."""

import json

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, InputError, Params, Run, controllers, paper, scenarios
from pdip_mj.cli import main
from pdip_mj.sweep import Sweep

RUNS = [
    Run(),
    Run("lqr", initial_state=tuple(paper.X_BAR), duration=1.5, seed=4, noise_snr_db=35.0, observer="kalman"),
    Run("ofmpc", name="custom", options={"N": 12, "Ts": 0.025, "Q": np.diag([2.0, 0.1, 2.0, 0.1]),
                                         "params": Params().scaled_masses(1.1), "solver_settings": {}},
        observer="disturbance", observer_options={"Qd": 1e5}, params=Params(M1=1.3, Fc1=0.05),
        initial_state=tuple(paper.X_BARBAR), duration=2.0, noise_std=0.002,
        disturbance=Disturbance((1.0, 0.02, 1.0, 0.0), "gust", start=0.33, duration=0.6), stop_on_fall=True),
    Run("nmpc", options={"N": 20}, disturbance=Disturbance((0.5, 0, 0, 0), "step", start=1.0)),
    scenarios.get("fig8-9"),
]


@pytest.mark.parametrize("run", RUNS, ids=range(len(RUNS)))
def test_json_round_trip_is_exact(run):
    text = run.to_json()
    again = Run.from_json(text)
    assert again == run and again.to_json() == text
    assert Run.from_dict(json.loads(text)) == run


@pytest.mark.parametrize("change, match", [
    ({"task": "walk"}, "unknown task 'walk'; tasks: balance"),
    ({"controller": "pid"}, "unknown controller 'pid'"),
    ({"options": {"horizon": 3}}, r"takes no option\(s\) \['horizon'\]"),
    ({"options": {"observer": "kalman"}}, "observer and observer_options are fields of their own"),
    ({"observer": "luenberger"}, "unknown observer 'luenberger'"),
    ({"params": {"M1": 1.0}}, "params must be a pdip_mj.Params"),
    ({"initial_state": (0.0,) * 5}, "initial_state needs 8 numbers .* or 4 positions"),
    ({"initial_state": (2.0,) + (0.0,) * 7}, "outside the rails"),
    ({"duration": 0.07}, r"duration must be a whole number of control periods Ts = 0.05 s.*nearest: 0.05 s"),
    ({"duration": 1.0, "options": {"Ts": 0.3}}, r"whole number of control periods Ts = 0.3 s"),
    ({"options": {"Ts": 0.051}}, r"Ts = 0.051 s is not a whole number of physics steps of 0.0025 s"),
    ({"noise_snr_db": 35.0, "noise_std": 0.1}, "not both"),
    ({"noise_snr_db": 1e308}, "noise_snr_db must be <= 300 dB"),
    ({"noise_snr_db": 35.0, "initial_state": (0.0,) * 8}, "give noise_std instead"),
    ({"seed": -1}, "seed must be an integer >= 0"),
    ({"seed": 2**40}, r"seed must be <= 2\*\*32 - 1"),
    ({"duration": 1e7}, r"duration 1e\+07 s is 2e\+08 control steps of 0.05 s; .* at most 1,000,000"),
    ({"disturbance": (1, 0, 0, 0)}, "disturbance must be a pdip_mj.Disturbance"),
    ({"stop_on_fall": "yes"}, "stop_on_fall must be True or False"),
])
def test_a_bad_field_is_named_when_the_run_is_made(change, match):
    with pytest.raises(InputError, match=match):
        Run(**change)
    with pytest.raises(InputError, match=match):
        Run().replace(**change)


def test_from_dict_refuses_unknown_fields():
    with pytest.raises(InputError, match=r"unknown run field\(s\) \['plant'\]"):
        Run.from_dict({**Run().to_dict(), "plant": {}})


def test_summary_holds_the_run_whole_and_rerun_simulates_it(tmp_path):
    run = RUNS[2]
    tr = pdip_mj.simulate(run)
    assert tr.run == run and tr.params == run.params
    summary = json.loads(tr.save(tmp_path)["summary"].read_text())
    assert Run.from_dict(summary["run"]) == run
    again = pdip_mj.closed_loop.rerun(tmp_path / "summary.json")
    np.testing.assert_array_equal(again.x, tr.x)
    np.testing.assert_array_equal(again.u, tr.u)


def test_the_short_form_builds_the_same_run():
    """simulate(controller, x0, ...) is a builder of the Run that simulate(run) runs: the same trajectory."""
    long = pdip_mj.simulate(Run("ofmpc", observer="kalman", initial_state=tuple(paper.X_BARBAR), duration=1.0,
                                noise_snr_db=35.0, seed=2))
    short = pdip_mj.simulate(controllers.make("ofmpc", observer="kalman"), paper.X_BARBAR, 1.0, noise_snr_db=35,
                             seed=2)
    np.testing.assert_array_equal(short.x, long.x)
    assert short.run.observer == "kalman" and short.run.initial_state == long.run.initial_state
    assert short.run.options["N"] == 10  # the options in effect, so the run rebuilds by name
    np.testing.assert_array_equal(pdip_mj.simulate(short.run).x, short.x)


def test_a_run_with_facts_given_twice_is_refused():
    with pytest.raises(InputError, match=r"takes the run's facts from the Run; got \['duration'\]"):
        pdip_mj.simulate(Run(), duration=1.0)


def test_a_plain_callable_runs_but_cannot_be_rebuilt_by_name(tmp_path):
    tr = pdip_mj.simulate(lambda ts: np.zeros(2), paper.X_BAR, 0.5)
    assert tr.run.options is None and tr.Ts == pdip_mj.CONTROL_TIMESTEP
    tr.save(tmp_path)
    with pytest.raises(InputError, match="cannot be rebuilt by name"):
        pdip_mj.closed_loop.rerun(tmp_path / "summary.json")


def test_a_scenario_is_a_named_run():
    for name, run in scenarios.SCENARIOS.items():
        assert isinstance(run, Run) and run.name == name and name in scenarios.DESCRIPTIONS
    run = scenarios.get("fig8-9")
    assert (run.controller, run.observer, run.noise_snr_db) == ("ofmpc", "kalman", 35.0)
    assert run.initial_state == tuple(paper.X_BARBAR)


def test_a_sweep_row_is_a_run():
    sweep = Sweep.build("lqr,ofmpc", ["theta1=-0.1:0.1:3"], ["M1=1.0:1.2:2"], duration=2.0, seed=5)
    rows = sweep.runs()
    assert len(rows) == 12 and all(isinstance(r["run"], Run) for r in rows)
    first = rows[0]["run"]
    assert (first.controller, first.duration, first.seed, first.stop_on_fall) == ("lqr", 2.0, 5, True)
    assert first.initial_state[1] == -0.1 and first.params.M1 == 1.0
    assert rows[-1]["run"].controller == "ofmpc" and rows[-1]["run"].params.M1 == 1.2


def test_the_cli_checks_its_run_before_any_folder_exists(tmp_path, capsys, monkeypatch):
    """A bad run is refused without building an environment: the task's loader is never reached."""
    def refuse(*args, **kwargs):
        raise AssertionError("an environment was built")

    monkeypatch.setattr(pdip_mj.tasks.registry, "load", refuse)
    monkeypatch.setattr(pdip_mj.closed_loop, "load", refuse)
    for argv, message in ((["--duration", "0.07"], "whole number of control periods"),
                          (["--option", "Ts=0.051"], "not a whole number of physics steps of 0.0025 s"),
                          (["--initial-state", "3,0,0,0"], "outside the rails")):
        out = tmp_path / "out"
        with pytest.raises(SystemExit) as exit_info:
            main(["simulate", *argv, "--out", str(out), "--quiet"])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err and not out.exists()


def test_four_positions_are_a_start_at_rest():
    assert Run(initial_state=(0.04, -0.1, 0.04, -0.15)).initial_state == (0.04, -0.1, 0.04, -0.15, 0, 0, 0, 0)
    tr = pdip_mj.simulate(controllers.make("lqr"), [0.04, -0.1, 0.04, -0.15], 0.5)
    np.testing.assert_array_equal(tr.x[0], [0.04, -0.1, 0.04, -0.15, 0, 0, 0, 0])
