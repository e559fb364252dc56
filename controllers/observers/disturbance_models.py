r"""The disturbance-model offset-free MPC's observers (`pdip_mj.controllers.disturbance_form`): `DeadbeatDisturbance`
(``"full"``: the state, and the disturbance deadbeat from the model's residual) and `AugmentedKalman`
(``"disturbance"``: a Kalman filter of cart forces and angle-sensor offsets), with their options, and the rank
condition an offset-free disturbance model must meet (`rank_condition`).  `DISTURBANCE_MODEL_OBSERVERS` is their
registry, which the disturbance form's options read.

With the controller's input ``delay`` (`pdip_mj.controllers.delay`) both predict through the inputs in flight, their
gains unchanged (`pdip_mj.controllers.observers`): r(k) = x(k) − A x(k−1) − Γ_0 u(k−1−d) − Γ_1 u(k−2−d), and the
Kalman filter's prior likewise; the disturbances enter undelayed."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import scipy.linalg

from pdip_mj.controllers import design
from pdip_mj.controllers.delay import DelayModel, InputHistory
from pdip_mj.controllers.design import N_INPUTS, N_OUTPUTS, N_STATES
from pdip_mj.controllers.observers.registry import ObserverRegistry
from pdip_mj.controllers.options import VARIANCE_RANGE, ObserverOptions, bounded, covariance, option
from pdip_mj.errors import InputError
from pdip_mj.params import CART_OUTPUTS

__all__ = ["DISTURBANCE_MODEL_OBSERVERS", "AugmentedKalman", "AugmentedKalmanOptions", "DeadbeatDisturbance",
           "DeadbeatOptions", "rank_condition"]

#: Observation: the task's ``position``, ``velocity`` and ``measured`` arrays.
Observation = Mapping[str, Any]


def rank_condition(plant: design.Plant, Bd: np.ndarray, Cd: np.ndarray, C: np.ndarray | None = None) -> int:
    """rank [[I − A, −B_d], [C, C_d]] (Pannocchia & Rawlings 2003); offset-free needs n + n_d.  ``C``: the
    measured map (default the plant's outputs)."""
    C = plant.C if C is None else C
    return int(np.linalg.matrix_rank(np.block([[np.eye(len(plant.A)) - plant.A, -Bd], [C, Cd]])))


@dataclasses.dataclass(frozen=True)
class DeadbeatOptions(ObserverOptions):
    """The deadbeat observer's disturbance model."""

    #: The disturbance models by ``model`` name.
    MODELS: ClassVar[tuple[str, ...]] = ("input", "state")

    model: str = option("input", "'input': a constant force on each cart (n_d = 2); 'state': a disturbance on "
                                 "every state (n_d = 8), the velocity form's")

    def __post_init__(self) -> None:
        if self.model not in self.MODELS:
            raise InputError(f"observer option model must be one of {', '.join(map(repr, self.MODELS))}, "
                             f"got {self.model!r}")


@dataclasses.dataclass(frozen=True)
class AugmentedKalmanOptions(ObserverOptions):
    """The augmented Kalman filter's covariances, the best of those `bench/bench_forms.py` tries (a number c
    standing for c·I)."""

    Qn: Any = option(1.0, "process noise covariance of the state, 8×8")
    Rn: Any = option(0.01, "measurement noise covariance, 4×4")
    Qd: float = option(1e3, "variance of a cart force's random-walk step, relative to Q_n (3e4, the "
                                   "disturbance Kalman's, makes the target cost fall on noise alone at 25 dB)")
    Qb: float = option(1e-6, "variance of an angle offset's random-walk step, rad² relative to Q_n")

    def __post_init__(self) -> None:
        defaults: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(self)}
        self._put("Qn", covariance("Qn", defaults["Qn"] if self.Qn is None else self.Qn, N_STATES))
        self._put("Rn", covariance("Rn", defaults["Rn"] if self.Rn is None else self.Rn, N_OUTPUTS))
        for name in ("Qd", "Qb"):
            value = getattr(self, name)
            self._put(name, bounded(name, defaults[name] if value is None else value, VARIANCE_RANGE))


