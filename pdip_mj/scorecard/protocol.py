"""The scorecard's protocol: its constants (the version, the starts, the criteria, their values, normalisations
and weights) and the runs it makes of one controller on one task (`cases`); see `pdip_mj.scorecard`."""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from pdip_mj import paper
from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError, checked_arguments, integer, real
from pdip_mj.params import PHYSICS_TIMESTEP, Params
from pdip_mj.robustness.configs import ABSOLUTE
from pdip_mj.run_description import Run
from pdip_mj.tasks import SUITE, task_class

__all__ = ["CONDITIONS", "DURATION", "MODEL_PARAMETERS", "NORMALISATION", "PERFORMANCE", "PERFORMANCE_WEIGHTS",
           "PROTOCOL_VERSION", "PUSH", "QUICK", "RANDOM_SEEDS", "RIG_RANGES", "ROBUSTNESS", "ROBUSTNESS_SEED",
           "ROBUSTNESS_WEIGHTS", "SCALE_RANGE", "STANDARD", "TASKS", "Case", "Protocol", "cases"]

#: The protocol's version: every output names it, and a change of the protocol (a constant below, a start, a
#: criterion's definition) changes it.  Runs of another version are never reused.
PROTOCOL_VERSION = 1
#: The tasks a card is made for.
TASKS = ("balance", "swingup")
#: Every run's duration, s, per task (the task's default episode).
DURATION: Mapping[str, float] = types.MappingProxyType({"balance": 10.0, "swingup": 10.0})
#: The random starts of the performance runs: the task's own random start (`pdip_mj.tasks.Balance.random_start`,
#: `pdip_mj.tasks.SwingUp.random_start`) drawn with these seeds.
RANDOM_SEEDS = tuple(range(1, 9))
#: The seed of every robustness run (its sensor and force noise).
ROBUSTNESS_SEED = 0

#: The performance criteria, in order: name → what it measures (per run).
PERFORMANCE: Mapping[str, str] = types.MappingProxyType({
    "success": "the task's own verdict (pdip_mj.Trajectory.stabilised: the whole duration, never fell, carts on the "
               "rails, every output within 1 cm / 0.01 rad of the goal over the last 1 s)",
    "time": "time to settle, s (pdip_mj.Trajectory.settling_time: inside that band from then on)",
    "energy": "mechanical work of the carts' forces, J: the sum over control steps and carts of |F_j (ẋ_j(t_k) + "
              "ẋ_j(t_k+1)) / 2| T_s",
    "peak_force": "max |F_j|, N, over the run and both carts",
    "integrated_force": "integrated force, N·s: the sum over control steps of (|F_1| + |F_2|) T_s",
    "force_cost": "quadratic force cost, N²·s: the sum over control steps of (F_1² + F_2²) T_s",
    "smoothness": "force smoothness, N: the standard deviation of the changes F_j(k+1) − F_j(k), both carts pooled",
    "velocity_cost": "velocity cost: the sum over control steps of q̇ᵀq̇ T_s (m²/s and rad²/s)",
})
#: Each performance criterion's normalisation c_n, per task: a run's score is 1 − min(c / c_n, 1) if it succeeded,
#: else 0 (peak force: u_max = 5 N, the actuator's range; the others about what the paper's hard start x̿ costs a
#: built-in controller on balance, and what a swing-up costs).
NORMALISATION: Mapping[str, Mapping[str, float]] = types.MappingProxyType({
    "balance": types.MappingProxyType({"time": 5.0, "energy": 4.0, "peak_force": 5.0, "integrated_force": 10.0,
                                       "force_cost": 20.0, "smoothness": 1.0, "velocity_cost": 2.0}),
    "swingup": types.MappingProxyType({"time": 10.0, "energy": 30.0, "peak_force": 5.0, "integrated_force": 50.0,
                                       "force_cost": 200.0, "smoothness": 2.0, "velocity_cost": 150.0}),
})
#: The units of the criteria's values.
UNITS: Mapping[str, str] = types.MappingProxyType({
    "time": "s", "energy": "J", "peak_force": "N", "integrated_force": "N·s", "force_cost": "N²·s", "smoothness": "N",
    "velocity_cost": "(m²/s, rad²/s)"})
#: The weights of the overall performance score (the success is not weighted: it gates every other criterion).
PERFORMANCE_WEIGHTS: Mapping[str, float] = types.MappingProxyType({
    "time": 0.2, "energy": 0.1, "peak_force": 0.1, "integrated_force": 0.1, "force_cost": 0.1, "smoothness": 0.2,
    "velocity_cost": 0.2})

