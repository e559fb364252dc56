"""The dm_control task: balance both pendulums upright with the carts centred.

In the style of ``dm_control.suite``: a `Physics` subclass with named accessors, a `Balance` task, and
task factories registered in `SUITE`; `load` builds a viewer-less `dm_control.rl.control.Environment`.
Adding a task is one factory decorated with ``@SUITE.add(...)`` here: `load`, `pdip_mj.simulate`, sweeps,
the CLI's ``--task`` and Gymnasium take its name.  Every factory takes the run's facts as keywords
(``time_limit``, ``params``, ``initial_state``, ``random``, ``noise_snr_db``, ``noise_std``,
``disturbance``; `pdip_mj.Run.task_kwargs`) and ``environment_kwargs``.

Observations (float64): ``position`` = [x1, θ1, x2, θ2] (m, rad), ``velocity`` = [ẋ1, θ̇1, ẋ2, θ̇2], and
``measured``: the positions as a sensor reads them, with white Gaussian noise when asked for.

Measurement noise (ERRATA 13): ``noise_snr_db`` sets one standard deviation for the four channels,
σ = rms(y(0)) / 10^(SNR/20), where rms(y(0)) = √(mean of y_i(0)²) is the RMS of the initial output
vector: the power MATLAB's ``awgn(y0, SNR, 'measured')`` would measure.  (From x̿ at 35 dB, σ ≈ 1.7 mm or
mrad.)  ``noise_std`` sets σ directly instead.  The noise is drawn from the task's ``random`` seed.
Action: the cart forces [u1, u2] in N, bounds ±u_max (MuJoCo clamps to the actuators' ``ctrlrange``).
One control step is T_s of physics: the task's default `CONTROL_TIMESTEP` = 0.05 s, or
``environment_kwargs={"control_timestep": Ts}``, a whole number of physics steps.  An action that carries
the period its controller was designed for (`pdip_mj.controllers.base.Action`) is refused at another one.

Episode end: the time limit only.  As in dm_control's own tasks, an episode runs on after a pendulum falls or
a cart passes its rail end (the physics keeps integrating, the reward stays low); each task's `FallRule` says
when a run has fallen, which `pdip_mj.simulate` (``stop_on_fall``), the summaries, the sweeps and the
Gymnasium environments (``terminated``) follow.
"""

from __future__ import annotations

import collections
import contextlib
import inspect
import threading
from collections.abc import Callable, Iterator
from typing import Any

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers
from dm_env import specs
from numpy.typing import ArrayLike

from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError, integer, real, vector
from pdip_mj.model import build_model, check_integrable
from pdip_mj.params import (
    ACTUATORS,
    CART_OUTPUTS,
    CONTROL_TIMESTEP,
    DEFAULT_DURATION,
    OUTPUTS,
    PHYSICS_TIMESTEP,
    POLE_OUTPUTS,
    STATES,
    Params,
    as_params,
    control_substeps,
)

__all__ = ["CATCH_ANGLE", "CATCH_HOLD", "FALL_ANGLE", "JOINTS", "MAX_ANGLE", "MAX_SPEED", "NOISE_SNR_RANGE_DB",
           "SPARSE_CART", "SPARSE_COSINE", "SUITE", "Balance", "CatchFallRule", "FallRule", "Physics", "SwingUp",
           "balance", "check_action", "check_period", "check_state", "check_time_limit", "environment", "load",
           "registered", "reusing_physics", "swingup", "swingup_sparse", "task_class", "wrap"]

