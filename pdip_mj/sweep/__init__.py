r"""Sweeps: where each controller works, over a grid of starts or plant parameters, or a Monte-Carlo study.

``Sweep(controllers, axes, ...).run(out_dir, jobs=2)`` or ``pdip-mj sweep``.  Each run is
`pdip_mj.simulate` from one start with one plant, stopped early once it is lost.

**Axes.** ``NAME=START:STOP:COUNT`` sweeps a state (`STATES`: ``x1``, ``theta1``, … ``theta2_dot``) over
``numpy.linspace(START, STOP, COUNT)``.  A linked axis sets several states at once, with signs:
``x1,-x2=-0.1:0.1:21`` is x1 = v, x2 = −v.  States no axis sets are those of ``initial_state``
(default: the task's nominal start, `pdip_mj.tasks.Balance.nominal_start`: at rest, upright and centred;
hanging for the swing-up).  A parameter axis does the same for `Params` fields (``M1=0.8:1.6:9``).

**Monte-Carlo** (``samples=N``): sample i draws each of ``vary`` (default the masses and k_s) as
nominal × (1 + U(−spread, spread)), independently, and the noise seed ``seed + i``, from
``numpy.random.default_rng([seed, i])``; so sample i is the same whatever else the sweep holds.  With
``vary`` empty (``vary=()``, ``--vary ""``) the samples are noise seeds only: every sample runs the same
plant with the noise seed ``seed + i``.

**Success** (`pdip_mj.Trajectory.stabilised`, `pdip_mj.trajectory.success_doc`): the run lasts its whole
duration, the pendulums never fall, no cart passes the rail end, and every output stays within the sweep's
``band`` (m and rad: one number for all four outputs, or 4) over its last ``hold`` s; by default 1 cm /
0.01 rad over the last 1 s (`SUCCESS_DOC`: `pdip_mj.trajectory.SETTLING_BAND`, `STEADY_WINDOW`).  Under
measurement noise that band is noise-limited (ERRATA 14): ``band=0.02, hold=2.0`` is the band of Figs 8–9.
Every row also records the default verdict (``success_1cm_1s``) from the same run, so one sweep gives both.

**Presets.** A base run whose options name a ``preset`` (``options={"preset": "robust"}``, ``--preset``)
gives every controller of the sweep that preset (`pdip_mj.controllers.PRESETS`; one a controller lacks is an
`InputError` before anything runs); sweep.json records the presets' options, so a folder made with other
contents of a preset is not silently resumed.

**Results in the sweep's folder:**

* ``sweep.json``: what the sweep is, and the pdip-mj version that last ran it; rerunning into a folder
  holding another sweep is refused;
* ``runs.jsonl``: one line per finished run, with the pdip-mj version that computed it, appended and flushed
  as runs finish, so a killed sweep loses nothing finished and a rerun computes only what is missing.  Runs
  of another version (whose controllers may act differently) count as missing: they are computed again,
  with a warning, and never mixed into the results;
* ``results.csv``: one row per run, sorted by its inputs, the same bytes whatever the worker count,
  backend or completion order; ``timings.csv``: wall and solve times, which vary from run to run;
* ``summary.json``: per controller, the fraction stabilised (the sweep's band and hold, and 1 cm / 1 s) and,
  on a grid, the area stabilised;
* ``roa.png``: every run in one cell (`pdip_mj.sweep.roa_map.plot_roa`), one block of panels per controller.

**Size.** A sweep is at most `MAX_RUNS` runs (controllers × the axes' counts × samples), refused at once above
that, naming its size; its rows are made one at a time as they are run (`Sweep.rows`), never the whole grid at
once, and at most a few runs per worker are queued ahead.  Local workers are at most `MAX_JOBS` processes.

**Parallel.** ``jobs=N`` runs N local worker processes (spawned, each dying with the sweep's process);
``scheduler="tcp://…"`` sends the runs to a Dask cluster instead (``pip install pdip-mj[cluster]``).  Each
worker builds each controller once and resets it per run (bit-for-bit a fresh one), reuses its physics, and
uses one BLAS thread.  `run_sweeps` runs several sweeps, each into its own folder, through one pool of
workers (the robustness report's studies, `pdip_mj.robustness`).
"""

from __future__ import annotations

import os

from pdip_mj.sweep import storage
from pdip_mj.sweep.executors import MAX_JOBS, DaskCluster, Executor, InProcess, LocalProcesses, run_one
from pdip_mj.sweep.grid import (
    BASE_RUN,
    CONTROLLER_AXES,
    DEFAULT_VARY,
    MAX_RUNS,
    PARAMETERS,
    RIG_AXES,
    Axis,
    Point,
    SweepGrid,
    check_preset,
)
from pdip_mj.sweep.outcomes import OUTCOMES
from pdip_mj.sweep.running import run_sweeps
from pdip_mj.trajectory import SUCCESS_DOC

__all__ = ["BASE_RUN", "CONTROLLER_AXES", "DEFAULT_VARY", "MAX_JOBS", "MAX_RUNS", "OUTCOMES", "PARAMETERS", "RIG_AXES",
           "SUCCESS_DOC", "Axis", "DaskCluster", "Executor", "InProcess", "LocalProcesses", "Point", "Sweep",
           "SweepGrid", "check_preset", "run_one", "run_sweeps"]


class Sweep(SweepGrid):
    """A sweep (`SweepGrid`: its fields, rows and checks) that runs itself into a folder and reads its results."""

    def run(self, out_dir: str | os.PathLike[str], jobs: int = 1, scheduler: str | None = None,
            progress: bool = True, plot: bool = True) -> dict:
        """Run what is missing in ``out_dir``, then write results.csv, timings.csv, summary.json and (``plot``)
        roa.png.

        Returns the summary.  Rows reach runs.jsonl as runs finish (see the module docstring).
        """
        return run_sweeps([(self, out_dir)], jobs, scheduler, progress, plot)[0]

    def results(self, out_dir: str | os.PathLike[str]) -> list[dict]:
        """The finished rows of runs.jsonl in ``out_dir`` (what `run_one` returns), in the order of `rows`; an
        `InputError` if the folder holds another sweep or misses some."""
        return storage.results(self, out_dir)
