"""Where a sweep's runs are computed, behind one small protocol, `Executor`: this process (`InProcess`), local
worker processes (`LocalProcesses`) or a Dask cluster (`DaskCluster`).  An executor takes (tag, row) pairs
one at a time, as it has room for them (`QUEUED_PER_WORKER` ahead of each worker, never the whole sweep), and
yields (tag, `run_one` of the row) as each finishes, in any order.  A batched or GPU executor plugs in here: it
takes rows in batches and yields the same rows (results.csv is sorted by the rows' inputs, so the order in which
they finish never shows).  Each executor takes the function it applies to a row (``work``, default `run_one`; a
scorecard's runs, `pdip_mj.scorecard`, use their own): a top-level function, so that worker processes and Dask can
import it.

Each worker builds each controller once (`controller_of`) and resets it per run (bit for bit a fresh one),
reuses its physics, and uses one BLAS thread.  Local workers are spawned (no state forked from the caller's) and
die with the sweep's process, even one killed outright."""

from __future__ import annotations

import concurrent.futures
import contextlib
import ctypes
import ctypes.util
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any, Protocol

from threadpoolctl import threadpool_limits

from pdip_mj import version
from pdip_mj.closed_loop import simulate
from pdip_mj.errors import InputError, integer
from pdip_mj.run_description import Run
from pdip_mj.trajectory import SETTLING_BAND, STEADY_WINDOW

if TYPE_CHECKING:  # for the annotations only: dask is optional (pdip-mj[cluster])
    from dask.distributed import Client

    from pdip_mj.controllers.base import Policy

__all__ = ["MAX_JOBS", "QUEUED_PER_WORKER", "DaskCluster", "Executor", "InProcess", "LocalProcesses", "Work",
           "controller_of", "executor", "jobs_of", "run_one"]

#: Runs queued ahead per worker: enough to keep each busy, never the whole sweep.
QUEUED_PER_WORKER = 4
#: The most local worker processes (each holds MuJoCo and the controllers, about 150 MB).
MAX_JOBS = 64
#: A tagged row of a sweep: (tag, row), the row as `pdip_mj.sweep.SweepGrid.rows` makes it.
Tagged = tuple[Any, dict]
#: What an executor applies to each row: a top-level function (picklable by name), `run_one` for a sweep.
Work = Callable[[dict], dict]


class Executor(Protocol):
    """Computes a sweep's runs (module docstring)."""

    def results(self, todo: Iterator[Tagged]) -> Iterator[Tagged]:
        """(tag, ``work(row)``) for each (tag, row) of ``todo`` as it finishes, taking rows only as it has room
        (``work``: the executor's function, `run_one` for a sweep)."""
        ...

    def close(self) -> None:
        """Free its workers (it is not used after)."""
        ...


class InProcess:
    """Each run in this process, one after another."""

    def __init__(self, work: Work | None = None) -> None:
        self.work = run_one if work is None else work

    def results(self, todo: Iterator[Tagged]) -> Iterator[Tagged]:
        for tag, row in todo:
            yield tag, self.work(row)

    def close(self) -> None:
        pass


class LocalProcesses:
    """``jobs`` spawned worker processes on this machine, each dying with the sweep's process."""

    def __init__(self, jobs: int, work: Work | None = None) -> None:
        self.jobs = jobs_of(jobs)
        self.work = run_one if work is None else work
        context = multiprocessing.get_context("spawn")  # a fresh interpreter: no state forked from the caller's
        self._pool = concurrent.futures.ProcessPoolExecutor(self.jobs, mp_context=context, initializer=_start_worker,
                                                            initargs=(os.getpid(),))

    def results(self, todo: Iterator[Tagged]) -> Iterator[Tagged]:
        pending: dict[concurrent.futures.Future, Any] = {}

        def fill() -> None:
            while len(pending) < QUEUED_PER_WORKER * self.jobs:
                item = next(todo, None)
                if item is None:
                    return
                with _sigint_blocked():  # a worker started here inherits it: Ctrl-C is the sweep's to handle
                    pending[self._pool.submit(self.work, item[1])] = item[0]

        fill()
        while pending:
            finished, _ = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
            for future in finished:
                tag = pending.pop(future)
                yield tag, future.result()
            fill()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskCluster:
    """The workers of the Dask scheduler at ``address`` (``pip install 'pdip-mj[cluster]'``), each of its threads
    `QUEUED_PER_WORKER` runs ahead.  An unreachable scheduler is an `InputError`, before anything is written."""

    def __init__(self, address: str, work: Work | None = None) -> None:
        self.client = _dask_client(address)
        self.work = run_one if work is None else work

    def results(self, todo: Iterator[Tagged]) -> Iterator[Tagged]:
        from dask.distributed import as_completed  # optional: pdip-mj[cluster]

        window = QUEUED_PER_WORKER * max(1, sum(self.client.nthreads().values()))
        where: dict[Any, Any] = {}

        def submit() -> Any:
            item = next(todo, None)
            if item is None:
                return None
            future = self.client.submit(self.work, item[1], pure=False)
            where[future.key] = item[0]
            return future

        started = [f for f in (submit() for _ in range(window)) if f is not None]
        if not started:
            return
        queue = as_completed(started)
        for future in queue:
            result = future.result()
            tag = where.pop(future.key)
            following = submit()
            if following is not None:
                queue.add(following)
            yield tag, result

    def close(self) -> None:
        self.client.close()