#: Joint names in ``qpos`` order: the generalised coordinates q of the paper.
JOINTS = OUTPUTS
#: dm_control's ``rewards.tolerance`` default: a Gaussian worth 0.1 at the margin.
_GAUSSIAN_AT_MARGIN = 0.1
#: Tasks are tagged by what they are ("paper": the paper's balance; "swing_up"), not "benchmarking": dm_control's
#: benchmarking tasks take actions in [-1, 1], and these take the cart forces in N (the Gymnasium
#: environments, `pdip_mj.gym`, take [-1, 1]).
#: The measurement noise's SNR must lie in this range, dB (outside it σ over- or underflows).
NOISE_SNR_RANGE_DB = (-100.0, 300.0)
#: The largest |θ_j| a start may have, rad, and the largest velocity, m/s or rad/s (1 m or 1 rad per physics step).
MAX_ANGLE, MAX_SPEED = 1e6, 1.0 / PHYSICS_TIMESTEP
#: A pendulum at or past this angle from the upright (horizontal), rad, has fallen.
FALL_ANGLE = np.pi / 2
#: The swing-up's catch region: both pendulums within this angle of the upright (modulo 2π), rad; held for
#: `CATCH_HOLD`, s, it is a catch.
CATCH_ANGLE, CATCH_HOLD = 0.3, 0.5
#: The sparse swing-up reward's box, as dm_control's cartpole: |x_j| ≤ 0.25 m and cos θ_j ≥ 0.995.
SPARSE_CART, SPARSE_COSINE = 0.25, 0.995

SUITE = containers.TaggedTasks()


class Physics(dm_mujoco.Physics):
    """Physics of the double pendulum with the quantities of the paper read by name.

    The joints' ``qpos``/``qvel``/dof indices are looked up by name once (dm_control's named indexing costs
    ~3 µs a read, which the closed loop would pay several times a step).  ``disturbance`` (a `Disturbance`
    or None) is applied through ``qfrc_applied`` at every physics step (`advance`).
    """

    disturbance: Disturbance | None = None

    def step(self, nstep: int = 1) -> None:
        """dm_control's step (state checked, derived quantities up to date), with the disturbance applied."""
        with self.check_invalid_state():
            self.advance(nstep)
            if self.legacy_step:
                mujoco.mj_step1(self.model.ptr, self.data.ptr)

    def advance(self, nstep: int) -> None:
        """``nstep`` physics steps with the disturbance applied (no checks, derived fields stale): one MuJoCo
        call per stretch of constant force of `Disturbance.stretches`."""
        model, data, profile = self.model.ptr, self.data.ptr, self.disturbance
        if profile is None:
            return mujoco.mj_step(model, data, nstep)
        forces, dofs = self.data.qfrc_applied, self.indices()[1]
        for count, force in profile.stretches(data.time, model.opt.timestep, nstep):
            forces[dofs] = force
            mujoco.mj_step(model, data, count)
        return None

    @classmethod
    def from_params(cls, params: Params | None = None) -> Physics:
        """A `Physics` of the MJCF compiled for ``params`` (default Table I); inside `reusing_physics`, the one
        this thread built last for those ``params``."""
        params = as_params(params)
        cache = _reused.__dict__.get("physics") if getattr(_reused, "active", False) else None
        if cache is None:
            return cls.from_model(wrapper.MjModel(build_model(params)))
        if params not in cache:
            if len(cache) >= _REUSED_MAX:
                cache.pop(next(iter(cache)))
            cache[params] = cls.from_model(wrapper.MjModel(build_model(params)))
        return cache[params]

    def indices(self) -> tuple[np.ndarray, np.ndarray]:
        """``qpos`` addresses and dof (``qvel``) indices of `JOINTS`, looked up by name once."""
        if getattr(self, "_joint_indices", None) is None:
            ids = [self.model.name2id(j, "joint") for j in JOINTS]
            self._joint_indices = (self.model.jnt_qposadr[ids].copy(), self.model.jnt_dofadr[ids].copy())
        return self._joint_indices

    def cart_positions(self) -> np.ndarray:
        """[x1, x2], m."""
        return self.data.qpos[self.indices()[0][list(CART_OUTPUTS)]]

    def pole_angles(self) -> np.ndarray:
        """[θ1, θ2], rad; positive tips the pendulum towards −x."""
        return self.data.qpos[self.indices()[0][list(POLE_OUTPUTS)]]

    def generalized_position(self) -> np.ndarray:
        """q = [x1, θ1, x2, θ2]."""
        return self.data.qpos[self.indices()[0]]

    def generalized_velocity(self) -> np.ndarray:
        """q̇ = [ẋ1, θ̇1, ẋ2, θ̇2]."""
        return self.data.qvel[self.indices()[1]]

    def state(self) -> np.ndarray:
        """x = [q, q̇], the paper's 8-state vector."""
        qpos, qvel = self.indices()
        return np.concatenate([self.data.qpos[qpos], self.data.qvel[qvel]])

    def set_state_vector(self, x: np.ndarray) -> None:
        """Set q and q̇ from the 8-vector x = [q, q̇] and recompute derived quantities."""
        qpos, qvel = self.indices()
        self.data.qpos[qpos] = x[:len(JOINTS)]
        self.data.qvel[qvel] = x[len(JOINTS):]
        self.forward()

    def spring_length(self) -> float:
        """l_d, the 3-D distance between sites A and B, m."""
        return float(self.named.data.ten_length["spring"])

    def spring_tension(self) -> float:
        """k_s (l_d − l_o), N: positive when the spring is stretched and pulls A and B together."""
        k = self.named.model.tendon_stiffness["spring"]
        lo = self.named.model.tendon_lengthspring["spring"][0]
        return float(k * (self.spring_length() - lo))


