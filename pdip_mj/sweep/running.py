"""Running sweeps: `run_sweeps` computes what is missing of several sweeps, each into its own folder, through
one `pdip_mj.sweep.executors.Executor`, appending each finished run to its folder's runs.jsonl, then writes
each folder's results (`pdip_mj.sweep.storage`)."""

from __future__ import annotations

import json
import os
import pathlib
import warnings
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING

from pdip_mj import version
from pdip_mj.errors import InputError
from pdip_mj.output_folders import SWEEP, writable_dir
from pdip_mj.progress import progress_bar
from pdip_mj.sweep.executors import Executor, executor, jobs_of
from pdip_mj.sweep.grid import MAX_RUNS, SweepGrid
from pdip_mj.sweep.storage import LOG, RunLog, check_folder, read_log, write_results

if TYPE_CHECKING:  # for the annotations only: tqdm is loaded with a bar
    from tqdm import tqdm

__all__ = ["run_sweeps"]


def run_sweeps(studies: Sequence[tuple[SweepGrid, str | os.PathLike[str]]], jobs: int = 1,
               scheduler: str | None = None, progress: bool = True, plot: bool = True, bar: tqdm | None = None,
               workers: Executor | None = None) -> list[dict]:
    """Run what is missing of several sweeps, each into its own folder, through one pool of workers; then
    write each folder's results (as `Sweep.run`).  Returns their summaries, in order.

    Every folder is checked before anything is written.  bar: a progress bar to use instead of one of its own
    (these sweeps' runs are added to its total, those already done counted at once; it is left open).
    workers: an `Executor` to compute the runs on instead of the one ``jobs`` and ``scheduler`` name (it is
    closed at the end).
    """
    jobs = jobs_of(jobs)
    outs = [pathlib.Path(out) for _, out in studies]
    if len({o.resolve() for o in outs}) != len(outs):
        raise InputError("two sweeps given the same folder")
    total = sum(sweep.size for sweep, _ in studies)
    if total > MAX_RUNS:
        raise InputError(f"these sweeps are {total:,} runs together; at most {MAX_RUNS:,} run at once")
    specs = [sweep.spec() for sweep, _ in studies]
    for out, spec in zip(outs, specs):
        check_folder(out, spec)
    runner = executor(jobs, scheduler) if workers is None else workers  # refused before anything is written
    logs, finished = [], []
    stale_in: dict[str, set[str]] = {}  # folder → the other versions whose runs it holds
    for out, spec in zip(outs, specs):
        out = writable_dir(out)
        (out / SWEEP).write_text(json.dumps(spec, indent=2) + "\n")
        log_path = out / LOG
        logs.append(log_path)
        done, stale = read_log(log_path)
        finished.append(set(done))
        if stale:
            stale_in[str(out)] = stale
    if stale_in:  # one line for all the folders (a robustness report has ~100)
        first = next(iter(stale_in))
        where = repr(first) if len(stale_in) == 1 else f"{len(stale_in)} folders (e.g. {first!r})"
        versions = ", ".join(sorted(set().union(*stale_in.values())))
        warnings.warn(f"{where}: runs made by pdip-mj {versions} are computed again by pdip-mj {version.__version__} "
                      f"(its controllers may act differently)", stacklevel=2)
    already = sum(sum(p.key in keys for p in sweep.points()) for (sweep, _), keys in zip(studies, finished))

    def todo() -> Iterator[tuple[int, dict]]:
        """The rows still to run, made one at a time (each `Run` checked as it is made)."""
        for i, ((sweep, _), keys) in enumerate(zip(studies, finished)):
            for point in sweep.points():
                if point.key not in keys:
                    try:
                        yield i, sweep._row(point)
                    except InputError as error:
                        raise InputError(f"sweep {str(outs[i])!r}, the run of "
                                         f"{dict(zip(sweep.columns(), point.inputs))}: {error}") from None

    own = bar is None
    if bar is None:
        bar = progress_bar(total, progress, "sweep", "run")
    else:  # the caller's bar: these runs join its total
        bar.total = (bar.total or 0) + total
        bar.refresh()
    bar.update(already)
    run_logs = [RunLog(path) for path in logs]
    try:
        for i, row in runner.results(todo()):
            bar.update(1)
            run_logs[i].append(row)
    finally:
        for log in run_logs:
            log.close()
        runner.close()
        if own:
            bar.close()
    return [write_results(sweep, out, read_log(log)[0], plot) for (sweep, _), out, log in zip(studies, outs, logs)]
