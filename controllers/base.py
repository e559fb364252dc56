"""The controller interface: a dm_control-style policy ``action = controller(time_step)``.

A controller reads ``time_step.observation``, resets itself when ``time_step.first()``, and returns the
cart forces [u1, u2] in N, always finite and within ±u_max.  So it plugs into the runner and into
``dm_control.viewer.launch(env, policy=controller)`` alike.  `Policy` is that protocol; after each call
the optional ``diagnostics`` holds the step's `Diagnostics`.  `as_policy` makes a plain callable one.

`Controller` is the package's base class: ``Controller(**options)`` checks its options once, as its class's
``Options`` dataclass (`ControllerOptions` and its subclasses, documented field by field), then designs itself
(``_design``) with one BLAS thread, and runs each step with one BLAS thread too (`controllers.blas_threads`: on
matrices this small the threads OpenBLAS starts only slow a step down, several-fold on a busy machine).  Its
``settings`` are its options with the values the design resolved (what summary.json records).

A controller whose options are `DelayOptions` (the LQR, the OfMPC of both forms, the NMPCs, the swing-up) takes
``delay``, the plant's input delay, which its design and predictions then carry as the inputs in flight
(`pdip_mj.controllers.delay`); the base class keeps their model (``delay_model``, ``design_plant``), the inputs
issued (``history``) and hands the delay to the observer.  ``delay=0`` is the undelayed controller, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from pdip_mj.controllers import design, observers
from pdip_mj.controllers.blas_threads import one_blas_thread
from pdip_mj.controllers.delay import DelayModel, InputHistory, check_delay
from pdip_mj.controllers.design import N_INPUTS, N_OUTPUTS, N_STATES
from pdip_mj.controllers.options import CheckedOptions, ObserverOptions, option
from pdip_mj.errors import InputError, real
from pdip_mj.frozen import freeze, plain
from pdip_mj.params import CONTROL_TIMESTEP, Params, as_params, control_substeps

__all__ = ["CLOSED_FORM", "Action", "Controller", "ControllerOptions", "DelayOptions", "Diagnostics", "Policy",
           "as_policy"]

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
        raise InputError(f"a controller is a callable action = controller(time_step) (a registered controller by name: "
                         f"simulate(pdip_mj.Run({controller!r})) or make({controller!r})), got "
                         f"{type(controller).__name__}" if isinstance(controller, str) else
                         f"a controller is a callable action = controller(time_step), got {type(controller).__name__}")
    name = str(getattr(controller, "name", None) or getattr(controller, "__name__", type(controller).__name__))
    return _Callable(controller, name, str(getattr(controller, "label", name)))


@dataclasses.dataclass(frozen=True)
class ControllerOptions(CheckedOptions):
    """What every controller of the package takes: its design model, its period, its state estimate."""

    #: The observers this controller may use, by name (None: `pdip_mj.controllers.observers.OBSERVERS`).
    OBSERVER_REGISTRY: ClassVar[Any] = None
    #: The value in effect of an option whose default is None, where it is one value at the other options' defaults
    #: (the listings show it; its documentation says what else it depends on, e.g. the delay).
    IN_EFFECT: ClassVar[dict[str, Any]] = {"Ts": CONTROL_TIMESTEP}

    params: Params | None = option(None, "design model (default Table I, the paper's); the plant may differ")
    Ts: float | None = option(None, "control period, s (default the paper's 0.05); a whole number of 2.5 ms "
                                    "physics steps")
    observer: str | None = option(None, "state estimate: 'full' (default, the true state), or an observer of the "
                                        "noisy measured positions (pdip-mj controllers lists them)")
    observer_options: Mapping[str, Any] | None = option(None, "the observer's options (its covariances, a number c "
                                                              "standing for c times the identity)")

    def __post_init__(self) -> None:
        self._put("params", None if self.params is None else as_params(self.params))
        if self.Ts is not None:
            self._put("Ts", real("Ts", self.Ts, low=0.0, strict_low=True, unit="s"))
            control_substeps(self.Ts)  # the loop holds u(k) over whole physics steps
        if self.observer is not None and not isinstance(self.observer, str):
            raise InputError(f"observer must be an observer's name, got {self.observer!r}")
        if self.observer_options is not None and not isinstance(self.observer_options, Mapping):
            raise InputError(f"observer_options must be a dict of the observer's options, got "
                             f"{self.observer_options!r}")
        self._put("observer_options", None if self.observer_options is None
                  else freeze("observer_options", self.observer_options))
        self.observer_class_options()  # the observer's name and options checked here, not at its design

    @property
    def design_model(self) -> Params:
        """The design model in effect (Table I when ``params`` is None)."""
        return as_params(self.params)

    @property
    def period(self) -> float:
        """The control period in effect, s."""
        return CONTROL_TIMESTEP if self.Ts is None else self.Ts

    def observer_class_options(self) -> ObserverOptions:
        """The observer's options, checked (`pdip_mj.controllers.observers.observer_options`)."""
        return observers.observer_options(self.observer, self.observer_options, self.OBSERVER_REGISTRY)


@dataclasses.dataclass(frozen=True)
class DelayOptions(ControllerOptions):
    """`ControllerOptions` and the input delay the controller knows of (`pdip_mj.controllers.delay`)."""

    delay: float = option(0.0, "the plant's input delay, s, which the design and predictions carry as the inputs in "
                               "flight (0 to 1, a fraction of a period included; 0: none; an actuator lag τ: tell it "
                               "the delay + τ)")

    def __post_init__(self) -> None:
        super().__post_init__()
        self._put("delay", check_delay(self.delay))


