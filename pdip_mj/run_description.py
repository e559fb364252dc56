"""`Run`: every fact of one closed-loop run, in one frozen, typed value.

The task, the controller and its options, the observer and its options, the plant `Params`, the start, the
duration, the noise, the seed and the disturbance.  The control period T_s is the controller's own ``Ts``
(an option; a controller that has none runs at the task's default, `CONTROL_TIMESTEP`).  A `Run` is checked
once, when it is made (an `InputError` names the field; the controller's options by the controller's own
checks), converts to JSON and back exactly (``Run.from_json(run.to_json()) == run``), is hashable, and is what
`pdip_mj.simulate` runs, what a scenario names, what a sweep makes for each row, what the CLI builds from its
arguments, and what ``summary.json`` holds whole (``pdip_mj.closed_loop.rerun(summary)`` simulates it again).

Names, one per fact, the same in the API, the CLI (``--initial-state``, ``--duration``, ...) and the files:
``task``, ``controller``, ``options``, ``observer``, ``observer_options``, ``params`` (the plant),
``initial_state``, ``duration`` (s), ``noise_snr_db``, ``noise_std``, ``seed``, ``disturbance``,
``stop_on_fall``, ``excitation`` (`pdip_mj.excitation`), and the rig's effects on the plant (`pdip_mj.rig`):
``input_delay`` (s), ``actuator_tau`` (s), ``force_noise_std`` (N), ``encoder_resolution`` ((m, rad)).
dm_control's task factories take two of them under dm_control's names: ``time_limit`` (the duration) and
``random`` (the seed).

A run read from a file (`Run.from_dict`, `Run.from_json`, ``rerun``) is data: it may name a registered
controller, or a ``"module:Class"`` one only with ``trust=True`` (importing a module runs its code), and its
controller is built only as that class (`pdip_mj.controllers.untrusted`).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from pdip_mj import controllers
from pdip_mj.controllers.base import as_policy
from pdip_mj.controllers.observers import OBSERVERS
from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError, checked_arguments, integer, json_data, real
from pdip_mj.excitation import Excitation
from pdip_mj.frozen import freeze, plain
from pdip_mj.model import check_integrable
from pdip_mj.params import CONTROL_TIMESTEP, DEFAULT_DURATION, OUTPUTS, Params, as_params, control_substeps
from pdip_mj.rig import RigEffects
from pdip_mj.tasks import NOISE_SNR_RANGE_DB, SUITE, check_state

if TYPE_CHECKING:  # for the annotations only
    from pdip_mj.controllers.base import Policy

__all__ = ["EFFECTS", "MAX_SEED", "MAX_STEPS", "Run", "check_duration"]

#: Keys of a controller's settings that are facts of their own in a `Run`.
_OWN_FIELDS = ("observer", "observer_options")
#: The rig's effects (`pdip_mj.rig`): fields of a `Run`, left out of `Run.to_dict` when all are zero (an ideal
#: plant's run reads, and hashes, as before they existed).
EFFECTS = tuple(f.name for f in dataclasses.fields(RigEffects))


#: The most control steps a run may have: a trajectory keeps every one in memory (~0.3 kB a step).
MAX_STEPS = 1_000_000
#: Seeds numpy's legacy generator (the tasks' ``random``) accepts.
MAX_SEED = 2**32 - 1


def check_duration(duration: float, Ts: float = CONTROL_TIMESTEP) -> float:
    """A positive whole number of control periods ``Ts``, at most `MAX_STEPS` of them, in s; else an
    `InputError` (never silently rounded)."""
    duration = real("duration", duration, low=0.0, strict_low=True, unit="s")
    if duration / Ts > MAX_STEPS:
        raise InputError(f"duration {duration:g} s is {duration / Ts:.3g} control steps of {Ts:g} s; a run keeps every "
                         f"step in memory, so at most {MAX_STEPS:,} ({MAX_STEPS * Ts:g} s at this Ts)")
    steps = round(duration / Ts)
    if steps < 1 or abs(steps * Ts - duration) > 1e-9 * max(1.0, duration):
        raise InputError(f"duration must be a whole number of control periods Ts = {Ts:g} s, "
                         f"got {duration!r} (nearest: {max(1, steps) * Ts:g} s)")
    return duration


@dataclasses.dataclass(frozen=True)
class Run:
    """One closed-loop run (module docstring).  Every field is checked here.

    name: what the run is called (a scenario's name), or None.
    task: a registered task (`pdip_mj.SUITE`).  controller: a registered controller name
    (`pdip_mj.controllers.available`).  options: its options, as `pdip_mj.controllers.make` takes them (``Ts``,
    ``N``, ``Q``, ``params`` = its design model, ...); None for a controller object that cannot be rebuilt by
    name (a plain callable), which such a run is simulated with.  observer, observer_options: its state
    estimate (`pdip_mj.controllers.observers`; None: the controller's default).  params: the plant (default
    Table I), which may differ from the design model.  initial_state: x0 = [x1, θ1, x2, θ2, ẋ1, θ̇1, ẋ2, θ̇2]
    (m, rad, m/s, rad/s), or None for the task's random start.  duration: s, a whole number of control
    periods.  noise_snr_db or noise_std: the sensors' white Gaussian noise (`pdip_mj.tasks`).  seed: of the
    random start and the noise.  disturbance: a `Disturbance`, or None.  stop_on_fall: end the run at the
    first control step where a pendulum has fallen or a cart is past the rail end.  input_delay (s, a whole
    number of 2.5 ms physics steps), actuator_tau (s), force_noise_std (N), encoder_resolution ((m, rad) or
    None): the rig's effects on the plant (`pdip_mj.rig`; all zero: the ideal plant), `effects` together.
    excitation: an `Excitation` added to the controller's command (an identification run), or None.
    """

    controller: str = "ofmpc"
    name: str | None = None
    options: Mapping[str, Any] | None = dataclasses.field(default_factory=dict)
    observer: str | None = None
    observer_options: Mapping[str, Any] | None = None
    task: str = "balance"
    params: Params = dataclasses.field(default_factory=Params)
    initial_state: tuple[float, ...] | None = None
    duration: float = DEFAULT_DURATION
    noise_snr_db: float | None = None
    noise_std: float | None = None
    seed: int = 0
    disturbance: Disturbance | None = None
    stop_on_fall: bool = False
    input_delay: float = 0.0
    actuator_tau: float = 0.0
    force_noise_std: float = 0.0
    encoder_resolution: tuple[float, float] | None = None
    excitation: Excitation | None = None

    def __new__(cls, *args: Any, **kwargs: Any) -> Run:
        """Unknown or repeated field names are an `InputError` (`pdip_mj.errors.checked_arguments`)."""
        checked_arguments(cls, args, kwargs)
        return super().__new__(cls)

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        if not isinstance(self.task, str) or self.task not in SUITE:
            raise InputError(f"unknown task {self.task!r}; tasks: {', '.join(SUITE)}")
        if self.name is not None and not isinstance(self.name, str):
            raise InputError(f"name must be text or None, got {self.name!r}")
        if not isinstance(self.controller, str) or not self.controller:
            raise InputError(f"controller must be a controller's name, got {self.controller!r}")
        if self.options is not None:
            if not isinstance(self.options, Mapping):
                raise InputError(f"options must be a dict of controller options, got {self.options!r}")
            _, known = controllers.describe(self.controller)  # an unknown name: InputError listing the known ones
            unknown = sorted(set(self.options) - set(known) | set(self.options) & set(_OWN_FIELDS))
            if unknown:
                raise InputError(f"options: controller {self.controller!r} takes no option(s) {unknown}; its options: "
                                 f"{', '.join(o for o in known if o not in _OWN_FIELDS)} (observer and "
                                 "observer_options are fields of their own)")
            put("options", freeze("options", self.options))
        if self.observer is not None and self.observer not in OBSERVERS:
            raise InputError(f"unknown observer {self.observer!r}; observers: {', '.join(OBSERVERS)}")
        if self.observer_options is not None:
            if not isinstance(self.observer_options, Mapping):
                raise InputError(f"observer_options must be a dict, got {self.observer_options!r}")
            put("observer_options", freeze("observer_options", self.observer_options))
        put("params", check_integrable(as_params(self.params)))
        if self.initial_state is not None:
            put("initial_state", tuple(check_state(self.initial_state, self.params).tolist()))
        if self.noise_snr_db is not None and self.noise_std is not None:
            raise InputError("give noise_snr_db or noise_std, not both")
        if self.noise_snr_db is not None:
            low, high = NOISE_SNR_RANGE_DB
            put("noise_snr_db", real("noise_snr_db", self.noise_snr_db, low=low, high=high, unit="dB"))
            if self.initial_state is not None and not any(self.initial_state[:len(OUTPUTS)]):
                raise InputError("noise_snr_db is relative to the initial output's power, which is zero here; "
                                 "give noise_std instead")
        if self.noise_std is not None:
            put("noise_std", real("noise_std", self.noise_std, low=0.0, unit="m or rad"))
        put("seed", integer("seed", self.seed, low=0))
        if self.seed > MAX_SEED:
            raise InputError(f"seed must be <= 2**32 - 1 = {MAX_SEED} (numpy's seed range), got {self.seed}")
        if self.disturbance is not None and not isinstance(self.disturbance, Disturbance):
            raise InputError(f"disturbance must be a pdip_mj.Disturbance, got {type(self.disturbance).__name__}")
        if isinstance(self.excitation, Mapping):
            put("excitation", Excitation(**self.excitation))
        if self.excitation is not None and not isinstance(self.excitation, Excitation):
            raise InputError(f"excitation must be a pdip_mj.excitation.Excitation, got "
                             f"{type(self.excitation).__name__}")
        if not isinstance(self.stop_on_fall, bool):
            raise InputError(f"stop_on_fall must be True or False, got {self.stop_on_fall!r}")
        for name, value in dataclasses.asdict(self.effects).items():  # checked, the delay as whole steps
            put(name, value)
        Ts = self.Ts
        put("duration", check_duration(self.duration, CONTROL_TIMESTEP if Ts is None else Ts))
        if self.options is not None:  # the controller's own checks of its options, once per set of them
            controllers.check(self.controller, self.options, self.observer, self.observer_options)

    @property
    def Ts(self) -> float | None:
        """The control period, s: the ``Ts`` option, else the controller's default (None: the task's default,
        or, without ``options``, the controller object's own)."""
        if self.options is None:
            return None
        Ts = self.options.get("Ts")
        if Ts is None:
            Ts = controllers.describe(self.controller)[1].get("Ts")
        if Ts is None:
            return None
        control_substeps(Ts)
        return float(Ts)

    def replace(self, **changes: Any) -> Run:
        """A copy with some fields changed, checked again."""
        return dataclasses.replace(self, **changes)

    def make_controller(self) -> Policy:
        """The controller this run names, built with its options (`pdip_mj.controllers.make`), as a `Policy`."""
        if self.options is None:
            raise InputError(f"this run's controller {self.controller!r} was an object that cannot be rebuilt by "
                             "name (no options recorded); simulate it with that object")
        options = {k: (v if k == "params" else plain(v)) for k, v in self.options.items()}
        if self.observer is not None:
            options["observer"] = self.observer
        if self.observer_options is not None:
            options["observer_options"] = plain(self.observer_options)
        if "params" in options:
            options["params"] = as_params(options["params"])
        return as_policy(controllers.make(self.controller, **options))

    def task_kwargs(self) -> dict:
        """The keyword arguments of the task's factory (`pdip_mj.load`): the run's facts, under dm_control's
        names where it has them (``time_limit``, ``random``)."""
        return {"time_limit": self.duration, "params": self.params,
                "initial_state": None if self.initial_state is None else np.array(self.initial_state),
                "random": self.seed, "noise_snr_db": self.noise_snr_db, "noise_std": self.noise_std,
                "disturbance": self.disturbance, **{name: getattr(self, name) for name in EFFECTS}}

    @property
    def effects(self) -> RigEffects:
        """The rig's effects on the plant (`pdip_mj.rig.RigEffects`)."""
        return RigEffects(*(getattr(self, name) for name in EFFECTS))

    def to_dict(self) -> dict:
        """Plain JSON types: `Params` as their fields, a `Disturbance` as `Disturbance.as_dict`; the rig's
        effects only when one is not zero, the excitation only when there is one."""
        out = {}
        ideal = not self.effects.any
        for field in dataclasses.fields(self):
            if ideal and field.name in EFFECTS or field.name == "excitation" and self.excitation is None:
                continue
            value = getattr(self, field.name)
            if isinstance(value, Params):
                value = dataclasses.asdict(value)
            elif isinstance(value, (Disturbance, Excitation)):
                value = value.as_dict()
            out[field.name] = plain(value)
        return out

    @classmethod
    def from_dict(cls, data: Mapping, trust: bool = False) -> Run:
        """The inverse of `to_dict` (``from_dict(r.to_dict()) == r``); unknown keys are refused.  A
        ``"module:Class"`` controller that is not registered is refused unless ``trust`` (module docstring)."""
        with controllers.untrusted(trust):
            try:
                return cls._from_dict(data)
            except RecursionError:
                raise InputError("a run's fields are nested too deep to read") from None

    @classmethod
    def _from_dict(cls, data: Mapping) -> Run:
        if not isinstance(data, Mapping):
            raise InputError(f"a run is a JSON object of its fields, got {type(data).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise InputError(f"unknown run field(s) {unknown}; fields are {', '.join(names)}")
        values = dict(data)
        if isinstance(values.get("params"), Mapping):
            values["params"] = Params(**values["params"])
        if isinstance(values.get("disturbance"), Mapping):
            values["disturbance"] = Disturbance(**values["disturbance"])
        if isinstance(values.get("initial_state"), list):
            values["initial_state"] = tuple(values["initial_state"])
        options = values.get("options")
        if isinstance(options, Mapping) and isinstance(options.get("params"), Mapping):
            values["options"] = {**options, "params": Params(**options["params"])}
        return cls(**values)

    def to_json(self, **dumps: Any) -> str:
        return json.dumps(self.to_dict(), **dumps)

    @classmethod
    def from_json(cls, text: str | bytes, trust: bool = False) -> Run:
        """`from_dict` of the JSON ``text``; text that is not JSON is an `InputError` saying where it breaks."""
        return cls.from_dict(json_data(text, "a run is a JSON object of its fields; this text"), trust)
