"""``pdip-mj score`` and ``pdip-mj leaderboard``: the card the API makes, several controllers, a plug-in outside the
package, bad input as one line with no folder left, and Ctrl-C keeping the finished runs."""

import fcntl
import json
import os
import pathlib
import pty
import signal
import struct
import subprocess
import sys
import termios
import time

import pytest

from pdip_mj.cli import main
from pdip_mj.scorecard import QUICK, read_card, score

ROOT = pathlib.Path(__file__).resolve().parents[2]
QUICKLY = ["--quick", "--quiet"]


def test_the_command_makes_the_api_card(tmp_path, capsys):
    out = tmp_path / "card"
    assert main(["score", "lqr", "--preset", "robust", "--task", "balance", "--out", str(out), *QUICKLY]) == 0
    printed = capsys.readouterr().out
    card = read_card(out)
    assert card == score("lqr", "balance", preset="robust", protocol=QUICK)
    assert f"lqr:robust on balance: overall {card.overall:.3f}" in printed and "[not the standard protocol]" in printed
    assert sorted(p.name for p in out.iterdir()) == ["runs.csv", "runs.jsonl", "score.png", "scorecard.json",
                                                     "scores.csv", "scores.json"]


def test_several_controllers_each_in_its_folder(tmp_path, capsys):
    """One folder per controller, an option for one of them; the same command resumes; another set, or one of
    them alone into the same folder, is refused."""
    out = tmp_path / "cards"
    argv = ["score", "lqr,ofmpc", "--preset", "robust", "--option", "ofmpc.N=12", "--task", "balance", "--out",
            str(out), *QUICKLY]
    assert main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == ["lqr-robust", "ofmpc-robust_N=12", "scorecards.json"]
    ofmpc = read_card(out / "ofmpc-robust_N=12")
    assert ofmpc.options == {"N": 12} and ofmpc.settings["N"] == 12 and read_card(out / "lqr-robust").options == {}
    assert ofmpc.command == "pdip-mj score ofmpc --task balance --preset robust --option N=12"
    log = (out / "lqr-robust" / "runs.jsonl").read_bytes()
    assert main(argv) == 0 and (out / "lqr-robust" / "runs.jsonl").read_bytes() == log
    capsys.readouterr()
    for other in (["score", "lqr", "--task", "balance"], ["score", "lqr,nmpc", "--task", "balance"]):
        with pytest.raises(SystemExit) as exit_info:
            main([*other, "--out", str(out), *QUICKLY])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and err.startswith("pdip-mj: error:") and err.count("\n") == 1, err


def test_a_plugin_outside_the_package_joins_with_one_command(userlaws, tmp_path):
    """The console script, from another folder, with two worker processes: the module is found on PYTHONPATH
    (no entry point); its card is the robust LQR's it wraps."""
    out = tmp_path / "mine"
    result = subprocess.run([str(pathlib.Path(sys.executable).parent / "pdip-mj"), "score", "userlaws:MyController",
                             "--task", "balance", "--out", str(out), "--jobs", "2", *QUICKLY],
                            capture_output=True, text=True, cwd=tmp_path, timeout=300,
                            env={**os.environ, "PYTHONPATH": str(userlaws)})
    assert result.returncode == 0, result.stderr
    assert "userlaws:MyController on balance" in result.stdout
    assert read_card(out).scores() == score("lqr", "balance", preset="robust", protocol=QUICK).scores()


def test_failed_runs_are_one_warning_line_and_the_card_is_written(userlaws, tmp_path, capsys):
    out = tmp_path / "raises"
    assert main(["score", "userlaws:RaisesAtTen", "--task", "balance", "--out", str(out), *QUICKLY]) == 0
    err = capsys.readouterr().err
    assert err == ("pdip-mj: warning: userlaws:RaisesAtTen: 28 of 28 runs raised or returned NaN, counted as "
                   "failures (first: RuntimeError: the 10th call (at __call__))\n")
    assert read_card(out).errors == 28


