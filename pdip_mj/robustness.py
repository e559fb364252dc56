r"""The robustness report: how far each controller and observer holds a plant unlike its design model.

``pdip-mj robustness --out DIR`` (or ``Report(...).run(DIR, jobs=2)``) writes ``DIR/report.md`` and
``DIR/report.json`` and prints the summary table.  Every run is a `pdip_mj.Run` of a `pdip_mj.sweep.Sweep`:

* it starts from x̿ (`pdip_mj.paper.X_BARBAR`, the hard start of Figs 4–5 and 8–9), lasts ``duration``
  (10 s), with white Gaussian noise of ``noise_snr_db`` (35 dB, as Figs 6–9) on the measured outputs, and is
  stopped once a pendulum falls or a cart leaves the rails (`pdip_mj.sweep.BASE_RUN`);
* each controller keeps its design model (Table I, or its preset's: `pdip_mj.controllers.presets`); only the
  simulated plant changes.

**Configurations** (``--configs``, comma-separated): ``CONTROLLER[:PRESET][+OBSERVER]``, a registered
controller (or ``module:Class``), optionally one of its presets (`pdip_mj.controllers.PRESETS`) and an
observer (`pdip_mj.controllers.observer.OBSERVERS`, overriding the preset's).  Default, `DEFAULT_CONFIGS`:
``ofmpc:paper`` (the paper's configuration: OfMPC with its steady-state Kalman filter), ``ofmpc:robust``,
``nmpc:robust``, ``lqr:robust``, and ``ofmpc+disturbance`` (the OfMPC's defaults with the plain disturbance
observer, the best configuration before the presets, for comparison).

**Verdicts.**  A run is *stabilised* if it ran its whole duration, never fell, kept its carts on the rails,
and every output was within the band over the last ``hold`` s (`pdip_mj.Trajectory.stabilised`).  Two
bands, from the same runs: the report's, ``band`` = 2 cm / 0.02 rad over the last ``hold`` = 2 s, as the
README gives Figs 8–9 (the default of `--band`, `--hold`), and the package default 1 cm / 0.01 rad over the
last 1 s, which measurement noise alone keeps a run from x̿ out of on some seeds (ERRATA 14).  *Fell*: a
pendulum fell or the physics diverged.

**The studies**, each per configuration, one `Sweep` (a folder) each:

1. *One parameter at a time* (``oat/<param>/``): each parameter of ``params`` over ``steps`` (11) values, all
   others nominal, each value with ``seeds`` (20) noise seeds ``seed … seed + seeds − 1``.  Scaled
   parameters (`SCALED`: the masses M1 M2 m1 m2, the lengths l1 l2 h, k_s, the viscous frictions mu1 mu2 v1
   v2; also d and lo if asked for) run nominal × linspace(0.5, 1.5, steps) (J_j follows m_j, l_j).  Dry
   friction (Fc1 Fc2 Tc1 Tc2: 0 in Table I, so a scale is useless) runs absolute ranges, `ABSOLUTE`: Fc_j
   from 0 to 0.5 N (10 % of u_max) and Tc_j from 0 to 0.005 N·m (the gravity torque m_j g l_j θ of a
   pendulum 0.019 rad from upright).  The paper gives no dry friction for the rig; these ranges are this
   package's choice.  Reported per parameter and value: the fraction of seeds stabilised in each band and the
   falls; per group (the five of the robust presets' floors, M1 M2 m1 m2 k_s; every scaled parameter; dry
   friction): the totals, the falls restricted to ×[0.7, 1.3], and the cases (parameter, value) held by every
   seed.
2. *Joint Monte-Carlo* (``joint/``): ``samples`` (200) plants, each drawing M1, M2, m1, m2, k_s as
   nominal × (1 + U(−spread, spread)) (spread 0.2: ±20 %) independently, sample i with the noise seed
   ``seed + i`` (`pdip_mj.sweep`'s Monte-Carlo: the same draws as ``pdip-mj sweep --samples``).
3. *Uniform mass scale* (``mass/x<s>/``): every mass (M1, M2, m1, m2) × s (`pdip_mj.Params.scaled_masses`),
   ``seeds`` noise seeds per s.  From s = 1 the search steps upward on the grid 1 + k·``mass_step`` (0.05)
   until a scale where not every seed is stabilised in the report's band, or past the top of ``mass_range``
   (0.1 to 3), and likewise downward.  Reported: the largest s (and the smallest) up to which every grid
   scale from 1 held every seed, and the first scale that did not (with its counts).  Scales are run a few
   grid steps ahead (`MASS_LOOKAHEAD`), so a search computes at most that many scales past its end.

**Files.** ``DIR/<config>/<study>/`` are sweep folders (sweep.json, runs.jsonl, results.csv with both
verdicts, summary.json; no roa.png); a killed report rerun with the same command computes only the runs
missing (each folder resumes; a changed preset or setting is refused, as a sweep refuses another one).
``report.md``: the markdown tables; ``report.json``: the same numbers and the settings.  All runs of a round
go through one pool of ``jobs`` workers.

A quick check: ``pdip-mj robustness --out /tmp/r --seeds 2 --samples 10 --params M1 --configs ofmpc:robust``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import re
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pdip_mj import controllers, paper
from pdip_mj.controllers.observer import OBSERVERS
from pdip_mj.controllers.presets import PRESETS
from pdip_mj.errors import InputError, integer, real
from pdip_mj.output_folders import check_writable_dir, writable_dir
from pdip_mj.params import UNITS, Params
from pdip_mj.progress import progress_bar
from pdip_mj.run_description import Run
from pdip_mj.sweep import BASE_RUN, MAX_RUNS, Axis, Sweep, check_preset, run_sweeps
from pdip_mj.trajectory import SUCCESS_DOC, as_band, band_text, success_doc

__all__ = ["ABSOLUTE", "DEFAULT_CONFIGS", "DEFAULT_PARAMS", "FIVE", "INNER", "SCALED", "Config", "Report"]

#: The configurations a report compares unless told otherwise.
DEFAULT_CONFIGS = ("ofmpc:paper", "ofmpc:robust", "nmpc:robust", "lqr:robust", "ofmpc+disturbance")
#: Parameters a one-at-a-time study scales by linspace(0.5, 1.5, steps) (d and lo are allowed, not default).
SCALED = ("M1", "M2", "m1", "m2", "l1", "l2", "h", "ks", "mu1", "mu2", "v1", "v2", "d", "lo")
#: Dry friction, nominal 0: its absolute range (first, last value), N or N·m.
ABSOLUTE = {"Fc1": (0.0, 0.5), "Fc2": (0.0, 0.5), "Tc1": (0.0, 0.005), "Tc2": (0.0, 0.005)}
#: What a one-at-a-time study varies by default: what a real rig gets wrong.
DEFAULT_PARAMS = ("M1", "M2", "m1", "m2", "l1", "l2", "h", "ks", "mu1", "mu2", "v1", "v2", "Fc1", "Fc2", "Tc1", "Tc2")
#: The five parameters of the robust presets' floors, which the joint Monte-Carlo draws.
FIVE = ("M1", "M2", "m1", "m2", "ks")
#: The scale range of the one-at-a-time study, and the inner range whose falls are counted apart.
SCALE_RANGE, INNER = (0.5, 1.5), (0.7, 1.3)
#: Grid steps of the mass-scale search run at once, per direction.
MASS_LOOKAHEAD = 4
FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True)
class Config:
    """A controller, optionally one of its presets and an observer: ``ofmpc:paper``, ``ofmpc+disturbance``."""

    controller: str
    preset: str | None = None
    observer: str | None = None

    def __post_init__(self) -> None:
        controllers.describe(self.controller)  # an unknown controller: InputError listing the registered ones
        if self.preset is not None:
            check_preset([self.controller], {"preset": self.preset})
        if self.observer is not None and self.observer not in OBSERVERS:
            raise InputError(f"configuration {self.text!r}: unknown observer {self.observer!r}; observers: "
                             f"{', '.join(OBSERVERS)}")

    @classmethod
    def parse(cls, text: str) -> Config:
        """``CONTROLLER[:PRESET][+OBSERVER]`` → Config (a ``module:Class`` controller takes no preset)."""
        if not isinstance(text, str) or not text.strip():
            raise InputError(f"a configuration is CONTROLLER[:PRESET][+OBSERVER], e.g. ofmpc:robust, got {text!r}")
        head, plus, observer = text.strip().partition("+")
        if plus and (not observer or "+" in observer):
            raise InputError(f"configuration {text!r}: after '+' give one observer ({', '.join(OBSERVERS)})")
        name, colon, preset = head.rpartition(":")
        known_presets = {p for presets in PRESETS.values() for p in presets}
        if not colon or not (name in controllers.available() or preset in known_presets):
            name, preset = head, ""  # no preset, or a module:Class controller
        if not name:
            raise InputError(f"configuration {text!r} names no controller")
        return cls(name, preset or None, observer or None)

    @property
    def text(self) -> str:
        return self.controller + (f":{self.preset}" if self.preset else "") + (f"+{self.observer}"
                                                                               if self.observer else "")

    @property
    def folder(self) -> str:
        """Its folder's name: the text with ':' and other awkward characters as '-'."""
        return re.sub(r"[^A-Za-z0-9_.+-]", "-", self.text)

    def run(self, base: Run) -> Run:
        """``base`` with this controller, preset and observer."""
        return base.replace(controller=self.controller, options={"preset": self.preset} if self.preset else {},
                            observer=self.observer, observer_options=None)

    def label(self) -> str:
        """How plots name it (``OfMPC + Kalman``): the built controller's label."""
        return str(self.run(Run()).make_controller().label)


