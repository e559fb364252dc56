"""What a user of the command line sees: falls reported on screen, settling that means settled, folders that
never mix runs, and bad input as one line.  Each through the CLI as a user runs it (a subprocess where the
process itself matters: signals, warnings)."""

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import pdip_mj
from pdip_mj import controllers, paper
from pdip_mj.cli import main


def _cli(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pdip_mj", *argv], capture_output=True, text=True, timeout=timeout)


def test_a_fall_and_a_cart_off_the_rails_are_reported_on_screen(tmp_path):
    """The LQR under a constant push runs off the rail and falls; its one line says both, with their times."""
    result = _cli("simulate", "--scenario", "push-lqr", "--quiet", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["fell"] and summary["fell_at_s"] > 0 and summary["off_rails_at_s"] is not None
    line = result.stdout.splitlines()[0]
    assert line.startswith(f"LQR: FELL at {summary['fell_at_s']:g} s, OFF THE RAILS at "
                           f"{summary['off_rails_at_s']:g} s, settling never"), line


def test_the_help_example_that_falls_says_so(tmp_path, capsys):
    """`--option terminal=output` (the printed S = Q, unstable at N = 10) falls, and the line says when."""
    assert main(["simulate", "--option", "terminal=output", "--duration", "3", "--quiet", "--out",
                 str(tmp_path)]) == 0
    fell_at = json.loads((tmp_path / "summary.json").read_text())["fell_at_s"]
    assert fell_at is not None and f"OfMPC: FELL at {fell_at:g} s" in capsys.readouterr().out


def test_settling_needs_the_band_held_before_the_end():
    """From x̿ the OfMPC enters the 1 cm band for good at 2.2 s: a 3.2 s run (held 1 s) has settled there, a
    2.5 s run (held 0.3 s) has not."""
    held = pdip_mj.simulate(controllers.make("ofmpc"), paper.X_BARBAR, 3.2)
    short = pdip_mj.simulate(controllers.make("ofmpc"), paper.X_BARBAR, 2.5)
    assert held.settling_time() == pytest.approx(2.2) and short.settling_time() is None
    assert short.summary()["settling_hold_s"] == 1.0


def test_band_reports_settling_for_another_band(tmp_path, capsys):
    """Figs 8-9 (Kalman OfMPC, 35 dB, seed 0): the 2 cm band is reached, as the README says, near 2 s."""
    assert main(["simulate", "--scenario", "fig8-9", "--band", "0.02", "--quiet", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["settling_band"] == [0.02] * 4 and 1.8 <= summary["settling_time_s"] <= 2.15
    assert f"settling (band 0.02) {summary['settling_time_s']:.2f} s" in capsys.readouterr().out


def test_default_folders_name_every_controller_and_the_start(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["compare", "--controllers", "ofmpc,lqr", "--initial-state", "0.04,-0.1,0.04,-0.15",
                 "--duration", "0.5", "--quiet"]) == 0
    assert main(["compare", "--controllers", "ofmpc,nmpc", "--initial-state", "0.03,0,-0.03,0",
                 "--duration", "0.5", "--quiet"]) == 0
    [first] = (tmp_path / "out/compare").glob("ofmpc-lqr_x0=0.04,-0.1,0.04,-0.15-*")
    [second] = (tmp_path / "out/compare").glob("ofmpc-nmpc_x0=0.03,0,-0.03,0-*")
    assert {p.name for p in first.iterdir()} == {"outputs.json", "summary.json", "trajectory.csv",
                                                 "lqr_summary.json", "lqr_trajectory.csv"}
    assert (second / "nmpc_summary.json").exists() and not (second / "lqr_summary.json").exists()


def test_default_folders_tell_runs_apart_by_every_fact(tmp_path, monkeypatch):
    """The same controllers and start with other options, observer or noise get folders of their own (a hash of
    the runs' facts after the readable name), so commands run one after another are never refused; the same
    command again finds its own folder."""
    monkeypatch.chdir(tmp_path)
    base = ["simulate", "--duration", "0.5", "--quiet"]
    variants = [[], ["--option", "N=12"], ["--observer", "kalman", "--noise-snr-db", "35"],
                ["--observer", "disturbance", "--noise-snr-db", "35"], ["--option", "N=12"]]
    for extra in variants:
        assert main(base + extra) == 0
    folders = sorted((tmp_path / "out/simulate").iterdir())
    assert len(folders) == 4  # the last command repeats the second: its own folder again
    assert all(f.name.startswith("ofmpc_x0=0.04,-0.1,0.04,-0.15-") for f in folders)


def test_a_folder_holding_other_runs_is_refused_or_replaced_whole(tmp_path, capsys):
    out = str(tmp_path / "run")
    assert main(["compare", "--controllers", "ofmpc,lqr", "--duration", "0.5", "--plot", "--quiet",
                 "--out", out]) == 0
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--controller", "nmpc", "--duration", "0.5", "--quiet", "--out", out])
    assert exit_info.value.code == 2 and "holds the outputs of other runs" in capsys.readouterr().err
    assert (tmp_path / "run/lqr_summary.json").exists()  # refused: nothing touched
    assert main(["compare", "--controllers", "ofmpc,lqr", "--duration", "0.5", "--plot", "--quiet",
                 "--out", out]) == 0  # the same command again: its outputs replaced
    with pytest.raises(SystemExit) as exit_info:  # the same runs without the plots would lose them
        main(["compare", "--controllers", "ofmpc,lqr", "--duration", "0.5", "--quiet", "--out", out])
    assert exit_info.value.code == 2 and "control.png, outputs.png, which this command would not write again" in \
        capsys.readouterr().err and (tmp_path / "run/outputs.png").exists()
    with pytest.raises(SystemExit) as exit_info:  # nor another band
        main(["compare", "--controllers", "ofmpc,lqr", "--duration", "0.5", "--plot", "--band", "0.02", "--quiet",
              "--out", out])
    assert exit_info.value.code == 2 and "with other settings" in capsys.readouterr().err
    assert main(["compare", "--controllers", "ofmpc,lqr", "--duration", "0.5", "--quiet", "--out", out,
                 "--overwrite"]) == 0
    assert not (tmp_path / "run/outputs.png").exists()  # replaced whole: the old plots do not stay
    assert main(["simulate", "--controller", "nmpc", "--duration", "0.5", "--quiet", "--out", out,
                 "--overwrite"]) == 0
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["outputs.json", "summary.json",
                                                                    "trajectory.csv"]
    assert json.loads((tmp_path / "run/summary.json").read_text())["run"]["controller"] == "nmpc"
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine/notes.txt").write_text("a user's own file")
    with pytest.raises(SystemExit):
        main(["simulate", "--duration", "0.5", "--quiet", "--out", str(tmp_path / "mine"), "--overwrite"])
    assert "did not write" in capsys.readouterr().err and (tmp_path / "mine/notes.txt").exists()


def test_ctrl_c_while_simulating_leaves_no_folder(tmp_path):
    out = tmp_path / "long"
    process = subprocess.Popen([sys.executable, "-m", "pdip_mj", "simulate", "--controller", "nmpc",
                                "--duration", "600", "--out", str(out)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)  # imported and simulating
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130 and "stopped by SIGINT" in err
    assert not out.exists()


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--seed", str(2**40)], "seed must be <= 2**32 - 1"),
    (["simulate", "--fps", "0"], "fps"),
    (["compare", "--controllers", "ofmpc,ofmpc"], "ofmpc named twice"),
    (["simulate", "--duration", "1e7"], "at most 1,000,000"),
    (["simulate", "--band", "-1"], "--band takes 1 or 4 positive numbers"),
])
def test_bad_input_is_one_line_and_writes_nothing(argv, message, tmp_path):
    result = _cli(*argv, "--quiet", "--out", str(tmp_path / "o"))
    assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "o").exists()


def test_a_design_warning_is_one_line(tmp_path):
    result = _cli("simulate", "--option", "N=40", "--duration", "0.5", "--quiet", "--out", str(tmp_path / "o"))
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("pdip-mj: warning: OfMPC N=40"), result.stderr


def test_seed_without_randomness_says_it_changes_nothing(tmp_path):
    result = _cli("simulate", "--seed", "3", "--duration", "0.5", "--quiet", "--out", str(tmp_path / "o"))
    assert result.returncode == 0 and "--seed seeds the random start and the measurement noise" in result.stderr


def test_controllers_prints_resolved_defaults(capsys):
    assert main(["controllers"]) == 0
    out = capsys.readouterr().out
    assert "built in" not in out
    assert "--option Q=…  (default diag(1.5, 0.1, 1.5, 0.1))" in out and "--option Ts=…  (default 0.05)" in out


def test_a_trajectory_prints_short():
    tr = pdip_mj.simulate(controllers.make("lqr"), paper.X_BAR, 1.0)
    assert len(repr(tr)) < 120 and repr(tr).startswith("<Trajectory LQR, balance, 20 steps of 0.05 s")


def test_the_sweep_line_counts_falls(tmp_path, capsys):
    """Opposite offsets of 3 cm fell the LQR (ERRATA 15); the sweep's line counts them as results.csv does, each
    run once: stabilised, fell, left the rails (without falling) or held without settling."""
    assert main(["sweep", "--controllers", "lqr", "--axis", "x1,-x2=-0.03:0.03:3", "--duration", "8",
                 "--out", str(tmp_path), "--quiet"]) == 0
    rows = list(csv.DictReader((tmp_path / "results.csv").open()))
    fell, held = (sum(row[key] == "true" for row in rows) for key in ("fell", "success"))
    off = sum(row["off_rails_at_s"] != "" and row["fell"] != "true" for row in rows)
    assert fell == 2 and f"lqr: {held}/3 stabilised ({held / 3:.1%}); of the others, {fell} fell, {off} left the " \
        f"rails without falling, {3 - held - fell - off} held without settling" in capsys.readouterr().out


def test_the_sweep_counts_every_run_in_exactly_one_outcome(tmp_path, capsys):
    """Carts at 0.98 m heading out at 1 m/s with the pendulums at 1.5 rad leave the rails as they fall: such a run
    counts once (fell), so the line's counts sum to the runs (they once read "47/121 stabilised, 44 fell, 38 off
    the rails")."""
    assert main(["sweep", "--controllers", "lqr", "--initial-state", "0.98,1.5,0.98,1.5,1,3,1,3",
                 "--axis", "x1_dot,x2_dot=0:1:5", "--duration", "4", "--out", str(tmp_path), "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())["controllers"]["lqr"]
    rows = list(csv.DictReader((tmp_path / "results.csv").open()))
    both = sum(row["fell"] == "true" and row["off_rails_at_s"] != "" for row in rows)
    assert both >= 1 and summary["fell"] + summary["off_rails"] > summary["runs"] - summary["stabilised"]
    assert sum(summary["outcomes"].values()) == summary["runs"] == 5, summary["outcomes"]
    line = capsys.readouterr().out.splitlines()[0]
    counts = [int(n) for n in re.findall(r"(\d+) (?:fell|left|held)", line)] + [summary["stabilised"]]
    assert sum(counts) == 5, line


def test_no_environment_leaks_a_display_requirement_without_video(tmp_path):
    """MUJOCO_GL set to nonsense matters only to a video: a run without one works."""
    env = {**os.environ, "MUJOCO_GL": "foo"}
    result = subprocess.run([sys.executable, "-m", "pdip_mj", "simulate", "--duration", "0.5", "--quiet",
                             "--out", str(tmp_path)], capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    assert np.isfinite(json.loads((tmp_path / "summary.json").read_text())["max_abs_u_N"])


def test_the_task_picks_its_own_controller_and_the_csv_records_the_mode(tmp_path, capsys):
    """`--task swingup` runs the swing-up controller (the task's own, as `--scenario swingup` does); each row of
    trajectory.csv says which law acted."""
    assert main(["simulate", "--task", "swingup", "--duration", "5", "--quiet", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith("Swing-up + NMPC:")
    rows = list(csv.DictReader((tmp_path / "trajectory.csv").open()))
    modes = [row["mode"] for row in rows[:-1]]
    assert modes[0] == "pump" and modes[-1] == "balance" and rows[-1]["mode"] == ""
    switch = json.loads((tmp_path / "summary.json").read_text())["switches"][1]
    assert float(rows[modes.index("balance")]["t"]) == pytest.approx(switch["t"])


def test_a_reader_that_stops_early_is_no_error(tmp_path):
    """`pdip-mj ... | head -1`: the closed pipe ends the command quietly, not with a traceback."""
    result = subprocess.run(f"{sys.executable} -m pdip_mj controllers | head -1", shell=True, capture_output=True,
                            text=True, timeout=120)
    assert result.stdout.count("\n") == 1 and "Traceback" not in result.stderr
