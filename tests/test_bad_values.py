"""Every value a user gives is checked where it is given, and a bad one is one `InputError` (one line from the
CLI): options of every type, observer covariances beyond what a filter can be designed with, solver settings,
a plug-in's own refusal, repeated or idle flags, a tampered summary or runs.jsonl.  Values that are allowed
never end a run in a traceback: an estimate that diverges or a QP that cannot be set up is a recorded fallback."""

import json
import textwrap

import numpy as np
import pytest

import pdip_mj
from pdip_mj import InputError, Run, controllers, paper
from pdip_mj.cli import main

SHORT = ["--duration", "0.5", "--quiet"]


def test_an_option_is_checked_by_its_type_whatever_was_checked_before():
    """20 == 20.0 == True in Python; a check remembered by value would let the second through."""
    Run(options={"N": 20})
    with pytest.raises(InputError, match="N must be an integer, got 20.0"):
        Run(options={"N": 20.0})
    Run("lqr", options={"cancel_disturbance": False})
    with pytest.raises(InputError, match="cancel_disturbance"):
        Run("lqr", options={"cancel_disturbance": 0})


@pytest.mark.parametrize("observer, options, match", [
    ("disturbance", {"Qn": 1e20}, r"Qn must be in \[1e-08, 1e\+08\]"),
    ("disturbance", {"Rn": 1e20}, r"Rn must be in"),
    ("disturbance", {"Qd": 1e-300}, r"Qd must be in"),
    ("kalman", {"Qn": np.diag([1.0] * 7 + [1e12]).tolist()}, r"Qn's eigenvalues must be in"),
    ("ekf", {"noise_std": 1e200}, r"noise_std must be in \[1e-06, 1000\]"),
    ("disturbance-ekf", {"disturbance_std": 1e300}, r"disturbance_std must be in"),
])
def test_observer_options_beyond_a_designable_filter_are_refused_when_the_run_is_made(observer, options, match):
    with pytest.raises(InputError, match=match):
        Run(observer=observer, observer_options=options)


def test_every_filter_is_designed_at_the_corners_of_its_ranges():
    """At the limits of `VARIANCE_RANGE` and `STD_RANGE` the filters are designed and run 0.5 s without a
    traceback (the Riccati equation has its stabilising solution)."""
    corners = [("kalman", {"Qn": 1e8, "Rn": 1e-8}), ("kalman", {"Qn": 1e-8, "Rn": 1e8}),
               ("disturbance", {"Qn": 1e-8, "Rn": 1e8, "Qd": 1e8}),
               ("disturbance", {"Qn": 1e8, "Rn": 1e-8, "Qd": 1e-8}),
               ("ekf", {"noise_std": 1e-6, "cart_accel_std": 1e3, "pole_accel_std": 1e3}),
               ("ekf", {"noise_std": 1e3, "cart_accel_std": 1e-6, "pole_accel_std": 1e-6})]
    for observer, options in corners:
        tr = pdip_mj.simulate(Run("lqr", observer=observer, observer_options=options, duration=0.5,
                                  initial_state=tuple(paper.X_BAR)))
        assert np.isfinite(tr.u).all(), (observer, options)


@pytest.mark.parametrize("argv", [["--noise-snr", "-50"], ["--noise-std", "1e10"]])
def test_an_ekf_that_diverges_on_huge_noise_falls_back_and_the_run_is_kept(argv, tmp_path, capsys):
    assert main(["simulate", "--observer", "ekf", *argv, *SHORT, "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run/summary.json").read_text())
    assert summary["fallback_count"] > 0 and "Traceback" not in capsys.readouterr().err