class DeadbeatDisturbance:
    """Observer ``"full"``: the true state, and the disturbance estimated deadbeat from the model's one-step
    residual r(k) = x(k) − A x(k−1) − B u(k−1); see the module.

    Option ``model``: ``"input"`` (default), a constant force on each cart, B_d = B, d̂ = B⁺ r (least squares,
    n_d = 2); or ``"state"``, a disturbance on every state, B_d = I₈, d̂ = r (n_d = 8): the velocity form's.
    Both have C_d = 0 and pass the rank condition with the state measured.  ``Bd``, ``Cd``: the model;
    ``d_hat``: d̂(k); ``disturbance``: the cart forces that explain r best, B⁺ r, N.
    """

    name = "full"
    label = "full state, deadbeat disturbance"
    Options = DeadbeatOptions
    #: The disturbance models by ``model`` name.
    MODELS = DeadbeatOptions.MODELS

    def __init__(self, plant: design.Plant, *model: str, delay: DelayModel | None = None, **options: Any) -> None:
        chosen = DeadbeatOptions(*model, **options)
        model_name = chosen.model
        self.options: dict[str, Any] | None = chosen.settings()
        self.A, self.B = plant.A, plant.B
        self._forces = np.linalg.pinv(plant.B)
        self.Bd = plant.B if model_name == "input" else np.eye(N_STATES)
        self._estimate = self._forces if model_name == "input" else np.eye(N_STATES)  # d̂ = this @ r
        self.Cd = np.zeros((N_OUTPUTS, self.Bd.shape[1]))
        self.delay = delay
        self._past = InputHistory(0) if delay is None else delay.history()
        self.reset()

    def reset(self) -> None:
        self._x: np.ndarray | None = None
        self._r = np.zeros(N_STATES)
        self._past.reset()

    def _input_term(self, u_prev: np.ndarray) -> np.ndarray:
        """B u(k−1), or with a delay Γ_0 u(k−1−d) + Γ_1 u(k−2−d): what the inputs added to x over the period."""
        return self.B @ u_prev if self.delay is None else self.delay.prediction_input(self._past)

    @property
    def d_hat(self) -> np.ndarray:
        return self._estimate @ self._r

    @property
    def disturbance(self) -> np.ndarray:
        return self._forces @ self._r

    def make_step(self, observation: Observation, u_prev: np.ndarray) -> np.ndarray:
        x = np.concatenate([observation["position"], observation["velocity"]])
        if self.delay is not None:
            self._past.push(u_prev)
        if self._x is not None:
            self._r = x - self.A @ self._x - self._input_term(u_prev)
        elif self.options is not None and self.options["model"] == "state":
            # the velocity form's first step: the plant taken at rest, x(−1) = x(0) (its equivalence needs it)
            self._r = x - self.A @ x - self._input_term(u_prev)
        else:  # no residual before a second state: no push is invented from the start's own motion
            self._r = np.zeros(N_STATES)
        self._x = x
        return x.copy()

    def outputs(self, observation: Observation) -> np.ndarray:
        return np.asarray(observation["position"], dtype=float)


