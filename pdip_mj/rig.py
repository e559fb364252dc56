r"""A rig, not an ideal plant: input delay, actuator lag, force noise and encoder steps, applied inside the plant
at the physics step (never by the controller).

`RigEffects` is the checked set of the four (the fields of `pdip_mj.Run` of the same names); `Actuator`
applies the first three between the controller's command and MuJoCo's ``ctrl``, physics step by physics step;
`RigEffects.quantise` the last to the measured positions.  With every effect zero the plant is the ideal one:
no `Actuator` is made, and `pdip_mj.tasks.Physics` steps exactly as without effects (bit for bit).  `RIGS`
names bundles of effects (``typical``: a bench rig).

With Δt the physics step (2.5 ms), i its index, c(i) the command in force at step i (the last one issued, 0 N
before the first), the force MuJoCo applies over step i is

.. math::  c_d(i) = c(i - n_d), \qquad n_d = τ_d / Δt \ \text{(a whole number of steps: the command issued at t
           acts from t + τ_d, and 0 N before the first arrives)},

           u_a(i+1) = a\, u_a(i) + (1 - a)\, c_d(i), \qquad a = e^{-Δt/τ}\ (a = 0 without lag: u_a(i) = c_d(i)),

           F(i) = \operatorname{clip}_{±u_{max}}\big(u_a(i) + w(k)\big),

u_a(i) held over step i (the exact discretisation of τ u̇_a = c_d − u_a with c_d held over the step, sampled
at the step's start: the applied force reaches 1 − e⁻¹ = 63.2 % of a step τ after it arrives), w(k) ~ N(0,
σ_F² I₂) drawn once per control step k (at its command) from a stream of its own,
``numpy.random.default_rng([seed, FORCE_NOISE_STREAM])``, so the sensor-noise draws of the seed are unchanged;
the clip is MuJoCo's ctrlrange (the noise is added before it: ctrl = u_a + w).  The encoders round the measured
positions, after the sensor noise, to the nearest step: round(y / q) q.

**Why not MuJoCo's own actuator delay and dynamics** (``delay=``/``nsample=``, ``dyntype="filterexact"``;
pinned by ``tests/test_rig.py``): under RK4 the delay buffer's new value already enters the later RK4 stages of
the step before it is due (a 1 N step delayed 10 ms moves a 1 kg slider 1/6 of a step early), and
``filterexact`` is integrated by the RK4 stages, so it is not exact (60.8 % at t = τ for τ = 8 Δt instead of
63.2 %) and diverges for τ ≪ Δt.  Neither lets the noise enter before the clamp.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Any

import mujoco
import numpy as np

from pdip_mj.errors import InputError, real
from pdip_mj.params import PHYSICS_TIMESTEP

__all__ = ["FORCE_NOISE_STREAM", "MAX_ACTUATOR_TAU", "MAX_ENCODER_STEP", "MAX_FORCE_NOISE", "MAX_INPUT_DELAY",
           "NO_EFFECTS", "RIGS", "Actuator", "RigEffects", "force_noise_rng"]

#: The largest input delay and actuator time constant, s.
MAX_INPUT_DELAY = MAX_ACTUATOR_TAU = 1.0
#: The largest force noise σ, N (20 times the paper's ±5 N).
MAX_FORCE_NOISE = 100.0
#: The coarsest encoder step, m or rad.
MAX_ENCODER_STEP = 1.0
#: The second word of the force noise's seed: numpy.random.default_rng([seed, FORCE_NOISE_STREAM]).
FORCE_NOISE_STREAM = 0xF0
#: A whole number of physics steps within this many steps counts as whole.
_WHOLE = 1e-6
#: The force noise is drawn this many control steps at a time (the same numbers as one pair a step).
_NOISE_BLOCK = 256


@dataclasses.dataclass(frozen=True)
class RigEffects:
    """The plant's effects (module docstring), checked: an `InputError` names the field and the value.

    input_delay: s, a whole number of physics steps, 0 … `MAX_INPUT_DELAY`.  actuator_tau: s, 0 (no lag) …
    `MAX_ACTUATOR_TAU`.  force_noise_std: N, 0 … `MAX_FORCE_NOISE`.  encoder_resolution: (m, rad) steps of the
    measured cart positions and angles, each in (0, `MAX_ENCODER_STEP`], or None (no rounding).
    """

    input_delay: float = 0.0
    actuator_tau: float = 0.0
    force_noise_std: float = 0.0
    encoder_resolution: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        delay = real("input_delay", self.input_delay, low=0.0, high=MAX_INPUT_DELAY, unit="s")
        steps = delay / PHYSICS_TIMESTEP
        if abs(steps - round(steps)) > _WHOLE:
            below, above = math.floor(steps) * PHYSICS_TIMESTEP, math.ceil(steps) * PHYSICS_TIMESTEP
            raise InputError(f"input_delay must be a whole number of {PHYSICS_TIMESTEP:g} s physics steps, got "
                             f"{self.input_delay!r} (the nearest: {below:.6g} s and {above:.6g} s)")
        object.__setattr__(self, "input_delay", round(steps) * PHYSICS_TIMESTEP if delay else 0.0)
        object.__setattr__(self, "actuator_tau", real("actuator_tau", self.actuator_tau, low=0.0,
                                                      high=MAX_ACTUATOR_TAU, unit="s"))
        object.__setattr__(self, "force_noise_std", real("force_noise_std", self.force_noise_std, low=0.0,
                                                         high=MAX_FORCE_NOISE, unit="N"))
        if self.encoder_resolution is not None:
            value = self.encoder_resolution
            if isinstance(value, (str, bytes)) or np.ndim(value) != 1 or len(value) != 2:
                raise InputError(f"encoder_resolution must be 2 steps (m, rad) or None, got {value!r}")
            quanta = tuple(real("encoder_resolution", v, low=0.0, strict_low=True, high=MAX_ENCODER_STEP, unit=unit)
                           for v, unit in zip(value, ("m", "rad")))
            object.__setattr__(self, "encoder_resolution", quanta)

    @property
    def delay_steps(self) -> int:
        """The input delay in whole physics steps."""
        return round(self.input_delay / PHYSICS_TIMESTEP)

    @property
    def actuated(self) -> bool:
        """Whether the actuator differs from the ideal one (delay, lag or noise): an `Actuator` is needed."""
        return bool(self.input_delay or self.actuator_tau or self.force_noise_std)

    @property
    def any(self) -> bool:
        """Whether the plant differs from the ideal one at all (the actuator or the encoders)."""
        return self.actuated or self.encoder_resolution is not None

    def quantise(self, y: np.ndarray) -> np.ndarray:
        """y = [x1, θ1, x2, θ2] rounded to the nearest encoder step (y itself without them): round(y / q) q, in
        floats (Python's round: halves to even, as numpy's)."""
        if self.encoder_resolution is None:
            return y
        m, rad = self.encoder_resolution
        y1, y2, y3, y4 = y.tolist()
        return np.array([round(y1 / m) * m, round(y2 / rad) * rad, round(y3 / m) * m, round(y4 / rad) * rad])

    def as_dict(self) -> dict[str, Any]:
        """The effects as JSON data (the encoder steps as a list, or None)."""
        return {"input_delay": self.input_delay, "actuator_tau": self.actuator_tau,
                "force_noise_std": self.force_noise_std,
                "encoder_resolution": None if self.encoder_resolution is None else list(self.encoder_resolution)}


NO_EFFECTS = RigEffects()

#: Named bundles of effects (``--rig NAME``; docs/rig.md gives the reasoning):
#: ``typical``, a bench rig of two DC-motor carts driven from a PC at 20 Hz: 10 ms from command to force (the
#: PC's loop, USB or CAN, the motor driver), a 20 ms current-and-belt response, force ripple of 1 % of ±5 N
#: (PWM, brushes), a 1000-line encoder on a belt pulley (0.1 mm) and a 1024-line quadrature encoder on each
#: pivot (2π/4096 rad).
RIGS: dict[str, RigEffects] = {
    "typical": RigEffects(input_delay=0.01, actuator_tau=0.02, force_noise_std=0.05,
                          encoder_resolution=(1e-4, 2 * math.pi / 4096)),
}


def force_noise_rng(random: Any) -> np.random.Generator:
    """The force noise's own stream for the task's ``random`` (a seed, a RandomState or None), which it leaves
    untouched: default_rng([seed, FORCE_NOISE_STREAM]) for a seed; for a RandomState, seeded from its state."""
    if random is None:
        return np.random.default_rng()
    if isinstance(random, np.random.RandomState):
        key = random.get_state(legacy=True)[1]  # type: ignore[index]  # (name, key, ...): legacy=True
        return np.random.default_rng([int(k) for k in key[:8]] + [FORCE_NOISE_STREAM])
    return np.random.default_rng([int(random), FORCE_NOISE_STREAM])


class Actuator:
    """The actuator between the commands and MuJoCo's ``ctrl``: delay, lag, noise (module docstring).

    ``command(u)`` at a control step (draws that step's noise); ``run(model, data, count)`` steps MuJoCo
    ``count`` physics steps, one MuJoCo call per stretch of constant ``ctrl`` (per step with a lag);
    ``applied_mean()`` is the mean applied force F over the steps since the last command (after the clip).
    """

    def __init__(self, effects: RigEffects, u_max: float, rng: np.random.Generator, dt: float = PHYSICS_TIMESTEP):
        self.effects, self.u_max, self.rng = effects, u_max, rng
        self.n_delay = effects.delay_steps
        self.a = math.exp(-dt / effects.actuator_tau) if effects.actuator_tau > 0.0 else 0.0
        self.sigma = effects.force_noise_std
        self.step_index = 0
        #: Commands not yet arrived: (arrival step, u1, u2), in order.
        self.pending: collections.deque[tuple[int, float, float]] = collections.deque()
        self.c1 = self.c2 = 0.0  # the delayed command c_d in force
        self.a1 = self.a2 = 0.0  # the lag's state u_a
        self.w1 = self.w2 = 0.0  # this control step's noise
        self._sum1 = self._sum2 = 0.0
        self._count = 0
        self._powers: list[float] = [self.a**j for j in range(64)]
        self._noise: list[list[float]] = []

    def command(self, u: np.ndarray) -> None:
        """Take the command ``u`` of this control step: queued behind the delay, with this step's force noise drawn."""
        u1, u2 = float(u[0]), float(u[1])
        self.pending.append((self.step_index + self.n_delay, u1, u2))
        if self.sigma:
            if not self._noise:  # drawn in blocks: the same sequence as one pair per control step
                self._noise = (self.sigma * self.rng.standard_normal((_NOISE_BLOCK, 2))).tolist()[::-1]
            self.w1, self.w2 = self._noise.pop()
        self._sum1 = self._sum2 = 0.0
        self._count = 0

    def applied_mean(self) -> tuple[float, float]:
        """Mean applied force over the steps since the last command, N (the commanded c_d clip if none ran)."""
        if not self._count:
            return self._clip(self.a1 + self.w1), self._clip(self.a2 + self.w2)
        return self._sum1 / self._count, self._sum2 / self._count

    def _clip(self, v: float) -> float:
        u_max = self.u_max
        return u_max if v > u_max else -u_max if v < -u_max else v

    def run(self, model: Any, data: Any, count: int) -> None:
        """``count`` physics steps of MuJoCo with the actuator's force in ``ctrl``."""
        if self.a:
            self._run_lagged(model, data, count)
        else:
            self._run_stretches(model, data, count)

    def _arrive(self) -> None:
        """Take the commands due at (or before) this step."""
        pending, i = self.pending, self.step_index
        while pending and pending[0][0] <= i:
            _, self.c1, self.c2 = pending.popleft()

    def _run_stretches(self, model: Any, data: Any, count: int) -> None:
        """No lag: ctrl = c_d + w changes only when a command arrives, so one mj_step per stretch."""
        ctrl, clip = data.ctrl, self._clip
        end = self.step_index + count
        while self.step_index < end:
            self._arrive()
            pending = self.pending
            stop = min(end, pending[0][0]) if pending else end
            n = stop - self.step_index
            f1, f2 = self.c1 + self.w1, self.c2 + self.w2
            ctrl[0], ctrl[1] = f1, f2
            mujoco.mj_step(model, data, n)
            self.step_index = stop
            self._sum1 += n * clip(f1)
            self._sum2 += n * clip(f2)
            self._count += n
        self.a1, self.a2 = self.c1, self.c2  # without a lag, u_a = c_d

    def _run_lagged(self, model: Any, data: Any, count: int) -> None:
        """With a lag: u_a changes every step, so one mj_step per step.  Within a stretch of constant c_d the
        recursion has the closed form u_a(i0 + j) = c_d + (u_a(i0) − c_d) a^j, so each step costs two
        multiply-adds (the powers a^j are tabulated), and the stretch's sum of F is closed-form too unless the
        clip can act (|u_a| + |w| > u_max somewhere in it)."""
        ctrl, step, powers, u_max = data.ctrl, mujoco.mj_step, self._powers, self.u_max
        end = self.step_index + count
        while self.step_index < end:
            self._arrive()
            pending = self.pending
            stop = min(end, pending[0][0]) if pending else end
            n = stop - self.step_index
            c1, c2, w1, w2 = self.c1, self.c2, self.w1, self.w2
            k1, k2, e1, e2 = c1 + w1, c2 + w2, self.a1 - c1, self.a2 - c2
            if n > len(powers):
                powers = self._tabulate(n)
            for p in powers[:n]:
                ctrl[0] = k1 + e1 * p
                ctrl[1] = k2 + e2 * p
                step(model, data)
            an = powers[n - 1] * self.a
            if max(abs(self.a1), abs(c1)) + abs(w1) <= u_max and max(abs(self.a2), abs(c2)) + abs(w2) <= u_max:
                geometric = (1.0 - an) / (1.0 - self.a)  # Σ_{j<n} a^j
                self._sum1 += n * k1 + e1 * geometric
                self._sum2 += n * k2 + e2 * geometric
            else:  # the clip may act: sum F step by step
                clip = self._clip
                self._sum1 += sum(clip(k1 + e1 * p) for p in powers[:n])
                self._sum2 += sum(clip(k2 + e2 * p) for p in powers[:n])
            self.a1, self.a2 = c1 + e1 * an, c2 + e2 * an
            self._count += n
            self.step_index = stop

    def _tabulate(self, n: int) -> list[float]:
        """a^0 … a^(n−1), kept for the next stretches."""
        self._powers = [self.a**j for j in range(max(n, 2 * len(self._powers)))]
        return self._powers
