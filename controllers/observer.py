r"""State estimators, one verb for both: ``x_hat = estimator.make_step(observation, u_prev)``.

* `FullState` reads the true state from the ``position`` and ``velocity`` observations.
* `Kalman` is the paper's steady-state Kalman filter (Section IV-B, Q_n = I₈, R_n = I₄) in **filter form**,
  reading the noisy ``measured`` positions:

  .. math::  \hat x(k|k-1) = A_d \hat x(k-1|k-1) + B_d u(k-1)   \quad\text{(prediction)}

             \hat x(k|k) = \hat x(k|k-1) + L_f (y(k) - C_d \hat x(k|k-1))   \quad\text{(measurement update)}

  The first estimate is x̂(0|−1) = [y(0); 0]: measured positions, zero velocities.  The paper's printed L
  (25) matches neither form exactly (ERRATA 12); ``pdip-mj check-model`` prints both beside it.
"""

from __future__ import annotations

import numpy as np

from pdip_mj.controllers import design
from pdip_mj.errors import InputError


class FullState:
    """The true state x = [q, q̇] from the observations (the paper's Section IV-A)."""

    name = "full"
    label = "full state"

    def reset(self) -> None:
        pass

    def make_step(self, observation, u_prev) -> np.ndarray:
        return np.concatenate([observation["position"], observation["velocity"]])

    @staticmethod
    def outputs(observation) -> np.ndarray:
        return np.asarray(observation["position"], dtype=float)


class Kalman:
    """Steady-state Kalman filter (filter form) on the discrete design model; see the module docstring."""

    name = "kalman"
    label = "Kalman"

    def __init__(self, plant: design.Plant, Qn=None, Rn=None):
        self.plant = plant
        self.L, _, _ = design.kalman_gains(plant, Qn, Rn)
        self._x = None

    def reset(self) -> None:
        self._x = None

    @staticmethod
    def outputs(observation) -> np.ndarray:
        return np.asarray(observation["measured"], dtype=float)

    def make_step(self, observation, u_prev) -> np.ndarray:
        y = self.outputs(observation)
        if self._x is None:
            prior = np.concatenate([y, np.zeros(4)])
        else:
            prior = self.plant.A @ self._x + self.plant.B @ u_prev
        self._x = prior + self.L @ (y - self.plant.C @ prior)
        return self._x.copy()


#: The observers by name; the first is the default.
OBSERVERS = {FullState.name: FullState, Kalman.name: Kalman}


def make_observer(observer: str | None, plant: design.Plant):
    """``None`` or ``"full"``: `FullState`; ``"kalman"``: `Kalman` on ``plant``."""
    if observer is None or observer == FullState.name:
        return FullState()
    if observer == Kalman.name:
        return Kalman(plant)
    raise InputError(f"unknown observer {observer!r}; observers: {', '.join(OBSERVERS)} (default {FullState.name})")
