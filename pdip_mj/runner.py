"""The closed-loop runner: ``pdip_mj.simulate(controller, ...) -> Trajectory``.

The controller is called once per control step T_s with a dm_control ``TimeStep``; its action is held
(zero-order) over the 20 physics steps of the MuJoCo plant that follow.

The loop is the dm_control environment's, minus what a closed-loop run never reads: the task's
``before_step``, the 20 physics steps (`pdip_mj.task.Physics.advance`, one MuJoCo call per stretch of
constant force), its ``after_step`` (the next noise draw) and ``get_observation``, in the environment's
order.  The reward is not computed (the time steps carry ``reward=None``), nor the derived MuJoCo fields
between steps.  The trajectory equals stepping the environment, bit for bit (tested).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import threading

import dm_env
import mujoco
import numpy as np
from dm_control.rl import control

from pdip_mj.controllers.base import as_policy
from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError, integer, real
from pdip_mj.params import CART_OUTPUTS, CONTROL_TIMESTEP, DEFAULT_DURATION, POLE_OUTPUTS, Params, as_params
from pdip_mj.progress import progress_bar
from pdip_mj.task import Balance, Physics, check_action
from pdip_mj.trajectory import FALL_ANGLE, Trajectory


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
                disturbance: Disturbance | None = None, seed: int = 0, physics: Physics | None = None):
    """The dm_control environment of one run, every argument checked (`simulate` takes the same ones).

    physics: reuse this `Physics` (of the same ``params``; the environment's reset restores its state).
    """
    task = Balance(params=params, initial_state=initial_state, random=integer("seed", seed, low=0),
                   noise_snr_db=noise_snr_db, noise_std=noise_std, disturbance=disturbance)
    return control.Environment(Physics.from_params(task.params) if physics is None else physics, task,
                               time_limit=check_duration(duration), control_timestep=CONTROL_TIMESTEP)


_reused = threading.local()


def _physics(params: Params | None) -> Physics:
    """One `Physics` per `Params` and thread, reused by `simulate` (building one costs ~2 ms, a run ~30 ms)."""
    cache = _reused.__dict__.setdefault("physics", {})
    key = as_params(params)
    if key not in cache:
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        cache[key] = Physics.from_params(key)
    return cache[key]


def simulate(controller, initial_state=None, duration: float = DEFAULT_DURATION, params: Params | None = None,
             noise_snr_db: float | None = None, noise_std: float | None = None,
             disturbance: Disturbance | None = None, seed: int = 0, progress: bool = False,
             info: dict | None = None, stop_on_fall: bool = False) -> Trajectory:
    """Run ``controller`` on the MuJoCo plant for ``duration`` s and return the `Trajectory`.

    controller: a `pdip_mj.controllers.Policy`, or any callable ``u = f(time_step)``.
    initial_state: x0 = [x1, θ1, x2, θ2, ẋ1, θ̇1, ẋ2, θ̇2] (default: the task's small random start).
    duration: s, a whole number of control periods T_s.  params: the *plant* (default Table I), which may
    differ from the controller's design model.  noise_snr_db / noise_std: sensor noise (`pdip_mj.task`).
    seed: seeds the random start and the measurement noise.

    If MuJoCo finds the physics diverged (e.g. a velocity of 1e6), the run ends there: the trajectory
    holds every step computed, and ``info["diverged_at_s"]`` says when.  With ``stop_on_fall``, the run
    also ends at the first control step where a pendulum has fallen (|θ_j| ≥ π/2) or a cart is past the
    rail end (|x_j| > x_max), and ``info["stopped_at_s"]`` says when (a sweep's runs then cost about their
    time to fall).
    """
    env = environment(initial_state, duration, params, noise_snr_db, noise_std, disturbance, seed, _physics(params))
    policy = as_policy(controller)
    steps = int(round(duration / env.control_timestep()))
    substeps = int(round(env.control_timestep() / env.physics.timestep()))
    physics, task = env.physics, env.task
    data = physics.data.ptr
    t, x, measured, u, diags = [], [], [], [], []
    diverged = stopped = None
    x_max = task.params.x_max
    bar = progress_bar(steps, progress, f"simulating {policy.name}", "step") if progress else None
    warnings = data.warning.number  # a view; reset to 0 with the episode, so any count is a new warning
    ts = env.reset()
    for k in range(steps + 1):
        observation = ts.observation
        t.append(data.time)
        x.append(np.concatenate((observation["position"], observation["velocity"])))
        measured.append(observation["measured"])
        if k == steps:
            break
        if stop_on_fall and k and _lost(x[-1], x_max):
            stopped = t[-1]
            break
        action = np.asarray(policy(ts), dtype=float)
        if action.shape != (2,) or not (math.isfinite(action[0]) and math.isfinite(action[1])):
            check_action(action)  # raises, naming the problem
        data.ctrl[:] = action  # the task's before_step, without re-validating
        physics.advance(substeps)
        if warnings.any():  # what dm_control's check_invalid_state reports; the invalid state is not recorded
            names = np.compress(warnings > 0, list(mujoco.mjtWarning.__members__))
            diverged = (t[-1], f"Physics state is invalid. Warning(s) raised: {', '.join(names)}")
            break
        task.after_step(physics)
        ts = dm_env.TimeStep(dm_env.StepType.LAST if k + 1 == steps else dm_env.StepType.MID, None, 1.0,
                             task.get_observation(physics))
        u.append(action)
        diags.append(getattr(policy, "diagnostics", None))  # optional in the Policy protocol
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    observer = getattr(policy, "observer", None)
    plant = env.task.params
    meta = {"label": policy.label, "controller_settings": getattr(policy, "settings", None),
            "plant": dataclasses.asdict(plant), "duration_request_s": duration, "versions": versions(),
            "observer": getattr(observer, "name", None), "noise_snr_db": noise_snr_db,
            "noise_std": env.task.noise_std, "seed": seed, "initial_state": np.asarray(x[0]).tolist(),
            "disturbance": disturbance.as_dict() if disturbance else None,
            "diverged_at_s": None if diverged is None else round(float(diverged[0]), 9), **(info or {})}
    if stop_on_fall:
        meta["stopped_at_s"] = None if stopped is None else round(float(stopped), 9)
    if diverged is not None:
        meta["divergence"] = diverged[1]
    return Trajectory(policy.name, np.array(t), np.array(x), np.array(measured), np.array(u).reshape(-1, 2),
                      params=plant, info=meta, **_per_step(diags))


@functools.lru_cache(maxsize=1)
def _versions() -> tuple:
    """Read once per process: the package metadata look-ups cost ~3.4 ms, a tenth of a 10 s run."""
    import importlib.metadata

    from pdip_mj.version import __version__

    found = {"pdip-mj": __version__}
    for package in ("mujoco", "dm-control", "numpy", "scipy", "daqp", "osqp"):
        try:
            found[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            found[package] = None
    return tuple(found.items())


def versions() -> dict:
    """The versions of pdip-mj and of what it runs on, as summary.json records them."""
    return dict(_versions())


def rerun(summary) -> Trajectory:
    """Run again what a `Trajectory.summary()` (or the path of a summary.json) recorded: the same controller
    and settings, plant, start, duration, noise, seed and disturbance; its trajectory is the same."""
    import json
    import pathlib

    from pdip_mj import controllers

    if isinstance(summary, (str, pathlib.Path)):
        summary = json.loads(pathlib.Path(summary).read_text())
    settings = dict(summary.get("controller_settings") or {})
    if not settings:
        raise InputError("this summary records no controller settings (a plain-callable controller?); "
                         "it cannot be re-run by name")
    name = settings.pop("name")
    if isinstance(settings.get("params"), dict):
        settings["params"] = Params(**settings["params"])
    disturbance = summary.get("disturbance")
    return simulate(controllers.make(name, **settings), summary["initial_state"], summary["duration_request_s"],
                    params=Params(**summary["plant"]), noise_snr_db=summary.get("noise_snr_db"),
                    noise_std=None if summary.get("noise_snr_db") is not None else (summary.get("noise_std") or None),
                    disturbance=Disturbance(**disturbance) if disturbance else None, seed=summary["seed"])


def _lost(x: np.ndarray, x_max: float) -> bool:
    """A pendulum has fallen (|θ_j| ≥ `FALL_ANGLE`) or a cart is past the rail end (|x_j| > x_max)."""
    return bool(max(abs(x[i]) for i in POLE_OUTPUTS) >= FALL_ANGLE or max(abs(x[i]) for i in CART_OUTPUTS) > x_max)


def _per_step(diags: list) -> dict:
    """The `Trajectory` fields read from each step's diagnostics (a policy without them gives NaN or empty)."""
    def field(name, missing):
        return [missing if getattr(d, name, None) is None else getattr(d, name) for d in diags]

    return {"solve_time": np.array(field("solve_time", np.nan), dtype=float),
            "iterations": np.array(field("iterations", 0), dtype=int),
            "status": field("status", ""), "fallback": [getattr(d, "fallback", None) for d in diags],
            "x_hat": np.array(field("state_estimate", np.full(8, np.nan)), dtype=float).reshape(-1, 8),
            "d_hat": np.array(field("disturbance_estimate", np.full(2, np.nan)), dtype=float).reshape(-1, 2)}
