"""What a task takes, checked: a start x0, an action, a control period, a time limit (each refused with an
`InputError` naming it), and the bounds those checks use."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pdip_mj.errors import InputError, real, vector
from pdip_mj.params import ACTUATORS, CART_OUTPUTS, OUTPUTS, PHYSICS_TIMESTEP, POLE_OUTPUTS, STATES, Params

__all__ = ["MAX_ANGLE", "MAX_SPEED", "NOISE_SNR_RANGE_DB", "check_action", "check_period", "check_state",
           "check_time_limit"]

#: The measurement noise's SNR must lie in this range, dB (outside it σ over- or underflows).
NOISE_SNR_RANGE_DB = (-100.0, 300.0)
#: The largest |θ_j| a start may have, rad, and the largest velocity, m/s or rad/s (1 m or 1 rad per physics step).
MAX_ANGLE, MAX_SPEED = 1e6, 1.0 / PHYSICS_TIMESTEP


def check_state(x0: ArrayLike, params: Params) -> np.ndarray:
    """x0 as a float array of 8 finite values, or 4 positions at rest, with both carts on the rails and within
    what a physics step integrates (`MAX_ANGLE`, `MAX_SPEED`), else an `InputError`."""
    if _shape(x0) == (len(OUTPUTS),):
        x0 = np.concatenate([np.asarray(vector("initial_state", x0, len(OUTPUTS), "[x1, θ1, x2, θ2]")),
                             np.zeros(len(OUTPUTS))])
    x = vector("initial_state", x0, len(STATES), "[x1, θ1, x2, θ2, ẋ1, θ̇1, ẋ2, θ̇2] (m, rad, m/s, rad/s), or "
               "4 positions [x1, θ1, x2, θ2] at rest")
    if np.abs(x[list(POLE_OUTPUTS)]).max() > MAX_ANGLE:
        raise InputError(f"initial_state: |θ_j| must be <= {MAX_ANGLE:g} rad (beyond, an angle keeps too few digits "
                         f"for a {PHYSICS_TIMESTEP:g} s step), got {x[list(POLE_OUTPUTS)].tolist()}")
    if np.abs(x[len(OUTPUTS):]).max() > MAX_SPEED:
        raise InputError(f"initial_state: every velocity must be <= {MAX_SPEED:g} m/s or rad/s (1 m or 1 rad per "
                         f"{PHYSICS_TIMESTEP:g} s physics step), got {x[len(OUTPUTS):].tolist()}")
    carts = x[list(CART_OUTPUTS)]
    if np.any(np.abs(carts) > params.x_max):
        raise InputError(f"initial_state puts a cart outside the rails: x1, x2 = {carts.tolist()} m, "
                         f"|x_j| ≤ x_max = {params.x_max} m")
    return x


def _shape(value: ArrayLike) -> tuple[int, ...] | None:
    """numpy's shape of ``value``, or None for a ragged sequence (which `vector` then names)."""
    try:
        return np.shape(value)
    except ValueError:
        return None


def check_action(action: ArrayLike) -> np.ndarray:
    """The action as 2 finite cart forces, else an `InputError` (bounds are MuJoCo's ctrlrange)."""
    return vector("action", action, len(ACTUATORS), "[u1, u2], the cart forces in N")


def check_period(action: ArrayLike, control_timestep: float | None) -> None:
    """Refuse an action whose controller was designed for another period than the environment steps at."""
    Ts = getattr(action, "Ts", None)
    if Ts is not None and control_timestep is not None and abs(Ts - control_timestep) > 1e-9 * control_timestep:
        raise InputError(f"the controller was designed for Ts = {Ts:g} s, but this environment steps every "
                         f"{control_timestep:g} s; load it with environment_kwargs={{'control_timestep': {Ts:g}}} "
                         f"(pdip_mj.simulate does this by itself)")


def check_time_limit(time_limit: float) -> float:
    """A positive number of seconds, or ``inf`` (an episode that never ends, as in dm_control)."""
    if isinstance(time_limit, float) and time_limit == float("inf"):
        return time_limit
    return real("time_limit", time_limit, low=0.0, strict_low=True, unit="s")
