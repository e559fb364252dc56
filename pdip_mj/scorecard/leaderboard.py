"""The leaderboard: every built-in controller's card, each with its presets, on both tasks, ranked; see
`pdip_mj.scorecard`.  ``make leaderboard`` (``pdip-mj leaderboard --out DIR``) computes it and copies its table
(docs/leaderboard.md), plots (docs/leaderboard_<task>.png) and data (pdip_mj/scorecard/leaderboard.json, which
every card's score.png reads) into the repository."""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping, Sequence
from typing import Any

from pdip_mj import version
from pdip_mj.errors import InputError
from pdip_mj.output_folders import check_kind
from pdip_mj.scorecard.board import BOARD_FORMAT, DATA
from pdip_mj.scorecard.card import Scorecard
from pdip_mj.scorecard.plot import plot_scores
from pdip_mj.scorecard.protocol import PERFORMANCE, PROTOCOL_VERSION, ROBUSTNESS, STANDARD, Protocol, check_task
from pdip_mj.scorecard.scoring import Entry, score_many

__all__ = ["DELAY_TOLD", "ENTRIES", "build", "cell", "delay_gains", "leaders", "markdown", "ranked"]

#: The input delay the delay-aware robust presets are told, s (the controllers' ``delay`` option): the middle of
#: the delay criterion's range, 0 … 0.1 s.
DELAY_TOLD = 0.05
#: The leaderboard's entries per task.  Balance: each balancing controller with its presets, ``paper`` and
#: ``robust``, and the delay-aware robust preset (``robust`` told ``DELAY_TOLD``).  Swing-up: the swing-up
#: controller (the only one that swings up: the balancers fall from hanging) with each built-in balancer, from the
#: full state and from the noisy positions (its extended Kalman filter), and told ``DELAY_TOLD`` (its balancer built
#: with it).
ENTRIES: Mapping[str, tuple[Entry, ...]] = {
    "balance": tuple(Entry(name, preset, options) for name in ("ofmpc", "nmpc", "lqr")
                     for preset, options in (("paper", {}), ("robust", {}), ("robust", {"delay": DELAY_TOLD}))),
    "swingup": (Entry("swingup"), Entry("swingup", observer="ekf"), Entry("swingup", options={"balancer": "ofmpc"}),
                Entry("swingup", options={"balancer": "lqr"}), Entry("swingup", options={"delay": DELAY_TOLD})),
}
#: The columns of a task's table: the overall scores, then each criterion's.
COLUMNS = ("overall", "performance", "robustness", *PERFORMANCE, *ROBUSTNESS)


def ranked(cards: Sequence[tuple[Entry, Scorecard]]) -> list[tuple[Entry, Scorecard]]:
    """Highest overall score first; a tie by the performance score, then by the entry's text (so the order is
    the same on every machine)."""
    return sorted(cards, key=lambda pair: (-pair[1].overall, -pair[1].performance, pair[0].text))


def leaders(rows: Sequence[Mapping[str, Any]]) -> dict[str, tuple[list[str], float]]:
    """Per column: the entries with the highest score (all of them when tied) and that score."""
    out = {}
    for column in COLUMNS:
        scores = [(row["entry"], Scorecard.from_dict(row["card"]).scores()[column]) for row in rows]
        if not scores:
            continue
        best = max(s for _, s in scores)
        out[column] = ([name for name, s in scores if s == best], best)
    return out


def delay_gains(rows: Sequence[Mapping[str, Any]]) -> list[tuple[str, float, float]]:
    """Per entry of ``rows`` told ``DELAY_TOLD`` whose twin (the same entry without ``delay``) is in ``rows`` too:
    (the twin's text, the delay criterion's score of the entry told, the twin's)."""
    cards = {row["entry"]: Scorecard.from_dict(row["card"]) for row in rows}
    out = []
    for entry in [e for task in ENTRIES.values() for e in task]:
        if entry.options.get("delay") == DELAY_TOLD and entry.text in cards:
            twin = dataclasses.replace(entry, options={k: v for k, v in entry.options.items() if k != "delay"})
            if twin.text in cards:
                out.append((twin.text, cards[entry.text].criterion("delay").score,
                            cards[twin.text].criterion("delay").score))
    return out


