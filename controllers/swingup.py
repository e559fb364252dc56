r"""Swing-up from hanging: energy pumping in common mode, then a switch to a balancing controller.

**Pumping.**  With the pivot inertia :math:`J_{p,j} = J_j + m_j l_j^2` and the energy of pendulum j relative
to the upright at rest

.. math::  E_j = \tfrac12 J_{p,j} \dot\theta_j^2 + m_j g l_j (\cos\theta_j - 1),

the pendulum row of :math:`M(q)\ddot q + C\dot q + K = Hu`, :math:`J_{p,j}\ddot\theta_j = m_j g l_j \sin\theta_j
+ m_j l_j \cos\theta_j\, \ddot x_j` (spring and friction aside), gives

.. math::  \dot E_j = m_j l_j \cos\theta_j\, \dot\theta_j\, \ddot x_j :

a cart accelerating along :math:`\dot\theta_j\cos\theta_j` feeds pendulum j energy.  The spring ties the
pendulum tops together, so both carts are pumped with one common acceleration and kept together:

.. math::

   a_c = \operatorname{sat}_{a_{max}}\!\big(k_E\, g\, \tilde e\, \bar s\big)
         - k_x \big(1 + \bar x^2 / x_r^2\big)\, \bar x - k_v \dot{\bar x},

   \tilde e = -\tfrac12 \textstyle\sum_j \frac{E_j}{m_j g l_j}, \qquad
   \bar s = \tfrac12 \textstyle\sum_j w_j \dot\theta_j \cos\theta_j, \qquad
   w_j = \lvert\sin(\theta_j/2)\rvert \text{ if } \tilde e > 0, \text{ else } 1,

   a_{1,2} = a_c \mp \delta, \qquad
   \delta = \tfrac12 \big(k_{sx} (x_1 - x_2 - \kappa h (\sin\theta_1 - \sin\theta_2))
            + k_{sv} (\dot x_1 - \dot x_2)\big).

ẽ is the mean energy still missing, in units of m_j g l_j (2 hanging at rest, 0 upright at rest).  While
energy is missing, the weight w_j (1 hanging, 0 upright) pumps hardest where the pendulum is low and not at all
at the top, which leaves the carts slower at the catch; an excess is removed wherever it can be.  The rail
term, on the carts' mean position x̄ and velocity, stiffer towards the rail ends (x_r), keeps the carts near
the centre.  The synchronising term δ keeps the carts together, so the spring stays near its upright length;
κ of the pendulum tops' offset h(sin θ1 − sin θ2) is added to the carts' separation, which brings pendulums
that start apart back into step.  The desired accelerations become forces through the design model
(`force_map`): the pendulum rows give θ̈_j for ẍ_j = a_j, the cart rows u_j, affine in a_j; a_c is clipped so
both |u_j| ≤ u_max, so saturation slows the carts alike.

**Switch.**  Pumping hands over to the balancer once both :math:`|\operatorname{wrap}\theta_j| \le`
``catch_angle``, at the first such step at which the balancer's own step succeeds (no fallback: its QP was
feasible), and takes over again if one leaves ``release_angle`` (> ``catch_angle``): a hysteresis, so the
switch does not chatter.  The balancer (the NMPC by default) runs at the swing-up's T_s on the estimate x̂
with the angles wrapped to [−π, π) (its own observer reads that state in full).  At the switch it is reset
and primed: it first sees x̂(k−1) as its first step, then its u(k−1) is set to the input the pumping
applied, so the velocity-form MPCs start from the true Δx̂(k) = x̂(k) − x̂(k−1) and u(k−1) rather than from
rest at u = 0 (measured in ``bench/bench_swingup.py``).

**With an input delay** (``delay``, `pdip_mj.controllers.delay`): the balancer is built with it (its design and
predictions carry the inputs in flight), and the swing-up's observer predicts through them; at the switch the
balancer is primed with the swing-up's own inputs in flight, which the pumping issued
(`pdip_mj.controllers.base.Controller.prime_inputs`).  The pumping law itself acts on x̂(k).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import dm_env
import numpy as np

from pdip_mj import lagrangian
from pdip_mj.controllers import registry
from pdip_mj.controllers.base import CLOSED_FORM, Controller, DelayOptions, Diagnostics
from pdip_mj.controllers.options import option
from pdip_mj.errors import InputError, real
from pdip_mj.frozen import freeze, plain
from pdip_mj.tasks.swingup import CATCH_ANGLE, wrap

__all__ = ["BALANCER_Q", "PUMP_SHARE", "RELEASE_ANGLE", "SwingUp", "SwingUpOptions"]

#: Default release angle, rad: the balancer hands back to pumping once a pendulum is farther from the upright.
RELEASE_ANGLE = 0.8
#: The balancer's output weight unless ``balancer_options`` are given: the paper's cart weights, the angles
#: weighted 20× more, for the large angles a catch leaves (with the paper's 0.1 the NMPC can hold a mismatched
#: plant at θ1 = −θ2 ≈ 0.05 rad; `bench/bench_swingup.py`).
BALANCER_Q = ((1.5, 0.0, 0.0, 0.0), (0.0, 2.0, 0.0, 0.0), (0.0, 0.0, 1.5, 0.0), (0.0, 0.0, 0.0, 2.0))
#: Default pumping acceleration a_max as a share of u_max / (M_j + m_j), the heavier cart's.
PUMP_SHARE = 0.85
#: Options of the balancer that the swing-up sets itself.
_OWN_OPTIONS = ("params", "Ts", "observer", "observer_options", "delay")
_POLES = [1, 3]


@dataclasses.dataclass(frozen=True)
class SwingUpOptions(DelayOptions):
    """The swing-up's options: the pumping law's gains, the switch, and the balancer (module docstring)."""

    catch_angle: float = option(CATCH_ANGLE, "both |wrap θ_j| within it hand over to the balancer, rad")
    release_angle: float = option(RELEASE_ANGLE, "one |wrap θ_j| beyond it hands back to pumping, rad "
                                                 "(> catch_angle)")
    balancer: str = option("nmpc", "the balancing controller, a registered name other than 'swingup'")
    balancer_options: Mapping[str, Any] | None = option(
        None, "its options, less params, Ts, the observer and the delay, which the swing-up sets (None: Q = "
              "BALANCER_Q and, for an MPC, input_horizon = its Nu, the input limits over its free moves only; {}: its "
              "defaults)")
    energy_gain: float = option(10.0, "k_E, the pumping gain, s")
    max_acceleration: float | None = option(None, "a_max, the pumping acceleration, m/s² (None: PUMP_SHARE "
                                                  "u_max / (M_j + m_j), the heavier cart's)")
    rail_gain: float = option(3.0, "k_x, the rail term's stiffness, 1/s²")
    rail_damping: float = option(2.0, "k_v, the rail term's damping, 1/s")
    rail_range: float = option(0.3, "x_r, how far the rail term stiffens towards the rail ends, m")
    sync_gain: float = option(25.0, "k_sx, the synchronising stiffness, 1/s²")
    sync_damping: float = option(10.0, "k_sv, the synchronising damping, 1/s")
    top_share: float = option(0.3, "κ: 0 keeps the carts together, 1 the pendulum tops")

    def __post_init__(self) -> None:
        super().__post_init__()
        self._put("catch_angle", real("catch_angle", self.catch_angle, low=0.0, strict_low=True, high=math.pi,
                                      unit="rad"))
        self._put("release_angle", real("release_angle", self.release_angle, low=self.catch_angle, strict_low=True,
                                        high=math.pi, unit="rad"))
        self._put("energy_gain", real("energy_gain", self.energy_gain, low=0.0, strict_low=True, unit="s"))
        if self.max_acceleration is not None:
            self._put("max_acceleration", real("max_acceleration", self.max_acceleration, low=0.0, strict_low=True,
                                               unit="m/s²"))
        for name, strict, unit in (("rail_gain", False, "1/s²"), ("rail_damping", False, "1/s"),
                                   ("rail_range", True, "m"), ("sync_gain", False, "1/s²"),
                                   ("sync_damping", False, "1/s")):
            self._put(name, real(name, getattr(self, name), low=0.0, strict_low=strict, unit=unit))
        self._put("top_share", real("top_share", self.top_share, low=0.0, high=1.0))
        if not isinstance(self.balancer, str) or self.balancer == SwingUp.name:
            raise InputError(f"balancer must be the name of a balancing controller other than {SwingUp.name!r}, "
                             f"got {self.balancer!r}")
        if self.balancer_options is not None and not isinstance(self.balancer_options, Mapping):
            raise InputError(f"balancer_options must be a dict of the balancer's options, got "
                             f"{self.balancer_options!r}")
        own = sorted(set(self.balancer_options or {}) & set(_OWN_OPTIONS))
        if own:
            raise InputError(f"balancer_options may not set {own}: the swing-up gives the balancer its design "
                             "model, its Ts, the state estimate and the delay")
        self._put("balancer_options", None if self.balancer_options is None
                  else freeze("balancer_options", self.balancer_options))
        try:  # the balancer's own checks, on the options it will be made with
            registry.check(self.balancer, self.balancer_build_options())
        except InputError as error:
            raise InputError(f"balancer {self.balancer!r}: {error}") from None

    def balancer_build_options(self) -> dict[str, Any]:
        """The options the balancer is made with: its own (`balancer_options`, or the swing-up's defaults for it)
        and the swing-up's design model and period, and its delay if it has one."""
        if self.balancer_options is None:
            options: dict[str, Any] = {"Q": BALANCER_Q}
            takes = registry.describe(self.balancer)[1] if self.balancer in registry.available() else {}
            if "input_horizon" in takes:  # an MPC: input limits over its free moves only, so a catch is feasible
                Nu = takes["Nu"]
                default_horizons = getattr(registry.options_class(self.balancer), "default_horizons", None)
                if Nu is None and default_horizons is not None:  # a default that depends on the delay
                    Nu = default_horizons(self.delay, self.period)[1]
                options["input_horizon"] = Nu
        else:
            options = {k: plain(v) for k, v in self.balancer_options.items()}
        delay = {"delay": self.delay} if self.delay > 0.0 else {}  # (a balancer that takes no delay: refused)
        return {**options, "params": self.design_model, "Ts": self.period, **delay}


class SwingUp(Controller):
    """Energy-pumping swing-up in common mode, then a balancing controller; see the module docstring.

    Options: `SwingUpOptions` (the design model, of the pumping and of the balancer, the period, the balancer's
    too, the pumping gains, the switch, the balancer and the state estimate).
    """

    name = "swingup"
    title = "Swing-up"
    Options = SwingUpOptions
    options: SwingUpOptions

    def _design(self) -> None:
        super()._design()
        o, p = self.options, self.params
        self.catch_angle, self.release_angle, self.energy_gain = o.catch_angle, o.release_angle, o.energy_gain
        self.max_acceleration = (PUMP_SHARE * p.u_max / max(p.M1 + p.m1, p.M2 + p.m2)
                                 if o.max_acceleration is None else o.max_acceleration)
        self.rail_gain, self.rail_damping, self.rail_range = o.rail_gain, o.rail_damping, o.rail_range
        self.sync_gain, self.sync_damping, self.top_share = o.sync_gain, o.sync_damping, o.top_share
        try:
            self.balancer = registry.make(o.balancer, **o.balancer_build_options())
        except InputError as error:
            raise InputError(f"balancer {o.balancer!r}: {error}") from None
        if getattr(self.balancer, "Ts", self.Ts) != self.Ts:
            raise InputError(f"balancer {o.balancer!r} runs at Ts = {self.balancer.Ts:g} s, not at the swing-up's "
                             f"{self.Ts:g} s")
        assert p.J1 is not None and p.J2 is not None  # Params fills them in
        self._mgl = np.array([p.m1 * p.g * p.l1, p.m2 * p.g * p.l2])
        self._Jp = np.array([p.J1 + p.m1 * p.l1**2, p.J2 + p.m2 * p.l2**2])
        SwingUp.reset(self)

    @property
    def label(self) -> str:
        """``Swing-up + NMPC``, and the observer's label unless the state is read in full."""
        text = f"{self.title} + {getattr(self.balancer, 'title', self.balancer.name)}"
        return text if self.observer.name == "full" else f"{text} + {self.observer.label}"

    def reset(self) -> None:
        """Pumping, and the balancer reset; no previous state."""
        super().reset()
        #: The law acting: ``"pump"`` or ``"balance"``.
        self.mode = "pump"
        self._x_prev: np.ndarray | None = None
        if hasattr(self, "balancer"):
            self.balancer.reset()

    # --- pumping -------------------------------------------------------------------------------------
    def energies(self, x: np.ndarray) -> np.ndarray:
        """[E_1, E_2], J: each pendulum's energy relative to the upright at rest (module docstring)."""
        theta, omega = x[_POLES], x[[5, 7]]
        return 0.5 * self._Jp * omega**2 + self._mgl * (np.cos(theta) - 1.0)

    def pump_accelerations(self, x: np.ndarray) -> tuple[float, float]:
        """(a_c, δ), m/s²: the common acceleration and the synchronising half-difference of the pumping law
        (module docstring); cart j is to accelerate at a_c ∓ δ."""
        x1, t1, x2, t2, v1, w1, v2, w2 = x.tolist()
        c1, c2 = math.cos(t1), math.cos(t2)
        missing = -float(np.mean(self.energies(x) / self._mgl))
        if missing > 0.0:  # pumping in: hardest low down, not at all at the top
            s = 0.5 * (w1 * c1 * abs(math.sin(0.5 * t1)) + w2 * c2 * abs(math.sin(0.5 * t2)))
        else:  # too much energy: removed wherever it can be
            s = 0.5 * (w1 * c1 + w2 * c2)
        a_max = self.max_acceleration
        pump = min(max(self.energy_gain * self.params.g * missing * s, -a_max), a_max)
        mean_x, mean_v = 0.5 * (x1 + x2), 0.5 * (v1 + v2)
        rail = -self.rail_gain * (1.0 + (mean_x / self.rail_range) ** 2) * mean_x - self.rail_damping * mean_v
        tops = self.top_share * self.params.h * (math.sin(t1) - math.sin(t2))
        sync = 0.5 * (self.sync_gain * (x1 - x2 - tops) + self.sync_damping * (v1 - v2))
        return pump + rail, sync

    def force_map(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(α, β) with u_j = α_j ẍ_j + β_j on the design model: the pendulum row of M q̈ + C q̇ + K = H u gives
        θ̈_j = −(M_θx ẍ_j + r_θ) / M_θθ, the cart row u_j = M_xx ẍ_j + M_xθ θ̈_j + r_x, with r = C q̇ + K."""
        q, qdot = x[:4], x[4:]
        M = lagrangian.mass_matrix(q, self.params)
        r = lagrangian.coriolis_matrix(q, qdot, self.params) @ qdot + lagrangian.stiffness_vector(q, self.params)
        alpha, beta = np.empty(2), np.empty(2)
        for j, (cart, pole) in enumerate(((0, 1), (2, 3))):
            alpha[j] = M[cart, cart] - M[cart, pole] * M[pole, cart] / M[pole, pole]
            beta[j] = r[cart] - M[cart, pole] * r[pole] / M[pole, pole]
        return alpha, beta

    def cart_forces(self, x: np.ndarray, common: float, sync: float) -> np.ndarray:
        """u for ẍ_j = a_c ∓ δ, a_c clipped to where both |u_j| ≤ u_max when there is such an a_c."""
        alpha, beta = self.force_map(x)
        offset = np.array([-sync, sync])
        low = float(np.max((-self.u_max - beta) / alpha - offset))
        high = float(np.min((self.u_max - beta) / alpha - offset))
        if low <= high:
            common = min(max(common, low), high)
        return alpha * (common + offset) + beta

    def _pump(self, x_hat: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        self.mode = "pump"
        return self.cart_forces(x_hat, *self.pump_accelerations(x_hat)), Diagnostics(0.0, 0, CLOSED_FORM, mode="pump")

    # --- the switch ----------------------------------------------------------------------------------
    @staticmethod
    def _time_step(x: np.ndarray, step_type: dm_env.StepType) -> dm_env.TimeStep:
        """The balancer's time step: the state x, the angles wrapped, read without noise."""
        position = x[:4].copy()
        position[_POLES] = wrap(position[_POLES])
        observation = {"position": position, "velocity": x[4:].copy(), "measured": position}
        return dm_env.TimeStep(step_type, None, None, observation)

    def _balance(self, x_hat: np.ndarray, catching: bool) -> tuple[np.ndarray, Diagnostics]:
        """The balancer's step on x̂; at the catch, the balancer reset and primed with x̂(k−1) and u(k−1), and
        pumping kept for this step if the balancer falls back."""
        if catching:
            previous = x_hat if self._x_prev is None else self._x_prev
            self.balancer(self._time_step(previous, dm_env.StepType.FIRST))
            if self._delayed and hasattr(self.balancer, "prime_inputs"):
                self.balancer.prime_inputs(self.history)
            elif hasattr(self.balancer, "u_prev"):
                self.balancer.u_prev = self.u_prev.copy()
        u = np.asarray(self.balancer(self._time_step(x_hat, dm_env.StepType.MID)), dtype=float)
        inner = getattr(self.balancer, "diagnostics", None)
        if catching and inner is not None and inner.fallback is not None:
            return self._pump(x_hat)
        self.mode = "balance"
        if inner is None:
            return u, Diagnostics(0.0, 0, "", mode="balance")
        return u, Diagnostics(0.0, inner.iterations, inner.status, inner.fallback, inner.predicted_outputs,
                              mode="balance")

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        farthest = float(np.abs(wrap(x_hat[_POLES])).max())
        if self.mode == "pump" and farthest <= self.catch_angle:
            u, diag = self._balance(x_hat, catching=True)
        elif self.mode == "balance" and farthest <= self.release_angle:
            u, diag = self._balance(x_hat, catching=False)
        else:
            u, diag = self._pump(x_hat)
        self._x_prev = x_hat.copy()
        return u, diag
