"""What can be fitted: each parameter as a `mujoco.sysid.Parameter` with its bounds, its scale and its spec
modifier, and the model of a `mujoco.sysid.ParameterDict` (`ModelBuilder`).

The names are the `pdip_mj.Params` fields (``M1``, ``ks``, ``Fc1`` …) plus ``gain`` (the actuators' gear: the
force per unit of the logged command, 1 for a log in N) and ``delay`` (the input delay, `pdip_mj.Run`'s
``input_delay``; inside the fit it counts physics steps).  A pendulum's inertia about its centre of mass keeps
its start ratio to m l² (the paper's 4/3, ERRATA 2) when its mass or length is fitted.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

import mujoco
import numpy as np

from pdip_mj.errors import InputError
from pdip_mj.identification.toolbox import sysid
from pdip_mj.model import build_spec
from pdip_mj.params import Params

__all__ = ["CORE", "DEFAULT_FIT", "FIX_PRIORITY", "PARAMETERS", "ModelBuilder", "Spec", "check_fit",
           "make_parameters", "to_params"]


@dataclasses.dataclass(frozen=True)
class Spec:
    """One fittable parameter.  relative: its bounds (``low``, ``high``) and scale are multiples of its start
    value; else they are absolute, ``scale`` its typical size (the optimiser's unit, and the reference of a
    value near 0).  unit: its unit.  what: what it is."""

    name: str
    relative: bool
    low: float
    high: float
    scale: float
    unit: str
    what: str


#: Every parameter a fit may free (``fit=[...]``, ``--fit``).
PARAMETERS: dict[str, Spec] = {s.name: s for s in (
    Spec("M1", True, 0.4, 2.5, 1.0, "kg", "cart 1 mass"),
    Spec("M2", True, 0.4, 2.5, 1.0, "kg", "cart 2 mass"),
    Spec("m1", True, 0.4, 2.5, 1.0, "kg", "pendulum 1 mass"),
    Spec("m2", True, 0.4, 2.5, 1.0, "kg", "pendulum 2 mass"),
    Spec("l1", True, 0.5, 2.0, 1.0, "m", "pivot to centre of mass of pendulum 1"),
    Spec("l2", True, 0.5, 2.0, 1.0, "m", "pivot to centre of mass of pendulum 2"),
    Spec("ks", True, 0.4, 2.5, 1.0, "N/m", "spring stiffness"),
    Spec("mu1", False, 0.0, 0.05, 0.002, "N·s/m", "viscous friction of cart 1"),
    Spec("mu2", False, 0.0, 0.05, 0.002, "N·s/m", "viscous friction of cart 2"),
    Spec("v1", False, 0.0, 0.02, 0.001, "N·m·s/rad", "viscous friction at pivot 1"),
    Spec("v2", False, 0.0, 0.02, 0.001, "N·m·s/rad", "viscous friction at pivot 2"),
    Spec("Fc1", False, 0.0, 1.0, 0.1, "N", "dry friction of cart 1"),
    Spec("Fc2", False, 0.0, 1.0, 0.1, "N", "dry friction of cart 2"),
    Spec("Tc1", False, 0.0, 0.05, 0.002, "N·m", "dry friction at pivot 1"),
    Spec("Tc2", False, 0.0, 0.05, 0.002, "N·m", "dry friction at pivot 2"),
    Spec("gain", True, 0.5, 2.0, 1.0, "N per unit", "input gain: force per unit of the logged command"),
    Spec("delay", False, 0.0, 0.1, 0.025, "s", "input delay: the command logged at t acts from t + delay"),
)}
#: What a fit frees unless told otherwise: what a rig differs in (the lengths, pivot dry frictions and the gain
#: only on request: a gain is degenerate with a common scale of every mass, spring and friction).
DEFAULT_FIT = ("M1", "M2", "m1", "m2", "ks", "mu1", "mu2", "v1", "v2", "Fc1", "Fc2", "delay")
#: Fitted first, before the identifiability screen: what every rig differs in.
CORE = ("M1", "M2", "ks", "Fc1", "Fc2")
#: Which member of a pair the data cannot tell apart is fixed (the one a user can measure on the bench: weigh
#: a pendulum, measure a rod, calibrate the amplifier), the earlier first.
FIX_PRIORITY = ("gain", "l1", "l2", "m1", "m2", "Tc1", "Tc2", "mu1", "mu2", "v1", "v2", "Fc1", "Fc2", "ks", "M1",
                "M2")
#: Dry frictions start off their bound 0 (a start exactly at a bound stalls the trust region there), N or N·m.
_DRY_START = {"Fc1": 0.05, "Fc2": 0.05, "Tc1": 0.001, "Tc2": 0.001}


def check_fit(fit: Iterable[str] | str) -> tuple[str, ...]:
    """The names to fit (a list or comma-separated text), each known and given once, else an `InputError`."""
    names = [n.strip() for n in fit.split(",")] if isinstance(fit, str) else list(fit)
    if not all(isinstance(n, str) for n in names):
        raise InputError(f"fit names parameters, got {fit!r}")
    names = [n for n in names if n]
    if not names:
        raise InputError(f"fit needs at least one parameter; parameters: {', '.join(PARAMETERS)}")
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        raise InputError(f"cannot fit {', '.join(map(repr, unknown))}; parameters: {', '.join(PARAMETERS)}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"fit names {', '.join(twice)} twice")
    return tuple(names)


def _modifier(name: str) -> Any:
    """The `mujoco.sysid` modifier ``(MjSpec, Parameter) -> None`` writing parameter ``name`` into a spec."""
    j = name[-1]

    def modify(spec: mujoco.MjSpec, parameter: Any) -> None:
        value = float(parameter.value[0])
        kind = name[:-1]
        if kind == "M":
            spec.body(f"cart{j}").mass = value
        elif kind == "m":
            spec.body(f"pole{j}").mass = value
        elif kind == "l":
            spec.body(f"pole{j}").ipos = [0, 0, value]
        elif name == "ks":
            spec.tendon("spring").stiffness = [value, 0, 0]
        elif kind == "mu":
            spec.joint(f"x{j}").damping = [value, 0, 0]
        elif kind == "v":
            spec.joint(f"theta{j}").damping = [value, 0, 0]
        elif kind == "Fc":
            spec.joint(f"x{j}").frictionloss = value
        elif kind == "Tc":
            spec.joint(f"theta{j}").frictionloss = value
        elif name == "gain":
            for actuator in ("u1", "u2"):
                spec.actuator(actuator).gear = [value, 0, 0, 0, 0, 0]

    return None if name == "delay" else modify


def start_value(name: str, start: Params, delay_steps: float) -> float:
    """A parameter's start value: the `Params` field, gain 1, the delay in physics steps."""
    if name == "gain":
        return 1.0
    if name == "delay":
        return float(delay_steps)
    return float(getattr(start, name))


