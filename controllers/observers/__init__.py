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

**With an input delay** (``delay``, a `pdip_mj.controllers.delay.DelayModel` the controller passes): the inputs
in flight are known exactly (the controller issued them), so on the augmented state [x; u(k−1); …] their process
noise is 0, and the steady-state Kalman filter of the augmented model has the undelayed filter's gain on x and
none on the queue (the DARE's solution is blkdiag(P_x, 0): the shift maps the queue's covariance to 0 in n_q
steps, and with it the cross terms).  So each filter keeps its gain and only its prediction changes: it carries
the inputs that acted over the period, x̂(k|k−1) = Φ x̂(k−1|k−1) + Γ_0 u(k−1−d) + Γ_1 u(k−2−d)
(`DelayModel.prediction_input`); the EKFs integrate the nonlinear model through the same pieces (u(k−2−d) for
f T_s, then u(k−1−d)) and take Φ as the product of the pieces' exponentials.  A push d is not delayed: it enters
over the whole period through B_d.  Each keeps its own history of the inputs, fed by the u(k−1) it receives.
Each observer's ``outputs(observation)`` is the y(k) that enters the OfMPC's velocity state x̃.
`Observer` is the interface; `OBSERVERS` the observers by name (`pdip_mj.controllers.observers.registry`);
`describe_observer` their options, `make_observer` one of them.  The filters live in `linear` (the full state,
`Kalman`, `DisturbanceKalman`) and `extended` (`ExtendedKalman`, `DisturbanceEKF`); the disturbance-model
OfMPC's own two observers in `disturbance_models`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pdip_mj.controllers import design
from pdip_mj.controllers.delay import DelayModel
from pdip_mj.controllers.observers.extended import DisturbanceEKF, ExtendedKalman
from pdip_mj.controllers.observers.linear import DisturbanceKalman, FullState, Kalman, Observation
from pdip_mj.controllers.observers.registry import ObserverRegistry
from pdip_mj.controllers.options import ObserverOptions

__all__ = ["OBSERVERS", "DisturbanceEKF", "DisturbanceKalman", "ExtendedKalman", "FullState", "Kalman", "Observer",
           "ObserverRegistry", "describe_observer", "make_observer", "observer_options"]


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


#: The observers by name; the first is the default.
OBSERVERS = ObserverRegistry(
    {FullState.name: FullState, Kalman.name: Kalman, DisturbanceKalman.name: DisturbanceKalman,
     ExtendedKalman.name: ExtendedKalman, DisturbanceEKF.name: DisturbanceEKF},
    unknown="unknown observer {name!r}; observers: {plain} (default {default})", what="observer {name!r}")


def describe_observer(name: str | None) -> dict[str, Any]:
    """{option: default} of observer ``name`` (None: the default, `FullState`), from its options dataclass.

    A covariance's default c stands for c·I: ``describe_observer("disturbance")`` is
    ``{"Qn": 1.0, "Rn": 0.01, "Qd": 30000.0}``, ``describe_observer("full")`` is ``{}``.

    Raises:
      InputError: an unknown name (the message lists the observers).
    """
    return OBSERVERS.describe(name)


def make_observer(observer: str | None, plant: design.Plant, options: Mapping[str, Any] | None = None,
                  delay: DelayModel | None = None) -> Observer:
    """The observer named ``observer`` (None: `FullState`) on ``plant``, with ``options`` (its covariances), and the
    controller's input ``delay`` (None: none; the package docstring)."""
    made: Observer = OBSERVERS.make(observer, plant, options, delay)
    return made


def observer_options(name: str | None, options: Mapping[str, Any] | None,
                     registry: ObserverRegistry | None = None) -> ObserverOptions:
    """The options of observer ``name`` of ``registry`` (default `OBSERVERS`), checked."""
    return (OBSERVERS if registry is None else registry).options(name, options)