class AugmentedKalman:
    r"""Observer ``"disturbance"``: the steady-state Kalman filter (filter form) of the model with a constant
    force on each cart and a constant offset of each angle sensor; see the module.

    On z = [x; d], d = [F₁, F₂, b_θ1, b_θ2]: z(k+1) = [[A, B_d], [0, I]] z + [B; 0] u + w, y = [C, C_d] z + v,
    with cov(w) = diag(Q_n, Q_d I₂, Q_b I₂) and cov(v) = R_n:

    .. math::  \hat z(k|k-1) = Φ_z \hat z(k-1|k-1) + Γ_z u(k-1), \qquad
               \hat z(k|k) = \hat z(k|k-1) + L (y(k) - C_z \hat z(k|k-1)).

    Options: ``Qn`` (8×8), ``Rn`` (4×4), a number c standing for c·I; ``Qd``, the variance of each cart
    force's random-walk step (how fast a push is followed); ``Qb``, that of each angle offset.  The defaults
    are the best of the settings `bench/bench_forms.py` tries on the MuJoCo plant (the only ones without a fall
    at 25 and 35 dB on 0.8–1.2× masses; R_n = 1e-3 measures the same within 0.01 mm).  The first estimate
    is ẑ(0|−1) = [y(0); 0; 0].
    ``d_hat``: d̂(k); ``disturbance``: the cart forces [F̂₁, F̂₂], N; ``outputs``: the filtered C_z ẑ(k|k).
    """

    name = "disturbance"
    label = "augmented Kalman"
    Options = AugmentedKalmanOptions
    #: Default process covariance of the state, × I₈.
    DEFAULT_QN = AugmentedKalmanOptions.Qn
    #: Default measurement covariance, × I₄.
    DEFAULT_RN = AugmentedKalmanOptions.Rn
    #: Default variance of a cart force's random-walk step, N² relative to Q_n (`DisturbanceKalman`'s 3e4
    #: makes the target cost fall on noise alone at 25 dB: `bench/bench_forms.py`).
    DEFAULT_QD = AugmentedKalmanOptions.Qd
    #: Default variance of an angle offset's random-walk step, rad² relative to Q_n.
    DEFAULT_QB = AugmentedKalmanOptions.Qb

    def __init__(self, plant: design.Plant, *, delay: DelayModel | None = None, **options: Any) -> None:
        chosen = AugmentedKalmanOptions(**options)
        n, m = plant.B.shape
        Qn, Rn, qd, qb = np.array(chosen.Qn), np.array(chosen.Rn), chosen.Qd, chosen.Qb
        angles = [i for i in range(N_OUTPUTS) if i not in CART_OUTPUTS]
        self.Bd = np.hstack([plant.B, np.zeros((n, len(angles)))])
        self.Cd = np.hstack([np.zeros((N_OUTPUTS, m)), np.eye(N_OUTPUTS)[:, angles]])
        nd = self.Bd.shape[1]
        rank = rank_condition(plant, self.Bd, self.Cd)
        assert rank == n + nd, f"the disturbance model fails the rank condition: rank {rank} < {n + nd}"
        self.A = np.block([[plant.A, self.Bd], [np.zeros((nd, n)), np.eye(nd)]])
        self.B = np.vstack([plant.B, np.zeros((nd, m))])
        self.C = np.hstack([plant.C, self.Cd])
        self.options: dict[str, Any] | None = chosen.settings()
        covariance = scipy.linalg.block_diag(Qn, qd * np.eye(m), qb * np.eye(len(angles)))
        self.L, _, _ = design.kalman_gains(design.Plant(self.A, self.B, self.C, plant.Ts, plant.params),
                                           covariance, Rn)
        self.delay = delay
        self._past = InputHistory(0) if delay is None else delay.history()
        self.reset()

    def reset(self) -> None:
        self._z: np.ndarray | None = None
        self._past.reset()

    @property
    def d_hat(self) -> np.ndarray:
        """d̂(k) = [F̂₁, F̂₂, b̂_θ1, b̂_θ2] (zero before the first step)."""
        return np.zeros(self.Bd.shape[1]) if self._z is None else self._z[N_STATES:].copy()

    @property
    def disturbance(self) -> np.ndarray | None:
        return None if self._z is None else self._z[N_STATES:N_STATES + N_INPUTS].copy()

    def make_step(self, observation: Observation, u_prev: np.ndarray) -> np.ndarray:
        y = np.asarray(observation["measured"], dtype=float)
        delay = self.delay
        if delay is not None:
            self._past.push(u_prev)
        if self._z is None:
            prior = np.concatenate([y, np.zeros(len(self.A) - N_OUTPUTS)])
        elif delay is None:
            prior = self.A @ self._z + self.B @ u_prev
        else:  # the inputs in flight drive x; the disturbances enter through A, undelayed
            prior = self.A @ self._z
            prior[:N_STATES] += delay.prediction_input(self._past)
        self._z = prior + self.L @ (y - self.C @ prior)
        return self._z[:N_STATES].copy()

    def outputs(self, observation: Observation) -> np.ndarray:
        assert self._z is not None, "outputs() follows make_step()"
        return self.C @ self._z


#: The disturbance form's observers by name; the first is the default.
DISTURBANCE_MODEL_OBSERVERS = ObserverRegistry(
    {DeadbeatDisturbance.name: DeadbeatDisturbance, AugmentedKalman.name: AugmentedKalman},
    unknown="form='disturbance' estimates disturbances: observer must be one of {names} (default 'full'), got "
            "{name!r}",
    what="observer {name!r} of form='disturbance'", sort=False)
