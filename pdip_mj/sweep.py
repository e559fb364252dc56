r"""Sweeps: where each controller works, over a grid of starts or plant parameters, or a Monte-Carlo study.

``Sweep(controllers, axes, ...).run(out_dir, jobs=2)`` or ``pdip-mj sweep``.  Each run is
`pdip_mj.simulate` from one start with one plant, stopped early once it is lost.

**Axes.** ``NAME=START:STOP:COUNT`` sweeps a state (`STATES`: ``x1``, ``theta1``, … ``theta2_dot``) over
``numpy.linspace(START, STOP, COUNT)``.  A linked axis sets several states at once, with signs:
``x1,-x2=-0.1:0.1:21`` is x1 = v, x2 = −v.  States no axis sets are those of ``initial_state``
(default: at rest, upright, centred).  A parameter axis does the same for `Params` fields (``M1=0.8:1.6:9``).

**Monte-Carlo** (``samples=N``): sample i draws each of ``vary`` (default the masses and k_s) as
nominal × (1 + U(−spread, spread)), independently, and the noise seed ``seed + i``, from
``numpy.random.default_rng([seed, i])``; so sample i is the same whatever else the sweep holds.

**Success** (`SUCCESS_DOC`): the pendulums never fall (|θ_j| < π/2), no cart passes the rail end
(|x_j| ≤ x_max), and every output stays within 1 cm / 0.01 rad over the last second.

**Results in the sweep's folder:**

* ``sweep.json``: what the sweep is; rerunning into a folder holding another sweep is refused;
* ``runs.jsonl``: one line per finished run, appended and flushed as runs finish, so a killed sweep loses
  nothing finished and a rerun computes only what is missing;
* ``results.csv``: one row per run, sorted by its inputs, the same bytes whatever the worker count,
  backend or completion order; ``timings.csv``: wall and solve times, which vary from run to run;
* ``summary.json``: per controller, the fraction stabilised and, on a grid, the area stabilised;
* ``roa.png``: heat maps of the first two axes, one panel per controller, the paper's starts marked.

**Parallel.** ``jobs=N`` runs N local worker processes (joblib's loky); ``scheduler="tcp://…"`` sends the
runs to a Dask cluster instead (``pip install pdip-mj[cluster]``).  Each worker builds each controller
once and resets it per run (bit-for-bit a fresh one), reuses its physics, and uses one BLAS thread.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import pathlib
import threading
import time

import numpy as np

from pdip_mj.errors import InputError, integer, real
from pdip_mj.params import STATES, Params
from pdip_mj.trajectory import SETTLING_BAND

#: Fields of `Params` a parameter axis or a Monte-Carlo draw may set (J1, J2 follow m and l).
PARAMETERS = tuple(f.name for f in dataclasses.fields(Params) if f.name not in ("J1", "J2"))
#: What a Monte-Carlo study varies unless told otherwise.
DEFAULT_VARY = ("M1", "M2", "m1", "m2", "ks")
#: Outcome columns of results.csv, after the inputs.
OUTCOMES = ("success", "settling_time_s", "fell", "fell_at_s", "fallbacks", "max_abs_u_N", "max_abs_x_m")
SUCCESS_DOC = (f"never fell (|theta_j| < pi/2), no cart past the rail end (|x_j| <= x_max), and every output "
               f"within {SETTLING_BAND[0]:g} m / {SETTLING_BAND[1]:g} rad over the last 1 s")
FORMAT_VERSION = 1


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
            start, stop, count = right.split(":")
            start, stop, count = float(start), float(stop), int(count)
        except ValueError:
            raise InputError(f"{what} axis {text!r}: after '=' give START:STOP:COUNT, e.g. -0.3:0.3:13") from None
        if not (math.isfinite(start) and math.isfinite(stop)) or count < 1 or (count > 1 and start == stop):
            raise InputError(f"{what} axis {text!r} is empty: it needs finite START != STOP and COUNT >= 1")
        return cls(tuple(names), tuple(signs), start, stop, count)

    @property
    def label(self) -> str:
        return ",".join(("-" if s < 0 else "") + n for n, s in zip(self.names, self.signs))

    @property
    def values(self) -> np.ndarray:
        """linspace(start, stop, count), rounded to 12 significant digits (0.1, not 0.09999999999999998)."""
        return np.array([float(f"{v:.12g}") for v in np.linspace(self.start, self.stop, self.count)])

    def text(self) -> str:
        return f"{self.label}={self.start!r}:{self.stop!r}:{self.count}"


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A sweep: controllers × the grid of ``axes`` (states) × ``params`` (plant) × ``samples``; see the module."""

    controllers: tuple
    axes: tuple = ()
    params: tuple = ()
    duration: float = 8.0
    initial_state: tuple = (0.0,) * 8
    observer: str | None = None
    noise_snr_db: float | None = None
    seed: int = 0
    samples: int = 0
    vary: tuple = DEFAULT_VARY
    spread: float = 0.2

    @classmethod
    def build(cls, controllers, axes=(), params=(), duration=8.0, initial_state=None, observer=None,
              noise_snr_db=None, seed=0, samples=0, vary=DEFAULT_VARY, spread=0.2) -> Sweep:
        """Check every input (with a message naming it) and make the sweep; axes may be `Axis` or text."""
        from pdip_mj import controllers as registry
        from pdip_mj.controllers.observer import OBSERVERS
        from pdip_mj.runner import check_duration
        from pdip_mj.task import NOISE_SNR_RANGE_DB, check_state

        names = tuple(controllers.split(",")) if isinstance(controllers, str) else tuple(controllers)
        names = tuple(n.strip() for n in names if n.strip())
        if not names:
            raise InputError("a sweep needs at least one controller")
        known = registry.available()
        for name in names:
            if name not in known:
                raise InputError(f"unknown controller {name!r}; available: {', '.join(known)}")
        if observer is not None and observer not in OBSERVERS:
            raise InputError(f"unknown observer {observer!r}; observers: {', '.join(OBSERVERS)}")
        axes = tuple(a if isinstance(a, Axis) else Axis.parse(a, STATES, "state") for a in axes)
        params = tuple(a if isinstance(a, Axis) else Axis.parse(a, PARAMETERS, "parameter") for a in params)
        for kind, group in (("state", axes), ("parameter", params)):
            seen = [n for a in group for n in a.names]
            if len(seen) != len(set(seen)):
                raise InputError(f"two {kind} axes set the same name: {', '.join(seen)}")
        if any(s < 0 for a in params for s in a.signs):
            raise InputError("a parameter axis takes no signs")
        vary = tuple(vary.split(",")) if isinstance(vary, str) else tuple(vary)
        for name in vary:
            if name not in PARAMETERS:
                raise InputError(f"--vary: unknown parameter {name!r}; known: {', '.join(PARAMETERS)}")
        x0 = check_state(np.zeros(8) if initial_state is None else initial_state, Params())
        low, high = NOISE_SNR_RANGE_DB
        sweep = cls(names, axes, params, check_duration(duration), tuple(float(v) for v in x0), observer,
                    None if noise_snr_db is None else real("noise_snr_db", noise_snr_db, low=low, high=high,
                                                           unit="dB"),
                    integer("seed", seed, low=0), integer("samples", samples, low=0), vary,
                    real("spread", spread, low=0.0, high=0.9))
        if not sweep.axes and not sweep.params and not sweep.samples:
            raise InputError("a sweep needs an --axis, a --param or --samples")
        for run in sweep.runs():  # every start on the rails and every plant buildable, before anything runs
            check_state([run["state"][s] for s in STATES], Params().replace(**run["plant"]))
        return sweep

    def spec(self) -> dict:
        """What the sweep is, as saved in sweep.json (and compared when a folder is reused)."""
        return {"format": FORMAT_VERSION, "controllers": list(self.controllers),
                "axes": [a.text() for a in self.axes], "params": [a.text() for a in self.params],
                "duration_s": self.duration, "initial_state": list(self.initial_state), "observer": self.observer,
                "noise_snr_db": self.noise_snr_db, "seed": self.seed, "samples": self.samples,
                "vary": list(self.vary) if self.samples else [], "spread": self.spread if self.samples else None,
                "success": SUCCESS_DOC}

    def columns(self) -> list:
        """Input columns of results.csv: every state or parameter an axis sets, then controller and seed."""
        states = [n for a in self.axes for n in a.names]
        params = [n for a in self.params for n in a.names] + [n for n in self.vary if self.samples]
        params = list(dict.fromkeys(params))
        return states + params + (["sample"] if self.samples else []) + ["controller", "seed"]

    def runs(self) -> list[dict]:
        """Every run's inputs, in the order of results.csv."""
        grid = list(itertools.product(*(range(a.count) for a in self.axes + self.params)))
        samples = range(self.samples) if self.samples else [None]
        out = []
        for controller, index, sample in itertools.product(self.controllers, grid, samples):
            state = dict(zip(STATES, self.initial_state))
            plant = {}
            for axis, i in zip(self.axes, index):
                for name, sign in zip(axis.names, axis.signs):
                    state[name] = sign * float(axis.values[i])
            for axis, i in zip(self.params, index[len(self.axes):]):
                for name in axis.names:
                    plant[name] = float(axis.values[i])
            seed = self.seed
            if sample is not None:
                rng = np.random.default_rng([self.seed, sample])
                draws = rng.uniform(-self.spread, self.spread, len(self.vary))
                nominal = Params()
                for name, draw in zip(self.vary, draws):
                    plant[name] = plant.get(name, getattr(nominal, name)) * (1.0 + float(draw))
                seed = self.seed + sample
            run = {"controller": controller, "state": state, "plant": plant, "sample": sample, "seed": seed}
            run["inputs"] = self._inputs(run)
            run["key"] = json.dumps(run["inputs"])
            out.append(run)
        return out

    def _inputs(self, run: dict) -> list:
        """The run's input columns (`columns`); as JSON text, its identity in runs.jsonl."""
        values = {**run["state"], **run["plant"], "sample": run["sample"], "controller": run["controller"],
                  "seed": run["seed"]}
        return [values[c] for c in self.columns()]

    def run(self, out_dir, jobs: int = 1, scheduler: str | None = None, progress: bool = True) -> dict:
        """Run what is missing in ``out_dir``, then write results.csv, timings.csv, summary.json, roa.png.

        Returns the summary.  Rows reach runs.jsonl as runs finish (see the module docstring).
        """
        from pdip_mj.files import writable_dir

        jobs = integer("jobs", jobs, low=1)
        out = pathlib.Path(out_dir)
        _check_folder(out, self.spec())
        client = _dask_client(scheduler) if scheduler else None  # unreachable: refused before anything is written
        out = writable_dir(out)
        (out / "sweep.json").write_text(json.dumps(self.spec(), indent=2) + "\n")
        done = _read_log(out / "runs.jsonl")
        runs = self.runs()
        todo = [r for r in runs if r["key"] not in done]
        spec = self.spec()
        log_path = out / "runs.jsonl"
        try:
            with log_path.open("a") as log:
                if log_path.stat().st_size and not log_path.read_bytes().endswith(b"\n"):
                    log.write("\n")  # a line cut short by a kill: the next row starts on its own line
                for row in _execute(spec, todo, jobs, client, progress, len(runs) - len(todo)):
                    log.write(json.dumps(row) + "\n")
                    log.flush()
        finally:
            if client is not None:
                client.close()
        rows = _read_log(log_path)
        return self._write_results(out, rows)

    def _write_results(self, out: pathlib.Path, rows: dict) -> dict:
        from pdip_mj import plots

        ordered = [rows[r["key"]] for r in self.runs()]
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
        if self.axes:
            plots.plot_roa(self, ordered, out / "roa.png")
        return summary

    def _summary(self, ordered: list) -> dict:
        per = {}
        for name in self.controllers:
            mine = [r for r in ordered if r["inputs"][-2] == name]
            fraction = sum(r["success"] for r in mine) / len(mine)
            entry = {"runs": len(mine), "stabilised": sum(r["success"] for r in mine), "fraction_stabilised": fraction,
                     "fell": sum(r["fell"] for r in mine)}
            if len(self.axes) == 2 and not self.params and not self.samples:
                a, b = self.axes
                cell = ((a.stop - a.start) / max(1, a.count - 1)) * ((b.stop - b.start) / max(1, b.count - 1))
                entry["area_stabilised"] = abs(cell) * entry["stabilised"]
                entry["area_units"] = f"({a.label}) x ({b.label})"
            per[name] = entry
        return {"sweep": self.spec(), "controllers": per, "success": SUCCESS_DOC}


