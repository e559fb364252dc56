"""The multiple-shooting least-squares problem: residuals, and its sparse Jacobian from one batched rollout.

Unknowns z = [the free parameters / their scale (`parameters.scale_of`), each window's start state / `STATE_SCALE`].
Residuals: (measured − predicted) / σ_c over the four positions of every sample of every window, σ_c the noise
level of channel c.  A window's start state touches that window's residuals only, so the Jacobian is a dense
block of parameter columns beside a block-diagonal of 8 columns per window.  `Problem.jacobian` computes only
those blocks by forward differences: one batch of every window per free parameter (its own model), and 8 batches
for the state directions, each perturbing that component in every window at once (the windows are independent):
(1 + n_free + 8) × n windows rollouts in one `mujoco.rollout` call, where `mujoco.sysid`'s residual would rerun
every window for each of the n_free + 8 n columns.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.optimize

from pdip_mj.identification.parameters import ModelBuilder, scale_of
from pdip_mj.identification.windows import Rollouts, Windows

__all__ = ["GAIN", "STATE_SCALE", "Problem", "solve"]

#: A step that lowers the cost ½ Σ r² (r in noise units) by less than this ends a fit: 2.6 % of the 1.92 by which
#: a 95 % interval's end exceeds the optimum, so the stop moves a parameter by about 0.1 of its interval.
GAIN = 0.05
#: The optimiser's unit of the start states: 1 cm (rad) for positions, 0.1 m/s (rad/s) for velocities.
STATE_SCALE = np.array([0.01, 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.1])


class Problem:
    """Residuals and Jacobian of the fit of ``parameters`` (a `mujoco.sysid.ParameterDict`, its free ones) and
    the start states of ``windows``, in scaled unknowns (module docstring).  Counts its evaluations."""

    def __init__(self, parameters: Any, windows: Windows, sigma: np.ndarray, rollouts: Rollouts,
                 build: ModelBuilder, fd_step: float = 1e-6) -> None:
        self.parameters, self.windows, self.rollouts, self.build = parameters, windows, rollouts, build
        self.sigma = np.asarray(sigma, dtype=float)
        self.names: list[str] = list(parameters.get_non_frozen_parameter_names())
        if "delay" in self.names:
            raise ValueError("the delay is searched over whole physics steps (pdip_mj.identification.fit), not fitted")
        self.scale = np.array([scale_of(name, parameters) for name in self.names])
        self.ng = len(self.names)
        self.fd_step = fd_step
        self.evaluations = self.jacobians = 0

    @property
    def size(self) -> int:
        """Residuals."""
        return self.windows.n * self.windows.W * 4

    def pack(self, states: np.ndarray) -> np.ndarray:
        """z of the parameters' current values and the start states (n, 8)."""
        return np.concatenate([self.parameters.as_vector() / self.scale, (states / STATE_SCALE).ravel()])

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(free parameter values, start states (n, 8)) of z."""
        return z[:self.ng] * self.scale, z[self.ng:].reshape(self.windows.n, 8) * STATE_SCALE

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of z: the free parameters' (scaled), then the window starts' (unbounded)."""
        low, high = self.parameters.get_bounds()
        free = 8 * self.windows.n
        return (np.concatenate([np.asarray(low) / self.scale, np.full(free, -np.inf)]),
                np.concatenate([np.asarray(high) / self.scale, np.full(free, np.inf)]))

    def set(self, z: np.ndarray) -> None:
        """Write z's parameter values into the `ParameterDict`."""
        if self.ng:
            self.parameters.update_from_vector(z[:self.ng] * self.scale)

    def _model_and_delay(self, values: np.ndarray) -> tuple[Any, float]:
        if self.ng:
            self.parameters.update_from_vector(values)
        return self.build(self.parameters), float(self.parameters["delay"].value[0])

    def predict(self, z: np.ndarray) -> np.ndarray:
        """Predicted positions (n, W, 4)."""
        values, states = self.unpack(z)
        model, tau = self._model_and_delay(values)
        w = self.windows
        return self.rollouts.run([model] * w.n, states, w.controls(tau), w.W, w.steps)

    def residual(self, z: np.ndarray) -> np.ndarray:
        """The weighted residuals (y − ŷ(z)) / σ of every window, flattened (what `least_squares` minimises)."""
        self.evaluations += 1
        return ((self.windows.y - self.predict(z)) / self.sigma).ravel()

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """∂residual/∂z by forward differences, its non-zero blocks from one batched rollout (module docstring),
        as a dense array."""
        self.jacobians += 1
        values, states = self.unpack(z)
        w = self.windows
        n, W = w.n, w.W
        low, high = self.bounds()
        base_model, base_tau = self._model_and_delay(values)
        base_controls = w.controls(base_tau)
        models, x0s, controls, steps = [base_model] * n, [states], [base_controls], []
        for j in range(self.ng):  # one batch of all windows per free parameter
            h = self.fd_step * max(1.0, abs(z[j]))
            if z[j] + h > high[j]:
                h = -h
            steps.append(h)
            zj = z[:self.ng].copy()
            zj[j] += h
            model, _ = self._model_and_delay(zj * self.scale)
            models += [model] * n
            x0s.append(states)
            controls.append(base_controls)
        for c in range(8):  # component c of every window's start state, all windows at once
            shifted = states.copy()
            shifted[:, c] += self.fd_step * STATE_SCALE[c]
            models += [base_model] * n
            x0s.append(shifted)
            controls.append(base_controls)
        self.parameters.update_from_vector(values) if self.ng else None
        predicted = self.rollouts.run(models, np.concatenate(x0s), np.concatenate(controls), W, w.steps)
        predicted = predicted.reshape(1 + self.ng + 8, n, W, 4) / self.sigma
        base = predicted[0]
        J = np.zeros((n * W * 4, self.ng + 8 * n))
        for j in range(self.ng):  # residual = (y - predicted) / sigma: d residual = -d predicted / sigma
            J[:, j] = -(predicted[1 + j] - base).ravel() / steps[j]
        rows = W * 4
        blocks = np.empty((n, rows, 8))
        for c in range(8):
            blocks[:, :, c] = -(predicted[1 + self.ng + c] - base).reshape(n, rows) / self.fd_step
        for i in range(n):
            J[i * rows:(i + 1) * rows, self.ng + 8 * i:self.ng + 8 * (i + 1)] = blocks[i]
        return J


