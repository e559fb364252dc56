"""Output folders hold one kind of output and lose nothing: a run's outputs are moved in whole (an error or a
signal while writing leaves the folder as it was), a sweep or a report never writes into a run's folder or a
user's, a video never lands among another run's outputs, a summary never picks where its rerun writes, and an
interrupted command says what it kept, once."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

import pdip_mj
from pdip_mj import InputError, Run, paper, plots
from pdip_mj.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHORT = ["--duration", "0.5", "--quiet"]


def _files(folder: pathlib.Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture
def run_folder(tmp_path):
    """A folder holding a run's outputs with its plots, as the CLI writes it."""
    out = tmp_path / "run"
    assert main(["simulate", *SHORT, "--plot", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("argv", [
    ["sweep", "--controllers", "lqr", "--axis", "theta1=0:0.1:2", "--duration", "0.5", "--quiet"],
    ["robustness", "--seeds", "1", "--samples", "0", "--params", "M1", "--steps", "2", "--configs", "lqr:robust",
     "--duration", "0.5", "--hold", "0.5", "--mass-step", "0.5", "--quiet"],
])
def test_a_sweep_or_report_never_writes_into_a_run_or_a_users_folder(argv, run_folder, tmp_path, capsys):
    before = _files(run_folder)
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(run_folder)])
    assert exit_info.value.code == 2 and "holds a run's outputs" in capsys.readouterr().err
    assert _files(run_folder) == before  # the run's result is whole
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "results.csv").write_text("a user's own table")
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(mine)])
    assert exit_info.value.code == 2 and "holds files pdip-mj did not write" in capsys.readouterr().err
    assert _files(mine) == {"results.csv": b"a user's own table"}


def test_a_run_never_writes_into_a_sweep(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--controllers", "lqr", "--axis", "theta1=0:0.1:2", "--duration", "0.5", "--quiet",
                 "--out", str(out)]) == 0
    before = _files(out)
    with pytest.raises(SystemExit):
        main(["simulate", *SHORT, "--out", str(out), "--overwrite"])
    assert "holds a sweep, not a run's outputs" in capsys.readouterr().err and _files(out) == before


def test_an_error_while_writing_leaves_the_folder_as_it_was(run_folder, monkeypatch):
    """The second run's outputs are written aside: its control plot failing (a full disk, say) leaves the
    first run's outputs exactly as they were, and no hidden partial folder beside them."""
    before = _files(run_folder)

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "plot_controls", disk_full)
    with pytest.raises(OSError, match="No space left"):
        main(["simulate", "--controller", "lqr", *SHORT, "--plot", "--out", str(run_folder), "--overwrite"])
    assert _files(run_folder) == before
    assert sorted(p.name for p in run_folder.parent.iterdir()) == ["run"]


def test_a_users_file_beside_a_runs_outputs_is_kept(run_folder):
    (run_folder / "notes.txt").write_text("mine")
    assert main(["simulate", "--controller", "lqr", *SHORT, "--out", str(run_folder), "--overwrite"]) == 0
    assert sorted(p.name for p in run_folder.iterdir()) == ["notes.txt", "outputs.json", "summary.json",
                                                            "trajectory.csv"]
    assert json.loads((run_folder / "summary.json").read_text())["run"]["controller"] == "lqr"


def test_a_video_goes_into_its_own_runs_folder_or_none_of_ours(run_folder, tmp_path, capsys):
    before = _files(run_folder)
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", "--controller", "lqr", *SHORT, "--out", str(tmp_path / "other"),
              "--video", str(run_folder / "outputs.mp4"), "--poster", "0.2"])
    assert exit_info.value.code == 2 and "its folder holds a run's outputs" in capsys.readouterr().err
    assert _files(run_folder) == before and not (tmp_path / "other").exists()
    own = tmp_path / "own"
    assert main(["simulate", *SHORT, "--out", str(own), "--video", str(own / "run.mp4"), "--poster", "0.2"]) == 0
    assert json.loads((own / "outputs.json").read_text())["files"] == ["trajectory.csv", "summary.json", "run.mp4",
                                                                     "run.png"]