class Controller:
    """Base class: options, estimator handling, input bookkeeping and the output guard (module docstring).

    A subclass sets `name`, `title` and its ``Options`` (a `ControllerOptions` subclass), extends ``_design`` (the
    offline design from ``self.options``, run with one BLAS thread) and implements ``_control(x_hat, y) -> (u,
    Diagnostics)``, the law on the estimate x̂(k) and the observer's outputs y(k); it may extend ``reset`` and
    ``_prepare``.
    """

    name = "controller"
    #: The controller's own name in plots and videos; `label` adds the observer's.
    title = "controller"
    #: Its options: checked once, documented field by field.
    Options: type[ControllerOptions] = ControllerOptions
    #: The options whose value in effect the design resolves (a None default), as ``settings`` records them.
    RESOLVED: tuple[str, ...] = ("Q", "R", "tail")

    def __init__(self, **options: Any) -> None:
        self.options = self.Options(**options)
        #: The preset it was made with (`pdip_mj.controllers.make`), which ``settings`` records, or None.
        self.preset: str | None = None
        with one_blas_thread:
            self._design()

    def _design(self) -> None:
        """The design model, the period, the discrete plant, the observer; every subclass extends it."""
        options = self.options
        self.params = options.design_model
        self.Ts = options.period
        self.plant = design.Plant.from_params(self.params, self.Ts)
        #: The input delay the controller knows of (`DelayOptions`; 0 for other options): its model, and the design
        #: plant on ξ = [x; u(k−1); …; u(k−n_q)] (the plant itself without delay).
        self.delay_model = DelayModel.of(self.params, self.Ts, options.delay if isinstance(options, DelayOptions)
                                         else 0.0, self.plant.A, self.plant.B)
        self.delay = self.delay_model.delay
        self._delayed = self.delay_model.active
        self.design_plant = (design.Plant(*self.delay_model.augmented(self.plant.C), self.Ts, self.params)
                             if self._delayed else self.plant)
        #: The inputs issued, newest first (with a delay: the n_q in flight and one more; else none).
        self.history = self.delay_model.history()
        self.observer = self._make_observer()
        self.u_max = self.params.u_max
        Controller.reset(self)

    @property
    def observer_delay(self) -> DelayModel | None:
        """The delay the observer predicts through: the controller's model, or None without delay."""
        return self.delay_model if self._delayed else None

    def _make_observer(self) -> Any:
        """The state estimate of ``observer`` and ``observer_options`` on the design plant (and the delay)."""
        return observers.make_observer(self.options.observer, self.plant, self.options.observer_options,
                                       delay=self.observer_delay)

    def augmented_state(self, x_hat: np.ndarray) -> np.ndarray:
        """ξ̂(k) = [x̂(k); u(k−1); …; u(k−n_q)], the design model's state (x̂ itself without delay)."""
        if not self._delayed:
            return x_hat
        return np.concatenate([x_hat, self.delay_model.known(self.history)])

    def prime_inputs(self, history: InputHistory) -> None:
        """Take over another controller's inputs (its ``history``, newest first): u(k−1) and the inputs in flight
        (a swing-up handing over to its balancer)."""
        self.u_prev = np.array(history.past[0], dtype=float)
        self.history.set(history)

    @property
    def settings(self) -> dict[str, Any]:
        """Every option in effect, the design's resolved values included (summary.json's ``controller_settings``):
        ``name``, ``preset`` (if one was used) and the options, with the weights, the tail law, the solver's
        settings and the observer's options as the design resolved them."""
        out: dict[str, Any] = {"name": self.name, **({"preset": self.preset} if self.preset is not None else {}),
                               **self.options.settings()}
        for key in self.RESOLVED:
            value = getattr(self, key, None)
            if key in out and value is not None:
                out[key] = plain(np.asarray(value).tolist() if isinstance(value, np.ndarray) else value)
        backend = getattr(self, "backend", None)
        if "solver_settings" in out and backend is not None:
            out["solver_settings"] = plain(backend.settings)
        if getattr(self.observer, "options", None) is not None:
            out["observer_options"] = plain(self.observer.options)
        return out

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
        self.history.reset()
        self.diagnostics: Diagnostics | None = None

    def __call__(self, time_step: Any) -> Action:
        with one_blas_thread:
            if time_step.first():
                self.reset()
            start = time.perf_counter()
            try:
                x_hat = self.observer.make_step(time_step.observation, self.u_prev)
                y = self.observer.outputs(time_step.observation)
            except (ArithmeticError, np.linalg.LinAlgError):  # an estimate beyond floats: no estimate
                x_hat, y = np.full(N_STATES, math.nan), np.full(N_OUTPUTS, math.nan)
            if math.isfinite(sum(x_hat.tolist()) + sum(y.tolist())):  # NaN or ±inf anywhere: a non-finite sum
                try:
                    u, diag = self._control(x_hat, y)
                except (ArithmeticError, np.linalg.LinAlgError) as error:
                    u, diag = np.zeros(N_INPUTS), Diagnostics(0.0, 0, f"law failed: {type(error).__name__}", "zero")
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
            if self._delayed:
                self.history.push(u)
            self._prepare(x_hat, u)
            diag.solve_time = time.perf_counter() - start
        self.diagnostics = diag
        return Action.of(u, self.Ts)

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        raise NotImplementedError

    def _prepare(self, x_hat: np.ndarray, u: np.ndarray) -> None:
        """After u(k) is known (and applied): prepare what the next step can compute before its measurement
        arrives.  x̂(k) as the law used it; u(k) as applied, within ±u_max (and pushed onto ``history``).  Nothing
        by default."""