def build(out_dir: str | os.PathLike[str], jobs: int = 1, scheduler: str | None = None, progress: bool = False,
          protocol: Protocol = STANDARD, entries: Mapping[str, Sequence[Entry]] | None = None) -> dict[str, Any]:
    """Score every entry (default `ENTRIES`; each card in ``out_dir/<task>/<entry>/``, resumed as a card is), then
    write ``out_dir``'s leaderboard.json, leaderboard.md and leaderboard_<task>.png; return leaderboard.json's data.
    A protocol other than `STANDARD` (a quick look) is written, marked as such, but is no leaderboard to commit."""
    out = check_kind(out_dir, "scorecards.json")
    chosen = dict(ENTRIES if entries is None else entries)
    for task, listed in chosen.items():
        check_task(task)
        if not listed or not all(isinstance(e, Entry) for e in listed):
            raise InputError(f"entries of {task!r}: a list of pdip_mj.scorecard.Entry")
        texts = [e.text for e in listed]
        if len(set(texts)) != len(texts):
            raise InputError(f"entries of {task!r} name an entry twice: {', '.join(texts)}")
    plan = [(entry, task, out / task / entry.folder) for task, listed in chosen.items() for entry in listed]
    marker = {"kind": "leaderboard", "entries": {task: [e.text for e in listed] for task, listed in chosen.items()}}
    cards = score_many(plan, jobs, scheduler, progress, protocol, parent=(out, marker))
    board: dict[str, Any] = {"format": BOARD_FORMAT, "protocol": PROTOCOL_VERSION, "standard": protocol.standard,
                             "pdip_mj": version.__version__, "command": "pdip-mj leaderboard", "tasks": {}}
    for task in chosen:
        mine = ranked([(entry, card) for (entry, t, _), card in zip(plan, cards) if t == task])
        board["tasks"][task] = [{"rank": i + 1, "entry": entry.text, "command": entry.command(task),
                                 "folder": f"{task}/{entry.folder}", "card": card.to_dict()}
                                for i, (entry, card) in enumerate(mine)]
        plot_scores([], [card for _, card in mine], f"Leaderboard, {task} (scorecard protocol {PROTOCOL_VERSION}"
                    + ("" if protocol.standard else ", NOT the standard protocol") + ")",
                    out / f"leaderboard_{task}.png")
    (out / DATA).write_text(json.dumps(board, indent=2) + "\n")
    (out / "leaderboard.md").write_text(markdown(board))
    return board


def cell(value: float) -> str:
    """A score as the tables print it."""
    return f"{value:.3f}"


def markdown(board: Mapping[str, Any]) -> str:
    """docs/leaderboard.md of a leaderboard.json's data: a ranked table per task, who leads each criterion, and
    what knowing the delay gains."""
    lines = ["# Leaderboard", "",
             f"Scorecard protocol {board['protocol']}, pdip-mj {board['pdip_mj']}"
             + ("" if board["standard"] else " (**not the standard protocol: a quick look, not a leaderboard**)")
             + ".  Made by `make leaderboard` (`pdip-mj leaderboard --out out/leaderboard`); every row is one "
             "scorecard, made again by the command beside it (`--out DIR` added).  The protocol, its criteria, "
             "normalisations and weights: [the scorecard](scorecard.md).  Your controller joins by the same command, "
             "`pdip-mj score mymodule:MyController --task balance --out DIR`, whose score.png draws it beside "
             "these.", "",
             "Scores are in [0, 1], higher is better: *overall* is the mean of *performance* (the weighted "
             "performance criteria, 0 without success) and *robustness* (the mean of the five robustness "
             "criteria, each the fraction of its runs that succeeded).", ""]
    for task, rows in board["tasks"].items():
        lines += [f"## {task}", "", f"![the scores of every entry on {task}](leaderboard_{task}.png)", ""]
        head = ["rank", "entry", *(c.replace("_", " ") for c in COLUMNS), "command"]
        lines += ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
        for row in rows:
            scores = Scorecard.from_dict(row["card"]).scores()
            lines.append("| " + " | ".join([str(row["rank"]), f"`{row['entry']}`",
                                            *(cell(scores[c]) for c in COLUMNS), f"`{row['command']}`"]) + " |")
        lines += ["", "Who leads each criterion:", ""]
        for column, (names, best) in leaders(rows).items():
            led = ", ".join(f"`{n}`" for n in names) if best > 0 else "none (every entry scores 0)"
            lines.append(f"- {column.replace('_', ' ')}: {led} ({cell(best)})")
        gains = delay_gains(rows)
        if gains:
            lines += ["", f"Knowing the delay: the delay criterion (input delays 0 … 0.1 s) of each entry told delay = "
                      f"{DELAY_TOLD:g} s against the same entry without it:", ""]
            for twin, told, plain in gains:
                lines.append(f"- `{twin}` told delay={DELAY_TOLD:g}: {cell(told)} against {cell(plain)} "
                             f"({told - plain:+.3f})")
        lines.append("")
    return "\n".join(lines)

