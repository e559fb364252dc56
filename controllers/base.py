"""The controller interface: a dm_control-style policy ``action = controller(time_step)``.

A controller reads ``time_step.observation``, resets itself when ``time_step.first()``, and returns the
cart forces [u1, u2] in N, always finite and within ±u_max.  So it plugs into the runner and into
``dm_control.viewer.launch(env, policy=controller)`` alike.  `Policy` is that protocol; after each call
the optional ``diagnostics`` holds the step's `Diagnostics`.  `as_policy` makes a plain callable one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Protocol, runtime_checkable

import numpy as np

from pdip_mj.controllers import design
from pdip_mj.controllers import observer as observers
from pdip_mj.errors import real
from pdip_mj.params import CONTROL_TIMESTEP, as_params

#: Solver statuses a controller may report besides the solver's own.
CLOSED_FORM = "closed-form"


@dataclasses.dataclass
class Diagnostics:
    """What one control step did.

    solve_time: wall time of the whole step (estimate, QP data, solve, fallback), s.
    iterations: solver iterations (0 for closed-form laws).
    status: the solver's status string (``"solved"`` on success), or ``"closed-form"``.
    fallback: ``None``, or which fallback produced the action (``"shifted_plan"``, ``"lqr"``).
    predicted_outputs: for MPC, y(k+1..k+N) of the applied plan, shape (N, 4); else None.
    raw_action: the law's u(k) before the guard clips it to ±u_max (the QP's own input, for MPC).
    state_estimate: x̂(k), the 8 states the law used.  disturbance_estimate: d̂(k), the estimated constant
    forces on the carts [d1, d2] in N (observer ``"disturbance"``), else None.
    """

    solve_time: float
    iterations: int
    status: str
    fallback: str | None = None
    predicted_outputs: np.ndarray | None = None
    raw_action: np.ndarray | None = None
    state_estimate: np.ndarray | None = None
    disturbance_estimate: np.ndarray | None = None


@runtime_checkable
class Policy(Protocol):
    """What the runner, the CLI and the video rely on.  ``diagnostics`` (a `Diagnostics` or None) is optional.

    name: the registry name (``"ofmpc"``).  label: how plots and videos name it (``"OfMPC + Kalman"``).
    """

    name: str
    label: str

    def reset(self) -> None: ...

    def __call__(self, time_step) -> np.ndarray: ...


@dataclasses.dataclass
class _Callable:
    """A plain callable ``u = f(time_step)`` as a `Policy` without diagnostics (its own ``reset`` if it has one)."""

    function: object
    name: str
    label: str
    diagnostics = None

    def reset(self) -> None:
        getattr(self.function, "reset", lambda: None)()

    def __call__(self, time_step) -> np.ndarray:
        return self.function(time_step)


def as_policy(controller) -> Policy:
    """``controller`` itself if it is a `Policy`, else a callable wrapped as one, named after itself."""
    if isinstance(controller, Policy):
        return controller
    if not callable(controller):
        raise TypeError(f"a controller is a callable action = controller(time_step), got {type(controller).__name__}")
    name = getattr(controller, "name", None) or getattr(controller, "__name__", type(controller).__name__)
    return _Callable(controller, name, getattr(controller, "label", name))


class Controller:
    """Base class: estimator handling, input bookkeeping and the output guard.

    Subclasses set `name` and `title` and implement ``_control(x_hat, y_prev) -> (u, Diagnostics)``, and may
    extend ``reset``.
    """

    name = "controller"
    #: The controller's own name in plots and videos; `label` adds the observer's.
    title = "controller"

    def __init__(self, params=None, Ts: float | None = None, observer: str | None = None,
                 observer_options: dict | None = None):
        self.params = as_params(params)
        self.Ts = CONTROL_TIMESTEP if Ts is None else real("Ts", Ts, low=0.0, strict_low=True, unit="s")
        self.plant = design.Plant.from_params(self.params, self.Ts)
        self.observer = observers.make_observer(observer, self.plant, observer_options)
        self.u_max = self.params.u_max
        Controller.reset(self)

    @property
    def label(self) -> str:
        """``title``, with the observer's label unless the state is read in full (``"OfMPC + Kalman"``)."""
        if self.observer.name == observers.FullState.name:
            return self.title
        return f"{self.title} + {self.observer.label}"

    def reset(self) -> None:
        """Forget the past: u(k−1) = 0, no previous state or plan."""
        self.observer.reset()
        self.u_prev = np.zeros(2)
        self.diagnostics = None

    def __call__(self, time_step) -> np.ndarray:
        if time_step.first():
            self.reset()
        start = time.perf_counter()
        x_hat = self.observer.make_step(time_step.observation, self.u_prev)
        y = self.observer.outputs(time_step.observation)
        if np.isfinite(x_hat.sum() + y.sum()):  # one reduction: NaN or ±inf anywhere makes the sum non-finite
            u, diag = self._control(x_hat, y)
        else:
            u, diag = np.zeros(2), Diagnostics(0.0, 0, "non-finite observation", "zero")
        diag.raw_action, diag.state_estimate = u, x_hat
        diag.disturbance_estimate = self.observer.disturbance
        if not (u.shape == (2,) and math.isfinite(u[0]) and math.isfinite(u[1])):  # last guard: never a NaN
            u, diag.fallback = np.zeros(2), "zero"
        u = np.minimum(np.maximum(u, -self.u_max), self.u_max)
        diag.solve_time = time.perf_counter() - start
        self.u_prev = u
        self.diagnostics = diag
        return u.copy()

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        raise NotImplementedError