#: The robustness criteria, in order: name → what it varies.
ROBUSTNESS: Mapping[str, str] = types.MappingProxyType({
    "model": "model inaccuracies: each plant parameter alone (MODEL_PARAMETERS), the controller keeping its design "
             "model",
    "noise": "measurement noise: white Gaussian noise of this standard deviation on each measured output, m or rad",
    "force_noise": "actuator noise: white noise on each cart's applied force, N",
    "lag": "actuator response: the first-order lag of the applied force, s",
    "delay": "input delay: from the command to the force, s",
})
#: The weights of the overall robustness score: equal (each criterion is one kind of imperfection of a real rig).
ROBUSTNESS_WEIGHTS: Mapping[str, float] = types.MappingProxyType({name: 0.2 for name in ROBUSTNESS})
#: The plant parameters of the model criterion: every field of `Params` but the gravity g (not the rig's) and the
#: limits u_max and x_max (the task's, not the plant's).  J1 and J2 vary alone (m_j and l_j move them too).
MODEL_PARAMETERS = ("M1", "M2", "m1", "m2", "l1", "l2", "J1", "J2", "h", "d", "ks", "lo", "mu1", "mu2", "v1", "v2",
                    "Fc1", "Fc2", "Tc1", "Tc2")
#: The scale of the model criterion's parameters: nominal × linspace(0.5, 1.5, steps); the dry frictions, 0 in
#: Table I, over the robustness report's absolute ranges instead (`pdip_mj.robustness.ABSOLUTE`: Fc_j 0 … 0.5 N,
#: Tc_j 0 … 0.005 N·m).
SCALE_RANGE = (0.5, 1.5)
#: The ranges of the rig's effects, each the Run field it sets and (first, last) over linspace(first, last, steps).
RIG_RANGES: Mapping[str, tuple[str, float, float]] = types.MappingProxyType({
    "noise": ("noise_std", 0.0, 0.004), "force_noise": ("force_noise_std", 0.0, 0.5),
    "lag": ("actuator_tau", 0.0, 0.1), "delay": ("input_delay", 0.0, 0.1)})
#: The push of the pushed condition: 0.5 N on cart 1 throughout the run (the ``push`` scenario's).
PUSH = Disturbance((0.5, 0.0, 0.0, 0.0))
#: Each robustness value runs these conditions, per task: (start, pushed).
CONDITIONS: Mapping[str, tuple[tuple[str, bool], ...]] = types.MappingProxyType({
    "balance": (("xbarbar", False), ("xbar", True)), "swingup": (("hanging", False), ("hanging", True))})
#: The named starts.
_STARTS = {"xbar": tuple(paper.X_BAR.tolist()), "xbarbar": tuple(paper.X_BARBAR.tolist())}


@dataclasses.dataclass(frozen=True)
class Protocol:
    """How many runs a card makes: ``steps`` values per robustness criterion (21), ``random_starts`` performance
    starts of the task's random start (8, the seeds `RANDOM_SEEDS` and on), the model criterion's ``parameters``
    (`MODEL_PARAMETERS`) and the runs' ``duration`` (None: the task's, `DURATION`).  `STANDARD` is the protocol;
    any other (`QUICK`, for a first look or a test) makes a card marked as not standard, which no leaderboard
    takes."""

    steps: int = 21
    random_starts: int = len(RANDOM_SEEDS)
    parameters: tuple[str, ...] = MODEL_PARAMETERS
    duration: float | None = None

    def __new__(cls, *args: Any, **kwargs: Any) -> Protocol:
        """Unknown or repeated arguments are an `InputError`, not a TypeError."""
        checked_arguments(cls, args, kwargs)
        return super().__new__(cls)

    def __post_init__(self) -> None:
        object.__setattr__(self, "steps", integer("steps", self.steps, low=2))
        object.__setattr__(self, "random_starts", integer("random_starts", self.random_starts, low=0))
        if isinstance(self.parameters, str):
            object.__setattr__(self, "parameters", tuple(p.strip() for p in self.parameters.split(",") if p.strip()))
        parameters = tuple(self.parameters)
        unknown = sorted(set(parameters) - set(MODEL_PARAMETERS))
        if unknown or not parameters or len(set(parameters)) != len(parameters):
            raise InputError(f"parameters: each of {', '.join(MODEL_PARAMETERS)} at most once, at least one; got "
                             f"{list(parameters)}")
        object.__setattr__(self, "parameters", tuple(p for p in MODEL_PARAMETERS if p in parameters))
        if self.duration is not None:
            object.__setattr__(self, "duration", real("duration", self.duration, low=0.0, strict_low=True, unit="s"))

    @property
    def standard(self) -> bool:
        """This is the protocol (`STANDARD`), whose cards compare and join a leaderboard."""
        return self == STANDARD

    def seeds(self) -> tuple[int, ...]:
        """The seeds of the random performance starts."""
        return tuple(range(RANDOM_SEEDS[0], RANDOM_SEEDS[0] + self.random_starts))

    def as_dict(self) -> dict[str, Any]:
        """The protocol as JSON data, with its version and whether it is the standard one."""
        return {"version": PROTOCOL_VERSION, "standard": self.standard, "steps": self.steps,
                "random_starts": self.random_starts, "parameters": list(self.parameters), "duration_s": self.duration}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Protocol:
        """The inverse of `as_dict` (its version and ``standard`` are the card's to check)."""
        return cls(steps=data["steps"], random_starts=data["random_starts"], parameters=tuple(data["parameters"]),
                   duration=data["duration_s"])


