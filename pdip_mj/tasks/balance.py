"""The balance task, the paper's: keep both pendulums upright and both carts centred (`Balance`, registered as
``balance``), and its fall rule (`FallRule`: a pendulum at or past horizontal)."""

from __future__ import annotations

import collections

import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs
from numpy.typing import ArrayLike

from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError, integer, real
from pdip_mj.model import check_integrable
from pdip_mj.params import CART_OUTPUTS, DEFAULT_DURATION, OUTPUTS, POLE_OUTPUTS, STATES, Params, as_params
from pdip_mj.rig import NO_EFFECTS, Actuator, RigEffects, force_noise_rng
from pdip_mj.tasks.inputs import NOISE_SNR_RANGE_DB, check_action, check_period, check_state
from pdip_mj.tasks.physics import JOINTS, Physics
from pdip_mj.tasks.registry import environment, registered

__all__ = ["FALL_ANGLE", "Balance", "FallRule", "balance", "rig_effects"]

#: dm_control's ``rewards.tolerance`` default: a Gaussian worth 0.1 at the margin.
_GAUSSIAN_AT_MARGIN = 0.1
#: A pendulum at or past this angle from the upright (horizontal), rad, has fallen.
FALL_ANGLE = np.pi / 2


class FallRule:
    """A run's fall, sample by sample: ``rule(t, y)`` is True from the first sample (time t in s, positions
    y = [x1, θ1, x2, θ2]) at which it has fallen; `at_end` says whether a run that ended without such a sample
    has fallen all the same."""

    def __call__(self, t: float, y: np.ndarray) -> bool:
        """The balance rule: a pendulum at or past `FALL_ANGLE` from the upright."""
        return bool(max(abs(y[POLE_OUTPUTS[0]]), abs(y[POLE_OUTPUTS[1]])) >= FALL_ANGLE)

    def at_end(self) -> bool:
        """Whether a run that ended without a fallen sample has fallen all the same: never, for the balance."""
        return False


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
      effects: the rig's effects on the plant (`pdip_mj.rig.RigEffects`: input delay, actuator lag, force
        noise, encoder steps), or None: the ideal plant.  The force noise has a stream of its own, seeded
        from ``random``, so the sensor noise of a seed is the same with it or without.
    """

    def __init__(self, params: Params | None = None, initial_state: ArrayLike | None = None,
                 random: int | np.random.RandomState | None = None,
                 noise_snr_db: float | None = None, noise_std: float | None = None,
                 disturbance: Disturbance | None = None, effects: RigEffects | None = None) -> None:
        self._params = check_integrable(as_params(params))
        if effects is not None and not isinstance(effects, RigEffects):
            raise InputError(f"effects must be a pdip_mj.rig.RigEffects, got {type(effects).__name__}")
        self.effects = NO_EFFECTS if effects is None else effects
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
        self._force_rng = force_noise_rng(random)  # drawn from only with force noise
        self._noise_snr_db, self.disturbance = noise_snr_db, disturbance
        self.noise_std = 0.0 if noise_std is None else noise_std
        self._noise = np.zeros(len(OUTPUTS))
        #: The environment's control period, s (set by `environment`; None: not known, not checked).
        self.control_timestep: float | None = None
        super().__init__(random=random)

    default_controller = "ofmpc"

    def reseed(self, seed: int | np.ndarray) -> None:
        """Seed the random start and the sensor noise with ``seed`` (an int, or the words of a longer seed), and
        the force noise's stream with it (`pdip_mj.rig.force_noise_rng`), as a task made with ``random=seed``."""
        self.random.seed(seed)
        self._force_rng = force_noise_rng(self.random if isinstance(seed, np.ndarray) else seed)

    @property
    def params(self) -> Params:
        """The plant's `Params`."""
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
        """Always False: the geoms' colours say which pendulum is which."""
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
        """Start the episode: its state (the task's initial state, else a random one), no applied forces, the
        disturbance, the rig's actuator and the sensor noise's size."""
        x0 = self._initial_state if self._initial_state is not None else self.random_start()
        physics.set_state_vector(x0)
        physics.data.qfrc_applied[:] = 0.0
        physics.disturbance = self.disturbance
        physics.actuator = (Actuator(self.effects, self._params.u_max, self._force_rng)
                            if self.effects.actuated else None)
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
        """Check the action's period and its forces, and command them to the plant."""
        check_period(action, self.control_timestep)
        physics.command(check_action(action))

    def after_step(self, physics: Physics) -> None:
        """Draw the next step's sensor noise."""
        self._draw_noise()

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        """``position``, ``velocity`` and ``measured``; the spec is inferred from it (so ``flat_observation`` works)."""
        obs = collections.OrderedDict()
        obs["position"] = physics.generalized_position()
        obs["velocity"] = physics.generalized_velocity()
        obs["measured"] = self.effects.quantise(obs["position"] + self._noise)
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


#: Tasks are tagged by what they are ("paper": the paper's balance; "swing_up"), not "benchmarking": dm_control's
#: benchmarking tasks take actions in [-1, 1], and these take the cart forces in N (the Gymnasium
#: environments, `pdip_mj.gym`, take [-1, 1]).
@registered(Balance, "paper", default=True)
def balance(time_limit: float = DEFAULT_DURATION, params: Params | None = None,
            initial_state: ArrayLike | None = None, random: int | np.random.RandomState | None = None,
            noise_snr_db: float | None = None, noise_std: float | None = None,
            disturbance: Disturbance | None = None, input_delay: float = 0.0, actuator_tau: float = 0.0,
            force_noise_std: float = 0.0, encoder_resolution: tuple[float, float] | None = None,
            environment_kwargs: dict | None = None) -> control.Environment:
    """Balance both pendulums from ``initial_state`` (default: small random near-upright start); the rig's
    effects as `pdip_mj.Run` names them (`pdip_mj.rig`)."""
    task = Balance(params=params, initial_state=initial_state, random=random, noise_snr_db=noise_snr_db,
                   noise_std=noise_std, disturbance=disturbance,
                   effects=rig_effects(input_delay, actuator_tau, force_noise_std, encoder_resolution))
    return environment(task, time_limit, environment_kwargs)


def rig_effects(input_delay: float = 0.0, actuator_tau: float = 0.0, force_noise_std: float = 0.0,
                encoder_resolution: tuple[float, float] | None = None) -> RigEffects | None:
    """A factory's effect keywords as a checked `pdip_mj.rig.RigEffects`, or None when every one is zero."""
    effects = RigEffects(input_delay, actuator_tau, force_noise_std, encoder_resolution)
    return effects if effects.any else None
