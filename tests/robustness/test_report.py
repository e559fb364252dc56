"""Band and hold verdicts, and the robustness report: its counts, its resumption, its configurations."""

import csv
import dataclasses
import json

import numpy as np
import pytest

import pdip_mj
from pdip_mj import InputError, Params, Run, paper, robustness, sweep
from pdip_mj.cli import main
from pdip_mj.controllers.presets import preset_options
from pdip_mj.sweep import executors
from pdip_mj.trajectory import SUCCESS_DOC, success_doc

#: Figs 8-9 (the paper's Kalman OfMPC from x̿, 35 dB): seed 0 is inside 2 cm over the last 2 s, never
#: inside 1 cm over the last 1 s (ERRATA 14's noise-limited band).
FIG8 = Run("ofmpc", options={"preset": "paper"}, initial_state=tuple(paper.X_BARBAR), duration=10.0,
           noise_snr_db=35.0, seed=0)


@pytest.fixture(scope="module")
def fig8():
    return pdip_mj.simulate(FIG8)


def test_a_noisy_run_is_inside_2_cm_and_not_1_cm(fig8):
    last = np.abs(fig8.goal_error[fig8.t >= fig8.t[-1] - 2.0 - 1e-9]).max(axis=0)
    assert np.all(last <= 0.02) and np.any(last > 0.01)  # what the verdicts below rest on
    assert fig8.stabilised(0.02, 2.0) and not fig8.stabilised(0.01, 2.0) and not fig8.stabilised()
    s = fig8.summary(0.02, 2.0)
    assert s["stabilised"] and s["settling_hold_s"] == 2.0 and s["settling_band"] == [0.02] * 4
    assert s["definitions"]["stabilised"] == success_doc(0.02, 2.0) != SUCCESS_DOC
    assert "within 0.02 m / 0.02 rad over the last 2 s" in s["definitions"]["stabilised"]
    assert not fig8.summary()["stabilised"] and fig8.summary()["definitions"]["stabilised"] == SUCCESS_DOC


def test_the_hold_is_the_window_the_band_must_hold_over(fig8):
    """The same run with x1 pushed 5 cm off from 8.5 s to 8.6 s: in the band over the last 1 s, not 2 s."""
    x = fig8.x.copy()
    x[(fig8.t > 8.45) & (fig8.t < 8.65), 0] += 0.05
    bumped = dataclasses.replace(fig8, x=x)
    assert bumped.stabilised(0.02, 1.0) and not bumped.stabilised(0.02, 2.0)
    assert bumped.settling_time(0.02, 1.0) == pytest.approx(8.65) and bumped.settling_time(0.02, 2.0) is None


def test_simulate_band_and_hold_flags_equal_the_api(fig8, tmp_path, capsys):
    assert main(["simulate", "--scenario", "fig8-9", "--band", "0.02", "--hold", "2", "--quiet",
                 "--out", str(tmp_path)]) == 0
    saved = json.loads((tmp_path / "summary.json").read_text())
    api = pdip_mj.simulate(Run.from_dict(saved["run"])).summary(0.02, 2.0)
    for key in ("stabilised", "settling_time_s", "settling_band", "settling_hold_s", "definitions"):
        assert saved[key] == api[key], key
    assert "(band 0.02, held 2 s)" in capsys.readouterr().out


