"""Nothing run that was not asked for, nothing lost, every value checked when it is made: a summary.json is data,
work is bounded, a refused command leaves nothing, a folder never mixes runs, and a bad input is one `InputError`."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc
import warnings

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, InputError, Params, Run, closed_loop, controllers, paper, render
from pdip_mj.cli import main
from pdip_mj.robustness import Report
from pdip_mj.sweep import MAX_RUNS, Sweep

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """A module of the user's on sys.path: a controller class with an option, a function and a class that are no
    controllers, each of which would leave a file behind if it were ever called."""
    marker = tmp_path / "ran"
    (tmp_path / "userlaw.py").write_text(textwrap.dedent(f"""
        import numpy as np

        MARKER = {str(marker)!r}

        class Gain:
            name, label = "gain", "Gain"

            def __init__(self, gain=1.0):
                self.gain = gain

            def reset(self):
                pass

            def __call__(self, time_step):
                return -self.gain * np.asarray(time_step.observation["position"])[[1, 3]]

        def run_anything(**options):
            open(MARKER, "w").write("called")

        class NotAController:
            def __init__(self, **options):
                open(MARKER, "w").write("constructed")
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    return marker


def _summary_naming(tmp_path, controller, options):
    """A summary.json whose run names ``controller`` with ``options`` (as a file received from someone could)."""
    tr = pdip_mj.simulate(Run("lqr", initial_state=tuple(paper.X_BAR), duration=0.5))
    summary = tr.summary()
    summary["run"] = {**summary["run"], "controller": controller, "options": options}
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(summary))
    return path


def test_a_summary_naming_a_shell_command_runs_nothing(tmp_path, capsys):
    """`os:system` with options={"command": ...} once ran the command on rerun; now it is refused, trusted or not."""
    marker = tmp_path / "pwned"
    path = _summary_naming(tmp_path, "os:system", {"command": f"touch {marker}"})
    with pytest.raises(InputError, match="not registered, and this run was read from a file.*trust=True"):
        closed_loop.rerun(path)
    with pytest.raises(InputError, match="'os:system' is not a controller class"):
        closed_loop.rerun(path, trust=True)
    for argv in (["rerun", str(path), "--out", str(tmp_path / "a")], ["rerun", str(path), "--trust", "--out",
                                                                      str(tmp_path / "b")]):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert not marker.exists() and not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_a_module_colon_name_is_built_only_as_a_controller_class(plugin):
    """A function or a class without __call__ and reset is refused before it is called, whoever names it."""
    for name in ("userlaw:run_anything", "userlaw:NotAController", "os:getcwd", "subprocess:Popen"):
        with pytest.raises(InputError, match="is not a controller class"):
            controllers.make(name)
        with pytest.raises(InputError, match="is not a controller class"):
            Run(name)
    assert not plugin.exists()
    with pytest.raises(InputError, match="is not a controller class"):  # nested: the swing-up's balancer
        Run("swingup", task="swingup", options={"balancer": "userlaw:run_anything"})
    assert not plugin.exists()


def test_an_unregistered_plugin_in_a_file_needs_trust(plugin, tmp_path, capsys):
    """The user's own plug-in runs when they name it; read from a file it needs trust=True / --trust, and then
    the rerun is the same run, bit for bit."""
    run = Run("userlaw:Gain", options={"gain": 2.0}, initial_state=tuple(paper.X_BAR), duration=0.5)
    tr = pdip_mj.simulate(run)
    tr.save(tmp_path / "run")
    path = tmp_path / "run" / "summary.json"
    with pytest.raises(InputError, match="trust"):
        Run.from_json(json.dumps(json.loads(path.read_text())["run"]))
    with pytest.raises(InputError, match="trust"):
        closed_loop.rerun(path)
    np.testing.assert_array_equal(closed_loop.rerun(path, trust=True).x, tr.x)
    with pytest.raises(SystemExit) as exit_info:
        main(["rerun", str(path), "--out", str(tmp_path / "again")])
    assert exit_info.value.code == 2 and "--trust" in capsys.readouterr().err
    assert main(["rerun", str(path), "--trust", "--out", str(tmp_path / "again")]) == 0
    assert "the same as" in capsys.readouterr().out
    # registered names need no trust: a summary of the paper's controller reruns as it is
    pdip_mj.simulate(Run("ofmpc", initial_state=tuple(paper.X_BAR), duration=0.5)).save(tmp_path / "ofmpc")
    assert main(["rerun", str(tmp_path / "ofmpc" / "summary.json"), "--out", str(tmp_path / "ofmpc2")]) == 0


