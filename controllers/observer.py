r"""State estimators, one verb for all: ``x_hat = estimator.make_step(observation, u_prev)``.

* `FullState` reads the true state from the ``position`` and ``velocity`` observations.
* `Kalman` is the paper's steady-state Kalman filter (Section IV-B, Q_n = I₈, R_n = I₄) in **filter form**,
  reading the noisy ``measured`` positions:

  .. math::  \hat x(k|k-1) = A_d \hat x(k-1|k-1) + B_d u(k-1)   \quad\text{(prediction)}

             \hat x(k|k) = \hat x(k|k-1) + L_f (y(k) - C_d \hat x(k|k-1))   \quad\text{(measurement update)}

  The paper's printed L (25) matches neither form exactly (ERRATA 12); ``pdip-mj check-model`` prints
  both beside it.  It has no disturbance state, so a constant push biases its estimate (ERRATA 16).
* `DisturbanceKalman` is the same filter on the model augmented with a constant force d_j on each cart,
  entering like the input: x(k+1) = A_d x + B_d (u + d), d(k+1) = d(k) + w_d.  Its estimate is unbiased
  under constant pushes and model mismatch, which is what makes the observer-based OfMPC offset-free.
  Pendulum torques are not estimated (`bench/bench_observer.py` compares the model that estimates them).

The first estimate is x̂(0|−1) = [y(0); 0] (measured positions, zero velocities, no disturbance).
Each observer's ``outputs(observation)`` is the y(k) that enters the OfMPC's velocity state x̃.
`Observer` is the interface; `OBSERVERS` the observers by name; `describe_observer` their options.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from pdip_mj.controllers import design
from pdip_mj.controllers.design import N_OUTPUTS, N_STATES
from pdip_mj.errors import InputError, real

__all__ = ["OBSERVERS", "DisturbanceKalman", "FullState", "Kalman", "Observer", "describe_observer", "make_observer"]

#: An observation as the task returns it: ``position``, ``velocity`` and ``measured`` arrays.
Observation = Mapping[str, Any]


@runtime_checkable
class Observer(Protocol):
    """What a controller needs of a state estimator, built as ``Observer(plant, **options)``.

    name: its ``observer=`` name; label: how plots name it.  options: the covariances in effect (None
    without).  disturbance: the estimated cart forces d̂ = [d1, d2] in N, or None.
    """

    name: str
    label: str
    options: dict[str, Any] | None

    @property
    def disturbance(self) -> np.ndarray | None: ...

    def reset(self) -> None: ...

    def make_step(self, observation: Observation, u_prev: np.ndarray) -> np.ndarray: ...

    def outputs(self, observation: Observation) -> np.ndarray: ...


class FullState:
    """The true state x = [q, q̇] from the observations (the paper's Section IV-A)."""

    name = "full"
    label = "full state"
    options: dict[str, Any] | None = None
    disturbance: np.ndarray | None = None

    def __init__(self, plant: design.Plant | None = None) -> None:
        pass

    def reset(self) -> None:
        pass

    def make_step(self, observation: Observation, u_prev: np.ndarray) -> np.ndarray:
        return np.concatenate([observation["position"], observation["velocity"]])

    def outputs(self, observation: Observation) -> np.ndarray:
        return np.asarray(observation["position"], dtype=float)


class Kalman:
    """Steady-state Kalman filter (filter form) on the discrete design model; see the module docstring.

    Options: ``Qn`` (8×8 process noise) and ``Rn`` (4×4 measurement noise); a number c stands for c·I, and
    the defaults are `DEFAULT_QN` I₈ and `DEFAULT_RN` I₄.
    """

    name = "kalman"
    label = "Kalman"
    #: Default process covariance, × I₈ (the paper's).
    DEFAULT_QN = 1.0
    #: Default measurement covariance, × I₄ (the paper's).
    DEFAULT_RN = 1.0

    def __init__(self, plant: design.Plant, Qn: ArrayLike | None = DEFAULT_QN,
                 Rn: ArrayLike | None = DEFAULT_RN) -> None:
        self.A, self.B, self.C = plant.A, plant.B, plant.C
        Qn = _covariance("Qn", self.DEFAULT_QN if Qn is None else Qn, N_STATES)
        Rn = _covariance("Rn", self.DEFAULT_RN if Rn is None else Rn, N_OUTPUTS)
        self.options: dict[str, Any] | None = {"Qn": Qn.tolist(), "Rn": Rn.tolist()}  # the covariances in effect
        self.L, _, _ = design.kalman_gains(plant, Qn, Rn)
        self._x: np.ndarray | None = None

    @property
    def disturbance(self) -> np.ndarray | None:
        """None: this filter has no disturbance state."""
        return None

    def reset(self) -> None:
        self._x = None

    def outputs(self, observation: Observation) -> np.ndarray:
        return np.asarray(observation["measured"], dtype=float)

    def make_step(self, observation: Observation, u_prev: np.ndarray) -> np.ndarray:
        y = np.asarray(observation["measured"], dtype=float)
        if self._x is None:
            prior = np.concatenate([y, np.zeros(self.A.shape[0] - N_OUTPUTS)])
        else:
            prior = self.A @ self._x + self.B @ u_prev
        self._x = prior + self.L @ (y - self.C @ prior)
        return self._x[:N_STATES].copy()


class DisturbanceKalman(Kalman):
    """`Kalman` on the model augmented with constant cart forces; see the module docstring.

    Options: ``Qn`` (8×8, default I₈), ``Rn`` (4×4, default `DEFAULT_RN` I₄) and ``Qd``, the variance of the
    random-walk step of each cart force (default `DEFAULT_QD`: how fast the estimate follows a push).
    ``disturbance`` is the current estimate d̂ = [d1, d2] (N).  The OfMPC's velocity state uses the
    filtered outputs C x̂ rather than the raw measurements (``outputs``).  The defaults are tuned on the
    MuJoCo plant at 35 dB; `bench/bench_observer.py` measures the settings tried.
    """

    name = "disturbance"
    label = "disturbance Kalman"
    #: Default disturbance covariance Q_d (per step, N²-like units relative to Q_n = I₈).
    DEFAULT_QD = 3e4
    #: Default measurement covariance, × I₄: a filter that trusts the sensors.
    DEFAULT_RN = 0.01

    def __init__(self, plant: design.Plant, Qn: ArrayLike | None = Kalman.DEFAULT_QN,
                 Rn: ArrayLike | None = DEFAULT_RN, Qd: float | None = DEFAULT_QD) -> None:
        n, m = plant.B.shape
        qd = real("Qd", self.DEFAULT_QD if Qd is None else Qd, low=0.0, strict_low=True)
        A = np.block([[plant.A, plant.B], [np.zeros((m, n)), np.eye(m)]])
        B = np.vstack([plant.B, np.zeros((m, m))])
        C = np.hstack([plant.C, np.zeros((plant.C.shape[0], m))])
        augmented = design.Plant(A, B, C, plant.Ts, plant.params)
        Qa = scipy.linalg.block_diag(_covariance("Qn", self.DEFAULT_QN if Qn is None else Qn, n), qd * np.eye(m))
        self.A, self.B, self.C = A, B, C
        self.C_out = plant.C
        Rn = _covariance("Rn", self.DEFAULT_RN if Rn is None else Rn, N_OUTPUTS)
        self.options = {"Qn": Qa[:n, :n].tolist(), "Rn": Rn.tolist(), "Qd": qd}  # the covariances in effect
        self.L, _, _ = design.kalman_gains(augmented, Qa, Rn)
        self._x = None

    @property
    def disturbance(self) -> np.ndarray | None:
        """d̂(k) = [d1, d2], N (None until the first step)."""
        return None if self._x is None else self._x[N_STATES:].copy()

    def outputs(self, observation: Observation) -> np.ndarray:
        assert self._x is not None, "outputs() follows make_step()"
        return self.C_out @ self._x[:N_STATES]


def _covariance(name: str, value: ArrayLike, n: int) -> np.ndarray:
    """An n×n symmetric positive definite covariance (a number c means c·I), else an `InputError`."""
    if np.ndim(value) == 0:
        value = real(name, value, low=0.0, strict_low=True) * np.eye(n)
    try:
        matrix = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"observer option {name} must be a {n}x{n} matrix or a positive number") from None
    if matrix.shape != (n, n) or not np.isfinite(matrix).all() or not np.allclose(matrix, matrix.T):
        raise InputError(f"observer option {name} must be a finite symmetric {n}x{n} matrix, got {matrix.shape}")
    if np.linalg.eigvalsh(matrix).min() <= 0:
        raise InputError(f"observer option {name} must be positive definite")
    return matrix


