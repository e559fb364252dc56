r"""The extended Kalman filters, on the nonlinear model of `pdip_mj.lagrangian`: `ExtendedKalman` (``"ekf"``) and
`DisturbanceEKF` (``"disturbance-ekf"``, with a constant force on each cart), each with its options
(`EKFOptions`, `DisturbanceEKFOptions`).  See `pdip_mj.controllers.observers` (also for the ``delay`` each takes
from its controller)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from pdip_mj import lagrangian
from pdip_mj.controllers import design
from pdip_mj.controllers.delay import DelayModel, InputHistory
from pdip_mj.controllers.design import N_OUTPUTS, N_STATES
from pdip_mj.controllers.observers.linear import Observation
from pdip_mj.controllers.options import STD_RANGE, ObserverOptions, bounded, option
from pdip_mj.errors import InputError, integer

__all__ = ["DisturbanceEKF", "DisturbanceEKFOptions", "EKFOptions", "ExtendedKalman"]


#: The most RK4 steps of the EKF's prediction per control period.
MAX_SUBSTEPS = 100


@dataclasses.dataclass(frozen=True)
class EKFOptions(ObserverOptions):
    """The extended Kalman filter's noise model: small, tuned on the MuJoCo plant at σ = 2 mm."""

    noise_std: float = option(0.002, "measurement noise σ, m and rad (R = σ² I₄): the task's noise_std")
    cart_accel_std: float = option(0.03, "σ of the unmodelled cart accelerations, m/s²")
    pole_accel_std: float = option(0.1, "σ of the unmodelled pendulum accelerations, rad/s²")
    position_std: float = option(0.001, "σ of the positions' random walk per step, m and rad")
    initial_velocity_std: float = option(1.0, "σ of the initial velocity estimate (zero), m/s and rad/s")
    substeps: int = option(4, "RK4 steps of the model's prediction per control period")

    def __post_init__(self) -> None:
        defaults: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(self)}

        def check(name: str, unit: str = "", zero: bool = False) -> None:
            value = getattr(self, name)
            self._put(name, bounded(name, defaults[name] if value is None else value, STD_RANGE, unit, zero))

        check("noise_std", "m and rad")
        check("cart_accel_std", "m/s²")
        check("pole_accel_std", "rad/s²")
        check("position_std", "m and rad", zero=True)
        check("initial_velocity_std", "m/s and rad/s")
        substeps = integer("substeps", defaults["substeps"] if self.substeps is None else self.substeps, low=1)
        if substeps > MAX_SUBSTEPS:
            raise InputError(f"observer option substeps must be at most {MAX_SUBSTEPS}, got {substeps}")
        self._put("substeps", substeps)


