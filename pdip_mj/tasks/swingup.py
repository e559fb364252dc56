"""The swing-up tasks: both pendulums from hanging to balanced (`SwingUp`, registered as ``swingup`` with the
balance task's smooth reward and ``swingup_sparse`` with cartpole's sparse one), and their fall rule
(`CatchFallRule`: fallen once a pendulum leaves the upright after the catch, or never caught)."""

from __future__ import annotations

from typing import Any

import numpy as np
from dm_control.rl import control
from numpy.typing import ArrayLike

from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError
from pdip_mj.params import DEFAULT_DURATION, POLE_OUTPUTS, STATES, Params
from pdip_mj.tasks.balance import FALL_ANGLE, Balance, FallRule, rig_effects
from pdip_mj.tasks.physics import Physics
from pdip_mj.tasks.registry import environment, registered

__all__ = ["CATCH_ANGLE", "CATCH_HOLD", "SPARSE_CART", "SPARSE_COSINE", "CatchFallRule", "SwingUp", "swingup",
           "swingup_sparse", "wrap"]

#: The swing-up's catch region: both pendulums within this angle of the upright (modulo 2π), rad; held for
#: `CATCH_HOLD`, s, it is a catch.
CATCH_ANGLE, CATCH_HOLD = 0.3, 0.5
#: The sparse swing-up reward's box, as dm_control's cartpole: |x_j| ≤ 0.25 m and cos θ_j ≥ 0.995.
SPARSE_CART, SPARSE_COSINE = 0.25, 0.995


def wrap(theta: ArrayLike) -> np.ndarray:
    """Angles modulo 2π, in [−π, π): a pendulum turned through a full circle is upright again at 0."""
    return np.remainder(np.asarray(theta, dtype=float) + np.pi, 2.0 * np.pi) - np.pi


class CatchFallRule(FallRule):
    """The swing-up rule: fallen once a pendulum leaves the upright region (|wrap θ_j| ≥ `FALL_ANGLE`) after
    both have been caught, held within `CATCH_ANGLE` of the upright for `CATCH_HOLD` (a swing through the
    top is no catch), or at the end if they never were."""

    def __init__(self) -> None:
        self.caught = False
        self._entered: float | None = None

    def __call__(self, t: float, y: np.ndarray) -> bool:
        """Whether the run has fallen at sample (t, y): caught first, then a pendulum past horizontal."""
        angles = np.abs(wrap(y[list(POLE_OUTPUTS)]))
        if not self.caught:
            inside = bool(angles.max() <= CATCH_ANGLE)
            self._entered = (t if self._entered is None else self._entered) if inside else None
            self.caught = self._entered is not None and t - self._entered >= CATCH_HOLD - 1e-9
            return False
        return bool(angles.max() >= FALL_ANGLE)

    def at_end(self) -> bool:
        """A run never caught has fallen at its end."""
        return not self.caught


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
        """The swing-up's rule: a fall counts only after the catch (`CatchFallRule`)."""
        return CatchFallRule()

    @staticmethod
    def goal_error(y: np.ndarray) -> np.ndarray:
        """The outputs with the angles modulo 2π, so a full turn is upright again."""
        error = np.array(y, dtype=float)
        error[..., list(POLE_OUTPUTS)] = wrap(error[..., list(POLE_OUTPUTS)])
        return error

    def get_reward(self, physics: Physics) -> float:
        """The smooth reward of the balance, or the sparse one (1 inside the goal region, else 0)."""
        if not self.sparse:
            return super().get_reward(physics)
        carts, poles = physics.cart_positions(), physics.pole_angles()
        return float(np.all(np.abs(carts) <= SPARSE_CART) and np.all(np.cos(poles) >= SPARSE_COSINE))


@registered(SwingUp, "swing_up")
def swingup(time_limit: float = DEFAULT_DURATION, params: Params | None = None,
            initial_state: ArrayLike | None = None, random: int | np.random.RandomState | None = None,
            noise_snr_db: float | None = None, noise_std: float | None = None,
            disturbance: Disturbance | None = None, input_delay: float = 0.0, actuator_tau: float = 0.0,
            force_noise_std: float = 0.0, encoder_resolution: tuple[float, float] | None = None,
            environment_kwargs: dict | None = None) -> control.Environment:
    """Swing both pendulums up from hanging and balance them (`SwingUp`, smooth reward)."""
    task = SwingUp(params=params, initial_state=initial_state, random=random, noise_snr_db=noise_snr_db,
                   noise_std=noise_std, disturbance=disturbance,
                   effects=rig_effects(input_delay, actuator_tau, force_noise_std, encoder_resolution))
    return environment(task, time_limit, environment_kwargs)


@registered(SwingUp, "swing_up")
def swingup_sparse(time_limit: float = DEFAULT_DURATION, params: Params | None = None,
                   initial_state: ArrayLike | None = None, random: int | np.random.RandomState | None = None,
                   noise_snr_db: float | None = None, noise_std: float | None = None,
                   disturbance: Disturbance | None = None, input_delay: float = 0.0, actuator_tau: float = 0.0,
                   force_noise_std: float = 0.0, encoder_resolution: tuple[float, float] | None = None,
                   environment_kwargs: dict | None = None) -> control.Environment:
    """`swingup` with the sparse reward (1 inside cartpole's box, else 0)."""
    task = SwingUp(sparse=True, params=params, initial_state=initial_state, random=random,
                   noise_snr_db=noise_snr_db, noise_std=noise_std, disturbance=disturbance,
                   effects=rig_effects(input_delay, actuator_tau, force_noise_std, encoder_resolution))
    return environment(task, time_limit, environment_kwargs)
