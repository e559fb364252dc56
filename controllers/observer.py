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
* `ExtendedKalman` is an extended Kalman filter (filter form) on the nonlinear model of `pdip_mj.lagrangian`,
  for states far from the upright (a swing-up, pendulums turning through 2π) where the linear model is wrong.
* `DisturbanceEKF` is that filter with the constant cart forces of `DisturbanceKalman`: nonlinear and
  unbiased under pushes and model errors.

The first estimate is x̂(0|−1) = [y(0); 0] (measured positions, zero velocities, no disturbance), so
x̂(0|0) = [y(0); 0] too (its innovation is zero).
Each observer's ``outputs(observation)`` is the y(k) that enters the OfMPC's velocity state x̃.
`Observer` is the interface; `OBSERVERS` the observers by name; `describe_observer` their options.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from pdip_mj import lagrangian
from pdip_mj.controllers import design
from pdip_mj.controllers.design import N_OUTPUTS, N_STATES
from pdip_mj.errors import InputError, integer, real

__all__ = ["OBSERVERS", "DisturbanceEKF", "DisturbanceKalman", "ExtendedKalman", "FullState", "Kalman", "Observer",
           "describe_observer",
           "make_observer"]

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


def _expm(M: np.ndarray, work: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    """e^M by scaling and squaring a degree-8 Taylor polynomial (‖M/2^s‖₁ ≤ ½: truncation < 1e-8), computed in
    the three n×n buffers ``work``; the result is one of them."""
    X, E, T = work
    norm = float(np.abs(M).sum(axis=0).max())
    s = math.frexp(2.0 * norm)[1] if norm > 0.5 else 0  # 2^s > 2‖M‖₁
    np.multiply(M, 0.5**s, out=X)
    diagonal = slice(None, None, M.shape[0] + 1)  # of the flattened matrix
    np.multiply(X, 1.0 / 8.0, out=E)
    E.flat[diagonal] += 1.0
    for k in range(7, 0, -1):  # Horner: I + X (I + X/2 (… (I + X/8)))
        np.matmul(X, E, out=T)
        np.multiply(T, 1.0 / k, out=E)
        E.flat[diagonal] += 1.0
    for _ in range(s):
        np.matmul(E, E, out=T)
        E, T = T, E
    return E


class ExtendedKalman:
    r"""Extended Kalman filter (filter form) on the nonlinear model of `pdip_mj.lagrangian` (exact geometry).

    State x = [q, q̇]; measurement y = H x + v, H = [I₄ 0], v ~ N(0, R), R = σ² I₄ with σ = ``noise_std``
    (m and rad; the task's ``noise_std``).  Angles are not wrapped: the hinges measure them continuously, so the
    estimate follows pendulums turning through 2π.  Each step, with u(k−1) held over T_s:

    .. math::  \hat x(k|k-1) = F(\hat x(k-1|k-1), u(k-1)), \qquad
               P(k|k-1) = \Phi P(k-1|k-1) \Phi^\top + Q_d, \quad
               \Phi = e^{A T_s},\ A = \frac{\partial g}{\partial x}(\hat x(k-1|k-1), u(k-1))

               S = H P(k|k-1) H^\top + R, \quad L = P(k|k-1) H^\top S^{-1}, \quad
               \hat x(k|k) = \hat x(k|k-1) + L (y(k) - H \hat x(k|k-1)), \quad P(k|k) = (I - L H) P(k|k-1)

    F integrates ẋ = g(x, u) by classical RK4 in ``substeps`` steps (`pdip_mj.lagrangian.ScalarModel`, whose
    analytic Jacobian gives A); Φ is a scaled-and-squared Taylor series.  Process noise: unmodelled
    accelerations constant over a step, σ_a = ``cart_accel_std`` (m/s²) on ẍ_j and ``pole_accel_std``
    (rad/s²) on θ̈_j, and a random walk of σ_p = ``position_std`` (m and rad) per step on the positions:

    .. math::  Q_d = \Gamma\,\mathrm{diag}(\sigma_a^2)\,\Gamma^\top + \mathrm{diag}(\sigma_p^2 I_4, 0),
               \qquad \Gamma = [\tfrac12 T_s^2 I_4;\ T_s I_4]

    The defaults are small, tuned on the MuJoCo plant at σ = 2 mm (where the model is exact): the MPCs amplify
    the noise of the velocity estimates.  There is no disturbance state, so a push or a design model unlike
    the plant biases the estimate.  Start: x̂(0|−1) = [y(0); 0], P(0|−1) = diag(σ² I₄,
    ``initial_velocity_std``² I₄), so x̂(0|0) = [y(0); 0].  ``outputs`` are the filtered positions
    H x̂(k|k); ``covariance`` is P(k|k).
    """

    name = "ekf"
    label = "EKF"
    #: Default measurement noise σ, m and rad (R = σ² I₄).
    DEFAULT_NOISE_STD = 0.002
    #: Default σ of the unmodelled cart accelerations, m/s².
    DEFAULT_CART_ACCEL_STD = 0.03
    #: Default σ of the unmodelled pendulum accelerations, rad/s².
    DEFAULT_POLE_ACCEL_STD = 0.1
    #: Default σ of the positions' random walk per step, m and rad.
    DEFAULT_POSITION_STD = 0.001
    #: Default σ of the initial velocity estimate (zero), m/s and rad/s.
    DEFAULT_INITIAL_VELOCITY_STD = 1.0
    #: Default RK4 steps per control period.
    DEFAULT_SUBSTEPS = 4

    #: Disturbance states appended to x (0 here; `DisturbanceEKF` has the two cart forces).
    n_d = 0

    def __init__(self, plant: design.Plant, noise_std: float | None = DEFAULT_NOISE_STD,
                 cart_accel_std: float | None = DEFAULT_CART_ACCEL_STD,
                 pole_accel_std: float | None = DEFAULT_POLE_ACCEL_STD,
                 position_std: float | None = DEFAULT_POSITION_STD,
                 initial_velocity_std: float | None = DEFAULT_INITIAL_VELOCITY_STD,
                 substeps: int | None = DEFAULT_SUBSTEPS) -> None:
        def check(name: str, value: float | None, default: float, strict: bool = True, unit: str = "") -> float:
            return real(name, default if value is None else value, low=0.0, strict_low=strict, unit=unit)

        sigma = check("noise_std", noise_std, self.DEFAULT_NOISE_STD)
        cart = check("cart_accel_std", cart_accel_std, self.DEFAULT_CART_ACCEL_STD, unit="m/s²")
        pole = check("pole_accel_std", pole_accel_std, self.DEFAULT_POLE_ACCEL_STD, unit="rad/s²")
        walk = check("position_std", position_std, self.DEFAULT_POSITION_STD, strict=False)
        velocity = check("initial_velocity_std", initial_velocity_std, self.DEFAULT_INITIAL_VELOCITY_STD)
        self.substeps = integer("substeps", self.DEFAULT_SUBSTEPS if substeps is None else substeps, low=1)
        self.options: dict[str, Any] | None = {  # the values in effect
            "noise_std": sigma, "cart_accel_std": cart, "pole_accel_std": pole, "position_std": walk,
            "initial_velocity_std": velocity, "substeps": self.substeps}
        self.Ts = Ts = plant.Ts
        self.model = lagrangian.ScalarModel(plant.params)
        gamma = np.vstack([0.5 * Ts**2 * np.eye(N_OUTPUTS), Ts * np.eye(N_OUTPUTS)])
        self.Q = gamma @ np.diag(np.array([cart, pole, cart, pole]) ** 2) @ gamma.T
        self.Q[:N_OUTPUTS, :N_OUTPUTS] += walk**2 * np.eye(N_OUTPUTS)
        self.R = sigma**2 * np.eye(N_OUTPUTS)
        self.P0 = np.diag(np.r_[np.full(N_OUTPUTS, sigma**2), np.full(N_STATES - N_OUTPUTS, velocity**2)])
        n = N_STATES + self.n_d
        self._A = np.zeros((n, n))  # A T_s, its rows of q̈ rewritten each step (with ∂q̈/∂d = ∂q̈/∂u)
        self._A[:N_OUTPUTS, N_OUTPUTS:N_STATES] = Ts * np.eye(N_OUTPUTS)
        self._expm_work = (np.empty_like(self._A), np.empty_like(self._A), np.empty_like(self._A))
        self._work = np.empty_like(self._A)  # for the products of P
        self.reset()

    @property
    def disturbance(self) -> np.ndarray | None:
        """None: this filter has no disturbance state."""
        return None

    @property
    def covariance(self) -> np.ndarray:
        """P(k|k), 8×8 (P(0|−1) before the first step)."""
        return self._P.copy()

    def reset(self) -> None:
        self._x: np.ndarray | None = None
        self._P = self.P0.copy()

    def outputs(self, observation: Observation) -> np.ndarray:
        assert self._x is not None, "outputs() follows make_step()"
        return self._x[:N_OUTPUTS].copy()

    def _forces(self, x: list[float], u_prev: np.ndarray) -> tuple[float, float]:
        """The cart forces the model is driven by over the coming step: u(k−1)."""
        u1, u2 = np.asarray(u_prev, dtype=float).tolist()
        return u1, u2

    def predict(self, x: ArrayLike, u: ArrayLike) -> np.ndarray:
        """F(x, u): the model's state T_s after ``x`` under the constant input ``u`` (the filter's prediction)."""
        u1, u2 = np.asarray(u, dtype=float).tolist()
        return np.array(self.model.step(np.asarray(x, dtype=float).tolist(), u1, u2, self.Ts, self.substeps))

    def make_step(self, observation: Observation, u_prev: np.ndarray) -> np.ndarray:
        y = np.asarray(observation["measured"], dtype=float)
        P, work = self._P, self._work
        if self._x is None:
            prior = np.concatenate([y, np.zeros(N_STATES - N_OUTPUTS + self.n_d)])
        else:
            x = self._x.tolist()
            u1, u2 = self._forces(x, u_prev)
            rows = self.model.jacobian_rows(x[:N_STATES], u1, u2, self.Ts)  # [A B] T_s's rows of q̈, 4×10
            self._A[N_OUTPUTS:N_STATES] = np.reshape(rows, (N_OUTPUTS, N_STATES + 2))[:, :N_STATES + self.n_d]
            Phi = _expm(self._A, self._expm_work)
            prior = np.array(self.model.step(x[:N_STATES], u1, u2, self.Ts, self.substeps) + x[N_STATES:])
            np.matmul(Phi, P, out=work)
            np.matmul(work, Phi.T, out=P)
            P += self.Q  # P(k|k−1)
        S = P[:N_OUTPUTS, :N_OUTPUTS] + self.R
        gain_T = np.linalg.solve(S, P[:N_OUTPUTS])  # Lᵀ = S⁻¹ H P (S and P symmetric)
        self._x = prior + (y - prior[:N_OUTPUTS]) @ gain_T
        np.matmul(gain_T.T, P[:N_OUTPUTS], out=work)
        P -= work  # (I − L H) P
        np.add(P, P.T, out=work)
        np.multiply(work, 0.5, out=P)  # symmetric against round-off
        return self._x[:N_STATES].copy()


class DisturbanceEKF(ExtendedKalman):
    r"""`ExtendedKalman` on the nonlinear model augmented with a constant force d_j on each cart, entering like
    the input (as `DisturbanceKalman` does on the linear model): z = [x; d],

    .. math::  \dot x = g(x, u + d), \qquad d(k+1) = d(k) + w_d, \quad w_d \sim N(0, q_d I_2)

    so ∂ż/∂d = ∂g/∂u, and Φ = e^{A_z T_s} of the 10×10 Jacobian.  Its estimate is unbiased under constant
    pushes and model errors that d absorbs, far from the upright too (where the linear filter's model is
    wrong), which keeps the NMPC offset-free and its region of attraction with noisy outputs only.
    Options: those of `ExtendedKalman`, and ``disturbance_std`` = √q_d, N per step (default
    `DEFAULT_DISTURBANCE_STD`), ``initial_disturbance_std`` (N, default 1).  ``disturbance``: d̂ (N).
    """

    name = "disturbance-ekf"
    label = "disturbance EKF"
    n_d = 2
    #: Default σ of each cart force's random-walk step, N.
    DEFAULT_DISTURBANCE_STD = 0.05
    #: Default σ of the initial force estimate (zero), N.
    DEFAULT_INITIAL_DISTURBANCE_STD = 1.0

    def __init__(self, plant: design.Plant, noise_std: float | None = ExtendedKalman.DEFAULT_NOISE_STD,
                 cart_accel_std: float | None = ExtendedKalman.DEFAULT_CART_ACCEL_STD,
                 pole_accel_std: float | None = ExtendedKalman.DEFAULT_POLE_ACCEL_STD,
                 position_std: float | None = ExtendedKalman.DEFAULT_POSITION_STD,
                 initial_velocity_std: float | None = ExtendedKalman.DEFAULT_INITIAL_VELOCITY_STD,
                 substeps: int | None = ExtendedKalman.DEFAULT_SUBSTEPS,
                 disturbance_std: float | None = DEFAULT_DISTURBANCE_STD,
                 initial_disturbance_std: float | None = DEFAULT_INITIAL_DISTURBANCE_STD) -> None:
        super().__init__(plant, noise_std, cart_accel_std, pole_accel_std, position_std, initial_velocity_std,
                         substeps)
        walk = real("disturbance_std", self.DEFAULT_DISTURBANCE_STD if disturbance_std is None else disturbance_std,
                    low=0.0, strict_low=True, unit="N")
        start = real("initial_disturbance_std", self.DEFAULT_INITIAL_DISTURBANCE_STD
                     if initial_disturbance_std is None else initial_disturbance_std, low=0.0, strict_low=True,
                     unit="N")
        assert self.options is not None
        self.options.update(disturbance_std=walk, initial_disturbance_std=start)
        self.Q = scipy.linalg.block_diag(self.Q, walk**2 * np.eye(self.n_d))
        self.P0 = scipy.linalg.block_diag(self.P0, start**2 * np.eye(self.n_d))
        self.reset()

    @property
    def disturbance(self) -> np.ndarray | None:
        """d̂(k) = [d1, d2], N (None until the first step)."""
        return None if self._x is None else self._x[N_STATES:].copy()

    @property
    def covariance(self) -> np.ndarray:
        """P(k|k), 10×10 (P(0|−1) before the first step)."""
        return self._P.copy()

    def _forces(self, x: list[float], u_prev: np.ndarray) -> tuple[float, float]:
        """u(k−1) + d̂: the input and the estimated push act alike on the carts."""
        u1, u2 = np.asarray(u_prev, dtype=float).tolist()
        return u1 + x[N_STATES], u2 + x[N_STATES + 1]

    def predict(self, x: ArrayLike, u: ArrayLike) -> np.ndarray:
        """F(z, u) for z = [x; d] (10 numbers): the model's state T_s later under u + d, and d unchanged."""
        z = np.asarray(x, dtype=float)
        return np.concatenate([super().predict(z[:N_STATES], np.asarray(u, dtype=float) + z[N_STATES:]),
                               z[N_STATES:]])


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
    FullState.name: FullState, Kalman.name: Kalman, DisturbanceKalman.name: DisturbanceKalman,
    ExtendedKalman.name: ExtendedKalman, DisturbanceEKF.name: DisturbanceEKF}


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
