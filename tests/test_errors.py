"""Bad input gets one clear error naming the input (`pdip_mj.InputError`), from the API and from the CLI;
the CLI leaves nothing behind when it refuses or is stopped."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, InputError, Params, controllers, paper, scenarios
from pdip_mj.cli import main


def _lqr():
    return controllers.make("lqr")


@pytest.mark.parametrize("kwargs, match", [
    ({"duration": "10"}, "duration must be a number"),
    ({"duration": None}, "duration must be a number"),
    ({"duration": True}, "duration must be a number"),
    ({"duration": 0.07}, r"whole number of control periods .*\(nearest: 0.05 s\)"),
    ({"duration": -1.0}, "duration must be > 0"),
    ({"noise_snr_db": "35"}, "noise_snr_db must be a number"),
    ({"noise_snr_db": 1e308}, "noise_snr_db must be <= 300 dB"),
    ({"noise_snr_db": -1e4}, "noise_snr_db must be >= -100 dB"),
    ({"seed": 1.5}, "seed must be an integer"),
    ({"seed": -1}, "seed must be an integer >= 0"),
    ({"initial_state": ["a"] * 8}, "initial_state needs 8 numbers"),
    ({"initial_state": [paper.X_BAR.tolist()]}, r"initial_state needs 8 numbers .* shape \(1, 8\)"),
    ({"params": {"M1": 1.0}}, "params must be a pdip_mj.Params"),
    ({"disturbance": (1, 0, 0, 0)}, "disturbance must be a pdip_mj.Disturbance"),
])
def test_simulate_names_the_bad_argument(kwargs, match):
    args = {"initial_state": paper.X_BAR, "duration": 0.5, **kwargs}
    with pytest.raises(InputError, match=match):
        pdip_mj.simulate(_lqr(), **args)


@pytest.mark.parametrize("build, match", [
    (lambda: Params(M1=True), "Params.M1 must be a number, got True"),
    (lambda: Params(ks=None), "Params.ks must be a number, got None"),
    (lambda: Disturbance((1, 0, 0, 0), "gust", duration=np.inf), "disturbance duration must be finite"),
    (lambda: Disturbance((1, 0, 0, 0), "step", start=-1), "disturbance start must be >= 0"),
    (lambda: Disturbance(("a", 0, 0, 0)), "disturbance magnitude needs 4 numbers"),
    (lambda: controllers.make("ofmpc", Ts="abc"), "Ts must be a number"),
])
def test_constructors_name_the_bad_argument(build, match):
    with pytest.raises(InputError, match=match):
        build()


@pytest.mark.parametrize("plant, ok", [(Params(m1=1e-5), True), (Params(ks=1e6), True),
                                        (Params(m1=1e-6), False), (Params(m1=1e-9), False), (Params(ks=1e7), False)])
def test_a_plant_too_fast_for_the_physics_step_is_refused_and_the_rest_runs(plant, ok):
    """A plant whose fastest mode outruns RK4 at 2.5 ms (|λ| Δt > 2.5: m1 = 1e-6 kg gives 16.8, ks = 1e7 N/m
    6.4) diverged at t = 0; it is refused with the reason.  m1 = 1e-5 kg (1.3) and ks = 1e6 N/m (2.0) run."""
    if ok:
        tr = pdip_mj.simulate(_lqr(), paper.X_BAR, duration=0.5, params=plant)
        assert not tr.diverged and tr.summary()["finite"] and len(tr.u) == 10
    else:
        with pytest.raises(InputError, match=r"too fast for the 0.0025 s RK4 step \(\|λ\| Δt = .* > 2.5\)"):
            pdip_mj.simulate(_lqr(), paper.X_BAR, duration=0.5, params=plant)
        with pytest.raises(InputError, match="too fast"):
            pdip_mj.load(task_kwargs={"params": plant})


@pytest.mark.parametrize("x0, match", [([0, 0, 0, 0, 0, 1e6, 0, 0], "every velocity must be <= 400"),
                                       ([0, 1e300, 0, 0, 0, 0, 0, 0], r"\|θ_j\| must be <= 1e\+06 rad")])
def test_a_start_no_physics_step_can_integrate_is_refused(x0, match):
    with pytest.raises(InputError, match=match):
        pdip_mj.simulate(_lqr(), x0, duration=0.5)


BLOW_UP = Disturbance((1e14, 0, 0, 0), "step", start=0.5)  # a push no plant survives, from t = 0.5 s


def test_a_physics_blow_up_ends_the_run_and_keeps_what_was_computed():
    tr = pdip_mj.simulate(_lqr(), paper.X_BAR, duration=1.0, disturbance=BLOW_UP)
    summary = tr.summary()
    assert tr.diverged and summary["diverged_at_s"] == 0.5 and "mjWARN_BADQ" in summary["divergence"]
    assert summary["settling_time_s"] is None
    calm = pdip_mj.simulate(_lqr(), paper.X_BAR, duration=0.5)
    np.testing.assert_array_equal(tr.x, calm.x)  # what was computed before is kept
    fine = pdip_mj.simulate(_lqr(), paper.X_BAR, duration=1.0)
    assert not fine.diverged and fine.summary()["diverged_at_s"] is None


def test_the_cli_reports_a_blow_up_and_writes_the_summary(tmp_path, capsys, monkeypatch):
    blow_up = pdip_mj.Run("lqr", name="blow-up", initial_state=tuple(paper.X_BAR), duration=1.0, disturbance=BLOW_UP)
    monkeypatch.setitem(scenarios.SCENARIOS, "blow-up", blow_up)
    monkeypatch.setitem(scenarios.DESCRIPTIONS, "blow-up", "a push no plant survives")
    assert main(["simulate", "--scenario", "blow-up", "--out", str(tmp_path), "--quiet"]) == 0
    assert "DIVERGED at 0.5 s" in capsys.readouterr().out
    assert json.loads((tmp_path / "summary.json").read_text())["diverged_at_s"] == 0.5


@pytest.mark.parametrize("argv, message", [
    (["--duration", "0.07"], "whole number of control periods"),
    (["--noise-snr", "1e308"], "noise_snr_db must be <= 300 dB"),
    (["--controller", "../escaped"], "unknown controller '../escaped'"),
    (["--observer", "kalman", "--noise-snr=-1e4"], "noise_snr_db must be >= -100"),
    (["--video", "v.mp4", "--poster", "nan"], "poster must be finite"),
    (["--video", "v.mp4", "--poster", "-1"], "poster must be >= 0"),
    (["--video", "v.mp4", "--poster", "11", "--duration", "10"], "poster must be <= 10"),
    (["--video", "v.mp4", "--fps", "0"], "fps must be > 0"),
    (["--initial-state", "3,0,0,0"], "outside the rails"),
])
def test_refused_cli_calls_leave_no_folder(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", *argv, "--quiet"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # no out/, no escaped folder, nothing


def test_export_model_bad_paths(tmp_path, capsys):
    for out, message in ((tmp_path / "missing" / "pdip.xml", "does not exist"), (tmp_path, "is a folder")):
        with pytest.raises(SystemExit) as exit_info:
            main(["export-model", "--out", str(out)])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err


def test_a_bug_keeps_its_traceback(monkeypatch):
    """Only InputError becomes exit 2; any other exception propagates (it is a bug to report, not bad input)."""
    from pdip_mj import crosschecks

    def broken(*args, **kwargs):
        raise ValueError("a bug")

    monkeypatch.setattr(crosschecks, "max_relative_qacc_error", broken)
    with pytest.raises(ValueError, match="a bug"):
        main(["check-model"])


def _start_render(tmp_path, **popen):
    video = tmp_path / "v.mp4"
    video.write_bytes(b"an earlier video")
    process = subprocess.Popen([sys.executable, "-m", "pdip_mj", "simulate", "--controller", "lqr", "--duration",
                                "10", "--quiet", "--out", str(tmp_path / "out"), "--video", str(video)],
                               stderr=subprocess.PIPE, text=True, **popen)
    deadline = time.monotonic() + 60  # the video is encoded into a hidden partial file beside it
    while not list(tmp_path.glob("*.partial.mp4")) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert list(tmp_path.glob("*.partial.mp4")), "rendering never started"
    time.sleep(0.3)  # some frames in
    return process, video


@pytest.mark.parametrize("how", ["SIGTERM", "Ctrl-C to the process group"])
def test_stopping_a_render_leaves_no_partial_file_and_keeps_the_old_video(tmp_path, how):
    if how == "SIGTERM":
        process, video = _start_render(tmp_path)
        process.send_signal(signal.SIGTERM)
        expected = (143, "stopped by SIGTERM")
    else:  # a terminal's Ctrl-C reaches python and ffmpeg alike
        process, video = _start_render(tmp_path, start_new_session=True)
        os.killpg(process.pid, signal.SIGINT)
        expected = (130, "stopped by SIGINT")
    _, err = process.communicate(timeout=60)
    assert (process.returncode, err.strip()) == (expected[0], f"pdip-mj: {expected[1]}; no partial output was kept")
    assert video.read_bytes() == b"an earlier video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]  # the run's files wait for the video: none
