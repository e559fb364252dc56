"""The command line."""

import json
import re
import subprocess
import sys

import pytest

from pdip_mj import controllers, crosschecks
from pdip_mj.cli import main


def test_check_model_prints_the_reviewer_numbers(capsys):
    assert main(["check-model"]) == 0
    out = capsys.readouterr().out
    errors = [float(v) for v in re.findall(r"max relative qacc error.*?:\s+([0-9.e+-]+)", out)]
    assert len(errors) == 2 and max(errors) <= 1e-9
    assert "paper spring geometry" in out.lower() and "open-loop poles" in out
    cmp = crosschecks.linearization_vs_paper()  # the numbers themselves are pinned in test_crosscheck
    assert cmp.agrees and f"stiffness columns {cmp.stiffness:.4f}, B {cmp.B:.1e}: agree within" in out


def test_python_dash_m_entry_point():
    result = subprocess.run([sys.executable, "-m", "pdip_mj", "--help"], capture_output=True, text=True, check=True)
    assert "check-model" in result.stdout


def test_export_model(tmp_path):
    out = tmp_path / "pdip.xml"
    assert main(["export-model", "--out", str(out)]) == 0
    assert out.read_text().startswith("<mujoco")


def test_compare_writes_both_runs_and_one_side_by_side_video(tmp_path, capsys):
    video = tmp_path / "both.mp4"
    assert main(["compare", "--controllers", "ofmpc,lqr", "--duration", "0.5", "--out", str(tmp_path),
                 "--video", str(video), "--size", "160x120", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "2 panels, 160x120 each" in out and video.stat().st_size > 0
    assert (tmp_path / "summary.json").exists() and (tmp_path / "lqr_summary.json").exists()


def test_compare_needs_two_controllers(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["compare", "--controllers", "ofmpc"])
    assert exit_info.value.code == 2 and "at least two" in capsys.readouterr().err


def test_controllers_lists_every_option_with_its_default(capsys):
    assert main(["controllers"]) == 0
    out = capsys.readouterr().out
    for needle in ("ofmpc:", "lqr:", "nmpc:", "--option N=…  (default 10)", "--option solver=…  (default 'exact')",
                   "disturbance: Qn=1, Rn=0.01, Qd=30000", "kalman: Qn=1, Rn=1", "a covariance c means c*I"):
        assert needle in out, needle


def test_controller_and_observer_options_and_noise_std_reach_the_run(tmp_path):
    assert main(["simulate", "--option", "N=20", "--option", "Nu=5", "--option", "terminal=output",
                 "--observer", "disturbance", "--observer-option", "Qd=1e5", "--noise-std", "0.002",
                 "--duration", "0.5", "--out", str(tmp_path), "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    settings = summary["controller_settings"]
    assert (settings["N"], settings["Nu"], settings["terminal"]) == (20, 5, "output")
    assert settings["observer_options"]["Qd"] == 1e5 and summary["run"]["noise_std"] == 0.002
    assert summary["run"]["options"] == {"N": 20, "Nu": 5, "terminal": "output"}
    assert summary["run"]["observer"] == "disturbance" and summary["run"]["observer_options"] == {"Qd": 1e5}


@pytest.mark.parametrize("argv, message", [
    (["--option", "N"], "--option takes NAME=VALUE"),
    (["--option", "horizon=3"], "takes no option(s) ['horizon']"),
    (["--option", "N=0"], "N must be an integer >= 1"),
])
def test_bad_options_are_one_line(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", *argv, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and message in err and not (tmp_path / "o").exists()


def test_controllers_lists_the_presets(capsys):
    from pdip_mj.controllers import PRESETS

    assert main(["controllers"]) == 0
    out = capsys.readouterr().out
    for name, presets in PRESETS.items():
        block = ("\n" + out).split(f"\n{name}: ")[1].split("\n")[1:]
        block = block[:next((i for i, line in enumerate(block) if not line.startswith(" ")), len(block))]
        assert [line.split()[1] for line in block if line.strip().startswith("--preset")] == list(presets), name
    assert "--preset paper  (observer=kalman)" in out
    # each preset told of a delay says what it changes: DELAYED_OPTIONS and DELAYED_DESIGN_SCALES
    ofmpc = ("\n" + out).split("\nofmpc: ")[1]
    robust = ofmpc[ofmpc.index("--preset robust"):].split("\n")[1]
    assert robust.strip() == "with --option delay=… > 0: N=10, Nu=3, design model M1 x1.2, M2 x1.2, ks x0.8", robust


def test_a_preset_through_the_cli(tmp_path, capsys):
    assert main(["simulate", "--preset", "paper", "--duration", "0.5", "--quiet", "--out", str(tmp_path / "a")]) == 0
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["label"] == "OfMPC + Kalman" and summary["run"]["options"] == {"preset": "paper"}
    assert summary["run"]["observer"] is None and summary["controller_settings"]["observer"] == "kalman"
    assert capsys.readouterr().out.startswith("OfMPC + Kalman: ")
    # another observer wins over the preset's; a scenario's observer gives way to the preset's
    assert main(["simulate", "--preset", "paper", "--observer", "disturbance", "--duration", "0.5", "--quiet",
                 "--out", str(tmp_path / "b")]) == 0
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["controller_settings"]["observer"] == "disturbance"
    assert main(["compare", "--controllers", "ofmpc,lqr", "--scenario", "fig8-9", "--preset", "robust",
                 "--duration", "0.5", "--quiet", "--out", str(tmp_path / "c")]) == 0
    for stem in ("", "lqr_"):
        s = json.loads((tmp_path / "c" / f"{stem}summary.json").read_text())
        assert s["run"]["options"]["preset"] == "robust" and s["run"]["observer"] is None
        assert s["controller_settings"]["observer"] == controllers.PRESETS[s["run"]["controller"]]["robust"]["observer"]


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--preset", "fast"], "controller 'ofmpc' has no preset 'fast'; its presets: paper, robust"),
    (["simulate", "--controller", "swingup", "--task", "swingup", "--preset", "robust"],
     "controller 'swingup' has no presets"),
    (["compare", "--controllers", "ofmpc,swingup", "--preset", "paper"], "controller 'swingup' has no presets"),
    (["sweep", "--controllers", "ofmpc,lqr", "--samples", "1", "--preset", "fast"], "has no preset 'fast'"),
    (["simulate", "--hold", "20"], "--hold takes seconds in [0, 10]"),
])
def test_a_preset_a_controller_lacks_is_one_line_and_writes_nothing(argv, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and message in err and not (tmp_path / "o").exists()