def _configs(configs: str | Iterable[str | Config]) -> tuple[Config, ...]:
    items = configs.split(",") if isinstance(configs, str) else list(configs)
    out = tuple(c if isinstance(c, Config) else Config.parse(c) for c in items if not isinstance(c, str) or c.strip())
    if not out:
        raise InputError("a report needs at least one configuration")
    texts = [c.text for c in out]
    twice = sorted({t for t in texts if texts.count(t) > 1})
    if twice:
        raise InputError(f"configuration(s) {', '.join(twice)} named twice")
    return out


def _names(params: str | Iterable[str]) -> tuple[str, ...]:
    names = tuple(p.strip() for p in (params.split(",") if isinstance(params, str) else params) if p.strip())
    for name in names:
        if name not in SCALED and name not in ABSOLUTE:
            raise InputError(f"--params: {name!r} is not a parameter a report varies; those it can: "
                             f"{', '.join(SCALED + tuple(ABSOLUTE))}")
    if len(set(names)) != len(names):
        raise InputError(f"--params names a parameter twice: {','.join(names)}")
    return names


def _pct(k: int, n: int) -> str:
    return "–" if n == 0 else f"{100 * k / n:.1f} %"


@dataclasses.dataclass(frozen=True)
class Report:
    """A robustness report's settings (module docstring); `run` computes it.  Every field is checked here.

    configs: `Config` or their text.  seeds: noise seeds per case (one-at-a-time, mass scale).  samples: joint
    Monte-Carlo plants.  params: the one-at-a-time parameters.  steps: values per parameter.  spread: the joint
    draws' relative half-width.  duration (s), noise_snr_db, seed: of every run.  band (m, rad; one number or
    4), hold (s): the report's verdict.  mass_step, mass_range (low, high): the mass-scale search's grid.
    """

    configs: tuple[Config, ...] = dataclasses.field(default_factory=lambda: _configs(DEFAULT_CONFIGS))
    seeds: int = 20
    samples: int = 200
    params: tuple[str, ...] = DEFAULT_PARAMS
    steps: int = 11
    spread: float = 0.2
    duration: float = 10.0
    noise_snr_db: float = 35.0
    seed: int = 0
    band: float | tuple[float, ...] = 0.02
    hold: float = 2.0
    mass_step: float = 0.05
    mass_range: tuple[float, float] = (0.1, 3.0)

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("configs", _configs(self.configs))
        put("params", _names(self.params))
        put("seeds", integer("seeds", self.seeds, low=1))
        put("samples", integer("samples", self.samples, low=0))
        put("steps", integer("steps", self.steps, low=2))
        try:
            put("band", tuple(as_band(self.band).tolist()))
        except (TypeError, ValueError):
            raise InputError(f"band must be 1 or 4 positive numbers (m, rad), got {self.band!r}") from None
        put("mass_step", real("mass_step", self.mass_step, low=0.0, strict_low=True))
        try:
            low, high = (float(v) for v in self.mass_range)
        except (TypeError, ValueError):
            raise InputError(f"mass_range is (low, high), got {self.mass_range!r}") from None
        if not (0 < low <= 1 <= high and math.isfinite(high)):
            raise InputError(f"mass_range must satisfy 0 < low <= 1 <= high, got {self.mass_range!r}")
        put("mass_range", (low, high))
        if self.size > MAX_RUNS:
            raise InputError(f"this report is up to {self.size:,} runs ({len(self.configs)} configurations × "
                             f"({len(self.params)} parameters × {self.steps} steps × {self.seeds} seeds + "
                             f"{self.samples} joint samples + the mass-scale search)); a report is at most "
                             f"{MAX_RUNS:,}: use fewer seeds, samples, steps or parameters")
        for config in self.configs:  # every run's facts checked (duration, noise, seed, hold) before anything runs
            self._sweep(config, samples=1)

    @property
    def size(self) -> int:
        """The most runs the report may make: per configuration the one-at-a-time and joint studies, and the
        mass-scale search over its whole grid (it usually stops long before)."""
        low, high = self._mass_limits()
        return len(self.configs) * (len(self.params) * self.steps * self.seeds + self.samples
                                    + (high - low + 1) * self.seeds)

    @property
    def bounds(self) -> tuple[float, ...]:
        """The band as the 4 bounds of [x1, θ1, x2, θ2] (m, rad)."""
        return tuple(as_band(self.band).tolist())

    @property
    def base(self) -> Run:
        """What every run shares: from x̿, ``duration``, ``noise_snr_db``, stopped once lost."""
        return BASE_RUN.replace(initial_state=tuple(paper.X_BARBAR), duration=self.duration,
                                noise_snr_db=self.noise_snr_db, seed=self.seed)

    def _sweep(self, config: Config, params: tuple[Axis, ...] = (), samples: int | None = None,
               vary: tuple[str, ...] = (), plant: Params | None = None) -> Sweep:
        base = config.run(self.base)
        if plant is not None:
            base = base.replace(params=plant)
        return Sweep((config.controller,), params=params, samples=self.seeds if samples is None else samples,
                     vary=vary, spread=self.spread, base=base, band=self.band, hold=self.hold)

    def axis(self, name: str) -> Axis:
        """The one-at-a-time axis of parameter ``name``: nominal × linspace(0.5, 1.5, steps), or its absolute
        range for dry friction."""
        if name in ABSOLUTE:
            first, last = ABSOLUTE[name]
        else:
            nominal = getattr(Params(), name)
            first, last = nominal * SCALE_RANGE[0], nominal * SCALE_RANGE[1]
        return Axis((name,), (1.0,), first, last, self.steps)

    def scales(self) -> np.ndarray:
        """The one-at-a-time scales of a scaled parameter."""
        return np.array([float(f"{v:.12g}") for v in np.linspace(*SCALE_RANGE, self.steps)])

    def oat(self, config: Config, name: str) -> Sweep:
        """The one-at-a-time sweep of parameter ``name``."""
        return self._sweep(config, params=(self.axis(name),))

    def joint(self, config: Config) -> Sweep:
        """The joint Monte-Carlo sweep."""
        return self._sweep(config, samples=self.samples, vary=FIVE)

    def mass(self, config: Config, k: int) -> Sweep:
        """The mass-scale sweep at s = 1 + k · mass_step."""
        return self._sweep(config, plant=Params().scaled_masses(self.mass_scale(k)))

    def mass_scale(self, k: int) -> float:
        return round(1.0 + k * self.mass_step, 10)

    def _mass_limits(self) -> tuple[int, int]:
        """The grid's lowest and highest k inside mass_range."""
        low, high = self.mass_range
        return -math.floor((1.0 - low) / self.mass_step + 1e-9), math.floor((high - 1.0) / self.mass_step + 1e-9)

    def settings(self) -> dict:
        return {"configs": [c.text for c in self.configs], "seeds": self.seeds, "samples": self.samples,
                "params": list(self.params), "steps": self.steps, "scale_range": list(SCALE_RANGE),
                "absolute_ranges": {k: list(v) for k, v in ABSOLUTE.items() if k in self.params},
                "inner_range": list(INNER), "spread": self.spread, "joint_vary": list(FIVE),
                "duration_s": self.duration, "noise_snr_db": self.noise_snr_db, "seed": self.seed,
                "initial_state": list(paper.X_BARBAR), "band": list(self.bounds), "hold_s": self.hold,
                "success": success_doc(self.band, self.hold), "success_1cm_1s": SUCCESS_DOC,
                "mass_step": self.mass_step, "mass_range": list(self.mass_range)}

    def command(self) -> str:
        """The ``pdip-mj robustness`` command line of these settings (less --out, --jobs), numbers exact."""
        def num(x: float) -> str:  # the shortest text that reads back as the same float
            text = repr(float(x))
            return text[:-2] if text.endswith(".0") else text

        band = sorted(set(self.bounds))
        return (f"pdip-mj robustness --configs {','.join(c.text for c in self.configs)} --seeds {self.seeds} "
                f"--samples {self.samples} --params {','.join(self.params)} --steps {self.steps} "
                f"--spread {num(self.spread)} --duration {num(self.duration)} "
                f"--noise-snr-db {num(self.noise_snr_db)} --seed {self.seed} "
                f"--band {','.join(num(b) for b in (band if len(band) == 1 else self.bounds))} "
                f"--hold {num(self.hold)} --mass-step {num(self.mass_step)} "
                f"--mass-range {num(self.mass_range[0])}:{num(self.mass_range[1])}")

    def run(self, out_dir: str | os.PathLike[str], jobs: int = 1, progress: bool = True) -> dict:
        """Compute what is missing in ``out_dir``; write report.md and report.json; return the report."""
        jobs = integer("jobs", jobs, low=1)  # every argument checked before the folder is made
        out = writable_dir(check_writable_dir(out_dir))
        bar = progress_bar(0, progress, "robustness", "run")
        try:
            fixed = [(s, out / c.folder / "oat" / name) for c in self.configs for name in self.params
                     for s in [self.oat(c, name)]]
            if self.samples:
                fixed += [(self.joint(c), out / c.folder / "joint") for c in self.configs]
            low, high = self._mass_limits()
            first = {c.text: [k for k in range(-MASS_LOOKAHEAD, MASS_LOOKAHEAD + 1) if low <= k <= high]
                     for c in self.configs}
            mass: dict[str, dict[int, dict]] = {c.text: {} for c in self.configs}
            pending = [(c, k) for c in self.configs for k in first[c.text]]
            studies = fixed
            while studies or pending:  # the fixed studies and the first mass scales, then the searches' rounds
                extra = [(self.mass(c, k), self._mass_folder(out, c, k)) for c, k in pending]
                summaries = run_sweeps(studies + extra, jobs, progress=progress, plot=False, bar=bar)
                for (c, k), summary in zip(pending, summaries[len(studies):]):
                    mass[c.text][k] = summary["controllers"][c.controller]
                studies = []
                pending = [(c, k) for c in self.configs for direction in (1, -1)
                           for k in self._next(mass[c.text], direction, low, high)]
        finally:
            bar.close()
        report = self._report(out, mass, low, high)
        (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        (out / "report.md").write_text(markdown(report))
        return report

    def _mass_folder(self, out: pathlib.Path, config: Config, k: int) -> pathlib.Path:
        return out / config.folder / "mass" / f"x{self.mass_scale(k):.10g}"

    @staticmethod
    def _held(entry: dict) -> bool:
        return bool(entry["stabilised"] == entry["runs"])

    def _next(self, done: dict[int, dict], direction: int, low: int, high: int) -> list[int]:
        """The grid steps the search in ``direction`` needs next (none once it has ended)."""
        if 0 not in done:
            return [0]
        if not self._held(done[0]):
            return []
        k = direction
        while low <= k <= high:
            if k not in done:
                return [j for j in range(k, k + direction * MASS_LOOKAHEAD, direction) if low <= j <= high]
            if not self._held(done[k]):
                return []
            k += direction
        return []

    def _search(self, done: dict[int, dict], direction: int, low: int, high: int) -> dict:
        """Where the search in ``direction`` ended: the last scale that held (every grid scale from 1 to it held
        every seed), the first that did not (its counts), or the end of the range."""
        last = None
        k = 0
        while low <= k <= high and k in done and self._held(done[k]):
            last = k
            k += direction
        failed = done.get(k) if low <= k <= high else None
        return {"holds_to": None if last is None else self.mass_scale(last),
                "fails_at": self.mass_scale(k) if failed is not None else None,
                "fails": None if failed is None else {key: failed[key] for key in
                                                      ("runs", "stabilised", "stabilised_1cm_1s", "fell")},
                "range_end": failed is None and last is not None}

    def _report(self, out: pathlib.Path, mass: dict[str, dict[int, dict]], low: int, high: int) -> dict:
        configs = {}
        for c in self.configs:
            oat = {}
            for name in self.params:
                sweep = self.oat(c, name)
                rows = sweep.results(out / c.folder / "oat" / name)
                per = [rows[i * self.seeds:(i + 1) * self.seeds] for i in range(self.steps)]
                oat[name] = {"values": sweep.params[0].values.tolist(),
                             "scales": None if name in ABSOLUTE else self.scales().tolist(),
                             "nominal": getattr(Params(), name), **_counts(per)}
            entry: dict[str, Any] = {"label": c.label(), "controller": c.controller, "preset": c.preset,
                                     "observer": c.observer, "folder": c.folder, "one_at_a_time": oat,
                                     "totals": self._totals(oat)}
            if self.samples:
                rows = self.joint(c).results(out / c.folder / "joint")
                entry["joint"] = {"samples": self.samples, "spread": self.spread, "vary": list(FIVE),
                                  **{k: v[0] for k, v in _counts([rows]).items()}}
            done = mass[c.text]
            entry["mass_scale"] = {"step": self.mass_step, "range": list(self.mass_range), "seeds": self.seeds,
                                   "up": self._search(done, 1, low, high), "down": self._search(done, -1, low, high),
                                   "scales": {f"{self.mass_scale(k):.10g}": {key: done[k][key] for key in
                                                                          ("runs", "stabilised", "stabilised_1cm_1s",
                                                                           "fell")} for k in sorted(done)}}
            configs[c.text] = entry
        return {"format": FORMAT_VERSION, "command": self.command(), "settings": self.settings(), "configs": configs}

    def _totals(self, oat: dict) -> dict:
        groups = {"five": [n for n in FIVE if n in oat], "scaled": [n for n in oat if n not in ABSOLUTE],
                  "dry_friction": [n for n in oat if n in ABSOLUTE]}
        out = {}
        for group, names in groups.items():
            total: dict[str, Any] = {"params": names, "cases": 0, "runs": 0, "stabilised": 0, "stabilised_1cm_1s": 0,
                                     "fell": 0, "cases_held": 0, "fell_inner": None if group == "dry_friction" else 0}
            for name in names:
                entry = oat[name]
                for i in range(len(entry["runs"])):
                    total["cases"] += 1
                    for key in ("runs", "stabilised", "stabilised_1cm_1s", "fell"):
                        total[key] += entry[key][i]
                    total["cases_held"] += entry["stabilised"][i] == entry["runs"][i]
                    scale = entry["scales"][i] if entry["scales"] is not None else None
                    if scale is not None and INNER[0] - 1e-9 <= scale <= INNER[1] + 1e-9:
                        total["fell_inner"] += entry["fell"][i]
            out[group] = total
        return out


def _counts(groups: Sequence[Sequence[dict]]) -> dict[str, list[int]]:
    """Per group of sweep rows: runs, stabilised (the sweep's band), stabilised_1cm_1s, fell, off_rails."""
    return {"runs": [len(g) for g in groups], "stabilised": [sum(r["success"] for r in g) for g in groups],
            "stabilised_1cm_1s": [sum(r["success_1cm_1s"] for r in g) for g in groups],
            "fell": [sum(bool(r["fell"]) for r in g) for g in groups],
            "off_rails": [sum(r["off_rails_at_s"] is not None for r in g) for g in groups]}


def _table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _short_band(settings: dict) -> str:
    """The report's band in a table header: ``2 cm`` (its cart bound) when the angle bound is the same number in
    rad, else the whole band."""
    b = as_band(settings["band"])
    return f"{100 * b[0]:g} cm" if np.all(b == b[0]) else band_text(b)


def _band_words(settings: dict) -> tuple[str, str]:
    return (f"{band_text(settings['band'])} over the last {settings['hold_s']:g} s",
            "1 cm / 0.01 rad over the last 1 s")


def _mass_text(search: dict, direction: int) -> str:
    if search["holds_to"] is None:
        return "×1 does not hold"
    text = f"×{search['holds_to']:g}"
    if search["range_end"]:
        return f"{'≥' if direction > 0 else '≤'} {text} (range end)"
    return text


def _mass_detail(search: dict) -> str:
    f = search["fails"]
    if f is None:
        return "–"
    return f"×{search['fails_at']:g}: {f['stabilised']}/{f['runs']} in band, {f['fell']} fell"


def summary_table(report: dict) -> str:
    """The summary: one row per configuration (markdown)."""
    settings = report["settings"]
    rows = []
    for text, c in report["configs"].items():
        t = c["totals"]
        five, scaled = t["five"], t["scaled"]
        row = [f"`{text}`", c["label"],
               f"{_pct(five['stabilised'], five['runs'])} / {_pct(five['stabilised_1cm_1s'], five['runs'])}",
               f"{five['fell']} ({five['fell_inner']})" if five["runs"] else "–",
               f"{_pct(scaled['stabilised'], scaled['runs'])} / {_pct(scaled['stabilised_1cm_1s'], scaled['runs'])}",
               f"{scaled['fell']} ({scaled['fell_inner']})" if scaled["runs"] else "–"]
        dry = t["dry_friction"]
        row += [f"{_pct(dry['stabilised'], dry['runs'])}, {dry['fell']} fell" if dry["runs"] else "–"]
        j = c.get("joint")
        row += ([f"{_pct(j['stabilised'], j['runs'])} / {_pct(j['stabilised_1cm_1s'], j['runs'])}", str(j["fell"])]
                if j else ["–", "–"])
        m = c["mass_scale"]
        row += ["×1 does not hold" if m["up"]["holds_to"] is None else
                f"{_mass_text(m['down'], -1)} … {_mass_text(m['up'], 1)}"]
        rows.append(row)
    b = _short_band(settings)
    header = ["configuration", "controller + observer", f"one at a time, the five: in {b} / 1 cm band",
              "fell (in ×[0.7, 1.3])", f"every scaled parameter: in {b} / 1 cm", "fell (in ×[0.7, 1.3])",
              f"dry friction: in {b}", f"joint ±{100 * settings['spread']:g} %: in {b} / 1 cm", "fell",
              f"masses × s: every seed in {b}"]
    return _table(header, rows)


def markdown(report: dict) -> str:
    """report.md: the settings, the summary, then each study's tables."""
    s = report["settings"]
    wide, narrow = _band_words(s)
    x0 = ", ".join(f"{v:g}" for v in s["initial_state"][:4])
    lines = ["# Robustness report", "",
             f"`{report['command']} --out DIR`", "",
             f"Every run starts from x̿ (x1, θ1, x2, θ2 = {x0}, at rest), lasts {s['duration_s']:g} s with "
             f"{s['noise_snr_db']:g} dB noise on the measured outputs, and stops once a pendulum falls or a cart "
             "leaves the rails; each controller keeps its design model (Table I, or its preset's), only the simulated "
             "plant changes.", "",
             f"**Stabilised**: ran its whole duration, never fell, carts on the rails, and every output within "
             f"**{wide}** (the band of Figs 8–9: the report's verdict), or within {narrow} (the package "
             "default, noise-limited from x̿: ERRATA 14); both from the same runs.  **Fell**: a pendulum fell or "
             "the physics diverged.", "",
             "## Summary", "",
             f"Per configuration: the fraction of runs stabilised in each band and the falls (in parentheses: those "
             f"at scales within ×[{s['inner_range'][0]:g}, {s['inner_range'][1]:g}]).  One at a time: "
             f"{s['steps']} values × {s['seeds']} noise seeds per parameter; the five are M1, M2, m1, m2, k_s (those "
             f"of the robust presets' floors).  Joint: {s['samples']} plants.  Masses × s: the range of the grid "
             f"1 ± k·{s['mass_step']:g} (within {s['mass_range'][0]:g} … {s['mass_range'][1]:g}) over which every "
             f"scale from 1 held all {s['seeds']} seeds in the {band_text(s['band'])} band.", "",
             summary_table(report)]
    lines += ["## One parameter at a time", "",
              f"Each parameter alone, the others nominal, {s['steps']} values, {s['seeds']} noise seeds each "
              f"(seeds {s['seed']} … {s['seed'] + s['seeds'] - 1}).  Scaled parameters run nominal × "
              f"{s['scale_range'][0]:g} … {s['scale_range'][1]:g}"
              + ("; dry friction (0 in Table I, no value in the paper) runs absolute ranges, this package's choice: "
                 + ", ".join(f"{k} {v[0]:g} … {v[1]:g} {'N' if k.startswith('F') else 'N·m'}"
                             for k, v in s["absolute_ranges"].items()) if s["absolute_ranges"] else "") + "."
              + f"  Each cell: % of seeds inside the {band_text(s['band'])} band (over the last {s['hold_s']:g} s) / "
              "inside the 1 cm band (1 s); `F n`: n seeds fell; `R n`: n seeds took a cart past the rail end.", ""]
    for text, c in report["configs"].items():
        lines += [f"### `{text}`: {c['label']}", ""]
        groups: dict[tuple, list[str]] = {}
        for name, entry in c["one_at_a_time"].items():
            head = (tuple(f"×{v:g}" for v in entry["scales"]) if entry["scales"] is not None else
                    tuple(f"{v:g} {UNITS[name]}" for v in entry["values"]))
            groups.setdefault(head, []).append(name)
        for head, names in groups.items():
            rows = []
            for name in names:
                e = c["one_at_a_time"][name]
                cells = [f"{round(100 * a / n)}/{round(100 * b / n)}" + (f" F{f}" if f else "")
                         + (f" R{r}" if r else "")
                         for a, b, f, r, n in zip(e["stabilised"], e["stabilised_1cm_1s"], e["fell"], e["off_rails"],
                                                  e["runs"])]
                rows.append([name, f"{e['nominal']:g}", *cells, str(sum(e["fell"]))])
            lines += [_table(["parameter", "nominal", *head, "fell"], rows)]
        total_rows = []
        for group, title in (("five", "the five (M1, M2, m1, m2, ks)"), ("scaled", "every scaled parameter"),
                             ("dry_friction", "dry friction")):
            t = c["totals"][group]
            if t["runs"]:
                total_rows.append([title, str(t["cases"]), str(t["runs"]), _pct(t["stabilised"], t["runs"]),
                                   _pct(t["stabilised_1cm_1s"], t["runs"]), str(t["fell"]),
                                   "–" if t["fell_inner"] is None else str(t["fell_inner"]),
                                   f"{t['cases_held']}/{t['cases']}"])
        b = _short_band(s)
        lines += ["Totals:", "", _table(["parameters", "cases", "runs", f"in {b} band", "in 1 cm band", "fell",
                                          "fell in ×[0.7, 1.3]", f"cases every seed in {b}"], total_rows)]
    if s["samples"]:
        lines += ["## Joint Monte-Carlo", "",
                  f"{s['samples']} plants, each drawing {', '.join(s['joint_vary'])} as nominal × (1 + U(−"
                  f"{s['spread']:g}, {s['spread']:g})) independently, sample i with noise seed {s['seed']} + i "
                  "(`pdip-mj sweep --samples`).", "",
                  _table(["configuration", "controller + observer", "samples", f"in {_short_band(s)} band",
                          "in 1 cm band", "fell",
                          "off the rails"],
                         [[f"`{t}`", c["label"], str(c["joint"]["runs"]),
                           f"{c['joint']['stabilised']} ({_pct(c['joint']['stabilised'], c['joint']['runs'])})",
                           f"{c['joint']['stabilised_1cm_1s']} "
                           f"({_pct(c['joint']['stabilised_1cm_1s'], c['joint']['runs'])})",
                           str(c["joint"]["fell"]), str(c["joint"]["off_rails"])]
                          for t, c in report["configs"].items()])]
    lines += ["## Uniform mass scale", "",
              f"Every mass (M1, M2, m1, m2) × s, {s['seeds']} noise seeds per s, on the grid 1 ± k·{s['mass_step']:g}"
              f" within {s['mass_range'][0]:g} … {s['mass_range'][1]:g}, searched from 1 upward and downward until "
              f"a scale where not every seed is stabilised in the {band_text(s['band'])} band.  *Holds to*: every "
              "grid scale from 1 to it held every seed (one further may hold again: the search stops at the first "
              "miss).", "",
              _table(["configuration", "controller + observer", "largest s", "first miss above", "smallest s",
                      "first miss below"],
                     [[f"`{t}`", c["label"], _mass_text(c["mass_scale"]["up"], 1),
                       _mass_detail(c["mass_scale"]["up"]), _mass_text(c["mass_scale"]["down"], -1),
                       _mass_detail(c["mass_scale"]["down"])] for t, c in report["configs"].items()])]
    return "\n".join(lines)


def report_of(args: Any) -> Report:
    """The `Report` of a ``robustness`` command's arguments, every input checked."""
    try:
        low, high = (float(v) for v in args.mass_range.split(":"))
    except ValueError:
        raise InputError(f"--mass-range takes LOW:HIGH, e.g. 0.1:3, got {args.mass_range!r}") from None
    band: ArrayLike = [float(v) for v in _numbers(args.band, "--band")]
    return Report(configs=args.configs, seeds=args.seeds, samples=args.samples, params=args.params, steps=args.steps,
                  spread=args.spread, duration=args.duration, noise_snr_db=args.noise_snr_db, seed=args.seed,
                  band=tuple(np.atleast_1d(band).tolist()), hold=args.hold, mass_step=args.mass_step,
                  mass_range=(low, high))


def _numbers(text: str, flag: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"{flag} takes a number or 4 comma-separated, got {text!r}") from None
    if len(values) not in (1, 4):
        raise InputError(f"{flag} takes 1 or 4 numbers (m, rad), got {text!r}")
    return values