#: The observers by name; the first is the default.
OBSERVERS: dict[str, Callable[..., Observer]] = {
    FullState.name: FullState, Kalman.name: Kalman, DisturbanceKalman.name: DisturbanceKalman}


def describe_observer(name: str | None) -> dict[str, Any]:
    """{option: default} of observer ``name`` (None: the default, `FullState`), from its signature.

    A covariance's default c stands for c·I: ``describe_observer("disturbance")`` is
    ``{"Qn": 1.0, "Rn": 0.01, "Qd": 30000.0}``, ``describe_observer("full")`` is ``{}``.

    Raises:
      InputError: an unknown name (the message lists the observers).
    """
    key = FullState.name if name is None else name
    if key not in OBSERVERS:
        raise InputError(f"unknown observer {name!r}; observers: {', '.join(OBSERVERS)} (default {FullState.name})")
    parameters = list(inspect.signature(OBSERVERS[key]).parameters.values())[1:]  # after the plant
    return {p.name: p.default for p in parameters}


def make_observer(observer: str | None, plant: design.Plant, options: Mapping[str, Any] | None = None) -> Observer:
    """The observer named ``observer`` (None: `FullState`) on ``plant``, with ``options`` (its covariances)."""
    name = FullState.name if observer is None else observer
    allowed = describe_observer(name)
    options = dict(options or {})
    unknown = set(options) - set(allowed)
    if unknown:
        raise InputError(f"observer {name!r} takes no option(s) {sorted(unknown)}; "
                         f"its options: {', '.join(sorted(allowed)) or 'none'}")
    return OBSERVERS[name](plant, **options)
