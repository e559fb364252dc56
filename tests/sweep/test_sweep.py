"""Sweeps: deterministic whatever the workers, resumable, clear errors, and the facts they record."""

import csv
import json

import numpy as np
import pytest

import pdip_mj
from pdip_mj import InputError, Params, controllers, sweep
from pdip_mj.cli import main
from pdip_mj.controllers.presets import preset_options
from pdip_mj.sweep import executors

GRID = dict(controllers="ofmpc,lqr", axes=["theta1=-0.2:0.2:3", "x1,-x2=-0.03:0.03:3"], duration=6.0)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "one"
    summary = sweep.Sweep.build(**GRID).run(out, jobs=1, progress=False)
    return out, summary


def test_results_are_the_same_bytes_with_two_workers(reference, tmp_path):
    out, _ = reference
    sweep.Sweep.build(**GRID).run(tmp_path, jobs=2, progress=False)
    assert (tmp_path / "results.csv").read_bytes() == (out / "results.csv").read_bytes()


def test_results_are_the_same_bytes_on_a_dask_cluster(reference, tmp_path):
    from dask.distributed import LocalCluster

    out, _ = reference
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        sweep.Sweep.build(**GRID).run(tmp_path, scheduler=cluster.scheduler_address, progress=False)
    assert (tmp_path / "results.csv").read_bytes() == (out / "results.csv").read_bytes()


def test_a_killed_sweep_resumes_and_computes_only_what_is_missing(reference, tmp_path, monkeypatch):
    out, _ = reference
    lines = (out / "runs.jsonl").read_text().splitlines()
    (tmp_path / "sweep.json").write_text((out / "sweep.json").read_text())
    (tmp_path / "runs.jsonl").write_text("\n".join(lines[:7]) + "\n" + lines[7][:40])  # killed mid-line
    calls = []
    real = sweep.run_one
    monkeypatch.setattr(executors, "run_one", lambda row: calls.append(row["key"]) or real(row))
    sweep.Sweep.build(**GRID).run(tmp_path, jobs=1, progress=False)
    assert len(calls) == len(lines) - 7 == 11  # the 7 whole lines are kept, the cut one is redone
    assert (tmp_path / "results.csv").read_bytes() == (out / "results.csv").read_bytes()


def test_results_csv_columns_rows_and_linked_axes(reference):
    out, summary = reference
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert list(rows[0])[:6] == ["theta1", "x1", "x2", "controller", "seed", "success"]
    assert len(rows) == 18 and [r["controller"] for r in rows] == ["ofmpc"] * 9 + ["lqr"] * 9
    for r in rows:  # the linked axis x1,-x2 sets x1 = v and x2 = −v
        assert float(r["x2"]) == -float(r["x1"])
    centre = next(r for r in rows if r["controller"] == "lqr" and float(r["theta1"]) == 0 and float(r["x1"]) == 0)
    assert centre["success"] == "true" and centre["settling_time_s"] == "0.0"  # at rest upright: nothing to do
    fallen = [r for r in rows if r["fell"] == "true"]
    assert fallen and all(r["success"] == "false" and 0 < float(r["fell_at_s"]) < 6.0 for r in fallen)
    assert {"wall_s", "solve_median_us"} <= set(next(csv.DictReader((out / "timings.csv").open())))
    entry = summary["controllers"]["lqr"]
    stabilised = sum(r["success"] == "true" for r in rows if r["controller"] == "lqr")
    assert entry["stabilised"] == stabilised and entry["fraction_stabilised"] == stabilised / 9
    assert entry["area_stabilised"] == pytest.approx(stabilised * 0.2 * 0.03)
    assert (out / "roa.png").stat().st_size > 0


