"""The leaderboard's machinery: entries scored into one folder, ranked, its table, plot and data agreeing."""

import json

import pytest
from PIL import Image

from pdip_mj import InputError, render
from pdip_mj.scorecard import QUICK, Entry, read_card
from pdip_mj.scorecard import leaderboard as lb
from pdip_mj.scorecard.board import read_board

ENTRIES = {"balance": [Entry("lqr", "paper"), Entry("lqr", "robust")], "swingup": [Entry("swingup")]}


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    out = tmp_path_factory.mktemp("board")
    return out, lb.build(out, protocol=QUICK, entries=ENTRIES)


def test_the_board_ranks_its_cards_and_its_files_agree(board):
    out, data = board
    assert sorted(p.name for p in out.iterdir()) == ["balance", "leaderboard.json", "leaderboard.md",
                                                     "leaderboard_balance.png", "leaderboard_swingup.png",
                                                     "scorecards.json", "swingup"]
    assert read_board((out / "leaderboard.json").read_text()) == data and not data["standard"]
    rows = data["tasks"]["balance"]
    assert [r["entry"] for r in rows] == ["lqr:robust", "lqr:paper"] and [r["rank"] for r in rows] == [1, 2]
    for row in rows:  # each row is the card in its folder, made by its command
        card = read_card(out / row["folder"])
        assert card.to_dict() == row["card"] and card.command == row["command"]
    assert rows[0]["command"] == "pdip-mj score lqr --task balance --preset robust"
    md = (out / "leaderboard.md").read_text()
    assert md == lb.markdown(data) and "**not the standard protocol" in md
    robust = read_card(out / "balance" / "lqr-robust")
    assert f"| 1 | `lqr:robust` | {robust.overall:.3f} | {robust.performance:.3f} | {robust.robustness:.3f} |" in md
    assert "`pdip-mj score lqr --task balance --preset robust`" in md
    assert "- success: `lqr:robust` (1.000)" in md  # the paper's LQR fails random starts: measured 0.667
    meta = json.loads(Image.open(out / "leaderboard_balance.png").text[render.POSTER_KEY])
    assert [c["preset"] for c in meta["cards"]] == ["robust", "paper"]
    assert meta["cards"][0]["scores"] == robust.scores()


def test_the_board_resumes_and_refuses_other_entries(board, tmp_path):
    out, data = board
    log = (out / "balance" / "lqr-robust" / "runs.jsonl").read_bytes()
    assert lb.build(out, protocol=QUICK, entries=ENTRIES) == data
    assert (out / "balance" / "lqr-robust" / "runs.jsonl").read_bytes() == log
    with pytest.raises(InputError, match="holds scorecards of other controllers"):
        lb.build(out, protocol=QUICK, entries={"balance": [Entry("lqr", "robust")]})
    with pytest.raises(InputError, match="name an entry twice"):
        lb.build(tmp_path / "x", protocol=QUICK, entries={"balance": [Entry("lqr"), Entry("lqr")]})
    with pytest.raises(InputError, match="task is one of"):
        lb.build(tmp_path / "x", protocol=QUICK, entries={"walk": [Entry("lqr")]})
    assert not (tmp_path / "x").exists()


def test_the_leaderboards_entries():
    """Each balancing controller with paper, robust and robust told the delay; the swing-up with each balancer,
    with its EKF, and told the delay."""
    texts = {task: [e.text for e in entries] for task, entries in lb.ENTRIES.items()}
    assert texts["balance"] == [f"{c}:{p}" for c in ("ofmpc", "nmpc", "lqr")
                                for p in ("paper", "robust", f"robust delay={lb.DELAY_TOLD}")]
    assert texts["swingup"] == ["swingup", "swingup+ekf", "swingup balancer=ofmpc", "swingup balancer=lqr",
                                f"swingup delay={lb.DELAY_TOLD}"]