def make_parameters(start: Params, free: Iterable[str], delay_steps: float, max_delay_steps: float,
                    values: Mapping[str, float] | None = None) -> Any:
    """A `mujoco.sysid.ParameterDict` of every parameter (`PARAMETERS`), those in ``free`` free and the others
    frozen, at ``values`` where given, else at their start (a free dry friction at 0 starts at `_DRY_START`);
    the delay in physics steps, bounded by ``max_delay_steps``."""
    free = set(free)
    values = dict(values or {})
    parameters = sysid().ParameterDict()
    for name, spec in PARAMETERS.items():
        nominal = start_value(name, start, delay_steps)
        if spec.relative:
            low, high = spec.low * nominal, spec.high * nominal
        elif name == "delay":
            low, high = 0.0, float(max_delay_steps)
        else:
            low, high = spec.low, max(spec.high, 4.0 * nominal)
        value = values.get(name, nominal)
        if name in free and name not in values and name in _DRY_START and value < _DRY_START[name]:
            value = _DRY_START[name]
        parameter = sysid().Parameter(name, nominal=nominal, min_value=low, max_value=high, frozen=name not in free,
                                    modifier=_modifier(name))
        parameter.value = np.atleast_1d(float(np.clip(value, low, high)))
        parameters.add(parameter)
    return parameters


def scale_of(name: str, parameters: Any) -> float:
    """The optimiser's unit of parameter ``name``: its start value if relative, else `Spec.scale`."""
    spec = PARAMETERS[name]
    if spec.relative:
        return abs(float(parameters[name].nominal[0])) or 1.0
    return spec.scale


def inertia_ratio(params: Params, j: str) -> float:
    """J_j / (m_j l_j²) of pendulum ``j`` ("1" or "2"): 4/3 for Table I (ERRATA 2), kept when m_j or l_j is
    fitted."""
    return float(getattr(params, f"J{j}")) / (getattr(params, f"m{j}") * getattr(params, f"l{j}") ** 2)


class ModelBuilder:
    """The `mujoco.sysid.BuildModelFn` of this plant: the start `Params`' spec without its visuals (what
    `mujoco.sysid.remove_visuals` does), every parameter's modifier applied
    (`mujoco.sysid.apply_param_modifiers_spec`), each pendulum's inertia kept at its start ratio to m l², then
    compiled (about 1 ms)."""

    def __init__(self, start: Params) -> None:
        self.start = start
        # mujoco.sysid.remove_visuals(spec) copies the spec first, which MuJoCo 4.2 cannot do for this one
        # (RuntimeError "Caught an unknown exception!", then a crash at exit): the same discard on a fresh spec.
        self.spec = build_spec(start)
        self.spec.discard_visual()
        self.ratio = {j: inertia_ratio(start, j) for j in "12"}

    def __call__(self, parameters: Any) -> mujoco.MjModel:
        """The model of ``parameters``: the start spec with their modifiers applied, each pendulum's inertia at
        its start ratio to m l², compiled."""
        spec = sysid().apply_param_modifiers_spec(parameters, self.spec)
        for j in "12":
            J = self.ratio[j] * float(parameters[f"m{j}"].value[0]) * float(parameters[f"l{j}"].value[0]) ** 2
            spec.body(f"pole{j}").inertia = [J, J, min(1e-6, J)]
        try:
            return spec.compile()
        except ValueError as error:
            raise InputError(f"MuJoCo cannot build the model for these parameters: {error}") from None


def to_params(parameters: Any, start: Params) -> Params:
    """The plant of ``parameters`` as `Params` in the logged command's units: the fields fitted or fixed, the
    inertias at their start ratio, and a gain g ≠ 1 folded in (every mass, inertia, spring and friction divided
    by g gives the same motion for the same command: the equations of motion are homogeneous in them)."""
    fields = {name: float(parameters[name].value[0]) for name in PARAMETERS if name not in ("gain", "delay")}
    for j in "12":
        fields[f"J{j}"] = inertia_ratio(start, j) * fields[f"m{j}"] * fields[f"l{j}"] ** 2
    gain = float(parameters["gain"].value[0])
    if gain != 1.0:
        for name in ("M1", "M2", "m1", "m2", "J1", "J2", "ks", "mu1", "mu2", "v1", "v2", "Fc1", "Fc2", "Tc1", "Tc2"):
            fields[name] /= gain
    return start.replace(**fields)