def test_an_early_stop_ends_a_fallen_run():
    tr = pdip_mj.simulate(controllers.make("lqr"), [0.0, 1.0, 0.0, -1.0, 0, 0, 0, 0], duration=8,
                          stop_on_fall=True)
    assert tr.stopped_at_s == pytest.approx(tr.t[-1]) and tr.t[-1] < 2.0 and not tr.stabilised()
    assert np.abs(tr.x[-1, [1, 3]]).max() >= np.pi / 2
    assert np.abs(tr.x[-2, [1, 3]]).max() < np.pi / 2  # stopped at the first step past π/2


def test_monte_carlo_draws_are_documented_and_reproducible():
    s = sweep.Sweep.build("lqr", samples=5, spread=0.2, seed=3)
    runs = s.runs()
    nominal = Params()
    assert s.columns() == [*sweep.DEFAULT_VARY, "sample", "controller", "seed"]
    for i, row in enumerate(runs):
        run = row["run"]
        assert run.seed == 3 + i and row["inputs"][-3:] == [i, "lqr", 3 + i]
        for name, value in zip(sweep.DEFAULT_VARY, row["inputs"]):
            assert getattr(run.params, name) == value and abs(value / getattr(nominal, name) - 1) <= 0.2
        unvaried = {f: getattr(nominal, f) for f in ("l1", "h", "d", "lo", "g")}
        assert {f: getattr(run.params, f) for f in unvaried} == unvaried
    again = sweep.Sweep.build("lqr,ofmpc", samples=5, spread=0.2, seed=3).runs()
    assert [r["run"].params for r in again[:5]] == [r["run"].params for r in runs]