def test_a_run_is_frozen_and_hashable():
    runs = {Run(), Run("lqr", options={"Q": np.diag([1.0, 2.0, 1.0, 2.0])}, observer="kalman",
                       observer_options={"Qn": 2.0}), Run()}
    assert len(runs) == 2 and hash(Run()) == hash(Run())
    run = Run(options={"N": 12})
    with pytest.raises(TypeError):
        run.options["N"] = 13  # type: ignore[index]
    assert run.options == {"N": 12} and Run.from_json(run.to_json()) == run


@pytest.mark.parametrize("fields, match", [
    ({"options": {"N": -1}}, "N must be an integer >= 1"),
    ({"options": {"Nu": 20}}, "need horizons 1 <= Nu <= N"),
    ({"options": {"Q": [[1, 0], [0, 1]]}}, "Q must be 4x4"),
    ({"options": {"soft_penalty": 0}}, "soft_penalty must be > 0"),
    ({"options": {"params": {"M1": 1.0}}}, "params must be a pdip_mj.Params"),
    ({"options": {"preset": "fast"}}, "has no preset 'fast'"),
    ({"options": {"form": "other"}}, "form must be one of"),
    ({"options": {"solver": "cplex"}}, "solver must be one of"),
    ({"options": {"N": 200, "tail": "zero"}}, r"over N·Ts = 10 s \(> 2.5 s\)"),
    ({"controller": "swingup", "task": "swingup", "options": {"balancer": "pid"}}, "unknown controller 'pid'"),
    ({"controller": "swingup", "task": "swingup", "options": {"catch_angle": -1}}, "catch_angle must be > 0"),
    ({"controller": "swingup", "task": "swingup", "options": {"energy_gain": 0}}, "energy_gain must be > 0"),
    ({"observer": "disturbance", "observer_options": {"Qd": -1}}, "Qd must be > 0"),
    ({"observer": "ekf", "observer_options": {"noise_std": "big"}}, "noise_std must be a number"),
    ({"observer": "kalman", "observer_options": {"Rn": [[1, 2], [3, 4]]}}, "Rn must be"),
    ({"controller": "lqr", "options": {"cancel_disturbance": True}}, "cancel_disturbance=True needs an observer"),
    ({"options": {"N": lambda: 3}}, "option options.N must be data"),
])
def test_a_bad_controller_option_is_refused_when_the_run_is_made(fields, match):
    with pytest.raises(InputError, match=match):
        Run(**fields)


@pytest.mark.parametrize("build, match", [
    (lambda: Run.from_json("not json"), r"not JSON \(Expecting value: line 1 column 1"),
    (lambda: Run.from_json('{"params": {"foo": 1}}'), r"unknown Params field\(s\) \['foo'\]"),
    (lambda: Run.from_json('{"disturbance": {"kind": "step"}}'), "Disturbance needs magnitude"),
    (lambda: Run.from_json('{"controller": 3}'), "controller must be a controller's name"),
    (lambda: Params(foo=1), r"unknown Params field\(s\) \['foo'\]"),
    (lambda: Params(1.0, M1=2.0), r"Params field\(s\) \['M1'\] given twice"),
    (lambda: Disturbance(kind="step"), "Disturbance needs magnitude"),
    (lambda: Run(plant=Params()), r"unknown Run field\(s\) \['plant'\]"),
    (lambda: controllers.make("ofmpc", N=2001), "N must be <= 2000 steps"),
])
def test_bad_input_is_one_input_error(build, match):
    with pytest.raises(InputError, match=match):
        build()