def wrap(theta: ArrayLike) -> np.ndarray:
    """Angles modulo 2π, in [−π, π): a pendulum turned through a full circle is upright again at 0."""
    return np.remainder(np.asarray(theta, dtype=float) + np.pi, 2.0 * np.pi) - np.pi


class FallRule:
    """A run's fall, sample by sample: ``rule(t, y)`` is True from the first sample (time t in s, positions
    y = [x1, θ1, x2, θ2]) at which it has fallen; `at_end` says whether a run that ended without such a sample
    has fallen all the same."""

    def __call__(self, t: float, y: np.ndarray) -> bool:
        """The balance rule: a pendulum at or past `FALL_ANGLE` from the upright."""
        return bool(max(abs(y[POLE_OUTPUTS[0]]), abs(y[POLE_OUTPUTS[1]])) >= FALL_ANGLE)

    def at_end(self) -> bool:
        return False


class CatchFallRule(FallRule):
    """The swing-up rule: fallen once a pendulum leaves the upright region (|wrap θ_j| ≥ `FALL_ANGLE`) after
    both have been caught, held within `CATCH_ANGLE` of the upright for `CATCH_HOLD` (a swing through the
    top is no catch), or at the end if they never were."""

    def __init__(self) -> None:
        self.caught = False
        self._entered: float | None = None

    def __call__(self, t: float, y: np.ndarray) -> bool:
        angles = np.abs(wrap(y[list(POLE_OUTPUTS)]))
        if not self.caught:
            inside = bool(angles.max() <= CATCH_ANGLE)
            self._entered = (t if self._entered is None else self._entered) if inside else None
            self.caught = self._entered is not None and t - self._entered >= CATCH_HOLD - 1e-9
            return False
        return bool(angles.max() >= FALL_ANGLE)

    def at_end(self) -> bool:
        return not self.caught