def test_save_checks_its_arguments_before_it_claims_a_folder(tmp_path, run_folder):
    tr = pdip_mj.simulate(Run("lqr", duration=0.5, initial_state=tuple(paper.X_BAR)))
    for kwargs, match in (({"stem": "../run/"}, "no folder, no '..'"), ({"stem": "/tmp/x_"}, "no folder"),
                          ({"band": -1}, "positive numbers"), ({"band": [0.01, 0.02]}, "1 or 4 positive"),
                          ({"hold": 1e9}, "hold must be <= 1 s"), ({"overwrite": "no"}, "True or False")):
        with pytest.raises(InputError, match=match):
            tr.save(tmp_path / "new", **kwargs)
        assert not (tmp_path / "new").exists(), kwargs
    before = _files(run_folder)
    with pytest.raises(InputError, match="no folder"):
        tr.save(tmp_path / "victim", stem="../run/")
    assert _files(run_folder) == before


def test_a_summarys_run_name_never_picks_another_folder(tmp_path, monkeypatch, capsys):
    tr = pdip_mj.simulate(Run("lqr", duration=0.5, initial_state=tuple(paper.X_BAR), name="../../escaped/x"))
    paths = tr.save(tmp_path / "given")
    monkeypatch.chdir(tmp_path)
    assert main(["rerun", str(paths["summary"])]) == 0
    made = [p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("summary.json")]
    assert sorted(made) == ["given/summary.json", next(m for m in made if m.startswith("out/rerun/"))]
    folder = made[1].split("/")
    assert len(folder) == 4 and folder[2].startswith("-..-escaped-x-"), made  # out/rerun/<one name>/summary.json
    assert not (tmp_path.parent / "escaped").exists()


def _wait_for(path_glob: str, where: pathlib.Path, process: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not list(where.glob(path_glob)) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert list(where.glob(path_glob)), f"{path_glob} never appeared"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_outputs_are_written_keeps_the_old_outputs(tmp_path, run_folder, sig):
    """Replacing a run's outputs (--overwrite) and stopped once the new ones are being written (the first file
    in the hidden partial folder): the folder holds the old run's outputs, whole, and the line says so."""
    before = _files(run_folder)
    process = subprocess.Popen([sys.executable, "-m", "pdip_mj", "simulate", "--controller", "lqr", "--duration",
                                "2", "--plot", "--quiet", "--overwrite", "--out", str(run_folder)],
                               stderr=subprocess.PIPE, text=True, cwd=ROOT, start_new_session=True)
    _wait_for(".run.partial-*/trajectory.csv", tmp_path, process)
    os.killpg(process.pid, sig)
    _, err = process.communicate(timeout=60)
    assert (process.returncode, err) == (128 + sig, f"pdip-mj: stopped by {signal.Signals(sig).name}; no partial "
                                                    "output was kept\n")
    assert _files(run_folder) == before and sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_ctrl_c_to_a_parallel_sweep_is_one_line_saying_what_it_kept(tmp_path):
    """A terminal's Ctrl-C reaches the sweep and its workers alike: one line, which says that the finished runs
    are kept and that the same command resumes."""
    out = tmp_path / "sweep"
    process = subprocess.Popen([sys.executable, "-m", "pdip_mj", "sweep", "--controllers", "lqr", "--axis",
                                "theta1=-0.1:0.1:400", "--duration", "2", "--jobs", "2", "--quiet", "--out", str(out)],
                               stderr=subprocess.PIPE, text=True, cwd=ROOT, start_new_session=True)
    deadline = time.monotonic() + 120
    while not (out / "runs.jsonl").exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert (process.returncode, err) == (130, f"pdip-mj: stopped by SIGINT; the runs finished are kept in {out}/"
                                              "runs.jsonl: the same command resumes\n")
    assert (out / "runs.jsonl").read_text().count("\n") >= 1