def _text(value) -> str:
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
        if old != spec:
            raise InputError(f"{str(out)!r} holds the results of a different sweep; use another folder "
                             f"(or the same command as before, to resume it)")


def _read_log(path: pathlib.Path) -> dict:
    """key → row of runs.jsonl; a line cut short by a kill is ignored (that run is simply redone)."""
    rows = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue
            rows[row["key"]] = row
    return rows


def _dask_client(address: str):
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed: pip install 'pdip-mj[cluster]'") from None
    try:
        return Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError) as error:
        raise InputError(f"cannot reach the Dask scheduler {address!r}: {error}") from None


def _execute(spec: dict, todo: list, jobs: int, client, progress: bool, already: int):
    """Yield each run's row as it finishes: in this process, in joblib workers, or on a Dask cluster."""
    from pdip_mj.progress import progress_bar

    bar = progress_bar(len(todo) + already, progress, "sweep", "run")
    bar.update(already)
    try:
        if client is not None:
            from dask.distributed import as_completed

            results = (f.result() for f in as_completed(client.map(run_one, [spec] * len(todo), todo, pure=False)))
        elif jobs == 1:
            results = (run_one(spec, r) for r in todo)
        else:
            import joblib

            with joblib.parallel_config(backend="loky", inner_max_num_threads=1):
                results = joblib.Parallel(n_jobs=jobs, return_as="generator_unordered")(
                    joblib.delayed(run_one)(spec, r) for r in todo)
                for row in results:
                    bar.update(1)
                    yield row
                return
        for row in results:
            bar.update(1)
            yield row
    finally:
        bar.close()