def jobs_of(jobs: object) -> int:
    """``jobs`` as a number of local worker processes, 1 to `MAX_JOBS`, else an `InputError`."""
    jobs = integer("jobs", jobs, low=1)
    if jobs > MAX_JOBS:
        raise InputError(f"jobs must be at most {MAX_JOBS} local worker processes, got {jobs}")
    return jobs


def executor(jobs: int = 1, scheduler: str | None = None, work: Work | None = None) -> Executor:
    """The executor of ``jobs`` local workers (1: this process), or of the Dask ``scheduler`` at that address,
    applying ``work`` to each row (default `run_one`)."""
    jobs = jobs_of(jobs)
    if scheduler:
        return DaskCluster(scheduler, work)
    return InProcess(work) if jobs == 1 else LocalProcesses(jobs, work)


def _dask_client(address: str) -> Client:
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed: pip install 'pdip-mj[cluster]'") from None
    try:
        return Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError) as error:
        raise InputError(f"cannot reach the Dask scheduler {address!r}: {error}") from None


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread within (a process started within starts with it blocked, so a terminal's
    Ctrl-C, sent to the whole process group, never interrupts a worker still importing); held signals act at
    the end."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _start_worker(parent: int) -> None:
    """In each local worker process: leave Ctrl-C to the sweep's process (a terminal sends it to the whole
    process group; the sweep stops its workers), and die with the sweep's process, even one killed outright
    (SIGKILL), as Linux's parent-death signal does; elsewhere, when the sweep ends normally."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the sweep died before the signal was armed
        os._exit(1)


#: Linux's prctl option that signals a process when its parent dies.
_PR_SET_PDEATHSIG = 1
_worker = threading.local()  # each worker thread's controllers (a Dask worker may run several threads)


def controller_of(run: Run) -> Policy:
    """The controller of ``run``, built once per thread (a worker's, or the caller's, which checked it when the
    sweep was made, and reuses it with ``jobs=1``); every run's first step resets it."""
    built = _worker.__dict__.setdefault("controllers", {})
    facts = run.to_dict()
    key = json.dumps([run.controller, facts["options"], run.observer, facts["observer_options"]])
    if key not in built:
        built[key] = run.make_controller()
    policy: Policy = built[key]
    return policy


def run_one(row: dict) -> dict:
    """One row of a sweep (`Sweep.runs`) simulated, as a line of runs.jsonl (a pure function of the row)."""
    run: Run = row["run"]
    with threadpool_limits(1):
        policy = controller_of(run)
        start = time.perf_counter()
        tr = simulate(run, policy=policy)
        wall = time.perf_counter() - start
    band, hold = row.get("band", SETTLING_BAND), row.get("hold", STEADY_WINDOW)
    summary = tr.summary(band, hold)
    fell = summary["fell"] or tr.diverged
    complete = abs(tr.t[-1] - run.duration) < 1e-9
    return {"key": row["key"], "pdip_mj": version.__version__, "inputs": row["inputs"], "controller": run.controller,
            "success": summary["stabilised"], "success_1cm_1s": tr.stabilised(),
            "settling_time_s": summary["settling_time_s"] if complete and not fell
            else None, "fell": fell, "fell_at_s": summary["fell_at_s"], "off_rails_at_s": summary["off_rails_at_s"],
            "fallbacks": summary["fallback_count"],
            "max_abs_u_N": summary["max_abs_u_N"], "max_abs_x_m": summary["max_abs_x_m"], "wall_s": wall,
            "solve_median_us": summary["solve_time_us"]["median"]}
