"""What a sweep is: its axes (`Axis`), its rows, one `Point` and one `pdip_mj.Run` each, made one at a time,
checked and bounded (`MAX_RUNS`), and its description as sweep.json holds it (`SweepGrid.spec`).
Running it and its files are `pdip_mj.sweep.running` and `pdip_mj.sweep.storage`; see `pdip_mj.sweep`."""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import math
from collections.abc import Iterable, Iterator, Mapping
from typing import Any, NamedTuple, Self

import numpy as np

from pdip_mj import controllers, version
from pdip_mj.controllers.presets import PRESETS, preset_options
from pdip_mj.errors import InputError, integer, real
from pdip_mj.frozen import freeze, plain
from pdip_mj.params import STATES, Params
from pdip_mj.run_description import Run
from pdip_mj.sweep.executors import controller_of
from pdip_mj.tasks import task_class
from pdip_mj.trajectory import SETTLING_BAND, STEADY_WINDOW, SUCCESS_DOC, as_band, success_doc

__all__ = ["BASE_RUN", "CONTROLLER_AXES", "DEFAULT_VARY", "FORMAT_VERSION", "MAX_RUNS", "PARAMETERS", "RIG_AXES",
           "Axis", "Point", "SweepGrid", "check_preset"]

#: Fields of `Params` a parameter axis or a Monte-Carlo draw may set (J1, J2 follow m and l).
PARAMETERS = tuple(f.name for f in dataclasses.fields(Params) if f.name not in ("J1", "J2"))
#: The rig's effects a parameter axis may set (`pdip_mj.rig`; the encoder's two steps are set with
#: ``--encoder-resolution``), and the controller's option a parameter axis may set: ``delay``, what the
#: controller is told (linked to the plant's: ``--param input_delay,delay=0:0.15:7``).
RIG_AXES, CONTROLLER_AXES = ("input_delay", "actuator_tau", "force_noise_std"), ("delay",)
#: What a Monte-Carlo study varies unless told otherwise.
DEFAULT_VARY = ("M1", "M2", "m1", "m2", "ks")
#: The version of sweep.json's format: a folder of another is refused.
FORMAT_VERSION = 4
#: The most runs one sweep (or one `pdip_mj.sweep.run_sweeps` call, a robustness report's round) may have:
#: runs.jsonl's finished rows are read into memory to write results.csv (~1 kB each), and at ~100 runs/s on 2
#: cores this is ~15 min.
MAX_RUNS = 100_000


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
        """The axis's states or parameters as ``--axis`` names them, a minus for each negated one."""
        return ",".join(("-" if s < 0 else "") + n for n, s in zip(self.names, self.signs))

    @functools.cached_property
    def values(self) -> np.ndarray:
        """linspace(start, stop, count), rounded to 12 significant digits (0.1, not 0.09999999999999998);
        read-only, computed once."""
        values = np.array([float(f"{v:.12g}") for v in np.linspace(self.start, self.stop, self.count)])
        values.flags.writeable = False
        return values

    def text(self) -> str:
        """The axis as ``--axis`` takes it back: ``NAME=START:STOP:COUNT``."""
        return f"{self.label}={self.start!r}:{self.stop!r}:{self.count}"


class Point(NamedTuple):
    """What one row of a sweep sets: its controller, start x0 (8 states), the plant fields its axes and draws
    set (`Params` fields, the rig's effects, the controller's ``delay``), its seed, its ``inputs`` (the values
    of `Sweep.columns`) and ``key`` (them as JSON text)."""

    controller: str
    state: tuple[float, ...]
    plant: dict[str, float]
    seed: int
    inputs: list
    key: str


#: The facts every run of a sweep shares unless told otherwise: 8 s from the task's nominal start, stopped
#: once lost.
BASE_RUN = Run(duration=8.0, stop_on_fall=True)