_worker = threading.local()  # each worker thread's controllers (a Dask worker may run several threads)


def run_one(spec: dict, run: dict) -> dict:
    """One run of a sweep, as a row of runs.jsonl (a pure function of ``spec`` and ``run``)."""
    from threadpoolctl import threadpool_limits

    from pdip_mj import controllers
    from pdip_mj.runner import simulate

    with threadpool_limits(1):
        built = _worker.__dict__.setdefault("controllers", {})
        key = (run["controller"], spec["observer"])
        if key not in built:  # built once per worker thread, reset by every run's first step
            options = {} if spec["observer"] is None else {"observer": spec["observer"]}
            built[key] = controllers.make(run["controller"], **options)
        start = time.perf_counter()
        tr = simulate(built[key], [run["state"][s] for s in STATES], spec["duration_s"],
                      params=Params().replace(**run["plant"]) if run["plant"] else None,
                      noise_snr_db=spec["noise_snr_db"], seed=run["seed"], stop_on_fall=True)
        wall = time.perf_counter() - start
    summary = tr.summary()
    fell = summary["fell"] or tr.diverged
    complete = abs(tr.t[-1] - spec["duration_s"]) < 1e-9
    inside = bool(np.all(np.abs(tr.y[tr.t >= tr.t[-1] - 1.0]) <= SETTLING_BAND))  # over the last second
    return {"key": run["key"], "inputs": run["inputs"],
            "success": bool(complete and not fell and summary["cart_limit_violations"] == 0 and inside),
            "settling_time_s": summary["settling_time_s"] if complete and not fell else None,
            "fell": fell, "fell_at_s": summary["fell_at_s"], "fallbacks": summary["fallback_count"],
            "max_abs_u_N": summary["max_abs_u_N"], "max_abs_x_m": summary["max_abs_x_m"], "wall_s": wall,
            "solve_median_us": summary["solve_time_us"]["median"]}
