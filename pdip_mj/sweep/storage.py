"""A sweep's folder: sweep.json (what the sweep is), runs.jsonl (one line per finished run, with the pdip-mj
version that computed it; `RunLog`, `read_log`), and the results written from it: results.csv, timings.csv,
summary.json and roa.png (`write_results`).  A folder holding another sweep is refused (`check_folder`)."""

from __future__ import annotations

import json
import os
import pathlib
from typing import TYPE_CHECKING, Any

from pdip_mj import version
from pdip_mj.errors import InputError
from pdip_mj.output_folders import KINDS, SWEEP, check_kind
from pdip_mj.sweep.outcomes import OUTCOME_NAMES, OUTCOMES, outcome, text
from pdip_mj.sweep.roa_map import plot_roa
from pdip_mj.trajectory import SUCCESS_DOC, success_doc

if TYPE_CHECKING:  # for the annotations only
    from pdip_mj.sweep.grid import SweepGrid

#: The file of a sweep's finished runs, one line each.
LOG = "runs.jsonl"

__all__ = ["LOG", "RunLog", "check_folder", "read_log", "results", "summarise", "write_results"]


def check_folder(out: pathlib.Path, spec: dict) -> None:
    """An `InputError` unless ``out`` can hold the sweep ``spec``: new, empty, or holding the same sweep (to
    resume it, or its runs.jsonl); never a folder of another kind or of files pdip-mj did not write
    (`pdip_mj.output_folders.check_kind`)."""
    other = any((out / marker).exists() for marker in KINDS if marker != SWEEP)  # a scorecard has a runs.jsonl too
    if other or not (out / LOG).is_file():  # a runs.jsonl alone is a sweep's (before 0.3 a sweep wrote no sweep.json)
        check_kind(out, SWEEP)
    saved = out / SWEEP
    if saved.exists():
        try:
            old = json.loads(saved.read_text())
        except (OSError, ValueError):
            raise InputError(f"{str(saved)!r} is not a sweep description; use another folder") from None
        if not isinstance(old, dict) or {**old, "pdip_mj": None} != {**spec, "pdip_mj": None}:
            raise InputError(f"{str(out)!r} holds the results of a different sweep; use another folder "
                             f"(or the same command as before, to resume it)")


def read_log(path: pathlib.Path) -> tuple[dict, set[str]]:
    """(key → row of runs.jsonl computed by this pdip-mj version, the last if a run was computed twice; the
    other versions whose rows it holds, "< 0.3" for rows that record none).  A line cut short by a kill is
    skipped (that run is simply redone)."""
    rows: dict = {}
    others: set[str] = set()
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if not _well_formed(row):
                continue
            made_by = row.get("pdip_mj") or "< 0.3"
            if made_by == version.__version__:
                rows[row["key"]] = row
            else:
                others.add(made_by)
    return rows, others


#: The fields of a runs.jsonl row and the JSON types each takes (None: null).
_ROW_TYPES: dict[str, tuple[type, ...]] = {
    "key": (str,), "inputs": (list,), "controller": (str,), "success": (bool,), "success_1cm_1s": (bool,),
    "fell": (bool,), "settling_time_s": (int, float, type(None)), "fell_at_s": (int, float, type(None)),
    "off_rails_at_s": (int, float, type(None)), "fallbacks": (int,), "max_abs_u_N": (int, float),
    "max_abs_x_m": (int, float), "wall_s": (int, float), "solve_median_us": (int, float)}


def _well_formed(row: Any) -> bool:
    """``row`` is a runs.jsonl row: every field of `_ROW_TYPES`, of its type (a bool is not a number)."""
    return isinstance(row, dict) and all(
        name in row and isinstance(row[name], types) and not (isinstance(row[name], bool) and bool not in types)
        for name, types in _ROW_TYPES.items())


