"""The controller interface: a dm_control-style policy ``action = controller(time_step)``.

A controller reads ``time_step.observation``, resets itself when ``time_step.first()``, and returns the
cart forces [u1, u2] in N, always finite and within ±u_max.  So it plugs into the runner and into
``dm_control.viewer.launch(env, policy=controller)`` alike.  After each call `diagnostics` holds the step's
`Diagnostics`; `history` keeps them all since the last reset.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from controllers import design, observer as observers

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
    refined: for MPC, whether the solution was certified exact on OSQP's active set (KKT check).
    """

    solve_time: float
    iterations: int
    status: str
    fallback: str | None = None
    predicted_outputs: np.ndarray | None = None
    refined: bool = False


class Controller:
    """Base class: estimator handling, input bookkeeping and the output guard.

    Subclasses implement ``_control(x_hat, y_prev) -> (u, Diagnostics)`` and may extend ``reset``.
    """

    name = "controller"
    #: How plots and videos name the controller.
    label = "controller"

    def __init__(self, params=None, Ts: float | None = None, observer: str | None = None):
        from pdip_mj.params import CONTROL_TIMESTEP, Params

        self.params = Params() if params is None else params
        if not isinstance(self.params, Params):
            raise TypeError(f"params must be a pdip_mj.Params, got {type(self.params).__name__}")
        self.Ts = CONTROL_TIMESTEP if Ts is None else float(Ts)
        if not self.Ts > 0:
            raise ValueError(f"Ts must be > 0 s, got {Ts!r}")
        self.plant = design.Plant.from_params(self.params, self.Ts)
        self.observer = observers.make_observer(observer, self.plant)
        self.u_max = self.params.u_max
        Controller.reset(self)

    def reset(self) -> None:
        """Forget the past: u(k−1) = 0, no previous state or plan."""
        self.observer.reset()
        self.u_prev = np.zeros(2)
        self.history = []
        self.diagnostics = None

    def __call__(self, time_step) -> np.ndarray:
        if time_step.first():
            self.reset()
        start = time.perf_counter()
        x_hat = self.observer.make_step(time_step.observation, self.u_prev)
        y = self.observer.outputs(time_step.observation)
        if np.isfinite(x_hat).all() and np.isfinite(y).all():
            u, diag = self._control(x_hat, y)
        else:
            u, diag = np.zeros(2), Diagnostics(0.0, 0, "non-finite observation", "zero")
        if not (u.shape == (2,) and np.isfinite(u).all()):  # last guard: never apply a NaN
            u, diag.fallback = np.zeros(2), "zero"
        u = np.minimum(np.maximum(u, -self.u_max), self.u_max)
        diag.solve_time = time.perf_counter() - start
        self.u_prev = u
        self.diagnostics = diag
        self.history.append(diag)
        return u.copy()

    def _control(self, x_hat: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Diagnostics]:
        raise NotImplementedError
