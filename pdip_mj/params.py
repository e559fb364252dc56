"""Physical parameters of the parallel-type double inverted pendulum: the one source of every constant.

Symbols follow the paper (Table I).  SI units throughout: m, kg, s, N, rad.

Conventions (paper Fig. 1, ERRATA 1), stated once for the whole package:

* generalised coordinates ``q = [x1, θ1, x2, θ2]`` (the MuJoCo ``qpos`` order), state ``x = [q, q̇]``;
* ``x_j`` is cart j's displacement from the rail centre, positive towards +x;
* ``θ_j`` is pendulum j's angle from the upright; positive θ tips the pendulum towards −x, so its centre
  of mass is at ``(x_j − l_j sin θ_j, l_j cos θ_j)`` above the pivot;
* the inputs ``u = [u1, u2]`` are forces on the carts in N (the paper's "voltage", ERRATA 4), |u_j| ≤ u_max.
"""

from __future__ import annotations

import dataclasses
import math

#: Control period T_s of the paper's experiments (Section IV), s.
CONTROL_TIMESTEP = 0.05


@dataclasses.dataclass(frozen=True)
class Params:
    """Plant parameters; the defaults are the paper's Table I.

    Friction follows eq. (10), which models both frictions as viscous (ERRATA 3): a force ``-mu_j ẋ_j``
    on cart j and a torque ``-v_j θ̇_j`` at pivot j.  Dry (Coulomb) friction is an extension, off by
    default: at most ``Fc_j`` N on cart j and ``Tc_j`` N·m at pivot j.

    ``J_j`` is pendulum j's inertia about its centre of mass along the hinge; it defaults to the paper's
    ``4/3 m_j l_j²`` (ERRATA 2), so the inertia about the pivot is ``7/3 m_j l_j²``.

    Raises:
      ValueError: a field is not a finite number, or is not positive where physics demands it.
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

    def __post_init__(self):
        for name, m, l in (("J1", self.m1, self.l1), ("J2", self.m2, self.l2)):
            if getattr(self, name) is None:
                object.__setattr__(self, name, 4.0 / 3.0 * _number("m" + name[1], m) * _number("l" + name[1], l) ** 2)
        for field in dataclasses.fields(self):
            value = _number(field.name, getattr(self, field.name))
            if field.name in self._POSITIVE and not value > 0:
                raise ValueError(f"Params.{field.name} must be > 0, got {value!r}")
            if value < 0:
                raise ValueError(f"Params.{field.name} must be >= 0, got {value!r}")
            object.__setattr__(self, field.name, value)

    def replace(self, **changes) -> "Params":
        """A copy with some fields changed (``J1``/``J2`` are recomputed unless given)."""
        values = dataclasses.asdict(self)
        for j in "12":
            if "J" + j not in changes and ("m" + j in changes or "l" + j in changes):
                values["J" + j] = None
        unknown = set(changes) - set(values)
        if unknown:
            raise TypeError(f"unknown Params field(s) {sorted(unknown)}; fields are {sorted(values)}")
        values.update(changes)
        return Params(**values)

    def scaled_masses(self, factor: float) -> "Params":
        """The same plant with every mass (carts and pendulums) multiplied by ``factor``."""
        return self.replace(M1=self.M1 * factor, M2=self.M2 * factor, m1=self.m1 * factor, m2=self.m2 * factor)


def _number(name: str, value) -> float:
    """``value`` as a finite float, or a ValueError naming the field."""
    try:
        result = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"Params.{name} must be a number, got {value!r}") from None
    if not math.isfinite(result):
        raise ValueError(f"Params.{name} must be finite, got {value!r}")
    return result