def test_a_long_horizon_takes_the_lqr_tail_by_a_rule_the_same_everywhere():
    """The choice hangs on N·Ts, never on a floating-point condition number near its threshold (at N = 30 one
    machine measured 1.1e7 and another 8.32e6 around a switch at 1e7): up to 1 s the paper's law, beyond it the
    LQR tail, with a warning.  N = 1724 (an SVD failure once) builds and settles from x̿."""
    def tail(**options):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            c = controllers.make("ofmpc", **options)
        return c.tail, bool(caught)

    assert tail() == ("zero", False) and tail(N=20) == ("zero", False) and tail(Ts=0.1) == ("zero", False)
    assert tail(N=21) == ("lqr", True) and tail(N=30) == ("lqr", True) and tail(Ts=0.125) == ("lqr", True)
    assert tail(N=30, tail="zero") == ("zero", False) and tail(N=30, tail="lqr") == ("lqr", False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tr = pdip_mj.simulate(controllers.make("ofmpc", N=1724), paper.X_BARBAR, 4.0)
    assert tr.settling_time() is not None and tr.settling_time() < 3.0, tr.settling_time()  # measured 2.0 s


@pytest.mark.parametrize("Ts", [0.01, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2])
def test_the_ofmpc_settles_under_5_s_at_every_period(Ts):
    """From x̿, full state, N = 10: under 5 s at every T_s from 0.01 to 0.2 s (the paper's law took 5.13 s at
    0.125 and 5.55 s at 0.15; measured now: 1.65, 2.78, 2.2, 2.78, 4.3 with the paper's law up to 0.1 s, then
    2.75, 2.85, 3.15, 4.2 with the LQR tail)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = controllers.make("ofmpc", Ts=Ts)
    tr = pdip_mj.simulate(c, paper.X_BARBAR, round(10 / Ts) * Ts)
    assert tr.settling_time() is not None and tr.settling_time() < 5.0, (Ts, tr.settling_time())


def test_the_controllers_listing_says_the_tail_is_chosen(capsys):
    assert main(["controllers"]) == 0
    out = capsys.readouterr().out
    ofmpc = out[out.index("ofmpc:"):]
    line = next(line for line in ofmpc.splitlines() if "--option tail=" in line)
    assert "(default None)" in line and "None: 'zero' while N*Ts <= 1 s, else 'lqr'" in line, line


@pytest.mark.parametrize("argv, size", [
    (["--axis", "theta1=1:2:100000000"], "100,000,000 values"),
    (["--axis", "theta1=-0.1:0.1:10000", "--axis", "theta2=-0.1:0.1:10000"], "100,000,000 runs"),
    (["--samples", "100000000"], "100,000,000 runs"),
])
def test_a_sweep_past_the_cap_is_refused_at_once(argv, size, tmp_path, capsys):
    out = tmp_path / "big"
    tracemalloc.start()
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", "--controllers", "lqr", *argv, "--out", str(out), "--quiet"])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and size in err and f"{MAX_RUNS:,}" in err and not out.exists(), err
    assert peak < 50e6, peak  # refused before any grid is built (measured: under 5 MB)


def test_a_sweep_at_the_cap_makes_its_rows_one_at_a_time():
    """A sweep of MAX_RUNS runs is made without building its grid: constructing it and taking its first rows
    costs little memory (the whole grid of Runs would be hundreds of MB)."""
    tracemalloc.start()
    sweep = Sweep.build("lqr", ["theta1=-0.1:0.1:1000", "theta2=-0.1:0.1:100"], duration=1.0)
    rows = sweep.rows()
    first = [next(rows) for _ in range(10)]
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert sweep.size == MAX_RUNS and first[-1]["run"].initial_state[3] == pytest.approx(-0.1 + 9 * 0.2 / 99)
    assert peak < 50e6, peak


@pytest.mark.parametrize("argv, message", [
    (["--samples", "100000000"], "100,000"), (["--seeds", "10000000"], "100,000"), (["--jobs", "0"], "jobs must be"),
])
def test_a_refused_robustness_report_leaves_no_folder(argv, message, tmp_path, capsys):
    out = tmp_path / "report"
    with pytest.raises(SystemExit) as exit_info:
        main(["robustness", "--out", str(out), "--quiet", "--configs", "lqr:robust", *argv])
    assert exit_info.value.code == 2 and message in capsys.readouterr().err and not out.exists()
    with pytest.raises(InputError):
        Report(samples=10**8)


def test_a_sweep_with_no_workers_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "sweep"
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", "--controllers", "lqr", "--axis", "theta1=-0.1:0.1:2", "--jobs", "0", "--out", str(out)])
    assert exit_info.value.code == 2 and "jobs must be" in capsys.readouterr().err and not out.exists()


def test_save_guards_its_folder_as_the_cli_does(tmp_path, capsys):
    """After a CLI run into out/run, another run's tr.save("out/run") is refused (it once overwrote summary.json and
    left the other run's plots beside it); overwrite=True replaces the folder whole; the same run replaces its own."""
    out = tmp_path / "run"
    assert main(["simulate", "--duration", "0.5", "--plot", "--quiet", "--out", str(out)]) == 0
    other = pdip_mj.simulate(Run("lqr", initial_state=tuple(paper.X_BAR), duration=0.5))
    with pytest.raises(InputError, match="holds the outputs of other runs"):
        other.save(out)
    assert (out / "outputs.png").exists() and json.loads((out / "summary.json").read_text())["run"]["controller"] \
        == "ofmpc"
    other.save(out, overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["outputs.json", "summary.json", "trajectory.csv"]
    other.save(out)  # its own outputs: replaced
    with pytest.raises(InputError, match="files pdip-mj did not write"):
        (tmp_path / "mine").mkdir()
        (tmp_path / "mine" / "notes.txt").write_text("mine")
        other.save(tmp_path / "mine", overwrite=True)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "mine"


def test_contradictory_flags_are_refused_naming_both(tmp_path, capsys):
    for argv, words in ((["--scenario", "swingup", "--task", "balance"], ("swingup", "'balance'")),
                        (["--option", "N=10", "--option", "N=20"], ("N=10", "N=20"))):
        with pytest.raises(SystemExit) as exit_info:
            main(["simulate", *argv, "--duration", "0.5", "--quiet", "--out", str(tmp_path / "x")])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and all(w in err for w in words), err
    assert not (tmp_path / "x").exists()


def test_an_option_for_one_controller(plugin, tmp_path, capsys):
    """``--option NAME.OPTION=VALUE`` gives one controller of the command an option; a plain option must suit
    every controller, and the refusal says which lacks it and how to give it to one."""
    out = tmp_path / "c"
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--controller", "userlaw:Gain", "--option", "gain=60", "--compare", "ofmpc,lqr",
              "--duration", "0.5", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "ofmpc, lqr take(s) no option 'gain'" in err
    assert "--option userlaw:Gain.gain=…" in err and not out.exists()
    assert main(["simulate", "--controller", "userlaw:Gain", "--option", "userlaw:Gain.gain=60", "--option",
                 "ofmpc.N=12", "--compare", "ofmpc,lqr", "--duration", "0.5", "--quiet", "--out", str(out)]) == 0
    runs = [json.loads((out / f"{stem}summary.json").read_text())["run"] for stem in ("", "ofmpc_", "lqr_")]
    assert [r["options"] for r in runs] == [{"gain": 60}, {"N": 12}, {}]
    sweep = tmp_path / "s"
    assert main(["sweep", "--controllers", "ofmpc,lqr", "--option", "ofmpc.N=12", "--option", "Ts=0.025",
                 "--axis", "theta1=-0.05:0.05:2", "--duration", "0.5", "--out", str(sweep), "--quiet"]) == 0
    spec = json.loads((sweep / "sweep.json").read_text())
    assert spec["controller_options"] == {"ofmpc": {"N": 12}} and spec["base"]["options"] == {"Ts": 0.025}
    with pytest.raises(SystemExit):
        main(["sweep", "--controllers", "ofmpc,lqr", "--option", "nmpc.N=12", "--axis", "theta1=-0.05:0.05:2",
              "--out", str(tmp_path / "t"), "--quiet"])
    assert "'nmpc' is not a controller of this command" in capsys.readouterr().err


def test_a_plugin_without_diagnostics_says_so(tmp_path, capsys):
    assert main(["simulate", "--controller", "tests.zero_controller:Zero", "--duration", "0.5", "--quiet",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "solve time not reported" in out and "nan" not in out


@pytest.mark.parametrize("delay", [0.15, 0.4, 0.8])
def test_a_signal_in_the_first_second_is_one_line(tmp_path, delay):
    """Ctrl-C while the command is still importing (mujoco, dm_control: about a second) ends it with one line and
    exit 130, as later: no KeyboardInterrupt traceback, no ImportError from a half-imported module.  (Python's own
    start-up, before any of the package's code runs, takes ~70 ms in this venv: a signal then is Python's.)"""
    process = subprocess.Popen([str(pathlib.Path(sys.executable).parent / "pdip-mj"), "simulate", "--quiet",
                                "--out", str(tmp_path / "out")], stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(delay)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130 and err == "pdip-mj: stopped by SIGINT; no partial output was kept\n", err
    assert not (tmp_path / "out").exists()


def test_sigterm_while_importing_is_one_line(tmp_path):
    process = subprocess.Popen([sys.executable, "-m", "pdip_mj", "check-model"], stderr=subprocess.PIPE, text=True,
                               cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)})
    time.sleep(0.2)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143 and err == "pdip-mj: stopped by SIGTERM; no partial output was kept\n", err


def test_a_poster_shows_the_instant_asked_for(tmp_path):
    """1.35 s is no frame at 30 f/s (1.333 and 1.367 are): the poster renders 1.35 s itself, clock included, and a
    time that is a frame gives that frame exactly."""
    tr = pdip_mj.simulate(controllers.make("lqr"), paper.X_BARBAR, 2.0)
    size = (160, 120)
    frames = render.frames(tr, fps=30, size=size)
    render.write_video(tr, tmp_path / "v.mp4", fps=30, size=size, poster=[1.0, 1.35], progress=False)
    from PIL import Image

    strip = np.asarray(Image.open(tmp_path / "v.png").convert("RGB"))
    at_one, at_135 = strip[:size[1]], strip[size[1]:]
    np.testing.assert_array_equal(at_one, frames[30])
    assert not any(np.array_equal(at_135, frames[i]) for i in (40, 41))
