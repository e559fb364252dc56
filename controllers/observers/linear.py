r"""The linear estimators: the true state (`FullState`), the paper's steady-state Kalman filter (`Kalman`) and the
same filter with a constant force on each cart (`DisturbanceKalman`), each with its options (`KalmanOptions`,
`DisturbanceKalmanOptions`).  See `pdip_mj.controllers.observers` (also for the ``delay`` each takes from its
controller)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg

from pdip_mj.controllers import design
from pdip_mj.controllers.delay import DelayModel, InputHistory
from pdip_mj.controllers.design import N_OUTPUTS, N_STATES
from pdip_mj.controllers.options import VARIANCE_RANGE, ObserverOptions, bounded, covariance, option

__all__ = ["DisturbanceKalman", "DisturbanceKalmanOptions", "FullState", "Kalman", "KalmanOptions", "Observation"]

#: An observation as the task returns it: ``position``, ``velocity`` and ``measured`` arrays.
Observation = Mapping[str, Any]


class FullState:
    """The true state x = [q, q̇] from the observations (the paper's Section IV-A)."""

    name = "full"
    label = "full state"
    Options = ObserverOptions
    options: dict[str, Any] | None = None
    disturbance: np.ndarray | None = None

    def __init__(self, plant: design.Plant | None = None, *, delay: DelayModel | None = None) -> None:
        pass

    def reset(self) -> None:
        pass

    def make_step(self, observation: Observation, u_prev: np.ndarray) -> np.ndarray:
        return np.concatenate([observation["position"], observation["velocity"]])

    def outputs(self, observation: Observation) -> np.ndarray:
        return np.asarray(observation["position"], dtype=float)


@dataclasses.dataclass(frozen=True)
class KalmanOptions(ObserverOptions):
    """The steady-state Kalman filter's covariances (a number c stands for c·I)."""

    Qn: Any = option(1.0, "process noise covariance Q_n, 8×8 (the paper's I₈)")
    Rn: Any = option(1.0, "measurement noise covariance R_n, 4×4 (the paper's I₄)")

    def __post_init__(self) -> None:
        defaults: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(self)}
        self._put("Qn", covariance("Qn", defaults["Qn"] if self.Qn is None else self.Qn, N_STATES))
        self._put("Rn", covariance("Rn", defaults["Rn"] if self.Rn is None else self.Rn, N_OUTPUTS))


class Kalman:
    """Steady-state Kalman filter (filter form) on the discrete design model; see the package docstring.

    Options (`KalmanOptions`): ``Qn`` (8×8 process noise) and ``Rn`` (4×4 measurement noise); a number c stands
    for c·I, and the defaults are `DEFAULT_QN` I₈ and `DEFAULT_RN` I₄.  ``options``: the covariances in effect.
    """

    name = "kalman"
    label = "Kalman"
    Options: type[KalmanOptions] = KalmanOptions
    #: Default process covariance, × I₈ (the paper's).
    DEFAULT_QN = KalmanOptions.Qn
    #: Default measurement covariance, × I₄ (the paper's).
    DEFAULT_RN = KalmanOptions.Rn

    def __init__(self, plant: design.Plant, *, delay: DelayModel | None = None, **options: Any) -> None:
        chosen = self.Options(**options)
        self.A, self.B, self.C = plant.A, plant.B, plant.C
        Qn, Rn = np.array(chosen.Qn), np.array(chosen.Rn)
        self.options: dict[str, Any] | None = chosen.settings()  # the covariances in effect
        self.L, _, _ = design.kalman_gains(plant, Qn, Rn)
        self._x: np.ndarray | None = None
        self._use_delay(delay)

    def _use_delay(self, delay: DelayModel | None) -> None:
        """The controller's input delay (None: none) and, with one, the history of the inputs the prediction
        carries (`pdip_mj.controllers.observers`)."""
        self.delay = delay
        self._past = InputHistory(0) if delay is None else delay.history()

    @property
    def disturbance(self) -> np.ndarray | None:
        """None: this filter has no disturbance state."""
        return None

    def reset(self) -> None:
        self._x = None
        self._past.reset()

    def outputs(self, observation: Observation) -> np.ndarray:
        return np.asarray(observation["measured"], dtype=float)

    def make_step(self, observation: Observation, u_prev: np.ndarray) -> np.ndarray:
        y = np.asarray(observation["measured"], dtype=float)
        delay = self.delay
        if delay is not None:
            self._past.push(u_prev)
        if self._x is None:
            prior = np.concatenate([y, np.zeros(self.A.shape[0] - N_OUTPUTS)])
        elif delay is None:
            prior = self.A @ self._x + self.B @ u_prev
        else:  # the inputs in flight drive x; a push enters through A's B_d block, undelayed
            prior = self.A @ self._x
            prior[:N_STATES] += delay.prediction_input(self._past)
        self._x = prior + self.L @ (y - self.C @ prior)
        return self._x[:N_STATES].copy()


