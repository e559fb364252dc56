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
* ``roa.png``: every run in one cell (`pdip_mj.plots.plot_roa`), one block of panels per controller.

**Size.** A sweep is at most `MAX_RUNS` runs (controllers × the axes' counts × samples), refused at once above
that, naming its size; its rows are made one at a time as they are run (`Sweep.rows`), never the whole grid at
once, and at most a few runs per worker are queued ahead.

**Parallel.** ``jobs=N`` runs N local worker processes (spawned, each dying with the sweep's process);
``scheduler="tcp://…"`` sends the runs to a Dask cluster instead (``pip install pdip-mj[cluster]``).  Each
worker builds each controller once and resets it per run (bit-for-bit a fresh one), reuses its physics, and
uses one BLAS thread.  `run_sweeps` runs several sweeps, each into its own folder, through one pool of
workers (the robustness report's studies, `pdip_mj.robustness`).
"""

from __future__ import annotations

import concurrent.futures
import ctypes
import ctypes.util
import dataclasses
import functools
import itertools
import json
import math
import multiprocessing
import os
import pathlib
import signal
import sys
import threading
import time
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from threadpoolctl import threadpool_limits

from pdip_mj import controllers, plots
from pdip_mj.closed_loop import simulate
from pdip_mj.controllers.presets import PRESETS, preset_options
from pdip_mj.errors import InputError, integer, real
from pdip_mj.frozen import freeze, plain
from pdip_mj.output_folders import writable_dir
from pdip_mj.params import STATES, Params
from pdip_mj.progress import progress_bar
from pdip_mj.run_description import Run
from pdip_mj.tasks import task_class
from pdip_mj.trajectory import SETTLING_BAND, STEADY_WINDOW, SUCCESS_DOC, as_band, success_doc
from pdip_mj.version import __version__

if TYPE_CHECKING:  # for the annotations only: dask is optional (pdip-mj[cluster]), tqdm loaded with a bar
    from dask.distributed import Client
    from tqdm import tqdm

    from pdip_mj.controllers.base import Policy

__all__ = ["Axis", "BASE_RUN", "DEFAULT_VARY", "MAX_RUNS", "OUTCOMES", "PARAMETERS", "SUCCESS_DOC", "Sweep",
           "check_preset", "run_one", "run_sweeps"]

#: Fields of `Params` a parameter axis or a Monte-Carlo draw may set (J1, J2 follow m and l).
PARAMETERS = tuple(f.name for f in dataclasses.fields(Params) if f.name not in ("J1", "J2"))
#: What a Monte-Carlo study varies unless told otherwise.
DEFAULT_VARY = ("M1", "M2", "m1", "m2", "ks")
#: Outcome columns of results.csv, after the inputs: ``success`` is the sweep's verdict (its band and hold),
#: ``success_1cm_1s`` the default one (`SUCCESS_DOC`) of the same run; ``settling_time_s`` is for the sweep's band.
OUTCOMES = ("success", "success_1cm_1s", "settling_time_s", "fell", "fell_at_s", "off_rails_at_s", "fallbacks",
            "max_abs_u_N", "max_abs_x_m")
FORMAT_VERSION = 4
#: The most runs one sweep (or one `run_sweeps` call, a robustness report's round) may have: runs.jsonl's finished
#: rows are read into memory to write results.csv (~1 kB each), and at ~100 runs/s on 2 cores this is ~15 min.
MAX_RUNS = 100_000
#: Runs queued ahead per worker: enough to keep each busy, never the whole sweep.
QUEUED_PER_WORKER = 4


@dataclasses.dataclass(frozen=True)
class Axis:
    """Values v = linspace(start, stop, count) given to each of ``names`` times its sign."""

    names: tuple
    signs: tuple
    start: float
    stop: float
    count: int

    @classmethod
    def parse(cls, text: str, known: tuple, what: str) -> Axis:
        """``"x1,-x2=-0.1:0.1:21"`` → Axis; ``known`` are the names allowed (states or parameters)."""
        if not isinstance(text, str) or "=" not in text:
            raise InputError(f"{what} axis {text!r} must be NAME=START:STOP:COUNT, e.g. theta1=-0.3:0.3:13")
        left, right = text.split("=", 1)
        names, signs = [], []
        for part in left.split(","):
            part = part.strip()
            sign = -1.0 if part.startswith("-") else 1.0
            name = part.lstrip("+-")
            if name not in known:
                raise InputError(f"{what} axis {text!r}: unknown name {name!r}; known: {', '.join(known)}")
            if name in names:
                raise InputError(f"{what} axis {text!r} names {name!r} twice")
            names.append(name)
            signs.append(sign)
        try:
            first, last, number = right.split(":")
            start, stop, count = float(first), float(last), int(number)
        except ValueError:
            raise InputError(f"{what} axis {text!r}: after '=' give START:STOP:COUNT, e.g. -0.3:0.3:13") from None
        if not (math.isfinite(start) and math.isfinite(stop)) or count < 1 or (count > 1 and start == stop):
            raise InputError(f"{what} axis {text!r} is empty: it needs finite START != STOP and COUNT >= 1")
        if count > MAX_RUNS:
            raise InputError(f"{what} axis {text!r} has {count:,} values; a sweep is at most {MAX_RUNS:,} runs")
        return cls(tuple(names), tuple(signs), start, stop, count)

    @property
    def label(self) -> str:
        return ",".join(("-" if s < 0 else "") + n for n, s in zip(self.names, self.signs))

    @functools.cached_property
    def values(self) -> np.ndarray:
        """linspace(start, stop, count), rounded to 12 significant digits (0.1, not 0.09999999999999998);
        read-only, computed once."""
        values = np.array([float(f"{v:.12g}") for v in np.linspace(self.start, self.stop, self.count)])
        values.flags.writeable = False
        return values

    def text(self) -> str:
        return f"{self.label}={self.start!r}:{self.stop!r}:{self.count}"


class Point(NamedTuple):
    """What one row of a sweep sets: its controller, start x0 (8 states), the plant fields its axes and draws
    set, its seed, its ``inputs`` (the values of `Sweep.columns`) and ``key`` (them as JSON text)."""

    controller: str
    state: tuple[float, ...]
    plant: dict[str, float]
    seed: int
    inputs: list
    key: str


#: The facts every run of a sweep shares unless told otherwise: 8 s from the task's nominal start, stopped
#: once lost.
BASE_RUN = Run(duration=8.0, stop_on_fall=True)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A sweep: controllers × the grid of ``axes`` (states) × ``params`` (plant) × ``samples``; see the module.

    base: the facts every row shares (duration, start, plant, observer, noise, seed, task; a ``preset`` in its
    options); each row is this `Run` with its controller, the states and parameters its axes set, and, for
    sample i, the draws and the seed ``base.seed + i``.  band: the settling band of ``success`` (m and rad, one
    number or 4; default 1 cm / 0.01 rad); hold: over the last how many seconds it must hold (default 1 s, or
    the whole run if shorter; a longer one given is refused).  controller_options: options of one controller
    only, {name: {option: value}}, over the base's (``--option ofmpc.N=20``).
    Every field is checked here; `build` takes the text forms the CLI gives.
    """

    controllers: tuple[str, ...]
    axes: tuple[Axis, ...] = ()
    params: tuple[Axis, ...] = ()
    samples: int = 0
    vary: tuple[str, ...] = DEFAULT_VARY
    spread: float = 0.2
    base: Run = BASE_RUN
    band: float | tuple[float, ...] = tuple(SETTLING_BAND.tolist())
    hold: float | None = None
    controller_options: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("controllers", "axes", "params", "vary"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if not self.controllers:
            raise InputError("a sweep needs at least one controller")
        twice = sorted({n for n in self.controllers if self.controllers.count(n) > 1})
        if twice:
            raise InputError(f"controller(s) {', '.join(twice)} named twice: each controller of a sweep runs once")
        for name in self.controllers:
            controllers.describe(name)  # an unknown name: InputError listing the registered ones
        if not isinstance(self.controller_options, Mapping) or \
                not all(isinstance(v, Mapping) for v in self.controller_options.values()):
            raise InputError(f"controller_options must be {{controller: {{option: value}}}}, got "
                             f"{self.controller_options!r}")
        strays = sorted(set(self.controller_options) - set(self.controllers))
        if strays:
            raise InputError(f"options given for controller(s) {strays}, which the sweep does not run "
                             f"({', '.join(self.controllers)})")
        object.__setattr__(self, "controller_options", freeze("controller_options", self.controller_options))
        if not all(isinstance(a, Axis) for a in self.axes + self.params):
            raise InputError("axes and params are pdip_mj.sweep.Axis values (or NAME=START:STOP:COUNT text, with "
                             "Sweep.build)")
        for kind, group in (("state", self.axes), ("parameter", self.params)):
            seen = [n for a in group for n in a.names]
            if len(seen) != len(set(seen)):
                raise InputError(f"two {kind} axes set the same name: {', '.join(seen)}")
        if any(s < 0 for a in self.params for s in a.signs):
            raise InputError("a parameter axis takes no signs")
        for name in self.vary:
            if name not in PARAMETERS:
                raise InputError(f"vary: unknown parameter {name!r}; known: {', '.join(PARAMETERS)}")
        object.__setattr__(self, "samples", integer("samples", self.samples, low=0))
        object.__setattr__(self, "spread", real("spread", self.spread, low=0.0, high=0.9))
        if not isinstance(self.base, Run):
            raise InputError(f"base must be a pdip_mj.Run, got {type(self.base).__name__}")
        check_preset(self.controllers, self.base.options)
        try:
            band = as_band(self.band)
        except (TypeError, ValueError):
            raise InputError(f"band must be 1 or 4 positive numbers (m, rad), got {self.band!r}") from None
        object.__setattr__(self, "band", tuple(band.tolist()))
        if self.hold is None:  # the default window, or the whole run if that is shorter
            object.__setattr__(self, "hold", min(STEADY_WINDOW, self.base.duration))
        hold = real("hold", self.hold, low=0.0, unit="s")
        if hold > self.base.duration:
            raise InputError(f"hold {hold:g} s is longer than the runs' duration {self.base.duration:g} s")
        object.__setattr__(self, "hold", hold)
        if not self.axes and not self.params and not self.samples:
            raise InputError("a sweep needs an --axis, a --param or --samples")
        if self.size > MAX_RUNS:
            raise InputError(f"this sweep is {self.size:,} runs ({self.shape_text()}); a sweep is at most "
                             f"{MAX_RUNS:,} runs: split it, or use fewer values")
        for run in self._corners():  # the grid's extremes checked (starts on the rails, plants buildable) at once
            _controller(run)  # and each controller built: a bad option fails now, not in a worker

    @property
    def size(self) -> int:
        """The number of runs: controllers × the counts of the axes × samples (at least 1)."""
        return len(self.controllers) * math.prod(a.count for a in self.axes + self.params) * max(1, self.samples)

    def shape_text(self) -> str:
        """``2 controllers × 21 × 21 × 4 samples``: how `size` comes about."""
        parts = [f"{len(self.controllers)} controller{'s' * (len(self.controllers) > 1)}"]
        parts += [f"{a.count:,}" for a in self.axes + self.params]
        parts += [f"{self.samples:,} samples"] if self.samples else []
        return " × ".join(parts)

    def _corners(self) -> Iterator[Run]:
        """The runs at the extremes of the grid, each controller's first: every axis at its first or last value
        (all combinations, for up to 6 axes; else each axis alone), which the checks of a `Run` hold for if every
        row's do (the axes are linear)."""
        dims = [(0, a.count - 1) for a in self.axes + self.params]
        combos: Iterable[tuple[int, ...]] = itertools.product(*dims)
        if len(dims) > 6:
            combos = [tuple(d[0] for d in dims)] + [tuple(d[k == i] for k, d in enumerate(dims))
                                                    for i in range(len(dims))]
        sample, columns = (0 if self.samples else None), self.columns()
        for controller in self.controllers:
            for index in combos if controller == self.controllers[0] else [tuple(0 for _ in dims)]:
                yield self._row(self._point(controller, index, sample, columns))["run"]

    # axes, params: `| tuple[Axis, ...]` adds no type, but gives mypy the type of their parsed tuples below
    @classmethod
    def build(cls, controllers: str | Iterable[str], axes: Iterable[str | Axis] | tuple[Axis, ...] = (),
              params: Iterable[str | Axis] | tuple[Axis, ...] = (), **fields: Any) -> Sweep:
        """The sweep of the text forms: controllers and ``vary`` as comma-separated names, axes as
        ``NAME=START:STOP:COUNT`` (or `Axis`); the other keywords are `Sweep` fields (``samples``, ``vary``,
        ``spread``, each defaulting to the field's default) or the facts of `BASE_RUN` to change, under
        the names of `Run` (``duration``, ``initial_state``, ``observer``, ``noise_snr_db``, ``seed``, ...;
        None keeps the base's)."""
        names = tuple(controllers.split(",")) if isinstance(controllers, str) else tuple(controllers)
        names = tuple(n.strip() for n in names if n.strip())
        axes = tuple(a if isinstance(a, Axis) else Axis.parse(a, STATES, "state") for a in axes)
        params = tuple(a if isinstance(a, Axis) else Axis.parse(a, PARAMETERS, "parameter") for a in params)
        own = {f.name for f in dataclasses.fields(cls)} - {"controllers", "axes", "params", "base"}
        kwargs = {k: v for k, v in fields.items() if k in own and v is not None}
        if isinstance(kwargs.get("vary"), str):
            kwargs["vary"] = tuple(v.strip() for v in kwargs["vary"].split(",") if v.strip())
        facts = {k: v for k, v in fields.items() if k not in own and v is not None}
        if not names:
            raise InputError("a sweep needs at least one controller")
        check_preset(names, facts.get("options"))  # before any Run is made: the clearer message
        return cls(names, axes, params, base=BASE_RUN.replace(controller=names[0], **facts), **kwargs)

    @property
    def window(self) -> float:
        """``hold`` as resolved at construction, s."""
        assert self.hold is not None
        return self.hold

    @property
    def bounds(self) -> tuple[float, ...]:
        """The band as the 4 bounds of [x1, θ1, x2, θ2] (m, rad)."""
        return tuple(as_band(self.band).tolist())

    def spec(self) -> dict:
        """What the sweep is, as saved in sweep.json (and compared when a folder is reused): its rows, its band
        and hold, and the options of the preset each controller runs with (so that a folder is not resumed
        once a preset changed), and the pdip-mj version that runs it (a record: `_check_folder` ignores it)."""
        preset = (self.base.options or {}).get("preset")
        presets = ({name: preset_options(name, preset) for name in self.controllers} if preset is not None else {})
        spec = {"format": FORMAT_VERSION, "pdip_mj": __version__, "controllers": list(self.controllers),
                "axes": [a.text() for a in self.axes], "params": [a.text() for a in self.params],
                "samples": self.samples, "vary": list(self.vary) if self.samples else [],
                "spread": self.spread if self.samples else None, "base": self.base.to_dict(),
                "presets": presets, "band": list(self.bounds), "hold": self.window,
                "success": success_doc(self.band, self.window), "success_1cm_1s": SUCCESS_DOC}
        if self.controller_options:  # a key of its own only when used, so that older folders still resume
            spec["controller_options"] = plain(self.controller_options)
        return dict(json.loads(json.dumps(spec, default=_jsonable)))  # as sweep.json reads back

    def columns(self) -> list:
        """Input columns of results.csv: every state or parameter an axis sets, then controller and seed."""
        states = [n for a in self.axes for n in a.names]
        params = [n for a in self.params for n in a.names] + [n for n in self.vary if self.samples]
        params = list(dict.fromkeys(params))
        return states + params + (["sample"] if self.samples else []) + ["controller", "seed"]

    def runs(self) -> list[dict]:
        """Every row (`rows`), as a list."""
        return list(self.rows())

    def rows(self) -> Iterator[dict]:
        """Every row, one at a time, in the order of results.csv: its ``run`` (a `Run`), its ``inputs`` (the
        values of `columns`) and ``key`` (the inputs as JSON text, its identity in runs.jsonl)."""
        for point in self.points():
            yield self._row(point)

    def points(self) -> Iterator[Point]:
        """Every row's `Point` (what its run sets), in the order of `rows`, without making its `Run`."""
        samples = range(self.samples) if self.samples else [None]
        columns = self.columns()
        for controller in self.controllers:
            for index in itertools.product(*(range(a.count) for a in self.axes + self.params)):
                for sample in samples:
                    yield self._point(controller, index, sample, columns)

    def _point(self, controller: str, index: tuple[int, ...], sample: int | None, columns: list[str]) -> Point:
        """What the row of ``controller`` at grid ``index`` (one value index per axis) and Monte-Carlo ``sample``
        sets."""
        base = self.base
        start = task_class(base.task).nominal_start() if base.initial_state is None else base.initial_state
        state = dict(zip(STATES, map(float, start)))
        plant = {}
        for axis, i in zip(self.axes, index):
            for name, sign in zip(axis.names, axis.signs):
                state[name] = sign * float(axis.values[i])
        for axis, i in zip(self.params, index[len(self.axes):]):
            for name in axis.names:
                plant[name] = float(axis.values[i])
        seed = base.seed
        if sample is not None:
            rng = np.random.default_rng([base.seed, sample])
            draws = rng.uniform(-self.spread, self.spread, len(self.vary))
            for name, draw in zip(self.vary, draws):
                plant[name] = plant.get(name, getattr(base.params, name)) * (1.0 + float(draw))
            seed = base.seed + sample
        values = {**state, **plant, "sample": sample, "controller": controller, "seed": seed}
        inputs = [values[c] for c in columns]
        return Point(controller, tuple(state[s] for s in STATES), plant, seed, inputs, json.dumps(inputs))

    def _row(self, point: Point) -> dict:
        """The row of ``point``: its `Run`, made (and so checked) here."""
        base = self.base
        own = self.controller_options.get(point.controller)
        options = base.options if not own else {**(base.options or {}), **own}
        run = base.replace(controller=point.controller, options=options, initial_state=point.state,
                           params=base.params.replace(**point.plant), seed=point.seed)
        return {"run": run, "inputs": point.inputs, "key": point.key, "band": list(self.bounds), "hold": self.window}

    def run(self, out_dir: str | os.PathLike[str], jobs: int = 1, scheduler: str | None = None,
            progress: bool = True, plot: bool = True) -> dict:
        """Run what is missing in ``out_dir``, then write results.csv, timings.csv, summary.json and (``plot``)
        roa.png.

        Returns the summary.  Rows reach runs.jsonl as runs finish (see the module docstring).
        """
        return run_sweeps([(self, out_dir)], jobs, scheduler, progress, plot)[0]

    def results(self, out_dir: str | os.PathLike[str]) -> list[dict]:
        """The finished rows of runs.jsonl in ``out_dir`` (what `run_one` returns), in the order of `runs`;
        an `InputError` if the folder holds another sweep or misses some."""
        out = pathlib.Path(out_dir)
        _check_folder(out, self.spec())
        done, _ = _read_log(out / "runs.jsonl")
        missing = sum(p.key not in done for p in self.points())
        if missing:
            raise InputError(f"{str(out)!r} misses {missing} of the sweep's runs; run it to complete them")
        return [done[p.key] for p in self.points()]

    def _write_results(self, out: pathlib.Path, done: dict, plot: bool = True) -> dict:
        ordered = [done[p.key] for p in self.points()]
        columns = self.columns()
        lines = [",".join(columns + list(OUTCOMES))]
        timings = [",".join(columns + ["wall_s", "solve_median_us"])]
        for row in ordered:
            inputs = [_text(v) for v in row["inputs"]]
            lines.append(",".join(inputs + [_text(row[k]) for k in OUTCOMES]))
            timings.append(",".join(inputs + [_text(row["wall_s"]), _text(row["solve_median_us"])]))
        (out / "results.csv").write_text("\n".join(lines) + "\n")
        (out / "timings.csv").write_text("\n".join(timings) + "\n")
        summary = self._summary(ordered)
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        if plot:
            plots.plot_roa(self, ordered, out / "roa.png")  # maps, strips, small multiples or one cell each
        return summary

    def _summary(self, ordered: list) -> dict:
        per = {}
        x_max = {p.key: p.plant.get("x_max", self.base.params.x_max) for p in self.points()}
        for name in self.controllers:
            mine = [r for r in ordered if r["controller"] == name]
            held, held_default = sum(r["success"] for r in mine), sum(r["success_1cm_1s"] for r in mine)
            kinds = [plots.outcome(r, x_max[r["key"]]) for r in mine]
            entry: dict[str, Any] = {"runs": len(mine), "stabilised": held, "fraction_stabilised": held / len(mine),
                     "stabilised_1cm_1s": held_default, "fraction_stabilised_1cm_1s": held_default / len(mine),
                     "fell": sum(r["fell"] for r in mine),
                     "off_rails": sum(r.get("off_rails_at_s") is not None for r in mine),
                     "outcomes": {plots.OUTCOME_NAMES[k]: kinds.count(k) for k in plots.OUTCOME_NAMES}}
            if len(self.axes) == 2 and not self.params and not self.samples:
                a, b = self.axes
                cell = ((a.stop - a.start) / max(1, a.count - 1)) * ((b.stop - b.start) / max(1, b.count - 1))
                entry["area_stabilised"] = abs(cell) * entry["stabilised"]
                entry["area_units"] = f"({a.label}) x ({b.label})"
            per[name] = entry
        return {"sweep": self.spec(), "controllers": per, "band": list(self.bounds), "hold_s": self.window,
                "success": success_doc(self.band, self.window), "success_1cm_1s": SUCCESS_DOC,
                "outcomes": "every run in exactly one, as roa.png colours it: stabilised (the sweep's band); else "
                            "fell (a pendulum fell, or the physics diverged); else off_rails (a cart past the rail "
                            "end); else held (not settled). fell and off_rails above count every run that fell, "
                            "and every run with a cart past the rail end: a run may be both"}


def check_preset(names: Iterable[str], options: Mapping[str, Any] | None) -> None:
    """An `InputError` unless every controller of ``names`` has the preset ``options`` names (if any)."""
    preset = (options or {}).get("preset")
    if preset is None:
        return
    for name in names:
        if name not in PRESETS:
            raise InputError(f"controller {name!r} has no presets (--preset {preset}); controllers with presets: "
                             f"{', '.join(PRESETS)}")
        preset_options(name, preset)  # InputError listing the controller's presets


def run_sweeps(studies: Sequence[tuple[Sweep, str | os.PathLike[str]]], jobs: int = 1, scheduler: str | None = None,
               progress: bool = True, plot: bool = True, bar: tqdm | None = None) -> list[dict]:
    """Run what is missing of several sweeps, each into its own folder, through one pool of workers; then
    write each folder's results (as `Sweep.run`).  Returns their summaries, in order.

    Every folder is checked before anything is written.  bar: a progress bar to use instead of one of its own
    (these sweeps' runs are added to its total, those already done counted at once; it is left open).
    """
    jobs = integer("jobs", jobs, low=1)
    outs = [pathlib.Path(out) for _, out in studies]
    if len({o.resolve() for o in outs}) != len(outs):
        raise InputError("two sweeps given the same folder")
    total = sum(sweep.size for sweep, _ in studies)
    if total > MAX_RUNS:
        raise InputError(f"these sweeps are {total:,} runs together; at most {MAX_RUNS:,} run at once")
    specs = [sweep.spec() for sweep, _ in studies]
    for out, spec in zip(outs, specs):
        _check_folder(out, spec)
    client = _dask_client(scheduler) if scheduler else None  # unreachable: refused before anything is written
    logs, finished = [], []
    stale_in: dict[str, set[str]] = {}  # folder → the other versions whose runs it holds
    for out, spec in zip(outs, specs):
        out = writable_dir(out)
        (out / "sweep.json").write_text(json.dumps(spec, indent=2) + "\n")
        log_path = out / "runs.jsonl"
        logs.append(log_path)
        done, stale = _read_log(log_path)
        finished.append(set(done))
        if stale:
            stale_in[str(out)] = stale
    if stale_in:  # one line for all the folders (a robustness report has ~100)
        first = next(iter(stale_in))
        where = repr(first) if len(stale_in) == 1 else f"{len(stale_in)} folders (e.g. {first!r})"
        versions = ", ".join(sorted(set().union(*stale_in.values())))
        warnings.warn(f"{where}: runs made by pdip-mj {versions} are computed again by pdip-mj {__version__} "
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

    handles: dict[int, Any] = {}
    own = bar is None
    if bar is None:
        bar = progress_bar(total, progress, "sweep", "run")
    else:  # the caller's bar: these runs join its total
        bar.total = (bar.total or 0) + total
        bar.refresh()
    bar.update(already)
    try:
        for i, row in _execute(todo(), jobs, client, bar):
            log = handles.get(i)
            if log is None:
                log = handles[i] = logs[i].open("a")
                if logs[i].stat().st_size and not logs[i].read_bytes().endswith(b"\n"):
                    log.write("\n")  # a line cut short by a kill: the next row starts on its own line
            log.write(json.dumps(row) + "\n")
            log.flush()
    finally:
        for log in handles.values():
            log.close()
        if client is not None:
            client.close()
        if own:
            bar.close()
    return [sweep._write_results(out, _read_log(log)[0], plot) for (sweep, _), out, log in zip(studies, outs, logs)]


def _jsonable(value: Any) -> Any:
    """For json.dumps: arrays and numpy numbers as plain lists and numbers, a dataclass (`Params`, a design
    model) as its fields, anything else as its text."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def _text(value: Any) -> str:
    """Deterministic CSV text: shortest round-trip floats, true/false, empty for None."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _check_folder(out: pathlib.Path, spec: dict) -> None:
    saved = out / "sweep.json"
    if saved.exists():
        try:
            old = json.loads(saved.read_text())
        except (OSError, ValueError):
            raise InputError(f"{str(saved)!r} is not a sweep description; use another folder") from None
        if not isinstance(old, dict) or {**old, "pdip_mj": None} != {**spec, "pdip_mj": None}:
            raise InputError(f"{str(out)!r} holds the results of a different sweep; use another folder "
                             f"(or the same command as before, to resume it)")


def _read_log(path: pathlib.Path) -> tuple[dict, set[str]]:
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
            version = row.get("pdip_mj") or "< 0.3"
            if version == __version__:
                rows[row["key"]] = row
            else:
                others.add(version)
    return rows, others


def _dask_client(address: str) -> Client:
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed: pip install 'pdip-mj[cluster]'") from None
    try:
        return Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError) as error:
        raise InputError(f"cannot reach the Dask scheduler {address!r}: {error}") from None


def _execute(todo: Iterator[tuple[Any, dict]], jobs: int, client: Client | None, bar: tqdm
             ) -> Iterator[tuple[Any, dict]]:
    """Yield (tag, row) for each (tag, run row) of ``todo`` as it finishes: in this process, in local worker
    processes, or on a Dask cluster; rows are taken from ``todo`` only as workers free up (`QUEUED_PER_WORKER`
    ahead each), and ``bar`` advances by one a run."""
    if client is not None:
        from dask.distributed import as_completed  # optional: pdip-mj[cluster]

        window = QUEUED_PER_WORKER * max(1, sum(client.nthreads().values()))
        where: dict[Any, Any] = {}

        def submit() -> Any:
            item = next(todo, None)
            if item is None:
                return None
            future = client.submit(run_one, item[1], pure=False)
            where[future.key] = item[0]
            return future

        started = [f for f in (submit() for _ in range(window)) if f is not None]
        if not started:
            return
        queue = as_completed(started)
        for future in queue:
            bar.update(1)
            result = future.result()
            tag = where.pop(future.key)
            following = submit()
            if following is not None:
                queue.add(following)
            yield tag, result
    elif jobs == 1:
        for tag, row in todo:
            result = run_one(row)
            bar.update(1)
            yield tag, result
    else:
        context = multiprocessing.get_context("spawn")  # a fresh interpreter: no state forked from the caller's
        with concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context, initializer=_start_worker,
                                                    initargs=(os.getpid(),)) as pool:
            pending: dict[concurrent.futures.Future, Any] = {}

            def fill() -> None:
                while len(pending) < QUEUED_PER_WORKER * jobs:
                    item = next(todo, None)
                    if item is None:
                        return
                    pending[pool.submit(run_one, item[1])] = item[0]

            try:
                fill()
                while pending:
                    finished, _ = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
                    for future in finished:
                        tag = pending.pop(future)
                        bar.update(1)
                        yield tag, future.result()
                    fill()
            finally:
                pool.shutdown(wait=True, cancel_futures=True)


def _start_worker(parent: int) -> None:
    """In each local worker process: die with the sweep's process, even one killed outright (SIGKILL), as
    Linux's parent-death signal does; elsewhere, when the sweep ends normally."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the sweep died before the signal was armed
        os._exit(1)


#: Linux's prctl option that signals a process when its parent dies.
_PR_SET_PDEATHSIG = 1
_worker = threading.local()  # each worker thread's controllers (a Dask worker may run several threads)


def _controller(run: Run) -> Policy:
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
        policy = _controller(run)
        start = time.perf_counter()
        tr = simulate(run, policy=policy)
        wall = time.perf_counter() - start
    band, hold = row.get("band", SETTLING_BAND), row.get("hold", STEADY_WINDOW)
    summary = tr.summary(band, hold)
    fell = summary["fell"] or tr.diverged
    complete = abs(tr.t[-1] - run.duration) < 1e-9
    return {"key": row["key"], "pdip_mj": __version__, "inputs": row["inputs"], "controller": run.controller,
            "success": summary["stabilised"], "success_1cm_1s": tr.stabilised(),
            "settling_time_s": summary["settling_time_s"] if complete and not fell
            else None, "fell": fell, "fell_at_s": summary["fell_at_s"], "off_rails_at_s": summary["off_rails_at_s"],
            "fallbacks": summary["fallback_count"],
            "max_abs_u_N": summary["max_abs_u_N"], "max_abs_x_m": summary["max_abs_x_m"], "wall_s": wall,
            "solve_median_us": summary["solve_time_us"]["median"]}
