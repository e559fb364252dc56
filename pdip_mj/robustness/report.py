"""The robustness report's studies and their running: `Report` (its settings, checked; one sweep per study and
configuration; `Report.run` computes what is missing and writes report.md and report.json); see
`pdip_mj.robustness`."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pdip_mj import paper, version
from pdip_mj.errors import InputError, integer, real
from pdip_mj.frozen import freeze, plain
from pdip_mj.output_folders import REPORT, check_kind, writable_dir
from pdip_mj.params import Params
from pdip_mj.progress import progress_bar
from pdip_mj.robustness.configs import (
    ABSOLUTE,
    DEFAULT_CONFIGS,
    DEFAULT_PARAMS,
    FIVE,
    INNER,
    SCALE_RANGE,
    Config,
    parameter_names,
    parse_configs,
)
from pdip_mj.robustness.tables import markdown
from pdip_mj.run_description import EFFECTS, Run
from pdip_mj.sweep import BASE_RUN, MAX_RUNS, Axis, Sweep, run_sweeps
from pdip_mj.sweep.executors import jobs_of
from pdip_mj.trajectory import SUCCESS_DOC, as_band, success_doc

__all__ = ["FORMAT_VERSION", "MASS_LOOKAHEAD", "Report"]

#: Grid steps of the mass-scale search run at once, per direction.
MASS_LOOKAHEAD = 4
#: The version of report.json's format.
FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True)
class Report:
    """A robustness report's settings (module docstring); `run` computes it.  Every field is checked here.

    configs: `Config` or their text.  seeds: noise seeds per case (one-at-a-time, mass scale).  samples: joint
    Monte-Carlo plants.  params: the one-at-a-time parameters.  steps: values per parameter.  spread: the joint
    draws' relative half-width.  duration (s), noise_snr_db, seed: of every run.  band (m, rad; one number or
    4), hold (s): the report's verdict.  mass_step, mass_range (low, high): the mass-scale search's grid.
    rig: the rig's effects on every run's plant, as `pdip_mj.Run` fields (``{"input_delay": 0.01, ...}``; none:
    the ideal plant).  delay: the input delay every configuration is told of, s (the controllers' option).
    """

    configs: tuple[Config, ...] = dataclasses.field(default_factory=lambda: parse_configs(DEFAULT_CONFIGS))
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
    rig: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    delay: float = 0.0

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        if not isinstance(self.rig, Mapping) or set(self.rig) - set(EFFECTS):
            raise InputError(f"rig is a dict of the rig's effects ({', '.join(EFFECTS)}), got {self.rig!r}")
        put("rig", freeze("rig", self.rig))
        put("delay", real("delay", self.delay, low=0.0, unit="s"))
        put("configs", parse_configs(self.configs))
        put("params", parameter_names(self.params))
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
                                noise_snr_db=self.noise_snr_db, seed=self.seed, **plain(self.rig))

    def _sweep(self, config: Config, params: tuple[Axis, ...] = (), samples: int | None = None,
               vary: tuple[str, ...] = (), plant: Params | None = None) -> Sweep:
        base = config.run(self.base, self.delay)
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
        """The scale of every mass at step ``k`` of the masses × s search."""
        return round(1.0 + k * self.mass_step, 10)

    def _mass_limits(self) -> tuple[int, int]:
        """The grid's lowest and highest k inside mass_range."""
        low, high = self.mass_range
        return -math.floor((1.0 - low) / self.mass_step + 1e-9), math.floor((high - 1.0) / self.mass_step + 1e-9)

    def settings(self) -> dict:
        """The report's settings as JSON data: its configurations, ranges, runs, band and verdicts."""
        return {"configs": [c.text for c in self.configs], "seeds": self.seeds, "samples": self.samples,
                "params": list(self.params), "steps": self.steps, "scale_range": list(SCALE_RANGE),
                "absolute_ranges": {k: list(v) for k, v in ABSOLUTE.items() if k in self.params},
                "inner_range": list(INNER), "spread": self.spread, "joint_vary": list(FIVE),
                "duration_s": self.duration, "noise_snr_db": self.noise_snr_db, "seed": self.seed,
                "initial_state": list(paper.X_BARBAR), "band": list(self.bounds), "hold_s": self.hold,
                "success": success_doc(self.band, self.hold), "success_1cm_1s": SUCCESS_DOC,
                "mass_step": self.mass_step, "mass_range": list(self.mass_range),
                **({"rig": dataclasses.asdict(self.base.effects)} if self.rig else {}),
                **({"delay_told_s": self.delay} if self.delay else {})}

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
                f"--mass-range {num(self.mass_range[0])}:{num(self.mass_range[1])}"
                + "".join(f" --{name.replace('_', '-')} {','.join(map(num, np.atleast_1d(value)))}"
                          for name in EFFECTS if (value := getattr(self.base, name)))
                + (f" --delay {num(self.delay)}" if self.delay else ""))

    def run(self, out_dir: str | os.PathLike[str], jobs: int = 1, progress: bool = True) -> dict:
        """Compute what is missing in ``out_dir``; write report.md and report.json; return the report."""
        jobs = jobs_of(jobs)  # every argument checked before the folder is made
        out = writable_dir(check_kind(out_dir, REPORT))
        (out / REPORT).write_text(json.dumps({"format": FORMAT_VERSION, "pdip_mj": version.__version__,
                                              "command": self.command()}, indent=2) + "\n")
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