@dataclasses.dataclass(frozen=True)
class DisturbanceKalmanOptions(KalmanOptions):
    """`KalmanOptions` with the disturbance's: tuned on the MuJoCo plant at 35 dB (`bench/bench_observer.py`)."""

    Rn: Any = option(0.01, "measurement noise covariance R_n, 4×4: a filter that trusts the sensors")
    Qd: float = option(3e4, "variance of each cart force's random-walk step, relative to Q_n: how fast the "
                                   "estimate follows a push")

    def __post_init__(self) -> None:
        super().__post_init__()
        default = next(f.default for f in dataclasses.fields(self) if f.name == "Qd")
        self._put("Qd", bounded("Qd", default if self.Qd is None else self.Qd, VARIANCE_RANGE))


class DisturbanceKalman(Kalman):
    """`Kalman` on the model augmented with constant cart forces; see the package docstring.

    Options (`DisturbanceKalmanOptions`): ``Qn`` (8×8, default I₈), ``Rn`` (4×4, default `DEFAULT_RN` I₄) and
    ``Qd``, the variance of the random-walk step of each cart force (default `DEFAULT_QD`: how fast the estimate
    follows a push).  ``disturbance`` is the current estimate d̂ = [d1, d2] (N).  The OfMPC's velocity state
    uses the filtered outputs C x̂ rather than the raw measurements (``outputs``).  The defaults are tuned on the
    MuJoCo plant at 35 dB; `bench/bench_observer.py` measures the settings tried.
    """

    name = "disturbance"
    label = "disturbance Kalman"
    Options: type[KalmanOptions] = DisturbanceKalmanOptions
    #: Default disturbance covariance Q_d (per step, N²-like units relative to Q_n = I₈).
    DEFAULT_QD = DisturbanceKalmanOptions.Qd
    #: Default measurement covariance, × I₄: a filter that trusts the sensors.
    DEFAULT_RN = DisturbanceKalmanOptions.Rn

    def __init__(self, plant: design.Plant, *, delay: DelayModel | None = None, **options: Any) -> None:
        chosen = self.Options(**options)
        assert isinstance(chosen, DisturbanceKalmanOptions)
        n, m = plant.B.shape
        A = np.block([[plant.A, plant.B], [np.zeros((m, n)), np.eye(m)]])
        B = np.vstack([plant.B, np.zeros((m, m))])
        C = np.hstack([plant.C, np.zeros((plant.C.shape[0], m))])
        augmented = design.Plant(A, B, C, plant.Ts, plant.params)
        Qa = scipy.linalg.block_diag(np.array(chosen.Qn), chosen.Qd * np.eye(m))
        self.A, self.B, self.C = A, B, C
        self.C_out = plant.C
        self.options = chosen.settings()  # the covariances in effect
        self.L, _, _ = design.kalman_gains(augmented, Qa, np.array(chosen.Rn))
        self._x = None
        self._use_delay(delay)

    @property
    def disturbance(self) -> np.ndarray | None:
        """d̂(k) = [d1, d2], N (None until the first step)."""
        return None if self._x is None else self._x[N_STATES:].copy()

    def outputs(self, observation: Observation) -> np.ndarray:
        assert self._x is not None, "outputs() follows make_step()"
        return self.C_out @ self._x[:N_STATES]