class Balance(base.Task):
    """Keep both pendulums upright and both carts centred.

    ``default_controller``: the registered controller the CLI runs on this task unless told otherwise.

    Args:
      params: the `Params` of the plant; only checked here (the physics is built from them by `balance`).
      initial_state: 8 values x0 = [x1, θ1, x2, θ2, ẋ1, θ̇1, ẋ2, θ̇2]; default a small random
        near-upright start (|x_j| ≤ 0.05 m, |θ_j| ≤ 0.05 rad, q̇ ~ 0.01 N(0, 1)).
      random: a seed or `numpy.random.RandomState` for the random start and the measurement noise.
      noise_snr_db: SNR of the white Gaussian noise on ``measured`` (module docstring), dB; or
      noise_std: its standard deviation directly (m and rad).  Default: no noise.
      disturbance: a `Disturbance` on the plant, or None.
    """

    def __init__(self, params: Params | None = None, initial_state: ArrayLike | None = None,
                 random: int | np.random.RandomState | None = None,
                 noise_snr_db: float | None = None, noise_std: float | None = None,
                 disturbance: Disturbance | None = None) -> None:
        self._params = check_integrable(as_params(params))
        self._initial_state = None if initial_state is None else check_state(initial_state, self._params)
        if noise_snr_db is not None and noise_std is not None:
            raise InputError("give noise_snr_db or noise_std, not both")
        if noise_snr_db is not None:
            low, high = NOISE_SNR_RANGE_DB
            noise_snr_db = real("noise_snr_db", noise_snr_db, low=low, high=high, unit="dB")
        if noise_std is not None:
            noise_std = real("noise_std", noise_std, low=0.0)
        if disturbance is not None and not isinstance(disturbance, Disturbance):
            raise InputError(f"disturbance must be a pdip_mj.Disturbance, got {type(disturbance).__name__}")
        if random is not None and not isinstance(random, np.random.RandomState):
            random = integer("random (the seed)", random, low=0)
        self._noise_snr_db, self.disturbance = noise_snr_db, disturbance
        self.noise_std = 0.0 if noise_std is None else noise_std
        self._noise = np.zeros(len(OUTPUTS))
        #: The environment's control period, s (set by `environment`; None: not known, not checked).
        self.control_timestep: float | None = None
        super().__init__(random=random)

    default_controller = "ofmpc"

    @property
    def params(self) -> Params:
        return self._params

    @staticmethod
    def nominal_start() -> np.ndarray:
        """The task's start without its random perturbation: at rest, upright and centred."""
        return np.zeros(len(STATES))

    @staticmethod
    def fall_rule() -> FallRule:
        """How a run of this task falls (`FallRule`): what the summary, the video's FALLEN mark, the sweeps'
        success and the early stop follow."""
        return FallRule()

    @staticmethod
    def goal_error(y: np.ndarray) -> np.ndarray:
        """The outputs y (rows [x1, θ1, x2, θ2]) relative to the task's goal, what the settling band bounds."""
        return y

    @property
    def visualize_reward(self) -> bool:
        return False

    @visualize_reward.setter
    def visualize_reward(self, value: bool) -> None:
        if value:
            raise InputError("the balance task does not support visualize_reward: the geoms' colours say which "
                             "cart is which (1 blue, 2 orange), and reward colouring would overwrite them")

    def random_start(self) -> np.ndarray:
        """The episode's start x0 when no ``initial_state`` is given: |x_j|, |θ_j| ≤ 0.05 uniform, q̇ ~ 0.01 N(0, 1)."""
        n = len(JOINTS)
        return np.concatenate([self.random.uniform(-0.05, 0.05, n), 0.01 * self.random.randn(n)])

    def initialize_episode(self, physics: Physics) -> None:
        x0 = self._initial_state if self._initial_state is not None else self.random_start()
        physics.set_state_vector(x0)
        physics.data.qfrc_applied[:] = 0.0
        physics.disturbance = self.disturbance
        if self._noise_snr_db is not None:
            rms = float(np.sqrt(np.mean(x0[:len(OUTPUTS)] ** 2)))
            if rms == 0.0:
                raise InputError("noise_snr_db is relative to the initial output's power, which is zero here; "
                                 "give noise_std instead")
            self.noise_std = rms / 10.0 ** (self._noise_snr_db / 20.0)
        self._draw_noise()
        super().initialize_episode(physics)

    def _draw_noise(self) -> None:
        """The sensor noise of the coming observation, drawn once per step (so reading it twice is the same)."""
        self._noise = self.noise_std * self.random.randn(len(OUTPUTS)) if self.noise_std else np.zeros(len(OUTPUTS))

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """The cart forces [u1, u2] in N, bounded by the actuators' ``ctrlrange`` (±u_max)."""
        low, high = physics.model.actuator_ctrlrange.T
        return specs.BoundedArray((physics.model.nu,), np.float64, low.copy(), high.copy(),
                                  name=",".join(physics.model.id2name(i, "actuator") for i in range(physics.model.nu)))

    def before_step(self, action: ArrayLike, physics: Physics) -> None:
        check_period(action, self.control_timestep)
        physics.set_control(check_action(action))

    def after_step(self, physics: Physics) -> None:
        self._draw_noise()

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        """``position``, ``velocity`` and ``measured``; the spec is inferred from it (so ``flat_observation`` works)."""
        obs = collections.OrderedDict()
        obs["position"] = physics.generalized_position()
        obs["velocity"] = physics.generalized_velocity()
        obs["measured"] = obs["position"] + self._noise
        return obs

    def get_reward(self, physics: Physics) -> float:
        r"""Smooth reward in [0, 1], 1 only upright, centred, at rest and unforced (cf. cartpole).

        The product of: upright Π (1 + cos θ_j)/2; centred (1 + Π g(x_j / x_max))/2; small control
        (4 + Π max(0, 1 − (u_j/u_max)²))/5; small velocity (1 + min g(q̇_i / 5))/2, with the Gaussian
        g(z) = 0.1^{z²}.  These are dm_control's ``rewards.tolerance`` with zero bounds (gaussian, value 0.1 at
        the margin; quadratic, 0 at the margin), written out since the environment evaluates it every step.
        """
        p = self._params
        q, qdot = physics.generalized_position(), physics.generalized_velocity()
        poles, carts = q[list(POLE_OUTPUTS)], q[list(CART_OUTPUTS)]
        upright = np.prod((np.cos(poles) + 1.0) / 2.0)
        centred = (1.0 + np.prod(_GAUSSIAN_AT_MARGIN ** ((carts / p.x_max) ** 2))) / 2.0
        small_control = (4.0 + np.prod(np.maximum(0.0, 1.0 - (physics.data.ctrl / p.u_max) ** 2))) / 5.0
        small_velocity = (1.0 + np.min(_GAUSSIAN_AT_MARGIN ** ((qdot / 5.0) ** 2))) / 2.0
        return float(upright * centred * small_control * small_velocity)


