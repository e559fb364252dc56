"""Physical parameters of the parallel-type double inverted pendulum: the one source of every constant.

Symbols follow the paper (Table I).  SI units throughout: m, kg, s, N, rad.

Conventions (paper Fig. 1, ERRATA 1), stated once for the whole package:

* generalised coordinates ``q = [x1, θ1, x2, θ2]`` (the MuJoCo ``qpos`` order), state ``x = [q, q̇]``;
* ``x_j`` is cart j's displacement from the rail centre, positive towards +x;
* ``θ_j`` is pendulum j's angle from the upright; positive θ tips the pendulum towards −x, so its centre
  of mass is at ``(x_j − l_j sin θ_j, l_j cos θ_j)`` above the pivot;
* the inputs ``u = [u1, u2]`` are forces on the carts in N (the paper's "voltage", ERRATA 4), |u_j| ≤ u_max;
* the outputs ``y = [x1, θ1, x2, θ2] = q`` (ERRATA 8): the carts are outputs `CART_OUTPUTS`, the pendulums
  `POLE_OUTPUTS`.

The names below are the MJCF's joint and actuator names and the columns of every table the package writes.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import types
from collections.abc import Mapping
from typing import Any

from pdip_mj.errors import InputError, checked_arguments, json_data, read_text, real

__all__ = ["ACTUATORS", "CART_OUTPUTS", "CONTROL_TIMESTEP", "DEFAULT_DURATION", "OUTPUTS", "PHYSICS_TIMESTEP",
           "POLE_OUTPUTS", "STATES", "UNITS", "Params", "as_params", "control_substeps"]

#: Physics step of the MuJoCo plant, s (RK4; see docs/model.md, "Integrator and timestep").
PHYSICS_TIMESTEP = 0.0025
#: Control period T_s of the paper's experiments (Section IV), s: the tasks' default, and the controllers'.
CONTROL_TIMESTEP = 0.05
#: Length of a run (and of a task's episode) unless one is given, s.
DEFAULT_DURATION = 10.0

#: Generalised coordinates q in ``qpos`` order: the MJCF joint names, and the outputs y.
OUTPUTS = ("x1", "theta1", "x2", "theta2")
#: The 8 states x = [q, q̇].
STATES = OUTPUTS + tuple(f"{name}_dot" for name in OUTPUTS)
#: Indices in y (and in q) of the cart positions x1, x2 and of the pendulum angles θ1, θ2.
CART_OUTPUTS, POLE_OUTPUTS = (0, 2), (1, 3)
#: Actuator names: u_j is the force on cart j.
ACTUATORS = ("u1", "u2")


@dataclasses.dataclass(frozen=True)
class Params:
    """Plant parameters; the defaults are the paper's Table I.

    Friction follows eq. (10), which models both frictions as viscous (ERRATA 3): a force ``-mu_j ẋ_j``
    on cart j and a torque ``-v_j θ̇_j`` at pivot j.  Dry (Coulomb) friction is an extension, off by
    default: at most ``Fc_j`` N on cart j and ``Tc_j`` N·m at pivot j.

    ``J_j`` is pendulum j's inertia about its centre of mass along the hinge; it defaults to the paper's
    ``4/3 m_j l_j²`` (ERRATA 2), so the inertia about the pivot is ``7/3 m_j l_j²``.

    Raises:
      InputError: a field is not a finite number, or is not positive where physics demands it.
    """

    M1: float = 1.096  # cart 1 mass, kg
    M2: float = 1.096  # cart 2 mass, kg
    m1: float = 0.109  # pendulum 1 mass, kg
    m2: float = 0.109  # pendulum 2 mass, kg
    l1: float = 0.25  # pivot to centre of mass of pendulum 1, m
    l2: float = 0.25  # pivot to centre of mass of pendulum 2, m
    h: float = 0.4  # pivot to spring end A (on pendulum 1) and B (on pendulum 2), m
    d: float = 0.187  # distance between the slide rails, m
    ks: float = 24.5  # spring stiffness, N/m
    lo: float = 0.181  # unstrained spring length, m
    g: float = 9.81  # gravity, m/s²
    mu1: float = 0.002  # viscous friction of cart 1 on its rail, N·s/m
    mu2: float = 0.002  # viscous friction of cart 2 on its rail, N·s/m
    v1: float = 0.001  # viscous friction at pivot 1, N·m·s/rad
    v2: float = 0.001  # viscous friction at pivot 2, N·m·s/rad
    J1: float | None = None  # inertia of pendulum 1 about its centre of mass, kg·m²; None: 4/3 m1 l1²
    J2: float | None = None  # inertia of pendulum 2 about its centre of mass, kg·m²; None: 4/3 m2 l2²
    Fc1: float = 0.0  # dry friction force limit on cart 1, N
    Fc2: float = 0.0  # dry friction force limit on cart 2, N
    Tc1: float = 0.0  # dry friction torque limit at pivot 1, N·m
    Tc2: float = 0.0  # dry friction torque limit at pivot 2, N·m
    u_max: float = 5.0  # input limit |u_j|, N
    x_max: float = 1.0  # rail half-length: |x_j| ≤ x_max, m

    _POSITIVE = ("M1", "M2", "m1", "m2", "l1", "l2", "h", "d", "ks", "lo", "g", "J1", "J2", "u_max", "x_max")

    def __new__(cls, *args: Any, **kwargs: Any) -> Params:
        """Unknown or repeated field names are an `InputError` (`pdip_mj.errors.checked_arguments`)."""
        checked_arguments(cls, args, kwargs)
        return super().__new__(cls)

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if value is None and field.name in ("J1", "J2"):
                continue
            value = real(f"Params.{field.name}", value, low=0.0, strict_low=field.name in self._POSITIVE)
            object.__setattr__(self, field.name, value)
        for j in "12":
            if getattr(self, "J" + j) is None:
                object.__setattr__(self, "J" + j, 4.0 / 3.0 * getattr(self, "m" + j) * getattr(self, "l" + j) ** 2)

    def replace(self, **changes: float | None) -> Params:
        """A copy with some fields changed (``J1``/``J2`` are recomputed unless given)."""
        values = dataclasses.asdict(self)
        for j in "12":
            if "J" + j not in changes and ("m" + j in changes or "l" + j in changes):
                values["J" + j] = None
        unknown = set(changes) - set(values)
        if unknown:
            raise InputError(f"unknown Params field(s) {sorted(unknown)}; fields are {sorted(values)}")
        values.update(changes)
        return Params(**values)

    def to_json(self, **dumps: Any) -> str:
        """Every field as JSON (``Params.from_json(p.to_json()) == p``); what ``params.json`` holds."""
        return json.dumps(dataclasses.asdict(self), **dumps)

    @classmethod
    def from_json(cls, text: str | bytes) -> Params:
        """The `Params` of a JSON object of fields (`to_json`; a fitted ``params.json`` of ``pdip-mj identify``).
        The text is data: reading it runs nothing.  Fields not given keep Table I's; text that is not JSON, a
        value that is not an object, an unknown field or a bad value is an `InputError`."""
        data = json_data(text, "a Params is a JSON object of its fields; this text")
        if not isinstance(data, Mapping):
            raise InputError(f"a Params is a JSON object of its fields, got {type(data).__name__}")
        return cls(**data)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> Params:
        """`from_json` of the file at ``path`` (``--params``, ``--design-params``); a file that cannot be read
        is an `InputError` naming it."""
        path = pathlib.Path(path)
        text = read_text(path)
        try:
            return cls.from_json(text)
        except InputError as error:
            raise InputError(f"{str(path)!r}: {error}") from None

    def scaled_masses(self, factor: float) -> Params:
        """The same plant with every mass (carts and pendulums) multiplied by ``factor`` (> 0).

        >>> heavy = Params().scaled_masses(1.2)
        >>> round(heavy.M1 / Params().M1, 12), heavy.ks == Params().ks
        (1.2, True)
        """
        factor = real("scaled_masses factor", factor, low=0.0, strict_low=True)
        return self.replace(M1=self.M1 * factor, M2=self.M2 * factor, m1=self.m1 * factor, m2=self.m2 * factor)


#: The unit of every state (`STATES`), every `Params` field, the rig's effects (`pdip_mj.rig`) and the controllers'
#: ``delay``, as figures label their axes: the one table of them (the comments on the fields above say the same).
UNITS: Mapping[str, str] = types.MappingProxyType({
    "x1": "m", "theta1": "rad", "x2": "m", "theta2": "rad",
    "x1_dot": "m/s", "theta1_dot": "rad/s", "x2_dot": "m/s", "theta2_dot": "rad/s",
    "M1": "kg", "M2": "kg", "m1": "kg", "m2": "kg", "l1": "m", "l2": "m", "h": "m", "d": "m",
    "ks": "N/m", "lo": "m", "g": "m/s²", "mu1": "N·s/m", "mu2": "N·s/m", "v1": "N·m·s/rad", "v2": "N·m·s/rad",
    "J1": "kg·m²", "J2": "kg·m²", "Fc1": "N", "Fc2": "N", "Tc1": "N·m", "Tc2": "N·m", "u_max": "N", "x_max": "m",
    "input_delay": "s", "actuator_tau": "s", "force_noise_std": "N", "delay": "s",
})


def as_params(params: Params | None, name: str = "params") -> Params:
    """The one normaliser of plant parameters: ``params`` if it is a `Params`, the default Table I `Params` if
    None, else an `InputError` (a dict is refused: ``Params(**fields)`` says which fields are wrong)."""
    if params is None:
        return Params()
    if isinstance(params, Params):
        return params
    raise InputError(f"{name} must be a pdip_mj.Params, got {type(params).__name__}")


def control_substeps(Ts: float, name: str = "Ts") -> int:
    """The physics steps in one control period ``Ts`` (s), a whole number ≥ 1, else an `InputError` naming both
    ``Ts`` and `PHYSICS_TIMESTEP`: the loop holds each input over exactly this many physics steps."""
    Ts = real(name, Ts, low=0.0, strict_low=True, unit="s")
    steps = round(Ts / PHYSICS_TIMESTEP)
    if steps < 1 or abs(steps * PHYSICS_TIMESTEP - Ts) > 1e-9 * Ts:
        raise InputError(f"{name} = {Ts!r} s is not a whole number of physics steps of {PHYSICS_TIMESTEP:g} s "
                         f"(nearest: {max(1, steps) * PHYSICS_TIMESTEP:g} s)")
    return steps