@pytest.mark.parametrize("argv, message", [
    (["score", "pid", "--task", "balance"], "unknown controller 'pid'"),
    (["score", "nomodule:Law", "--task", "balance"], "cannot import it"),
    (["score", "lqr", "--task", "walk"], "invalid choice: 'walk'"),
    (["score", "lqr"], "the following arguments are required: --task"),
    (["score", "lqr", "--task", "balance", "--preset", "fast"], "has no preset 'fast'"),
    (["score", "swingup", "--task", "swingup", "--preset", "robust"], "has no presets"),
    (["score", "lqr", "--task", "balance", "--option", "gain=2"], r"takes no option(s) ['gain']"),
    (["score", "lqr", "--task", "balance", "--option", "N=-1"], "takes no option(s) ['N']"),
    (["score", "ofmpc", "--task", "balance", "--option", "N=-1"], "N must be an integer >= 1"),
    (["score", "lqr", "--task", "balance", "--preset", "robust", "--option", "preset=paper"], "give it once"),
    (["score", "lqr", "--task", "balance", "--jobs", "0"], "jobs must be"),
    (["score", "lqr", "--task", "balance", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:9"], "give one"),
    (["score", "lqr", "--task", "balance", "--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler"),
    (["score", "lqr,lqr", "--task", "balance"], "named twice"),
    (["leaderboard", "--jobs", "0"], "jobs must be"),
])
def test_bad_input_is_one_line_and_leaves_no_folder(argv, message, tmp_path, capsys):
    out = tmp_path / "card"
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(out), *QUICKLY])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count("\n") == 1 and err.startswith("pdip-mj: error:"), err
    assert message in err and not out.exists() and list(tmp_path.iterdir()) == [], err


def test_a_folder_of_another_card_or_kind_is_refused_untouched(tmp_path, capsys):
    card = tmp_path / "card"
    assert main(["score", "lqr", "--task", "balance", "--out", str(card), *QUICKLY]) == 0
    before = {p.name: p.read_bytes() for p in card.iterdir()}
    run = tmp_path / "run"
    assert main(["simulate", "--duration", "0.5", "--quiet", "--out", str(run)]) == 0
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("a user's")
    capsys.readouterr()
    for argv, message in ((["lqr", "--preset", "robust", "--out", str(card)], "holds a scorecard of 'lqr'"),
                          (["ofmpc", "--out", str(card)], "holds a scorecard of 'lqr' on 'balance'"),
                          (["lqr", "--task", "swingup", "--out", str(card)], "holds a scorecard"),
                          (["lqr", "--out", str(run)], "holds a run's outputs, not a scorecard"),
                          (["lqr", "--out", str(mine)], "holds files pdip-mj did not write")):
        task = [] if "--task" in argv else ["--task", "balance"]
        with pytest.raises(SystemExit) as exit_info:
            main(["score", *argv, *task, *QUICKLY])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and message in err and err.count("\n") == 1, err
    assert {p.name: p.read_bytes() for p in card.iterdir()} == before
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    with pytest.raises(SystemExit):
        main(["sweep", "--controllers", "lqr", "--axis", "theta1=0:0.1:2", "--duration", "0.5", "--quiet", "--out",
              str(card)])
    assert "holds a scorecard, not a sweep" in capsys.readouterr().err


def test_a_folder_of_another_version_is_computed_again_with_one_warning(tmp_path, capsys):
    out = tmp_path / "card"
    argv = ["score", "lqr", "--task", "balance", "--out", str(out), *QUICKLY]
    assert main(argv) == 0
    before = (out / "scores.json").read_bytes()
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    (out / "runs.jsonl").write_text("".join(json.dumps({**r, "protocol": 0}) + "\n" for r in rows))
    capsys.readouterr()
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pdip-mj: warning:") and "computed again" in err, err
    assert (out / "scores.json").read_bytes() == before
    assert len((out / "runs.jsonl").read_text().splitlines()) == 2 * len(rows)


def test_ctrl_c_keeps_the_finished_runs_and_says_so(tmp_path):
    out = tmp_path / "card"
    process = subprocess.Popen([sys.executable, "-m", "pdip_mj", "score", "ofmpc", "--task", "balance", "--jobs", "2",
                                "--quiet", "--out", str(out)], stderr=subprocess.PIPE, text=True, cwd=ROOT,
                               start_new_session=True)
    deadline = time.monotonic() + 120
    while not (out / "runs.jsonl").exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert (process.returncode, err) == (130, f"pdip-mj: stopped by SIGINT; the runs finished are kept in {out}: "
                                              "the same command resumes\n")
    assert (out / "runs.jsonl").read_text().count("\n") >= 1 and not (out / "scores.json").exists()


def test_a_card_shows_a_progress_bar_on_a_terminal(tmp_path):
    """On a terminal (here a pseudo-terminal as stderr) the card draws a bar of its distinct runs; --quiet, none."""
    out, printed = {}, {}
    for name, extra in (("shown", []), ("quiet", ["--quiet"])):
        leader, follower = pty.openpty()
        fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a new one is 0 wide
        result = subprocess.run([sys.executable, "-m", "pdip_mj", "score", "lqr", "--task", "balance", "--quick",
                                 "--out", str(tmp_path / name), *extra], stderr=follower, stdout=subprocess.DEVNULL,
                                cwd=ROOT, timeout=300)
        os.close(follower)
        chunks = []
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # the terminal's other end closed: all read
                break
            if not chunk:
                break
            chunks.append(chunk)
        os.close(leader)
        out[name], printed[name] = result.returncode, b"".join(chunks).decode(errors="replace")
    assert out == {"shown": 0, "quiet": 0}
    assert "score:" in printed["shown"] and "/28 [" in printed["shown"] and "run/s" in printed["shown"], printed
    assert printed["quiet"] == ""