class RunLog:
    """runs.jsonl, appended to as runs finish: each row one line, flushed at once, so a killed sweep loses only
    the runs in progress (a line cut short by the kill is skipped when read, and the next starts on its own)."""

    def __init__(self, path: pathlib.Path) -> None:
        self.path = path
        self._file: Any = None

    def append(self, row: dict) -> None:
        if self._file is None:
            self._file = self.path.open("a")
            if self.path.stat().st_size and not self.path.read_bytes().endswith(b"\n"):
                self._file.write("\n")  # a line cut short by a kill: the next row starts on its own line
        self._file.write(json.dumps(row) + "\n")
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def results(sweep: SweepGrid, out_dir: str | os.PathLike[str]) -> list[dict]:
    """The finished rows of runs.jsonl in ``out_dir`` (what `pdip_mj.sweep.executors.run_one` returns), in the
    order of the sweep's points; an `InputError` if the folder holds another sweep or misses some."""
    out = pathlib.Path(out_dir)
    check_folder(out, sweep.spec())
    done, _ = read_log(out / LOG)
    missing = sum(p.key not in done for p in sweep.points())
    if missing:
        raise InputError(f"{str(out)!r} misses {missing} of the sweep's runs; run it to complete them")
    return [done[p.key] for p in sweep.points()]


def write_results(sweep: SweepGrid, out: pathlib.Path, done: dict, plot: bool = True) -> dict:
    """results.csv, timings.csv, summary.json and (``plot``) roa.png of ``sweep`` from its finished rows ``done``
    (key → row of runs.jsonl); returns the summary."""
    ordered = [done[p.key] for p in sweep.points()]
    columns = sweep.columns()
    lines = [",".join(columns + list(OUTCOMES))]
    timings = [",".join(columns + ["wall_s", "solve_median_us"])]
    for row in ordered:
        inputs = [text(v) for v in row["inputs"]]
        lines.append(",".join(inputs + [text(row[k]) for k in OUTCOMES]))
        timings.append(",".join(inputs + [text(row["wall_s"]), text(row["solve_median_us"])]))
    (out / "results.csv").write_text("\n".join(lines) + "\n")
    (out / "timings.csv").write_text("\n".join(timings) + "\n")
    summary = summarise(sweep, ordered)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if plot:
        plot_roa(sweep, ordered, out / "roa.png")  # maps, strips, small multiples or one cell each
    return summary


def summarise(sweep: SweepGrid, ordered: list) -> dict:
    """summary.json of ``sweep``'s finished rows ``ordered`` (in the order of its points)."""
    per = {}
    x_max = {p.key: p.plant.get("x_max", sweep.base.params.x_max) for p in sweep.points()}
    for name in sweep.controllers:
        mine = [r for r in ordered if r["controller"] == name]
        held, held_default = sum(r["success"] for r in mine), sum(r["success_1cm_1s"] for r in mine)
        kinds = [outcome(r, x_max[r["key"]]) for r in mine]
        entry: dict[str, Any] = {"runs": len(mine), "stabilised": held, "fraction_stabilised": held / len(mine),
                 "stabilised_1cm_1s": held_default, "fraction_stabilised_1cm_1s": held_default / len(mine),
                 "fell": sum(r["fell"] for r in mine),
                 "off_rails": sum(r.get("off_rails_at_s") is not None for r in mine),
                 "outcomes": {OUTCOME_NAMES[k]: kinds.count(k) for k in OUTCOME_NAMES}}
        if len(sweep.axes) == 2 and not sweep.params and not sweep.samples:
            a, b = sweep.axes
            cell = ((a.stop - a.start) / max(1, a.count - 1)) * ((b.stop - b.start) / max(1, b.count - 1))
            entry["area_stabilised"] = abs(cell) * entry["stabilised"]
            entry["area_units"] = f"({a.label}) x ({b.label})"
        per[name] = entry
    return {"sweep": sweep.spec(), "controllers": per, "band": list(sweep.bounds), "hold_s": sweep.window,
            "success": success_doc(sweep.band, sweep.window), "success_1cm_1s": SUCCESS_DOC,
            "outcomes": "every run in exactly one, as roa.png colours it: stabilised (the sweep's band); else "
                        "fell (a pendulum fell, or the physics diverged); else off_rails (a cart past the rail "
                        "end); else held (not settled). fell and off_rails above count every run that fell, "
                        "and every run with a cart past the rail end: a run may be both"}
