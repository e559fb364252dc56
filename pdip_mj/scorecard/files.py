"""A card's files: scores.json (the card), scores.csv (one row per criterion), runs.csv (every run's verdict) and
score.png (`pdip_mj.scorecard.plot`), each written aside and moved in, so an interrupted card leaves whole files."""

from __future__ import annotations

import json
import os
import pathlib
from collections.abc import Mapping, Sequence
from typing import Any

from pdip_mj import interrupts
from pdip_mj.errors import read_text
from pdip_mj.scorecard.card import Scorecard
from pdip_mj.scorecard.plot import plot_card
from pdip_mj.scorecard.protocol import Case
from pdip_mj.scorecard.runs import METRICS
from pdip_mj.sweep.outcomes import text

__all__ = ["CARD_FILES", "RUN_COLUMNS", "SCORE_COLUMNS", "read_card", "runs_csv", "scores_csv", "write_card"]

#: The files of a card's folder besides its marker and runs.jsonl.
CARD_FILES = ("scores.json", "scores.csv", "runs.csv", "score.png")
#: The columns of scores.csv.
SCORE_COLUMNS = ("task", "controller", "kind", "criterion", "score", "weight", "runs", "succeeded", "errors",
                 "normalisation", "unit", "mean", "protocol", "pdip_mj")
#: The columns of runs.csv (the metrics as runs.jsonl names them, with their units).
RUN_COLUMNS = ("criterion", "parameter", "step", "value", "start", "pushed", "seed", "success", "fell", "error",
               "time_s", "energy_J", "peak_force_N", "integrated_force_Ns", "force_cost_N2s", "smoothness_N",
               "velocity_cost", "key")


def _csv_text(value: Any) -> str:
    out = text(value)
    return f'"{out.replace(chr(34), chr(34) * 2)}"' if any(c in out for c in ',"\n') else out


def scores_csv(card: Scorecard) -> str:
    """scores.csv: one row per criterion (`SCORE_COLUMNS`)."""
    lines = [",".join(SCORE_COLUMNS)]
    for c in card.criteria:
        lines.append(",".join(_csv_text(v) for v in (
            card.task, card.controller, c.kind, c.name, c.score, c.weight, c.runs, c.succeeded, c.errors,
            c.normalisation, c.unit, c.mean, card.protocol["version"], card.pdip_mj)))
    return "\n".join(lines) + "\n"


def runs_csv(cases: Sequence[Case], rows: Sequence[Mapping[str, Any]]) -> str:
    """runs.csv: one row per run, its case and its verdict (`RUN_COLUMNS`)."""
    lines = [",".join(RUN_COLUMNS)]
    for case, row in zip(cases, rows):
        lines.append(",".join(_csv_text(v) for v in (
            case.criterion, case.parameter, case.step, case.value, case.start, case.pushed, case.run.seed,
            row["success"], row["fell"], row["error"], *(row[m] for m in METRICS), row["key"])))
    return "\n".join(lines) + "\n"


def write_card(out: pathlib.Path, card: Scorecard, cases: Sequence[Case], rows: Sequence[Mapping[str, Any]],
               plot: bool = True) -> None:
    """The card's files in ``out``, each written aside then moved in together (signals held back meanwhile)."""
    staged = {"scores.json": json.dumps(card.to_dict(), indent=2) + "\n", "scores.csv": scores_csv(card),
              "runs.csv": runs_csv(cases, rows)}
    temps = []
    try:
        for name, content in staged.items():
            temp = out / f".{name}.partial-{os.getpid()}"
            temp.write_text(content)
            temps.append((temp, out / name))
        if plot:
            temp = out / f".score.partial-{os.getpid()}.png"
            plot_card(card, temp)
            temps.append((temp, out / "score.png"))
        with interrupts.deferred():
            for temp, final in temps:
                os.replace(temp, final)
    finally:
        for temp, _ in temps:
            temp.unlink(missing_ok=True)


def read_card(path: str | os.PathLike[str]) -> Scorecard:
    """The `Scorecard` in scores.json at ``path`` (or in the folder ``path``): data only, nothing is run."""
    path = pathlib.Path(path)
    if path.is_dir():
        path = path / "scores.json"
    content = read_text(path)
    return Scorecard.from_json(content)
