"""The closed-loop runner: ``pdip_mj.simulate(controller, ...) -> Trajectory``.

The controller is called once per control step T_s with the dm_control ``TimeStep``; its action is held
(zero-order) over the 20 physics steps of the MuJoCo plant that follow.
"""

from __future__ import annotations

import numpy as np
from dm_control.rl.control import PhysicsError

from pdip_mj.controllers.base import as_policy
from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError, integer, real
from pdip_mj.params import CONTROL_TIMESTEP, DEFAULT_DURATION, Params
from pdip_mj.progress import progress_bar
from pdip_mj.task import load
from pdip_mj.trajectory import Trajectory


def check_duration(duration) -> float:
    """A positive whole number of control periods T_s, in s; else an `InputError` (never silently rounded)."""
    duration = real("duration", duration, low=0.0, strict_low=True, unit="s")
    steps = round(duration / CONTROL_TIMESTEP)
    if steps < 1 or abs(steps * CONTROL_TIMESTEP - duration) > 1e-9 * max(1.0, duration):
        raise InputError(f"duration must be a whole number of control periods T_s = {CONTROL_TIMESTEP:g} s, "
                         f"got {duration!r} (nearest: {max(1, steps) * CONTROL_TIMESTEP:g} s)")
    return duration


def environment(initial_state=None, duration: float = DEFAULT_DURATION, params: Params | None = None,
                noise_snr_db: float | None = None, noise_std: float | None = None,
                disturbance: Disturbance | None = None, seed: int = 0):
    """The dm_control environment of one run, every argument checked (`simulate` takes the same ones)."""
    return load(task_kwargs={"params": params, "initial_state": initial_state, "random": integer("seed", seed, low=0),
                             "noise_snr_db": noise_snr_db, "noise_std": noise_std, "disturbance": disturbance,
                             "time_limit": check_duration(duration)})


def simulate(controller, initial_state=None, duration: float = DEFAULT_DURATION, params: Params | None = None,
             noise_snr_db: float | None = None, noise_std: float | None = None,
             disturbance: Disturbance | None = None, seed: int = 0, progress: bool = False,
             info: dict | None = None) -> Trajectory:
    """Run ``controller`` on the MuJoCo plant for ``duration`` s and return the `Trajectory`.

    controller: a `pdip_mj.controllers.Policy`, or any callable ``u = f(time_step)``.
    initial_state: x0 = [x1, θ1, x2, θ2, ẋ1, θ̇1, ẋ2, θ̇2] (default: the task's small random start).
    duration: s, a whole number of control periods T_s.  params: the *plant* (default Table I), which may
    differ from the controller's design model.  noise_snr_db / noise_std: sensor noise (`pdip_mj.task`).
    seed: seeds the random start and the measurement noise.

    If MuJoCo finds the physics diverged (e.g. a velocity of 1e6), the run ends there: the trajectory
    holds every step computed, and ``info["diverged_at_s"]`` says when.
    """
    env = environment(initial_state, duration, params, noise_snr_db, noise_std, disturbance, seed)
    policy = as_policy(controller)
    steps = int(round(duration / env.control_timestep()))
    t, x, measured, u, solve, iters, status, fallback, x_hat, d_hat = [], [], [], [], [], [], [], [], [], []
    diverged = None
    bar = progress_bar(steps, progress, f"simulating {policy.name}", "step")
    ts = env.reset()
    while True:
        t.append(env.physics.data.time)
        x.append(env.physics.state())
        measured.append(ts.observation["measured"])
        if ts.last():
            break
        action = np.asarray(policy(ts), dtype=float)
        diag = policy.diagnostics
        try:
            ts = env.step(action)
        except PhysicsError as error:
            diverged = (t[-1], str(error))
            break
        u.append(action)
        solve.append(diag.solve_time if diag else np.nan)
        iters.append(diag.iterations if diag else 0)
        status.append(diag.status if diag else "")
        fallback.append(diag.fallback if diag else None)
        estimate = getattr(diag, "state_estimate", None)
        x_hat.append(np.full(8, np.nan) if estimate is None else estimate)
        disturbance_estimate = getattr(diag, "disturbance_estimate", None)
        d_hat.append(np.full(2, np.nan) if disturbance_estimate is None else disturbance_estimate)
        bar.update(1)
    bar.close()
    if diverged is not None:  # the state at which the physics diverged is not kept
        t, x, measured = t[:len(u) + 1], x[:len(u) + 1], measured[:len(u) + 1]
    observer = getattr(policy, "observer", None)
    plant = env.task.params
    meta = {"label": policy.label, "observer": getattr(observer, "name", None), "noise_snr_db": noise_snr_db,
            "noise_std": env.task.noise_std, "seed": seed, "initial_state": np.asarray(x[0]).tolist(),
            "disturbance": disturbance.as_dict() if disturbance else None,
            "diverged_at_s": None if diverged is None else round(float(diverged[0]), 9), **(info or {})}
    if diverged is not None:
        meta["divergence"] = diverged[1]
    return Trajectory(policy.name, np.array(t), np.array(x), np.array(measured), np.array(u).reshape(-1, 2),
                      np.array(solve), np.array(iters), status, fallback, plant, meta,
                      np.array(x_hat).reshape(-1, 8), np.array(d_hat).reshape(-1, 2))