def solve(problem: Problem, z0: np.ndarray, max_nfev: int, jac: Any = None) -> Any:
    """`scipy.optimize.least_squares` (trust-region reflective, bounds, ``x_scale="jac"``) from z0 with the
    problem's Jacobian (or ``jac``: a fixed array, a chord iteration), at most ``max_nfev`` evaluations.  With
    free parameters it stops when a step lowers the cost ½ Σ r² by less than `GAIN` near the noise level (its
    ``ftol`` relative to ½ m, the cost of m residuals at the noise); SciPy's ``ftol`` is relative to the current
    cost, so far above it a step gaining more would stop it too, which the start states alone (started far off,
    each window's own) cannot afford: they run their ``max_nfev``."""
    low, high = problem.bounds()
    z0 = np.clip(z0, low, high)
    if jac is None:
        jac_fn = problem.jacobian
    else:
        fixed = jac

        def jac_fn(z: np.ndarray) -> np.ndarray:
            return fixed

    return scipy.optimize.least_squares(problem.residual, z0, jac=jac_fn, bounds=(low, high), method="trf",
                                        tr_solver="exact", x_scale="jac", max_nfev=max_nfev,
                                        ftol=GAIN / (0.5 * problem.size) if problem.ng else 1e-12, xtol=1e-10,
                                        gtol=1e-10)