def test_a_qp_that_cannot_be_set_up_is_a_fallback_not_a_traceback():
    """At Ts = 4 s the velocity form's QP Hessian is not positive definite in floats (DAQP's setup refuses it):
    those steps fall back (recorded), the run ends."""
    with pytest.warns(UserWarning, match="pre-stabilised predictions"):  # N·Ts = 40 s
        tr = pdip_mj.simulate(Run(options={"Ts": 4.0}, duration=12.0))
    assert len(tr.u) == 3 and any(status.startswith("DAQP setup exit flag") for status in tr.status), tr.status
    assert tr.summary()["fallback_count"] > 0


@pytest.mark.parametrize("options, match", [
    ({"solver_settings": {"iter_limit": "x"}}, "DAQP setting iter_limit must be an integer"),
    ({"solver_settings": {"iter_limit": -1}}, "DAQP setting iter_limit must be an integer >= 1"),
    ({"solver_settings": {"primal_tol": "x"}}, "DAQP setting primal_tol must be a number"),
    ({"solver_settings": {"primal_tol": -1.0}}, "DAQP setting primal_tol must be >= 0"),
    ({"solver": "osqp", "solver_settings": {"eps_abs": "x"}}, "OSQP setting eps_abs must be a number"),
    ({"solver": "osqp", "solver_settings": {"max_iter": -1}}, "OSQP setting max_iter must be >= 0"),
    ({"slack_weight": 1e40}, r"slack_weight must be <= 1e\+12"),
    ({"soft_penalty": 1e300}, r"soft_penalty must be <= 1e\+12"),
])
def test_solver_settings_and_penalties_are_checked_when_the_run_is_made(options, match):
    with pytest.raises(InputError, match=match):
        Run("ofmpc", options=options)


@pytest.fixture
def laws(tmp_path, monkeypatch):
    (tmp_path / "mylaws.py").write_text(textwrap.dedent("""
        import numpy as np

        class Strict:
            name = "strict"

            def __init__(self, gain=1.0):
                if gain <= 0:
                    raise ValueError(f"gain must be > 0, got {gain}")
                self.gain = gain

            def reset(self):
                pass

            def __call__(self, time_step):
                return np.zeros(2)

        class Text(Strict):
            def __call__(self, time_step):
                return "x"
    """))
    monkeypatch.syspath_prepend(str(tmp_path))


def test_a_plugins_own_refusal_is_an_input_error(laws, capsys):
    with pytest.raises(InputError, match=r"controller 'mylaws:Strict' refused its options \{'gain': -1\}: "
                                         "ValueError: gain must be > 0, got -1"):
        Run("mylaws:Strict", options={"gain": -1})
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--controller", "mylaws:Strict", "--option", "gain=-1", *SHORT])
    assert exit_info.value.code == 2 and capsys.readouterr().err.count("\n") == 1


def test_an_action_that_is_not_numbers_is_an_input_error(laws):
    with pytest.raises(InputError, match="action needs 2 numbers"):
        pdip_mj.simulate(Run("mylaws:Text", duration=0.5))
    with pytest.raises(InputError, match=r"a registered controller by name: simulate\(pdip_mj.Run\('ofmpc'\)\)"):
        pdip_mj.simulate("ofmpc", duration=0.5)