class SwingUp(Balance):
    """Swing both pendulums up from hanging, then balance them with the carts centred (cf. dm_control's
    cartpole ``swingup``).

    Start (unless ``initial_state`` is given): θ_j = π + 0.01 N(0, 1), the carts and every velocity
    0.01 N(0, 1), from ``random``.  Reward: the smooth reward of `Balance` (it reads cos θ, so a full turn is
    upright again); ``sparse=True``: 1 when both |x_j| ≤ `SPARSE_CART` and cos θ_j ≥ `SPARSE_COSINE`, else 0.
    Angles count modulo 2π (`goal_error`), and a run falls as `CatchFallRule` says.
    """

    default_controller = "swingup"

    def __init__(self, sparse: bool = False, **kwargs: Any) -> None:
        if not isinstance(sparse, bool):
            raise InputError(f"sparse must be True or False, got {sparse!r}")
        self.sparse = sparse
        super().__init__(**kwargs)

    def random_start(self) -> np.ndarray:
        """Hanging: θ_j = π + 0.01 N(0, 1), the carts and every velocity 0.01 N(0, 1) (cartpole's start)."""
        x0 = 0.01 * self.random.randn(len(STATES))
        x0[list(POLE_OUTPUTS)] += np.pi
        return x0

    @staticmethod
    def nominal_start() -> np.ndarray:
        """At rest, hanging (θ_j = π), centred."""
        x0 = np.zeros(len(STATES))
        x0[list(POLE_OUTPUTS)] = np.pi
        return x0

    @staticmethod
    def fall_rule() -> FallRule:
        return CatchFallRule()

    @staticmethod
    def goal_error(y: np.ndarray) -> np.ndarray:
        error = np.array(y, dtype=float)
        error[..., list(POLE_OUTPUTS)] = wrap(error[..., list(POLE_OUTPUTS)])
        return error

    def get_reward(self, physics: Physics) -> float:
        if not self.sparse:
            return super().get_reward(physics)
        carts, poles = physics.cart_positions(), physics.pole_angles()
        return float(np.all(np.abs(carts) <= SPARSE_CART) and np.all(np.cos(poles) >= SPARSE_COSINE))