@dataclasses.dataclass(frozen=True)
class DisturbanceEKFOptions(EKFOptions):
    """`EKFOptions` and the cart forces' random walk."""

    disturbance_std: float = option(0.05, "σ of each cart force's random-walk step, N")
    initial_disturbance_std: float = option(1.0, "σ of the initial force estimate (zero), N")

    def __post_init__(self) -> None:
        super().__post_init__()
        defaults: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(self)}
        for name in ("disturbance_std", "initial_disturbance_std"):
            value, default = getattr(self, name), defaults[name]
            self._put(name, bounded(name, default if value is None else value, STD_RANGE, "N"))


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
    Options: type[EKFOptions] = EKFOptions
    #: Default measurement noise σ, m and rad (R = σ² I₄).
    DEFAULT_NOISE_STD = EKFOptions.noise_std
    #: Default σ of the unmodelled cart accelerations, m/s².
    DEFAULT_CART_ACCEL_STD = EKFOptions.cart_accel_std
    #: Default σ of the unmodelled pendulum accelerations, rad/s².
    DEFAULT_POLE_ACCEL_STD = EKFOptions.pole_accel_std
    #: Default σ of the positions' random walk per step, m and rad.
    DEFAULT_POSITION_STD = EKFOptions.position_std
    #: Default σ of the initial velocity estimate (zero), m/s and rad/s.
    DEFAULT_INITIAL_VELOCITY_STD = EKFOptions.initial_velocity_std
    #: Default RK4 steps per control period.
    DEFAULT_SUBSTEPS = EKFOptions.substeps

    #: Disturbance states appended to x (0 here; `DisturbanceEKF` has the two cart forces).
    n_d = 0

    def __init__(self, plant: design.Plant, *, delay: DelayModel | None = None, **options: Any) -> None:
        chosen = self.Options(**options)
        sigma, cart, pole = chosen.noise_std, chosen.cart_accel_std, chosen.pole_accel_std
        walk, velocity = chosen.position_std, chosen.initial_velocity_std
        self.substeps = chosen.substeps
        self.options: dict[str, Any] | None = chosen.settings()  # the values in effect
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
        self.delay = delay
        self._past = InputHistory(0) if delay is None else delay.history()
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
        self._past.reset()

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

    def _predict_delayed(self, delay: DelayModel, x: list[float]) -> tuple[np.ndarray, np.ndarray]:
        """(x̂(k|k−1), Φ) with the input delay: the model through the pieces of the period just ended, Φ the
        product of the pieces' exponentials, each at its start point and force (+ d̂ for the disturbance EKF)."""
        n = N_STATES + self.n_d
        Phi = np.eye(n)
        state = x[:N_STATES]
        push = x[N_STATES:N_STATES + 2] if self.n_d else (0.0, 0.0)
        for duration, u in delay.segments_last_period(self._past.past):
            u1, u2 = u.tolist()
            rows = self.model.jacobian_rows(state, u1 + push[0], u2 + push[1], duration)
            self._A[N_OUTPUTS:N_STATES] = np.reshape(rows, (N_OUTPUTS, N_STATES + 2))[:, :n]
            self._A[:N_OUTPUTS, N_OUTPUTS:N_STATES] = duration * np.eye(N_OUTPUTS)
            Phi = _expm(self._A, self._expm_work) @ Phi
            state = delay.flow(self.model, state, [(duration, u)], self.substeps, push)
        return np.array(state + x[N_STATES:]), Phi

    def make_step(self, observation: Observation, u_prev: np.ndarray) -> np.ndarray:
        y = np.asarray(observation["measured"], dtype=float)
        P, work = self._P, self._work
        delay = self.delay
        if delay is not None:
            self._past.push(u_prev)
        if self._x is None:
            prior = np.concatenate([y, np.zeros(N_STATES - N_OUTPUTS + self.n_d)])
        elif not math.isfinite(sum(self._x.tolist())):  # diverged (noise far beyond its model): no estimate
            return self._x[:N_STATES].copy()
        elif delay is not None:
            try:
                prior, Phi = self._predict_delayed(delay, self._x.tolist())
            except (ValueError, OverflowError):  # the prediction overflowed (math.sin(inf)): diverged
                self._x = np.full_like(self._x, math.nan)
                return self._x[:N_STATES].copy()
            np.matmul(Phi, P, out=work)
            np.matmul(work, Phi.T, out=P)
            P += self.Q  # P(k|k−1)
        else:
            x = self._x.tolist()
            u1, u2 = self._forces(x, u_prev)
            try:
                rows = self.model.jacobian_rows(x[:N_STATES], u1, u2, self.Ts)  # [A B] T_s's rows of q̈, 4×10
                prior = np.array(self.model.step(x[:N_STATES], u1, u2, self.Ts, self.substeps) + x[N_STATES:])
            except (ValueError, OverflowError):  # the prediction overflowed (math.sin(inf)): diverged
                self._x = np.full_like(self._x, math.nan)
                return self._x[:N_STATES].copy()
            self._A[N_OUTPUTS:N_STATES] = np.reshape(rows, (N_OUTPUTS, N_STATES + 2))[:, :N_STATES + self.n_d]
            Phi = _expm(self._A, self._expm_work)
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
    Options: type[EKFOptions] = DisturbanceEKFOptions
    n_d = 2
    #: Default σ of each cart force's random-walk step, N.
    DEFAULT_DISTURBANCE_STD = DisturbanceEKFOptions.disturbance_std
    #: Default σ of the initial force estimate (zero), N.
    DEFAULT_INITIAL_DISTURBANCE_STD = DisturbanceEKFOptions.initial_disturbance_std

    def __init__(self, plant: design.Plant, *, delay: DelayModel | None = None, **options: Any) -> None:
        super().__init__(plant, delay=delay, **options)
        chosen = self.Options(**options)
        assert isinstance(chosen, DisturbanceEKFOptions)
        walk, start = chosen.disturbance_std, chosen.initial_disturbance_std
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
