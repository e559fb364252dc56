"""The dm_control task: balance both pendulums upright with the carts centred.

In the style of ``dm_control.suite``: a `Physics` subclass with named accessors, a `Balance` task, and
task factories registered in `SUITE`; `load` builds a viewer-less `dm_control.rl.control.Environment`.

Observations (float64): ``position`` = [x1, θ1, x2, θ2] (m, rad), ``velocity`` = [ẋ1, θ̇1, ẋ2, θ̇2], and
``measured``: the positions as a sensor reads them, with white Gaussian noise when asked for.

Measurement noise (ERRATA 13): ``noise_snr_db`` sets one standard deviation for the four channels,
σ = rms(y(0)) / 10^(SNR/20), where rms(y(0)) = √(mean of y_i(0)²) is the RMS of the initial output
vector: the power MATLAB's ``awgn(y0, SNR, 'measured')`` would measure.  (From x̿ at 35 dB, σ ≈ 1.7 mm or
mrad.)  ``noise_std`` sets σ directly instead.  The noise is drawn from the task's ``random`` seed.
Action: the cart forces [u1, u2] in N, bounds ±u_max (MuJoCo clamps to the actuators' ``ctrlrange``).
One control step is T_s = `CONTROL_TIMESTEP` = 0.05 s of physics.
"""

from __future__ import annotations

import collections

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers, rewards
from dm_env import specs

from pdip_mj.disturbance import Disturbance
from pdip_mj.model import build_model
from pdip_mj.params import CONTROL_TIMESTEP, Params

#: Joint names in ``qpos`` order: the generalised coordinates q of the paper.
JOINTS = ("x1", "theta1", "x2", "theta2")
CARTS, POLES, ACTUATORS = ("x1", "x2"), ("theta1", "theta2"), ("u1", "u2")
DEFAULT_TIME_LIMIT = 10.0  # s

SUITE = containers.TaggedTasks()


class Physics(dm_mujoco.Physics):
    """Physics of the double pendulum with the quantities of the paper read by name.

    ``disturbance`` (a `Disturbance` or None) is applied to ``qfrc_applied`` before every physics step.
    """

    disturbance: Disturbance | None = None

    def step(self, nstep: int = 1) -> None:
        if self.disturbance is None:
            return super().step(nstep)
        dofs = self._joint_dofs()
        if self.disturbance.kind == "constant":
            self.data.qfrc_applied[dofs] = self.disturbance(0.0)
            return super().step(nstep)
        for _ in range(nstep):
            self.data.qfrc_applied[dofs] = self.disturbance(self.data.time)
            super().step(1)

    @classmethod
    def from_params(cls, params: Params | None = None) -> "Physics":
        """A `Physics` of the MJCF compiled for ``params`` (default Table I)."""
        return cls.from_model(wrapper.MjModel(build_model(params)))

    def _joint_dofs(self) -> np.ndarray:
        """dof indices of `JOINTS`, looked up by name once."""
        if getattr(self, "_dofs", None) is None:
            self._dofs = self.model.jnt_dofadr[[self.model.name2id(j, "joint") for j in JOINTS]]
        return self._dofs

    def cart_positions(self) -> np.ndarray:
        """[x1, x2], m."""
        return self.named.data.qpos[list(CARTS)].copy()

    def pole_angles(self) -> np.ndarray:
        """[θ1, θ2], rad; positive tips the pendulum towards −x."""
        return self.named.data.qpos[list(POLES)].copy()

    def generalized_position(self) -> np.ndarray:
        """q = [x1, θ1, x2, θ2]."""
        return self.named.data.qpos[list(JOINTS)].copy()

    def generalized_velocity(self) -> np.ndarray:
        """q̇ = [ẋ1, θ̇1, ẋ2, θ̇2]."""
        return self.named.data.qvel[list(JOINTS)].copy()

    def state(self) -> np.ndarray:
        """x = [q, q̇], the paper's 8-state vector."""
        return np.concatenate([self.generalized_position(), self.generalized_velocity()])

    def set_state_vector(self, x) -> None:
        """Set q and q̇ from the 8-vector x = [q, q̇] and recompute derived quantities."""
        self.named.data.qpos[list(JOINTS)] = x[:4]
        self.named.data.qvel[list(JOINTS)] = x[4:]
        self.forward()

    def spring_length(self) -> float:
        """l_d, the 3-D distance between sites A and B, m."""
        return float(self.named.data.ten_length["spring"])

    def spring_tension(self) -> float:
        """k_s (l_d − l_o), N: positive when the spring is stretched and pulls A and B together."""
        k = self.named.model.tendon_stiffness["spring"]
        lo = self.named.model.tendon_lengthspring["spring"][0]
        return float(k * (self.spring_length() - lo))


