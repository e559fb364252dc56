"""The controller interface: a dm_control-style policy ``action = controller(time_step)``.

A controller reads ``time_step.observation``, resets itself when ``time_step.first()``, and returns the
cart forces [u1, u2] in N, always finite and within ±u_max.  So it plugs into the runner and into
``dm_control.viewer.launch(env, policy=controller)`` alike.  `Policy` is that protocol; after each call
the optional ``diagnostics`` holds the step's `Diagnostics`.  `as_policy` makes a plain callable one.

A `Controller` builds itself and runs each step with one BLAS thread (`controllers.blas_threads`): on matrices
this small the threads OpenBLAS starts only slow a step down, several-fold on a busy machine.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pdip_mj.controllers import design
from pdip_mj.controllers import observer as observers
from pdip_mj.controllers.blas_threads import one_blas_thread
from pdip_mj.controllers.design import N_INPUTS
from pdip_mj.errors import real
from pdip_mj.params import CONTROL_TIMESTEP, Params, as_params, control_substeps

__all__ = ["CLOSED_FORM", "Action", "Controller", "Diagnostics", "Policy", "as_policy"]

#: Solver statuses a controller may report besides the solver's own.
CLOSED_FORM = "closed-form"


@dataclasses.dataclass
class Diagnostics:
    """What one control step did.

    solve_time: wall time of the whole step (estimate, QP data, solve, fallback, and any preparation of the
    next step), s.
    iterations: solver iterations (0 for closed-form laws).
    status: the solver's status string (``"solved"`` on success), or ``"closed-form"``.
    fallback: ``None``, or which fallback produced the action (``"shifted_plan"``, ``"lqr"``; the NMPC's
    ``"tail_limits_dropped"``: its QP solved without the tail's input limits, where it was infeasible).
    predicted_outputs: for MPC, y(k+1..k+N) of the applied plan, shape (N, 4); else None.
    raw_action: the law's u(k), unclipped by the guard's ±u_max (the QP's own input, for MPC).
    state_estimate: x̂(k), the 8 states the law used.  disturbance_estimate: d̂(k), the estimated constant
    forces on the carts [d1, d2] in N (observer ``"disturbance"``), else None.
    mode: which part of a controller that switches between laws acted (the swing-up's ``"pump"`` or
    ``"balance"``), else None; the trajectory records where it changes.
    feedback_time: wall time from the call's start (the measurement) to the input u(k), s: ``solve_time``
    less what the controller prepares for the next step after u(k) is known (the NMPC's real-time-iteration
    split, `controllers.nmpc`).
    """

    solve_time: float
    iterations: int
    status: str
    fallback: str | None = None
    predicted_outputs: np.ndarray | None = None
    raw_action: np.ndarray | None = None
    state_estimate: np.ndarray | None = None
    disturbance_estimate: np.ndarray | None = None
    mode: str | None = None
    feedback_time: float | None = None


class Action(np.ndarray):
    """The cart forces [u1, u2] in N, carrying ``Ts``, the control period the controller was designed for (s).

    A plain float array everywhere; a task's ``before_step`` reads ``Ts`` to refuse an environment stepped at
    another period (`pdip_mj.tasks`), the mistake a hand-written loop would otherwise make silently.
    """

    Ts: float | None = None

    @classmethod
    def of(cls, u: np.ndarray, Ts: float) -> Action:
        action = np.array(u, dtype=float).view(cls)
        action.Ts = Ts
        return action

    def __array_finalize__(self, obj: Any) -> None:
        self.Ts = getattr(obj, "Ts", None)


@runtime_checkable
class Policy(Protocol):
    """What the runner, the CLI and the video rely on.  ``diagnostics`` (a `Diagnostics` or None) is optional.

    name: the registry name (``"ofmpc"``).  label: how plots and videos name it (``"OfMPC + Kalman"``).
    """

    name: str
    label: str

    def reset(self) -> None: ...

    def __call__(self, time_step: Any) -> np.ndarray: ...


@dataclasses.dataclass
class _Callable:
    """A plain callable ``u = f(time_step)`` as a `Policy` without diagnostics (its own ``reset`` if it has one)."""

    function: Callable[[Any], np.ndarray]
    name: str
    label: str
    diagnostics = None

    def reset(self) -> None:
        getattr(self.function, "reset", lambda: None)()

    def __call__(self, time_step: Any) -> np.ndarray:
        return self.function(time_step)


def as_policy(controller: Any) -> Policy:
    """``controller`` itself if it is a `Policy`, else a callable wrapped as one, named after itself."""
    if isinstance(controller, Policy):
        return controller
    if not callable(controller):
        raise TypeError(f"a controller is a callable action = controller(time_step), got {type(controller).__name__}")
    name = str(getattr(controller, "name", None) or getattr(controller, "__name__", type(controller).__name__))
    return _Callable(controller, name, str(getattr(controller, "label", name)))


def _one_blas_thread_init(init: Callable[..., None]) -> Callable[..., None]:
    """``init`` run with one BLAS thread: a controller's design (Riccati recursions, Kalman gains, QPs).  The
    wrapper keeps ``init``'s signature, which `pdip_mj.controllers.describe` reads."""
    @functools.wraps(init)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> None:
        with one_blas_thread:
            init(self, *args, **kwargs)

    return wrapper


class Controller:
    """Base class: estimator handling, input bookkeeping and the output guard.

    Subclasses set `name` and `title` and implement ``_control(x_hat, y) -> (u, Diagnostics)``, the law on the
    estimate x̂(k) and the observer's outputs y(k), and may extend ``reset`` and ``_prepare``.  Construction
    and each call run with one BLAS thread (`controllers.blas_threads`): a subclass's own ``__init__`` is wrapped
    when the subclass is defined.
    """

    name = "controller"
    #: The controller's own name in plots and videos; `label` adds the observer's.
    title = "controller"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "__init__" in cls.__dict__:
            cls.__init__ = _one_blas_thread_init(cls.__dict__["__init__"])  # type: ignore[method-assign]

    @_one_blas_thread_init
    def __init__(self, params: Params | None = None, Ts: float | None = None, observer: str | None = None,
                 observer_options: Mapping[str, Any] | None = None) -> None:
        self.params = as_params(params)
        self.Ts = CONTROL_TIMESTEP if Ts is None else real("Ts", Ts, low=0.0, strict_low=True, unit="s")
        control_substeps(self.Ts)  # the loop holds u(k) over whole physics steps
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
        self.u_prev = np.zeros(N_INPUTS)
        self.diagnostics: Diagnostics | None = None

    def __call__(self, time_step: Any) -> Action:
        with one_blas_thread:
            if time_step.first():
                self.reset()
            start = time.perf_counter()
            x_hat = self.observer.make_step(time_step.observation, self.u_prev)
            y = self.observer.outputs(time_step.observation)
            if math.isfinite(sum(x_hat.tolist()) + sum(y.tolist())):  # NaN or ±inf anywhere: a non-finite sum
                u, diag = self._control(x_hat, y)
            else:
                u, diag = np.zeros(N_INPUTS), Diagnostics(0.0, 0, "non-finite observation", "zero")
            diag.raw_action, diag.state_estimate = u, x_hat
            diag.disturbance_estimate = self.observer.disturbance
            values = u.tolist() if u.shape == (N_INPUTS,) else [math.nan]
            if not all(map(math.isfinite, values)):  # last guard: never a NaN
                values, diag.fallback = [0.0] * N_INPUTS, "zero"
            u_max = self.u_max
            u = np.array([min(max(value, -u_max), u_max) for value in values], dtype=float)  # np.clip, in floats
            diag.feedback_time = time.perf_counter() - start
            self.u_prev = u
            self._prepare(x_hat, u)
            diag.solve_time = time.perf_counter() - start
        self.diagnostics = diag
        return Action.of(u, self.Ts)

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        raise NotImplementedError

    def _prepare(self, x_hat: np.ndarray, u: np.ndarray) -> None:
        """After u(k) is known (and applied): prepare what the next step can compute before its measurement
        arrives.  x̂(k) as the law used it; u(k) as applied, within ±u_max.  Nothing by default."""