def test_a_sweep_gives_both_verdicts_and_its_cli_equals_its_api(fig8, tmp_path, capsys):
    facts = dict(initial_state=tuple(paper.X_BARBAR), duration=10.0, noise_snr_db=35.0, options={"preset": "paper"})
    api = sweep.Sweep.build("ofmpc", samples=3, vary="", band=0.02, hold=2.0, **facts)
    api.run(tmp_path / "api", progress=False, plot=False)
    assert main(["sweep", "--controllers", "ofmpc", "--preset", "paper", "--samples", "3", "--vary", "",
                 "--initial-state", "0.04,-0.1,0.04,-0.15", "--duration", "10", "--noise-snr-db", "35",
                 "--band", "0.02", "--hold", "2", "--quiet", "--out", str(tmp_path / "cli")]) == 0
    assert (tmp_path / "cli" / "results.csv").read_bytes() == (tmp_path / "api" / "results.csv").read_bytes()
    rows = list(csv.DictReader((tmp_path / "cli" / "results.csv").open()))
    assert [r["seed"] for r in rows] == ["0", "1", "2"]  # samples of noise seeds only: vary is empty
    for row, r in zip(rows, api.runs()):
        assert r["run"].params == Params() and r["run"].options == {"preset": "paper"}
        tr = fig8 if r["run"] == FIG8.replace(stop_on_fall=True) else pdip_mj.simulate(r["run"])
        assert row["success"] == str(tr.stabilised(0.02, 2.0)).lower()
        assert row["success_1cm_1s"] == str(tr.stabilised()).lower()
    assert rows[0]["success"] == "true" and rows[0]["success_1cm_1s"] == "false"  # seed 0: fig8 above
    summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    entry = summary["controllers"]["ofmpc"]
    assert entry["stabilised"] == sum(r["success"] == "true" for r in rows)
    assert entry["stabilised_1cm_1s"] == sum(r["success_1cm_1s"] == "true" for r in rows) < entry["stabilised"]
    spec = json.loads((tmp_path / "cli" / "sweep.json").read_text())
    assert spec["band"] == [0.02] * 4 and spec["hold"] == 2.0
    assert spec["presets"]["ofmpc"]["observer"] == preset_options("ofmpc", "paper")["observer"]
    out = capsys.readouterr().out
    assert f"ofmpc: {entry['stabilised']}/3 stabilised within 0.02 m / 0.02 rad over the last 2 s" in out


TINY = dict(configs="ofmpc:paper,ofmpc+disturbance", seeds=2, samples=3, params=("M1", "Fc1"), steps=3,
            duration=4.0, hold=1.0, mass_range=(0.95, 1.05))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    report = robustness.Report(**TINY)
    return out, report, report.run(out, progress=False)


def test_the_report_counts_what_its_runs_did(tiny):
    out, report, result = tiny
    entry = result["configs"]["ofmpc:paper"]
    assert entry["label"] == "OfMPC + Kalman" and result["configs"]["ofmpc+disturbance"]["observer"] == "disturbance"
    m1 = entry["one_at_a_time"]["M1"]
    assert m1["scales"] == [0.5, 1.0, 1.5] and m1["values"] == pytest.approx([0.548, 1.096, 1.644])
    fc1 = entry["one_at_a_time"]["Fc1"]
    assert fc1["values"] == [0.0, 0.25, 0.5] and fc1["scales"] is None
    for name in ("M1", "Fc1"):  # every count, from the runs simulated again here
        e = entry["one_at_a_time"][name]
        for i, value in enumerate(e["values"]):
            runs = [FIG8.replace(duration=4.0, params=Params().replace(**{name: value}), seed=s, stop_on_fall=True)
                    for s in range(2)]
            trs = [pdip_mj.simulate(r) for r in runs]
            assert e["runs"][i] == 2
            assert e["stabilised"][i] == sum(tr.stabilised(0.02, 1.0) for tr in trs), (name, i)
            assert e["stabilised_1cm_1s"][i] == sum(tr.stabilised() for tr in trs), (name, i)
            assert e["fell"][i] == sum(tr.fell_at is not None or tr.diverged for tr in trs), (name, i)
    five, dry = entry["totals"]["five"], entry["totals"]["dry_friction"]
    assert five["params"] == ["M1"] and five["cases"] == 3 and five["runs"] == 6
    assert five["fell_inner"] == m1["fell"][1] and dry["fell_inner"] is None and dry["runs"] == 6
    joint = entry["joint"]
    rows = list(csv.DictReader((out / "ofmpc-paper" / "joint" / "results.csv").open()))
    assert joint["runs"] == len(rows) == 3 and joint["stabilised"] == sum(r["success"] == "true" for r in rows)
    mass = entry["mass_scale"]
    assert set(mass["scales"]) == {"0.95", "1", "1.05"}
    up = mass["up"]
    held = [mass["scales"][s]["stabilised"] == 2 for s in ("1", "1.05")]
    assert up["holds_to"] == (None if not held[0] else 1.05 if held[1] else 1.0)
    assert up["range_end"] == all(held)
    text = (out / "report.md").read_text()
    for needle in ("## Summary", "## One parameter at a time", "### `ofmpc:paper`: OfMPC + Kalman", "| M1 | 1.096 |",
                   "| Fc1 | 0 |", "## Joint Monte-Carlo", "## Uniform mass scale",
                   "0.02 m / 0.02 rad over the last 1 s", "1 cm / 0.01 rad over the last 1 s"):
        assert needle in text, needle
    assert json.loads((out / "report.json").read_text()) == result