STANDARD = Protocol()
#: A first look in seconds: 3 values per criterion, one random start, two model parameters (M1, ks).
QUICK = Protocol(steps=3, random_starts=1, parameters=("M1", "ks"))


class Case(NamedTuple):
    """One run of a card: its ``criterion`` (``performance`` or a robustness criterion), the ``parameter`` it
    varies (a `Params` field, or the Run field of a rig effect; None for performance), the value's ``step``
    index and ``value`` (None for performance), its ``start`` (``xbar``, ``xbarbar``, ``hanging``,
    ``random-<seed>``), whether it is ``pushed``, and the `Run`."""

    criterion: str
    parameter: str | None
    step: int | None
    value: float | None
    start: str
    pushed: bool
    run: Run


def check_task(task: object) -> str:
    if not isinstance(task, str) or task not in TASKS:
        known = ", ".join(TASKS)
        raise InputError(f"a scorecard's task is one of {known}, got {task!r}" + (
            " (a registered task the protocol does not cover)" if isinstance(task, str) and task in SUITE else ""))
    return task


def values(criterion: str, parameter: str, steps: int) -> np.ndarray:
    """The ``steps`` values of a robustness criterion's parameter: scaled or absolute for the model, the rig's
    range otherwise (a delay rounded to whole physics steps), 12 significant digits."""
    if criterion == "model":
        if parameter in ABSOLUTE:
            first, last = ABSOLUTE[parameter]
        else:
            nominal = getattr(Params(), parameter)
            first, last = nominal * SCALE_RANGE[0], nominal * SCALE_RANGE[1]
    else:
        _, first, last = RIG_RANGES[criterion]
    out = np.linspace(first, last, steps)
    if criterion == "delay":
        out = np.round(out / PHYSICS_TIMESTEP) * PHYSICS_TIMESTEP
    return np.array([float(f"{v:.12g}") for v in out])


def scales(steps: int) -> list[float]:
    """The model criterion's scales of a scaled parameter (×0.5 … ×1.5)."""
    return [float(f"{v:.12g}") for v in np.linspace(*SCALE_RANGE, steps)]


def cases(base: Run, protocol: Protocol = STANDARD) -> list[Case]:
    """Every run of the card of ``base``'s controller on ``base.task``: the performance runs, then each robustness
    criterion's (its parameters, each value, each condition), in the order of runs.csv.  ``base`` carries the
    controller, its options and observer; everything else is the protocol's."""
    task = check_task(base.task)
    duration = DURATION[task] if protocol.duration is None else protocol.duration
    common = base.replace(duration=duration, stop_on_fall=True, seed=ROBUSTNESS_SEED, params=Params(),
                          initial_state=None, disturbance=None, noise_snr_db=None, noise_std=None, input_delay=0.0,
                          actuator_tau=0.0, force_noise_std=0.0, encoder_resolution=None)
    hanging = tuple(task_class(task).nominal_start().tolist())

    def start(name: str) -> tuple[float, ...]:
        return hanging if name == "hanging" else _STARTS[name]

    out = []
    named = ("xbar", "xbarbar") if task == "balance" else ("hanging",)
    for name in named:
        out.append(Case("performance", None, None, None, name, False, common.replace(initial_state=start(name))))
    for seed in protocol.seeds():
        out.append(Case("performance", None, None, None, f"random-{seed}", False, common.replace(seed=seed)))
    for criterion in ROBUSTNESS:
        parameters = protocol.parameters if criterion == "model" else (RIG_RANGES[criterion][0],)
        for parameter in parameters:
            for step, value in enumerate(values(criterion, parameter, protocol.steps).tolist()):
                for name, pushed in CONDITIONS[task]:
                    run = common.replace(initial_state=start(name), disturbance=PUSH if pushed else None)
                    if criterion == "model":
                        run = run.replace(params=Params().replace(**{parameter: value}))
                    elif criterion == "noise":
                        run = run.replace(noise_std=value or None)  # no noise: the nominal run, shared
                    else:
                        run = run.replace(**{parameter: value})
                    out.append(Case(criterion, parameter, step, value, name, pushed, run))
    return out


def is_finite_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