@pytest.mark.parametrize("argv, message", [
    (["--axis", "theta1=0:0:5"], "is empty"),
    (["--axis", "theta1=-0.3:0.3"], "START:STOP:COUNT"),
    (["--axis", "theta1"], "must be NAME=START:STOP:COUNT"),
    (["--axis", "phi=-0.3:0.3:3"], "unknown name 'phi'"),
    (["--param", "mass=1:2:3"], "unknown name 'mass'"),
    (["--axis", "theta1=-0.1:0.1:3", "--controllers", "pid"], "unknown controller 'pid'"),
    (["--axis", "theta1=-0.1:0.1:3", "--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler"),
    ([], "needs an --axis, a --param or --samples"),
    (["--axis", "theta1=-0.1:0.1:3", "--noise-snr", "1e308"], "noise_snr_db must be <= 300"),
    (["--param", "M1=-1:1:3"], "Params.M1 must be > 0"),
    (["--axis", "x1=-1.5:1.5:3"], "outside the rails"),
])
def test_bad_sweeps_are_one_clear_line_and_write_nothing(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    controllers = [] if "--controllers" in argv else ["--controllers", "lqr"]
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", *controllers, *argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and message in err and "Traceback" not in err
    assert not out.exists()


def test_a_folder_holding_another_sweep_is_refused(reference):
    out, _ = reference
    before = (out / "results.csv").read_bytes()
    with pytest.raises(InputError, match="different sweep"):
        sweep.Sweep.build("lqr", ["theta1=-0.1:0.1:3"], duration=3.0).run(out, progress=False)
    assert (out / "results.csv").read_bytes() == before
    assert json.loads((out / "sweep.json").read_text())["controllers"] == ["ofmpc", "lqr"]


def test_runs_made_by_another_version_are_computed_again(tmp_path, capsys, monkeypatch):
    """Runs made by another pdip-mj may differ from this one's (a controller changed): resuming them would mix
    the two silently.  They count as missing: computed again with a one-line warning naming the versions,
    never in the results; the same version resumes, and a row that records no version (before 0.3) is
    another version's, sweep.json or not."""
    argv = ["sweep", "--controllers", "lqr", "--axis", "theta1=-0.1:0.1:3", "--duration", "1", "--out",
            str(tmp_path), "--quiet"]
    log = tmp_path / "runs.jsonl"

    def versions():
        return [json.loads(line).get("pdip_mj") for line in log.read_text().splitlines()]

    assert main(argv) == 0 and versions() == [pdip_mj.__version__] * 3
    results = (tmp_path / "results.csv").read_bytes()
    assert main(argv) == 0 and versions() == [pdip_mj.__version__] * 3  # resumed: nothing computed again
    capsys.readouterr()
    monkeypatch.setattr(pdip_mj.version, "__version__", "99.0.0")
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"pdip-mj: warning: {str(tmp_path)!r}: runs made by pdip-mj {pdip_mj.__version__} are computed " \
           "again by pdip-mj 99.0.0" in err, err
    assert versions() == [pdip_mj.__version__] * 3 + ["99.0.0"] * 3  # the old rows kept, not used
    assert json.loads((tmp_path / "sweep.json").read_text())["pdip_mj"] == "99.0.0"
    assert (tmp_path / "results.csv").read_bytes() == results  # (the same code: the same runs)
    rows = [{k: v for k, v in json.loads(line).items() if k != "pdip_mj"} for line in log.read_text().splitlines()]
    log.write_text("".join(json.dumps(r) + "\n" for r in rows[:3]))  # rows of a version that recorded none
    (tmp_path / "sweep.json").unlink()
    assert main(argv) == 0
    assert "runs made by pdip-mj < 0.3 are computed again" in capsys.readouterr().err
    assert versions() == [None] * 3 + ["99.0.0"] * 3


def test_several_folders_of_another_version_warn_once(tmp_path, monkeypatch):
    """One sweep call over many folders (as the robustness report makes) gives one warning, not one per folder."""
    studies = [(sweep.Sweep.build("lqr", [f"theta1=-0.1:0.1:{n}"], duration=1.0), tmp_path / str(n)) for n in (2, 3)]
    sweep.run_sweeps(studies, progress=False, plot=False)
    monkeypatch.setattr(pdip_mj.version, "__version__", "99.0.0")
    with pytest.warns(UserWarning) as caught:
        sweep.run_sweeps(studies, progress=False, plot=False)
    assert len(caught) == 1, [str(w.message) for w in caught]
    assert str(caught[0].message).startswith(f"2 folders (e.g. {str(tmp_path / '2')!r}): runs made by pdip-mj "
                                             f"{pdip_mj.__version__} are computed again by pdip-mj 99.0.0")


def test_the_cli_runs_a_sweep(tmp_path, capsys):
    assert main(["sweep", "--controllers", "lqr", "--axis", "theta1=-0.1:0.1:3", "--duration", "8",
                 "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "lqr: 3/3 stabilised (100.0%)" in out and (tmp_path / "results.csv").exists()


def test_a_killed_sweep_leaves_no_worker_behind(tmp_path):
    """SIGKILL of `pdip-mj sweep --jobs 2`: its worker processes exit within their idle time, not minutes."""
    import signal
    import subprocess
    import sys
    import time

    import psutil

    process = subprocess.Popen([sys.executable, "-m", "pdip_mj", "sweep", "--controllers", "nmpc", "--axis",
                                "theta1=-0.2:0.2:41", "--duration", "8", "--jobs", "2", "--quiet", "--out",
                                str(tmp_path)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parent = psutil.Process(process.pid)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(parent.children(recursive=True)) < 2:
        time.sleep(0.2)
    time.sleep(1.0)
    children = parent.children(recursive=True)
    assert len(children) >= 2
    process.send_signal(signal.SIGKILL)
    process.wait()
    gone, alive = psutil.wait_procs(children, timeout=10)
    names = [p.name() for p in alive]
    for orphan in alive:  # leave nothing running whatever the outcome
        orphan.kill()
    assert not alive, names


def test_samples_without_vary_are_noise_seeds_only():
    s = sweep.Sweep.build("lqr", samples=3, vary="", seed=5)
    assert s.vary == () and s.columns() == ["sample", "controller", "seed"]
    assert [(r["run"].seed, r["run"].params) for r in s.runs()] == [(5 + i, Params()) for i in range(3)]


def test_band_and_hold_are_checked_and_recorded():
    s = sweep.Sweep.build("lqr", samples=1, band=0.02, hold=2.0)
    assert s.band == (0.02,) * 4 and s.spec()["band"] == [0.02] * 4 and s.spec()["hold"] == 2.0
    assert "within 0.02 m / 0.02 rad over the last 2 s" in s.spec()["success"]
    assert sweep.Sweep.build("lqr", samples=1, band=(0.01, 0.02, 0.01, 0.02)).spec()["band"] == [0.01, 0.02] * 2
    with pytest.raises(InputError, match="band must be 1 or 4 positive"):
        sweep.Sweep.build("lqr", samples=1, band=0.0)
    with pytest.raises(InputError, match="longer than the runs' duration"):
        sweep.Sweep.build("lqr", samples=1, hold=9.0, duration=8.0)


def test_a_preset_told_a_delay_records_its_delayed_design(tmp_path, monkeypatch):
    """A sweep whose controllers may be told a delay records the preset's delayed design too, so that a change
    of DELAYED_DESIGN_SCALES is not resumed; without a delay the spec is as before (older folders resume)."""
    plain = sweep.Sweep.build("lqr", samples=1, duration=1.0, options={"preset": "robust"})
    assert "delayed_presets" not in plain.spec()
    delayed = {"lqr": json.loads(json.dumps(preset_options("lqr", "robust", delayed=True),
                                            default=sweep.grid._jsonable))}
    assert delayed["lqr"] != plain.spec()["presets"]["lqr"]  # the delayed design differs (x1.35, cart weight 5)
    for kwargs in ({"options": {"preset": "robust", "delay": 0.05}},
                   {"options": {"preset": "robust"}, "params": ["input_delay,delay=0:0.1:3"]}):
        s = sweep.Sweep.build("lqr", samples=1, duration=1.0, **kwargs)
        assert s.spec()["delayed_presets"] == delayed, kwargs
    s = sweep.Sweep.build("lqr", samples=1, duration=1.0, options={"preset": "robust", "delay": 0.05})
    s.run(tmp_path, progress=False, plot=False)
    monkeypatch.setitem(controllers.presets.DELAYED_DESIGN_SCALES, ("lqr", "robust"), {"M1": 1.1})
    with pytest.raises(InputError, match="different sweep"):
        sweep.Sweep.build("lqr", samples=1, duration=1.0, options={"preset": "robust", "delay": 0.05}).run(tmp_path)


def test_a_preset_reaches_every_controller_and_a_changed_one_is_not_resumed(tmp_path, monkeypatch):
    s = sweep.Sweep.build("ofmpc,lqr", samples=1, duration=1.0, options={"preset": "robust"})
    assert {r["run"].controller: r["run"].options["preset"] for r in s.runs()} == {"ofmpc": "robust", "lqr": "robust"}
    resolved = {n: preset_options(n, "robust") for n in ("ofmpc", "lqr")}  # the design model's scales included
    assert s.spec()["presets"] == json.loads(json.dumps(resolved, default=sweep.grid._jsonable))
    s.run(tmp_path, progress=False, plot=False)
    assert not (tmp_path / "roa.png").exists()
    monkeypatch.setitem(controllers.PRESETS["lqr"], "robust", {"observer": "kalman"})
    with pytest.raises(InputError, match="different sweep"):
        sweep.Sweep.build("ofmpc,lqr", samples=1, duration=1.0, options={"preset": "robust"}).run(tmp_path)
    with pytest.raises(InputError, match="controller 'swingup' has no presets"):
        sweep.Sweep.build("ofmpc,swingup", samples=1, options={"preset": "robust"})
    with pytest.raises(InputError, match="has no preset 'fast'"):
        sweep.Sweep.build("ofmpc", samples=1, options={"preset": "fast"})