@pytest.mark.parametrize("argv, match", [
    (["simulate", "--controller", "lqr", "--controller", "ofmpc"], "--controller is given twice"),
    (["simulate", "--duration", "0.5", "--duration", "1"], "--duration is given twice"),
    (["simulate", "--out", "a", "--out", "b"], "--out is given twice"),
    (["simulate", "--noise-snr", "30", "--noise-snr-db", "35"], "--noise-snr-db is given twice"),
    (["simulate", "--preset", "robust", "--option", "preset=paper"], "given by --preset and by --option"),
    (["simulate", "--poster", "0.2"], "give --video PATH.mp4 too"),
    (["simulate", "--video", "v.mp4", "--poster", ",".join(["0.1"] * 21)], "at most 20 frames"),
    (["simulate", "--duration", "abc"], r"pdip-mj simulate: argument --duration: invalid float value: 'abc'"),
    (["simulate", "--noise-snr", "3", "--noise-std", "1"], "not allowed with argument"),
    (["sweep", "--controllers", "lqr", "--axis", "theta1=0:1:2", "--spread", "0.5", "--out", "s"],
     "give --samples N too"),
    (["sweep", "--controllers", "lqr", "--axis", "theta1=0:1:2", "--scheduler", "tcp://x:1", "--jobs", "2",
      "--out", "s"], "give one"),
    (["sweep", "--controllers", "lqr", "--axis", "theta1=0:1:2", "--jobs", "1000000", "--out", "s"],
     "jobs must be at most 64"),
    (["robustness", "--jobs", "65", "--out", "r"], "jobs must be at most 64"),
])
def test_a_repeated_idle_or_unbounded_flag_is_one_line(argv, match, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count("\n") == 1 and match in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("change, match", [
    ({"settling_hold_s": None}, "settling_hold_s is not seconds"),
    ({"settling_hold_s": "x"}, "settling_hold_s is not seconds"),
    ({"settling_hold_s": 1e9}, "settling_hold_s is not seconds"),
])
def test_a_tampered_summary_is_one_line(change, match, tmp_path, capsys):
    tr = pdip_mj.simulate(Run("lqr", duration=0.5, initial_state=tuple(paper.X_BAR)))
    path = tr.save(tmp_path / "run")["summary"]
    path.write_text(json.dumps({**json.loads(path.read_text()), **change}))
    with pytest.raises(SystemExit) as exit_info:
        main(["rerun", str(path), "--out", str(tmp_path / "again")])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count("\n") == 1 and match in err, err


def test_a_summary_nested_too_deep_is_an_input_error(tmp_path):
    deep = '{"run": ' + "[" * 100_000 + "]" * 100_000 + "}"
    with pytest.raises(InputError, match="nested too deep"):
        Run.from_json(deep)
    (tmp_path / "deep.json").write_text(deep)
    with pytest.raises(InputError, match="nested too deep"):
        pdip_mj.closed_loop.rerun(tmp_path / "deep.json")


def test_a_tampered_runs_jsonl_row_is_computed_again(tmp_path, capsys):
    argv = ["sweep", "--controllers", "lqr", "--axis", "theta1=-0.1:0.1:2", "--duration", "0.5", "--quiet",
            "--out", str(tmp_path)]
    assert main(argv) == 0
    log = tmp_path / "runs.jsonl"
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    log.write_text(json.dumps({**rows[0], "success": "maybe", "max_abs_u_N": "big"}) + "\n" + json.dumps(rows[1])
                   + "\n")
    assert main(argv) == 0
    again = [json.loads(line) for line in log.read_text().splitlines()]
    timing = ("wall_s", "solve_median_us")
    assert len(again) == 3 and {**again[2], **{k: rows[0][k] for k in timing}} == rows[0]  # recomputed, the same


def test_export_model_never_overwrites_a_file_it_did_not_write(tmp_path, capsys):
    notes = tmp_path / "notes.xml"
    notes.write_text("a user's notes")
    with pytest.raises(SystemExit) as exit_info:
        main(["export-model", "--out", str(notes)])
    assert exit_info.value.code == 2 and "is not a model pdip-mj wrote" in capsys.readouterr().err
    assert notes.read_text() == "a user's notes"
    model = tmp_path / "pdip.xml"
    assert main(["export-model", "--out", str(model)]) == 0 and main(["export-model", "--out", str(model)]) == 0


def test_the_long_horizon_warning_never_suggests_a_refused_tail():
    with pytest.warns(UserWarning) as caught:
        controllers.make("ofmpc", N=60)  # N·Ts = 3 s: tail='zero' is refused beyond 2.5 s
    text = " ".join(str(w.message) for w in caught)
    assert "tail='zero' is refused beyond 2.5 s" in text and "to insist" not in text