class Balance(base.Task):
    """Keep both pendulums upright and both carts centred.

    Args:
      params: the `Params` of the plant; only checked here (the physics is built from them by `balance`).
      initial_state: 8 values x0 = [x1, θ1, x2, θ2, ẋ1, θ̇1, ẋ2, θ̇2]; default a small random
        near-upright start (|x_j| ≤ 0.05 m, |θ_j| ≤ 0.05 rad, q̇ ~ 0.01 N(0, 1)).
      random: a seed or `numpy.random.RandomState` for the random start and the measurement noise.
      noise_snr_db: SNR of the white Gaussian noise on ``measured`` (module docstring), dB; or
      noise_std: its standard deviation directly (m and rad).  Default: no noise.
      disturbance: a `Disturbance` on the plant, or None.
    """

    def __init__(self, params: Params | None = None, initial_state=None, random=None,
                 noise_snr_db: float | None = None, noise_std: float | None = None,
                 disturbance: Disturbance | None = None):
        self._params = Params() if params is None else params
        if not isinstance(self._params, Params):
            raise TypeError(f"params must be a pdip_mj.Params, got {type(self._params).__name__}")
        self._initial_state = None if initial_state is None else check_state(initial_state, self._params)
        if noise_snr_db is not None and noise_std is not None:
            raise ValueError("give noise_snr_db or noise_std, not both")
        if noise_snr_db is not None and not np.isfinite(noise_snr_db):
            raise ValueError(f"noise_snr_db must be finite, got {noise_snr_db!r}")
        if noise_std is not None and not (np.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std must be finite and >= 0, got {noise_std!r}")
        if disturbance is not None and not isinstance(disturbance, Disturbance):
            raise TypeError(f"disturbance must be a pdip_mj.Disturbance, got {type(disturbance).__name__}")
        self._noise_snr_db, self._noise_std_given, self.disturbance = noise_snr_db, noise_std, disturbance
        self.noise_std = 0.0 if noise_std is None else float(noise_std)
        super().__init__(random=random)

    @property
    def params(self) -> Params:
        return self._params

    def initialize_episode(self, physics: Physics) -> None:
        if self._initial_state is not None:
            x0 = self._initial_state
        else:
            x0 = np.concatenate([self.random.uniform(-0.05, 0.05, 4), 0.01 * self.random.randn(4)])
        physics.set_state_vector(x0)
        physics.data.qfrc_applied[:] = 0.0
        physics.disturbance = self.disturbance
        if self._noise_snr_db is not None:
            rms = float(np.sqrt(np.mean(x0[:4] ** 2)))
            if rms == 0.0:
                raise ValueError("noise_snr_db is relative to the initial output's power, which is zero here; "
                                 "give noise_std instead")
            self.noise_std = rms / 10.0 ** (self._noise_snr_db / 20.0)
        super().initialize_episode(physics)

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        u = self._params.u_max
        return specs.BoundedArray((2,), np.float64, np.full(2, -u), np.full(2, u), name=",".join(ACTUATORS))

    def before_step(self, action, physics: Physics) -> None:
        physics.set_control(check_action(action))

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        obs = collections.OrderedDict()
        obs["position"] = physics.generalized_position()
        obs["velocity"] = physics.generalized_velocity()
        obs["measured"] = obs["position"] + self.noise_std * self.random.randn(4) if self.noise_std else \
            obs["position"].copy()
        return obs

    def observation_spec(self, physics: Physics) -> collections.OrderedDict:
        return collections.OrderedDict((name, specs.Array((4,), np.float64, name=name))
                                       for name in ("position", "velocity", "measured"))

    def get_reward(self, physics: Physics) -> float:
        """Smooth reward in [0, 1], 1 only upright, centred, at rest and unforced (cf. cartpole)."""
        upright = ((np.cos(physics.pole_angles()) + 1) / 2).prod()
        centred = (1 + rewards.tolerance(physics.cart_positions(), margin=self._params.x_max).prod()) / 2
        small_control = (4 + rewards.tolerance(physics.control() / self._params.u_max, margin=1,
                                               value_at_margin=0, sigmoid="quadratic").prod()) / 5
        small_velocity = (1 + rewards.tolerance(physics.generalized_velocity(), margin=5).min()) / 2
        return float(upright * centred * small_control * small_velocity)


def check_state(x0, params: Params) -> np.ndarray:
    """x0 as a float array of 8 finite values with both carts on the rails, else a ValueError."""
    x = np.asarray(x0, dtype=float).ravel() if np.ndim(x0) else np.array([x0], dtype=float)
    if x.shape != (8,):
        raise ValueError(f"initial_state needs 8 values [x1, θ1, x2, θ2, ẋ1, θ̇1, ẋ2, θ̇2], got {x.size}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"initial_state must be finite, got {x.tolist()}")
    carts = x[[0, 2]]
    if np.any(np.abs(carts) > params.x_max):
        raise ValueError(f"initial_state puts a cart outside the rails: x1, x2 = {carts.tolist()} m, "
                         f"|x_j| ≤ x_max = {params.x_max} m")
    return x


def check_action(action) -> np.ndarray:
    """The action as 2 finite cart forces, else a ValueError (bounds are MuJoCo's ctrlrange)."""
    u = np.asarray(action, dtype=float)
    if u.shape != (2,):
        raise ValueError(f"action must be the 2 cart forces [u1, u2] in N, got shape {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"action must be finite, got {u.tolist()}")
    return u


@SUITE.add("benchmarking")
def balance(time_limit: float = DEFAULT_TIME_LIMIT, params: Params | None = None, initial_state=None,
            random=None, noise_snr_db: float | None = None, noise_std: float | None = None,
            disturbance: Disturbance | None = None, environment_kwargs: dict | None = None) -> control.Environment:
    """Balance both pendulums from ``initial_state`` (default: small random near-upright start)."""
    task = Balance(params=params, initial_state=initial_state, random=random, noise_snr_db=noise_snr_db,
                   noise_std=noise_std, disturbance=disturbance)
    physics = Physics.from_params(task.params)
    kwargs = {"time_limit": time_limit, "control_timestep": CONTROL_TIMESTEP, **(environment_kwargs or {})}
    return control.Environment(physics, task, **kwargs)


def load(task_name: str = "balance", task_kwargs: dict | None = None,
         environment_kwargs: dict | None = None) -> control.Environment:
    """The `control.Environment` of task ``task_name`` (see `SUITE`), like ``dm_control.suite.load``.

    ``task_kwargs`` go to the task factory (``params``, ``initial_state``, ``random``, ``noise_snr_db``,
    ``noise_std``, ``disturbance``);
    ``environment_kwargs`` to `control.Environment` (``time_limit`` in s, default 10).
    """
    if task_name not in SUITE:
        raise ValueError(f"unknown task {task_name!r}; tasks: {', '.join(SUITE)}")
    task_kwargs = dict(task_kwargs or {})
    for reserved in ("environment_kwargs", "time_limit"):
        if reserved in task_kwargs:
            raise TypeError(f"pass {reserved!r} through environment_kwargs, not task_kwargs")
    allowed = {"params", "initial_state", "random", "noise_snr_db", "noise_std", "disturbance"}
    unknown = set(task_kwargs) - allowed
    if unknown:
        raise TypeError(f"unknown task_kwargs {sorted(unknown)}; known: {sorted(allowed)}")
    environment_kwargs = dict(environment_kwargs or {})
    time_limit = environment_kwargs.pop("time_limit", DEFAULT_TIME_LIMIT)
    return SUITE[task_name](time_limit=time_limit, environment_kwargs=environment_kwargs, **task_kwargs)
