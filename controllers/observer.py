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
  Pendulum torques are not estimated: the model with constant torques as well is observable (rank 12),
  but its loop fell on 18–20 of 20 noise seeds in the hard cases below, against 0–1 with cart forces only.

The first estimate is x̂(0|−1) = [y(0); 0] (measured positions, zero velocities, no disturbance).
Each observer's ``outputs(observation)`` is the y(k) that enters the OfMPC's velocity state x̃.
"""

from __future__ import annotations

import numpy as np

from pdip_mj.controllers import design
from pdip_mj.errors import InputError, real


class FullState:
    """The true state x = [q, q̇] from the observations (the paper's Section IV-A)."""

    name = "full"
    label = "full state"
    disturbance = None
    options = None

    def __init__(self, plant: design.Plant | None = None):
        pass

    def reset(self) -> None:
        pass

    def make_step(self, observation, u_prev) -> np.ndarray:
        return np.concatenate([observation["position"], observation["velocity"]])

    def outputs(self, observation) -> np.ndarray:
        return np.asarray(observation["position"], dtype=float)


class Kalman:
    """Steady-state Kalman filter (filter form) on the discrete design model; see the module docstring.

    Options: ``Qn`` (8×8 process noise, default I₈) and ``Rn`` (4×4 measurement noise, default I₄).
    """

    name = "kalman"
    label = "Kalman"
    disturbance = None

    def __init__(self, plant: design.Plant, Qn=None, Rn=None):
        self.A, self.B, self.C = plant.A, plant.B, plant.C
        Qn = np.eye(8) if Qn is None else _covariance("Qn", Qn, 8)
        Rn = np.eye(4) if Rn is None else _covariance("Rn", Rn, 4)
        self.options = {"Qn": Qn.tolist(), "Rn": Rn.tolist()}  # the covariances in effect
        self.L, _, _ = design.kalman_gains(plant, Qn, Rn)
        self._x = None

    def reset(self) -> None:
        self._x = None

    def outputs(self, observation) -> np.ndarray:
        return np.asarray(observation["measured"], dtype=float)

    def make_step(self, observation, u_prev) -> np.ndarray:
        y = np.asarray(observation["measured"], dtype=float)
        if self._x is None:
            prior = np.concatenate([y, np.zeros(self.A.shape[0] - 4)])
        else:
            prior = self.A @ self._x + self.B @ u_prev
        self._x = prior + self.L @ (y - self.C @ prior)
        return self._x[:8].copy()


class DisturbanceKalman(Kalman):
    """`Kalman` on the model augmented with constant cart forces; see the module docstring.

    Options: ``Qn`` (8×8, default I₈), ``Rn`` (4×4, default `DEFAULT_RN` I₄) and ``Qd``, the variance of the
    random-walk step of each cart force (default `DEFAULT_QD`: how fast the estimate follows a push).
    ``disturbance`` is the current estimate d̂ = [d1, d2] (N).  The OfMPC's velocity state uses the
    filtered outputs C x̂ rather than the raw measurements (``outputs``); with the defaults the two differ
    little (the filter trusts the sensors), and neither changed the falls below.

    Tuning, on the MuJoCo plant at 35 dB over noise seeds 0–19 (x̿, 1 N constant on either cart, and a plant
    with 1.2× masses with 0.5–0.6 N from t = 1 s on either cart): falls per case were 0 for (Q_d, R_n) =
    (3e4, 0.01); 1 for (3e4, 1), the paper's R_n; 1–15 for Q_d = 1e4 or 6e4; 2–20 for slower filters
    (R_n = 10–1000).  Over seeds 0–39 the default still falls on 1–2 of 40 in those x̿ cases (0 from x̄), and
    no setting tried did better.  The limit is the OfMPC's own margin on the heavier
    plant: its full-state loop there has spectral radius 0.981 on the linear model (0.929 on the nominal
    one), a lightly damped mode that noise and saturation can drive.
    """

    name = "disturbance"
    label = "disturbance Kalman"
    #: Default disturbance covariance Q_d (per step, N²-like units relative to Q_n = I₈).
    DEFAULT_QD = 3e4
    #: Default measurement covariance, × I₄: a filter that trusts the sensors (see the tuning above).
    DEFAULT_RN = 0.01

    def __init__(self, plant: design.Plant, Qn=None, Rn=None, Qd=None):
        n, m = plant.B.shape
        qd = self.DEFAULT_QD if Qd is None else real("Qd", Qd, low=0.0, strict_low=True)
        A = np.block([[plant.A, plant.B], [np.zeros((m, n)), np.eye(m)]])
        B = np.vstack([plant.B, np.zeros((m, m))])
        C = np.hstack([plant.C, np.zeros((plant.C.shape[0], m))])
        augmented = design.Plant(A, B, C, plant.Ts, plant.params)
        Qa = np.diag(np.r_[np.ones(n), np.full(m, qd)])
        if Qn is not None:
            Qa[:n, :n] = _covariance("Qn", Qn, n)
        self.A, self.B, self.C = A, B, C
        self.C_out = plant.C
        Rn = self.DEFAULT_RN * np.eye(4) if Rn is None else _covariance("Rn", Rn, 4)
        self.options = {"Qn": Qa[:n, :n].tolist(), "Rn": Rn.tolist(), "Qd": qd}  # the covariances in effect
        self.L, _, _ = design.kalman_gains(augmented, Qa, Rn)
        self._x = None

    @property
    def disturbance(self) -> np.ndarray | None:
        return None if self._x is None else self._x[8:].copy()

    def outputs(self, observation) -> np.ndarray:
        return self.C_out @ self._x[:8]


def _covariance(name: str, value, n: int):
    """None, or an n×n symmetric positive definite covariance (a scalar means that multiple of I)."""
    if value is None:
        return None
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
OBSERVERS = {FullState.name: FullState, Kalman.name: Kalman, DisturbanceKalman.name: DisturbanceKalman}


def make_observer(observer: str | None, plant: design.Plant, options: dict | None = None):
    """The observer named ``observer`` (None: `FullState`) on ``plant``, with ``options`` (its covariances)."""
    name = FullState.name if observer is None else observer
    if name not in OBSERVERS:
        raise InputError(f"unknown observer {observer!r}; observers: {', '.join(OBSERVERS)} (default {FullState.name})")
    options = dict(options or {})
    allowed = {"kalman": {"Qn", "Rn"}, "disturbance": {"Qn", "Rn", "Qd"}}.get(name, set())
    unknown = set(options) - allowed
    if unknown:
        raise InputError(f"observer {name!r} takes no option(s) {sorted(unknown)}; "
                         f"its options: {', '.join(sorted(allowed)) or 'none'}")
    return OBSERVERS[name](plant, **options)