def check_state(x0: ArrayLike, params: Params) -> np.ndarray:
    """x0 as a float array of 8 finite values, or 4 positions at rest, with both carts on the rails and within
    what a physics step integrates (`MAX_ANGLE`, `MAX_SPEED`), else an `InputError`."""
    if _shape(x0) == (len(OUTPUTS),):
        x0 = np.concatenate([np.asarray(vector("initial_state", x0, len(OUTPUTS), "[x1, θ1, x2, θ2]")),
                             np.zeros(len(OUTPUTS))])
    x = vector("initial_state", x0, len(STATES), "[x1, θ1, x2, θ2, ẋ1, θ̇1, ẋ2, θ̇2] (m, rad, m/s, rad/s), or "
               "4 positions [x1, θ1, x2, θ2] at rest")
    if np.abs(x[list(POLE_OUTPUTS)]).max() > MAX_ANGLE:
        raise InputError(f"initial_state: |θ_j| must be <= {MAX_ANGLE:g} rad (beyond, an angle keeps too few digits "
                         f"for a {PHYSICS_TIMESTEP:g} s step), got {x[list(POLE_OUTPUTS)].tolist()}")
    if np.abs(x[len(OUTPUTS):]).max() > MAX_SPEED:
        raise InputError(f"initial_state: every velocity must be <= {MAX_SPEED:g} m/s or rad/s (1 m or 1 rad per "
                         f"{PHYSICS_TIMESTEP:g} s physics step), got {x[len(OUTPUTS):].tolist()}")
    carts = x[list(CART_OUTPUTS)]
    if np.any(np.abs(carts) > params.x_max):
        raise InputError(f"initial_state puts a cart outside the rails: x1, x2 = {carts.tolist()} m, "
                         f"|x_j| ≤ x_max = {params.x_max} m")
    return x


def _shape(value: ArrayLike) -> tuple[int, ...] | None:
    """numpy's shape of ``value``, or None for a ragged sequence (which `vector` then names)."""
    try:
        return np.shape(value)
    except ValueError:
        return None


def check_action(action: ArrayLike) -> np.ndarray:
    """The action as 2 finite cart forces, else an `InputError` (bounds are MuJoCo's ctrlrange)."""
    return vector("action", action, len(ACTUATORS), "[u1, u2], the cart forces in N")


def check_period(action: ArrayLike, control_timestep: float | None) -> None:
    """Refuse an action whose controller was designed for another period than the environment steps at."""
    Ts = getattr(action, "Ts", None)
    if Ts is not None and control_timestep is not None and abs(Ts - control_timestep) > 1e-9 * control_timestep:
        raise InputError(f"the controller was designed for Ts = {Ts:g} s, but this environment steps every "
                         f"{control_timestep:g} s; load it with environment_kwargs={{'control_timestep': {Ts:g}}} "
                         f"(pdip_mj.simulate does this by itself)")


def check_time_limit(time_limit: float) -> float:
    """A positive number of seconds, or ``inf`` (an episode that never ends, as in dm_control)."""
    if isinstance(time_limit, float) and time_limit == float("inf"):
        return time_limit
    return real("time_limit", time_limit, low=0.0, strict_low=True, unit="s")


def environment(task: base.Task, time_limit: float, environment_kwargs: dict | None,
                control_timestep: float = CONTROL_TIMESTEP) -> control.Environment:
    """The `control.Environment` of ``task`` on a `Physics` of its ``params``: what every factory returns.

    ``control_timestep`` is the task's default period; ``environment_kwargs`` may set another (a whole number
    of physics steps, else an `InputError` naming both) and anything else `control.Environment` takes.
    """
    kwargs = {"control_timestep": control_timestep, **(environment_kwargs or {})}
    control_substeps(kwargs["control_timestep"], "control_timestep")
    env = control.Environment(Physics.from_params(task.params), task, time_limit=check_time_limit(time_limit),
                              **kwargs)
    task.control_timestep = env.control_timestep()
    return env


def registered(task_class: type[Balance], *tags: str) -> Callable[[Callable[..., control.Environment]],
                                                                 Callable[..., control.Environment]]:
    """``@registered(TaskClass, "tag")`` adds the decorated factory to `SUITE` under its name, recording the
    `Balance` (sub)class whose rules (`Balance.fall_rule`, `Balance.goal_error`) its runs follow."""
    def decorate(factory: Callable[..., control.Environment]) -> Callable[..., control.Environment]:
        factory.task_class = task_class  # type: ignore[attr-defined]
        return SUITE.add(*tags)(factory)
    return decorate


def task_class(task_name: str) -> type[Balance]:
    """The task class of a registered task (`Balance` for a factory registered without one)."""
    if task_name not in SUITE:
        raise InputError(f"unknown task {task_name!r}; tasks: {', '.join(SUITE)}")
    return getattr(SUITE[task_name], "task_class", Balance)