#: The facts every run of a sweep shares unless told otherwise: 8 s from the task's nominal start, stopped
#: once lost.
BASE_RUN = Run(duration=8.0, stop_on_fall=True)


@dataclasses.dataclass(frozen=True)
class SweepGrid:
    """What a sweep runs: controllers × the grid of ``axes`` (states) × ``params`` (plant) × ``samples``; see
    `pdip_mj.sweep`, whose `pdip_mj.sweep.Sweep` adds running it and reading its results.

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
            controller_of(run)  # and each controller built: a bad option fails now, not in a worker

    @property
    def size(self) -> int:
        """The number of runs, controllers × the counts of the axes × samples (at least 1)."""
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
              params: Iterable[str | Axis] | tuple[Axis, ...] = (), **fields: Any) -> Self:
        """The sweep of the text forms: controllers and ``vary`` as comma-separated names, axes as
        ``NAME=START:STOP:COUNT`` (or `Axis`); the other keywords are `Sweep` fields (``samples``, ``vary``,
        ``spread``, each defaulting to the field's default) or the facts of `BASE_RUN` to change, under
        the names of `Run` (``duration``, ``initial_state``, ``observer``, ``noise_snr_db``, ``seed``, ...;
        None keeps the base's)."""
        names = tuple(controllers.split(",")) if isinstance(controllers, str) else tuple(controllers)
        names = tuple(n.strip() for n in names if n.strip())
        axes = tuple(a if isinstance(a, Axis) else Axis.parse(a, STATES, "state") for a in axes)
        params = tuple(a if isinstance(a, Axis) else Axis.parse(a, PARAMETERS + RIG_AXES + CONTROLLER_AXES,
                                                                "parameter") for a in params)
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
        once a preset changed), and the pdip-mj version that runs it (a record, which
        `pdip_mj.sweep.storage.check_folder` ignores)."""
        preset = (self.base.options or {}).get("preset")
        presets = ({name: preset_options(name, preset) for name in self.controllers} if preset is not None else {})
        spec = {"format": FORMAT_VERSION, "pdip_mj": version.__version__, "controllers": list(self.controllers),
                "axes": [a.text() for a in self.axes], "params": [a.text() for a in self.params],
                "samples": self.samples, "vary": list(self.vary) if self.samples else [],
                "spread": self.spread if self.samples else None, "base": self.base.to_dict(),
                "presets": presets, "band": list(self.bounds), "hold": self.window,
                "success": success_doc(self.band, self.window), "success_1cm_1s": SUCCESS_DOC}
        if self.controller_options:  # a key of its own only when used, so that older folders still resume
            spec["controller_options"] = plain(self.controller_options)
        if preset is not None and self._told_a_delay():  # the delayed design of the preset, also only when used
            spec["delayed_presets"] = {name: preset_options(name, preset, delayed=True) for name in self.controllers}
        return dict(json.loads(json.dumps(spec, default=_jsonable)))  # as sweep.json reads back

    def _told_a_delay(self) -> bool:
        """Whether a row's controller may be told a delay (a ``delay`` axis, or a ``delay`` option of the base's
        or of one controller's), and so run its preset's delayed design (`preset_options` ``delayed``)."""
        options = [self.base.options or {}, *self.controller_options.values()]
        return any("delay" in a.names for a in self.params) or any(o.get("delay", 0.0) != 0 for o in options)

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
        own = {**self.controller_options.get(point.controller, {}),
               **{k: v for k, v in point.plant.items() if k in CONTROLLER_AXES}}
        options = base.options if not own else {**(base.options or {}), **own}
        plant = {k: v for k, v in point.plant.items() if k in PARAMETERS}
        effects = {k: v for k, v in point.plant.items() if k in RIG_AXES}
        run = base.replace(controller=point.controller, options=options, initial_state=point.state,
                           params=base.params.replace(**plant), seed=point.seed, **effects)
        return {"run": run, "inputs": point.inputs, "key": point.key, "band": list(self.bounds), "hold": self.window}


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
