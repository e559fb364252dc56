"""The committed leaderboard (docs/leaderboard.md, docs/leaderboard_<task>.png, pdip_mj/scorecard/leaderboard.json) is
what `make leaderboard`'s command makes: the board's cards are of this protocol and package version, of the
leaderboard's entries with the settings their commands build today; its table and plots are drawn from it; and a
row's command, rerun briefly (the quick protocol), gives the committed card's verdicts at the values both share."""

import json
import pathlib
import re
import shlex

import pytest
from PIL import Image

import pdip_mj
from pdip_mj import render
from pdip_mj.cli import main
from pdip_mj.frozen import plain
from pdip_mj.scorecard import PROTOCOL_VERSION, QUICK, STANDARD, Scorecard, read_card
from pdip_mj.scorecard import leaderboard as lb
from pdip_mj.scorecard.board import committed
from pdip_mj.scorecard.plot import metadata

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _recipe() -> tuple[list[str], dict[str, str]]:
    """The Makefile's leaderboard recipe: its pdip-mj command's words and its copies (made → committed)."""
    text = (ROOT / "Makefile").read_text().replace("\\\n", " ")
    body = re.search(r"^leaderboard:.*\n((?:\t.*\n)+)", text, re.M)
    assert body, "the Makefile has no leaderboard recipe"
    lines = [shlex.split(line.strip()) for line in body.group(1).splitlines()]
    command = next(words[1:] for words in lines if words[0].endswith("pdip-mj"))
    return command, {words[1]: words[2] for words in lines if words[0] == "cp"}


COMMAND, COPIES = _recipe()
BOARD = committed()
ROWS = [(task, row) for task, rows in (BOARD or {"tasks": {}})["tasks"].items() for row in rows]


def test_make_leaderboard_commits_every_file_of_the_board():
    out = COMMAND[COMMAND.index("--out") + 1]
    assert COMMAND[0] == "leaderboard" and "--quick" not in COMMAND
    assert COPIES == {f"{out}/leaderboard.md": "docs/leaderboard.md",
                      **{f"{out}/leaderboard_{t}.png": f"docs/leaderboard_{t}.png" for t in lb.ENTRIES},
                      f"{out}/leaderboard.json": "pdip_mj/scorecard/leaderboard.json"}
    assert all((ROOT / committed_path).is_file() for committed_path in COPIES.values())


def test_the_committed_board_is_this_protocol_and_these_entries():
    """Standard cards of this protocol and pdip-mj version, one per entry, each row's command the entry's, each
    card's settings what that command builds today (a preset changed since would show here)."""
    assert BOARD is not None
    assert (BOARD["standard"], BOARD["protocol"], BOARD["pdip_mj"]) == (True, PROTOCOL_VERSION, pdip_mj.__version__)
    assert BOARD["command"] == f"pdip-mj {COMMAND[0]}"
    assert {task: sorted(r["entry"] for r in rows) for task, rows in BOARD["tasks"].items()} == {
        task: sorted(e.text for e in entries) for task, entries in lb.ENTRIES.items()}
    for task, row in ROWS:
        entry = next(e for e in lb.ENTRIES[task] if e.text == row["entry"])
        card = Scorecard.from_dict(row["card"])
        assert card.standard and card.task == task and row["command"] == card.command == entry.command(task)
        assert card.runs == {"balance": 975, "swingup": 974}[task]
        built = entry.run(task).make_controller().settings
        assert card.settings == json.loads(json.dumps(plain(built), default=str)), row["entry"]
    for rows in BOARD["tasks"].values():
        cards = [Scorecard.from_dict(r["card"]) for r in rows]
        assert [r["rank"] for r in rows] == list(range(1, len(rows) + 1))
        assert [c.overall for c in cards] == sorted((c.overall for c in cards), reverse=True)


def test_the_table_and_plots_are_drawn_from_the_board():
    assert (ROOT / "docs" / "leaderboard.md").read_text() == lb.markdown(BOARD)
    for task, rows in BOARD["tasks"].items():
        meta = json.loads(Image.open(ROOT / "docs" / f"leaderboard_{task}.png").text[render.POSTER_KEY])
        assert meta == json.loads(json.dumps(metadata([Scorecard.from_dict(r["card"]) for r in rows])))