@registered(Balance, "paper")
def balance(time_limit: float = DEFAULT_DURATION, params: Params | None = None,
            initial_state: ArrayLike | None = None, random: int | np.random.RandomState | None = None,
            noise_snr_db: float | None = None, noise_std: float | None = None,
            disturbance: Disturbance | None = None, environment_kwargs: dict | None = None) -> control.Environment:
    """Balance both pendulums from ``initial_state`` (default: small random near-upright start)."""
    task = Balance(params=params, initial_state=initial_state, random=random, noise_snr_db=noise_snr_db,
                   noise_std=noise_std, disturbance=disturbance)
    return environment(task, time_limit, environment_kwargs)


@registered(SwingUp, "swing_up")
def swingup(time_limit: float = DEFAULT_DURATION, params: Params | None = None,
            initial_state: ArrayLike | None = None, random: int | np.random.RandomState | None = None,
            noise_snr_db: float | None = None, noise_std: float | None = None,
            disturbance: Disturbance | None = None, environment_kwargs: dict | None = None) -> control.Environment:
    """Swing both pendulums up from hanging and balance them (`SwingUp`, smooth reward)."""
    task = SwingUp(params=params, initial_state=initial_state, random=random, noise_snr_db=noise_snr_db,
                   noise_std=noise_std, disturbance=disturbance)
    return environment(task, time_limit, environment_kwargs)


@registered(SwingUp, "swing_up")
def swingup_sparse(time_limit: float = DEFAULT_DURATION, params: Params | None = None,
                   initial_state: ArrayLike | None = None, random: int | np.random.RandomState | None = None,
                   noise_snr_db: float | None = None, noise_std: float | None = None,
                   disturbance: Disturbance | None = None,
                   environment_kwargs: dict | None = None) -> control.Environment:
    """`swingup` with the sparse reward (1 inside cartpole's box, else 0)."""
    task = SwingUp(sparse=True, params=params, initial_state=initial_state, random=random,
                   noise_snr_db=noise_snr_db, noise_std=noise_std, disturbance=disturbance)
    return environment(task, time_limit, environment_kwargs)


def load(task_name: str = "balance", task_kwargs: dict | None = None,
         environment_kwargs: dict | None = None) -> control.Environment:
    """The `control.Environment` of task ``task_name`` (see `SUITE`), like ``dm_control.suite.load``.

    ``task_kwargs`` go straight to the task's factory: ``time_limit`` (s, default 10; where
    ``dm_control.suite.load`` takes it), ``params``, ``initial_state``, ``random``, ``noise_snr_db``,
    ``noise_std``, ``disturbance``.  ``environment_kwargs`` go to `control.Environment` (``control_timestep``,
    ``flat_observation``, ...; ``time_limit`` is accepted there too, but not in both).
    """
    if task_name not in SUITE:
        raise InputError(f"unknown task {task_name!r}; tasks: {', '.join(SUITE)}")
    factory = SUITE[task_name]
    task_kwargs, environment_kwargs = dict(task_kwargs or {}), dict(environment_kwargs or {})
    known = [name for name in inspect.signature(factory).parameters if name != "environment_kwargs"]
    unknown = set(task_kwargs) - set(known)
    if unknown:
        raise TypeError(f"unknown task_kwargs {sorted(unknown)} for task {task_name!r}; known: {known}")
    if "time_limit" in environment_kwargs:
        if "time_limit" in task_kwargs:
            raise InputError("time_limit given in both task_kwargs and environment_kwargs; give it once")
        task_kwargs["time_limit"] = environment_kwargs.pop("time_limit")
    return factory(environment_kwargs=environment_kwargs, **task_kwargs)


_reused = threading.local()
#: `reusing_physics` keeps at most this many `Physics` per thread.
_REUSED_MAX = 8


@contextlib.contextmanager
def reusing_physics() -> Iterator[None]:
    """Within it, `Physics.from_params` (so every factory) reuses one `Physics` per `Params` and thread: building
    one costs ~3 ms (dm_control's wrapper), a tenth of a 10 s run.  For loops that reset the environment before
    stepping it and keep one environment at a time, as `pdip_mj.simulate` does; every other caller gets a new
    `Physics`, so two environments never share one."""
    before = getattr(_reused, "active", False)
    _reused.__dict__.setdefault("physics", {})
    _reused.active = True
    try:
        yield
    finally:
        _reused.active = before