def test_a_killed_report_resumes_with_only_the_missing_runs(tiny, tmp_path, monkeypatch):
    import shutil

    out, report, result = tiny
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    log = copy / "ofmpc-paper" / "oat" / "M1" / "runs.jsonl"
    lines = log.read_text().splitlines()
    log.write_text("\n".join(lines[:4]) + "\n" + lines[4][:30])  # killed mid-line: 2 runs lost
    shutil.rmtree(copy / "ofmpc+disturbance" / "joint")
    calls = []
    real = sweep.run_one
    monkeypatch.setattr(executors, "run_one", lambda row: calls.append(row["key"]) or real(row))
    again = robustness.Report(**TINY).run(copy, progress=False)
    assert len(calls) == 2 + 3 and again == result
    assert (copy / "ofmpc-paper" / "oat" / "M1" / "results.csv").read_bytes() == \
        (out / "ofmpc-paper" / "oat" / "M1" / "results.csv").read_bytes()


def test_another_report_into_the_same_folder_is_refused(tiny):
    out, _, _ = tiny
    with pytest.raises(InputError, match="different sweep"):
        robustness.Report(**{**TINY, "seeds": 3}).run(out, progress=False)


def test_the_cli_writes_the_report_and_prints_its_summary(tiny, capsys):
    out, _, result = tiny
    assert main(["robustness", "--out", str(out), "--configs", TINY["configs"], "--seeds", "2", "--samples", "3",
                 "--params", "M1,Fc1", "--steps", "3", "--duration", "4", "--hold", "1", "--mass-range", "0.95:1.05",
                 "--quiet"]) == 0  # everything reused
    printed = capsys.readouterr().out
    assert "| `ofmpc:paper` | OfMPC + Kalman |" in printed and "wrote" in printed
    assert json.loads((out / "report.json").read_text()) == result


@pytest.mark.parametrize("text, controller, preset, observer", [
    ("ofmpc:paper", "ofmpc", "paper", None), ("ofmpc+disturbance", "ofmpc", None, "disturbance"),
    ("nmpc:robust+kalman", "nmpc", "robust", "kalman"), ("lqr", "lqr", None, None),
    ("tests.zero_controller:Zero", "tests.zero_controller:Zero", None, None),
])
def test_configurations_parse(text, controller, preset, observer):
    config = robustness.Config.parse(text)
    assert (config.controller, config.preset, config.observer) == (controller, preset, observer)
    assert config.text == text and ":" not in config.folder


@pytest.mark.parametrize("argv, message", [
    (["--configs", "lqr:fast"], "controller 'lqr' has no preset 'fast'; its presets: paper, robust"),
    (["--configs", "swingup:robust"], "controller 'swingup' has no presets"),
    (["--configs", "pid"], "unknown controller 'pid'"),
    (["--configs", "ofmpc+foo"], "unknown observer 'foo'"),
    (["--configs", "ofmpc+"], "after '+' give one observer"),
    (["--configs", "ofmpc:paper,ofmpc:paper"], "named twice"),
    (["--params", "g"], "'g' is not a parameter a report varies"),
    (["--hold", "20"], "longer than the runs' duration"),
    (["--mass-range", "1.2:3"], "0 < low <= 1 <= high"),
    (["--band", "0,1"], "1 or 4 numbers"),
])
def test_bad_reports_are_one_line_and_write_nothing(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main(["robustness", *argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and message in err and "Traceback" not in err
    assert not out.exists()