def test_the_delay_aware_preset_scores_higher_on_the_delay_criterion():
    """robust told delay = 0.05 s against robust, on the delay criterion (0 … 0.1 s): measured OfMPC 0.619 against
    0.190, NMPC 0.643 against 0.238, LQR 0.619 against 0.333."""
    gains = {twin: (told, plain_) for twin, told, plain_ in lb.delay_gains(BOARD["tasks"]["balance"])}
    assert set(gains) == {"ofmpc:robust", "nmpc:robust", "lqr:robust"}
    assert all(told > plain_ for told, plain_ in gains.values()), gains


def _rerun(task: str, row: dict, tmp_path: pathlib.Path) -> None:
    """The row's command on the quick protocol: its card's settings, and every verdict it shares with the
    committed card (each rig criterion at 0, the middle and the end of its range; the model's M1 and k_s at ×0.5,
    ×1, ×1.5; the success from the paper's starts and the first random one if all or none succeeded), agree; its
    score.png draws the board's other cards of the task beside it."""
    words = shlex.split(row["command"])
    assert words[:2] == ["pdip-mj", "score"]
    out = tmp_path / "card"
    assert main([*words[1:], "--out", str(out), "--quick", "--quiet"]) == 0
    quick, card = read_card(out), Scorecard.from_dict(row["card"])
    assert quick.settings == card.settings and quick.command == card.command
    shared = [0, STANDARD.steps // 2, STANDARD.steps - 1]
    assert QUICK.steps == 3
    for c in quick.criteria:
        if c.kind != "robustness":
            continue
        full = card.criterion(c.name)
        assert c.values == tuple(full.values[i] for i in shared)
        if c.name != "model":  # the model's pooled curve is over other parameters: compared per parameter below
            assert c.curve == tuple(full.curve[i] for i in shared), c.name
        for part in c.parts:
            full_part = next(p for p in full.parts if p.parameter == part.parameter)
            assert part.curve == tuple(full_part.curve[i] for i in shared), part.parameter
    if card.criterion("success").score in (0.0, 1.0):
        assert quick.criterion("success").score == card.criterion("success").score
    others = [Scorecard.from_dict(r["card"]) for r in BOARD["tasks"][task] if r["entry"] != row["entry"]]
    drawn = json.loads(Image.open(out / "score.png").text[render.POSTER_KEY])  # its bars beside the board's
    assert drawn == json.loads(json.dumps(metadata([quick, *others])))


def test_a_row_reruns_briefly(tmp_path):
    """The delay-aware robust OfMPC's row (the floor's): 28 runs."""
    task, row = next((t, r) for t, r in ROWS if r["entry"] == f"ofmpc:robust delay={lb.DELAY_TOLD}")
    _rerun(task, row, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("task, row", ROWS, ids=[f"{t}-{r['entry']}" for t, r in ROWS])
def test_every_row_reruns_briefly(task, row, tmp_path):
    _rerun(task, row, tmp_path)


def test_the_readme_shows_the_top_of_the_board():
    """README's rows (task, rank, entry, overall, performance, robustness) are the committed board's."""
    lines = [line for line in (ROOT / "README.md").read_text().splitlines()
             if re.match(r"\| (balance|swingup) \| \d+ \|", line)]
    assert {line.split("|")[1].strip() for line in lines} == set(BOARD["tasks"])
    for line in lines:
        task, rank, entry, *scores = (cell.strip() for cell in line.split("|")[1:-1])
        row = BOARD["tasks"][task][int(rank) - 1]
        card = Scorecard.from_dict(row["card"])
        assert entry == f"`{row['entry']}`" and scores == [lb.cell(card.overall), lb.cell(card.performance),
                                                           lb.cell(card.robustness)], line
    assert "docs/leaderboard.md" in (ROOT / "README.md").read_text()
