"""The closed-loop runner: ``pdip_mj.simulate(run) -> Trajectory``, or ``simulate(controller, x0, ...)``.

The controller is called once per control period T_s with a dm_control ``TimeStep``; its action is held
(zero-order) over the T_s / 2.5 ms physics steps of the MuJoCo plant that follow.  T_s is the controller's own
``Ts``; a controller that has none (a plug-in, a plain function) runs at the task's default.

The loop is the dm_control environment's (`pdip_mj.load` of the run's task, at that period), minus what a
closed-loop run never reads: the task's ``before_step`` (the action is checked here), the physics steps
(`pdip_mj.tasks.Physics.advance`, one MuJoCo call per stretch of constant force), its ``after_step`` (the
next noise draw) and ``get_observation``, in the environment's order.  The reward is not computed (the time
steps carry ``reward=None``), nor the derived MuJoCo fields between steps.  The trajectory equals stepping
the environment, bit for bit (tested for every task).
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
import os
import pathlib
import threading
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import dm_env
import mujoco
import numpy as np
from numpy.typing import ArrayLike

from pdip_mj import controllers
from pdip_mj.controllers.base import Policy, as_policy
from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError, json_data, read_text
from pdip_mj.excitation import Excited
from pdip_mj.params import ACTUATORS, CART_OUTPUTS, STATES, Params, control_substeps
from pdip_mj.progress import progress_bar
from pdip_mj.run_description import Run, check_duration
from pdip_mj.tasks import Physics, check_action, check_period, load, physics_from
from pdip_mj.trajectory import Trajectory
from pdip_mj.version import __version__

if TYPE_CHECKING:  # for the annotations only
    from dm_control.rl import control

__all__ = ["environment", "read_summary", "rerun", "simulate", "versions"]

#: A fact `simulate`'s short form was not given: the `Run` default holds.
_UNSET: Any = object()


def environment(run: Run, Ts: float | None = None) -> control.Environment:
    """The dm_control environment of ``run``: its task at the period ``Ts`` (default ``run.Ts``, else the
    task's own), what `simulate` steps."""
    Ts = run.Ts if Ts is None else Ts
    return load(run.task, task_kwargs=run.task_kwargs(),
                environment_kwargs=None if Ts is None else {"control_timestep": Ts})


#: Each thread's reused `Physics`, by plant: at most `_REUSED_MAX`, the oldest dropped first.
_reused = threading.local()
_REUSED_MAX = 8


def _reused_physics(params: Params) -> Physics:
    """This thread's `Physics` of ``params``, built once: building one costs ~3 ms (dm_control's wrapper), a tenth
    of a 10 s run.  Safe because `simulate` resets the environment before stepping it and keeps one at a time."""
    cache: dict[Params, Physics] = _reused.__dict__.setdefault("physics", {})
    if params not in cache:
        if len(cache) >= _REUSED_MAX:
            cache.pop(next(iter(cache)))
        cache[params] = Physics.from_params(params)
    return cache[params]


def _environment(run: Run, Ts: float | None) -> control.Environment:
    """`environment` on this thread's reused `Physics` of the run's plant (`_reused_physics`); every other
    caller of the tasks gets a new `Physics`, so two environments never share one."""
    with physics_from(_reused_physics):
        return environment(run, Ts)


def simulate(controller: Run | Policy | Callable, initial_state: ArrayLike | None = _UNSET,
             duration: float = _UNSET, params: Params = _UNSET, noise_snr_db: float | None = _UNSET,
             noise_std: float | None = _UNSET, disturbance: Disturbance | None = _UNSET, seed: int = _UNSET,
             task: str = _UNSET, stop_on_fall: bool = _UNSET, input_delay: float = _UNSET,
             actuator_tau: float = _UNSET, force_noise_std: float = _UNSET,
             encoder_resolution: tuple[float, float] | None = _UNSET, progress: bool = False,
             policy: Policy | None = None) -> Trajectory:
    """Simulate a `Run` on the MuJoCo plant and return its `Trajectory`.

    ``simulate(run)`` builds the run's controller by name; ``simulate(run, policy=c)`` runs the controller
    object ``c`` instead (a sweep builds each once and reuses it; its ``Ts`` must be the run's).  The short
    form ``simulate(controller, x0, duration, params=..., ...)`` takes a `pdip_mj.controllers.Policy` (or any
    callable ``u = f(time_step)``) and the run's facts under the names of `Run` (the defaults of `Run` for
    those not given: 10 s, Table I, no noise, seed 0, the balance task, the ideal plant), and runs that `Run`.
    The rig's effects (``input_delay``, ``actuator_tau``, ``force_noise_std``, ``encoder_resolution``;
    `pdip_mj.rig`) act inside the plant; the trajectory records the force applied (``u_applied``) beside the
    command.

    If MuJoCo finds the physics diverged (e.g. a velocity of 1e6), the run ends there: the trajectory holds
    every step computed, and ``diverged_at_s`` says when.  With ``stop_on_fall``, the run also ends at the first
    control step where the run has fallen by its task's rule (`pdip_mj.tasks.Balance.fall_rule`: a pendulum
    past horizontal) or a cart is past the rail end (|x_j| > x_max), and ``stopped_at_s`` says when (a sweep's
    runs then cost about their time to fall).
    """
    facts = {"initial_state": initial_state, "duration": duration, "params": params,
             "noise_snr_db": noise_snr_db, "noise_std": noise_std, "disturbance": disturbance, "seed": seed,
             "task": task, "stop_on_fall": stop_on_fall, "input_delay": input_delay, "actuator_tau": actuator_tau,
             "force_noise_std": force_noise_std, "encoder_resolution": encoder_resolution}
    given = {k: v for k, v in facts.items() if v is not _UNSET}
    if isinstance(controller, Run):
        if given:
            raise InputError(f"simulate(run) takes the run's facts from the Run; got {sorted(given)} as well "
                             "(use run.replace(...))")
        run = controller
        policy = run.make_controller() if policy is None else as_policy(policy)
    else:
        if policy is not None:
            raise InputError("give the controller once: simulate(controller, ...) or simulate(run, policy=...)")
        policy = as_policy(controller)
        settings = getattr(policy, "settings", None)
        settings = settings if isinstance(settings, Mapping) else {}
        observer = settings.get("observer")
        facts_given: dict[str, Any] = given
        run = Run(controller=policy.name, options=_options(policy), observer=observer,
                  observer_options=settings.get("observer_options") if observer is not None else None, **facts_given)
    return _simulate(run, policy, progress)


def _options(policy: Policy) -> dict | None:
    """The options a controller made by `pdip_mj.controllers.make` was built with, as in effect (its
    ``settings``, less its name, its preset (whose values are among them) and observer); None for an object
    that cannot be rebuilt by name."""
    settings = getattr(policy, "settings", None)
    if not isinstance(settings, Mapping):
        return None
    options = {k: v for k, v in settings.items() if k not in ("name", "preset", "observer", "observer_options")}
    if isinstance(options.get("params"), Mapping):  # the design model, recorded as its fields
        options["params"] = Params(**options["params"])
    if "Ts" in options and getattr(policy, "Ts", None) is not None:
        options["Ts"] = policy.Ts  # type: ignore[attr-defined]  # optional in the Policy protocol: checked above
    return options


def _simulate(run: Run, policy: Policy, progress: bool) -> Trajectory:
    if run.excitation is not None:
        policy = Excited(policy, run.excitation, run.params.u_max)
    Ts = getattr(policy, "Ts", None)
    if Ts is not None and run.Ts is not None and abs(Ts - run.Ts) > 1e-12:
        raise InputError(f"the controller runs at Ts = {Ts:g} s but the run says Ts = {run.Ts:g} s")
    env = _environment(run, Ts)
    Ts = env.control_timestep()
    check_duration(run.duration, Ts)
    steps = int(round(run.duration / Ts))
    substeps = control_substeps(Ts)
    physics, task = env.physics, env.task
    data = physics.data.ptr
    t, x, measured, u, diags, applied = [], [], [], [], [], []
    diverged = stopped = None
    x_max, fall = run.params.x_max, task.fall_rule()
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
        if run.stop_on_fall and (fall(t[-1], x[-1]) or _off_the_rails(x[-1], x_max)) and k:
            stopped = t[-1]
            break
        action = policy(ts)
        if k == 0:
            check_period(action, Ts)
        try:
            forces = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            forces = np.array([math.nan])
        if forces.shape != (len(ACTUATORS),) or not (math.isfinite(forces[0]) and math.isfinite(forces[1])):
            check_action(action)  # raises, naming the problem
        action = forces
        actuator = physics.actuator  # the task's before_step, without re-validating
        if actuator is None:
            data.ctrl[:] = action
        else:
            actuator.command(action)
        physics.advance(substeps)
        if warnings.any():  # what dm_control's check_invalid_state reports; the invalid state is not recorded
            names = np.compress(warnings > 0, list(mujoco.mjtWarning.__members__))
            diverged = (t[-1], f"Physics state is invalid. Warning(s) raised: {', '.join(names)}")
            break
        task.after_step(physics)
        ts = dm_env.TimeStep(dm_env.StepType.LAST if k + 1 == steps else dm_env.StepType.MID, None, 1.0,
                             task.get_observation(physics))
        u.append(action)
        if actuator is not None:
            applied.append(actuator.applied_mean())
        diags.append(getattr(policy, "diagnostics", None))  # optional in the Policy protocol
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return Trajectory(run, policy.label, Ts, np.array(t), np.array(x), np.array(measured),
                      np.array(u).reshape(-1, len(ACTUATORS)), **_per_step(diags),
                      diverged_at_s=None if diverged is None else round(float(diverged[0]), 9),
                      divergence=None if diverged is None else diverged[1],
                      stopped_at_s=None if stopped is None else round(float(stopped), 9), versions=versions(),
                      controller_settings=getattr(policy, "settings", None),
                      u_applied=np.array(applied).reshape(-1, len(ACTUATORS)) if applied else None)


@functools.lru_cache(maxsize=1)
def _versions() -> tuple:
    """Read once per process: the package metadata look-ups cost ~3.4 ms, a tenth of a 10 s run."""
    found: dict[str, str | None] = {"pdip-mj": __version__}
    for package in ("mujoco", "dm-control", "numpy", "scipy", "daqp", "osqp"):
        try:
            found[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            found[package] = None
    return tuple(found.items())


def versions() -> dict:
    """The versions of pdip-mj and of what it runs on, as summary.json records them."""
    return dict(_versions())


def rerun(summary: Mapping[str, Any] | str | pathlib.Path, trust: bool = False) -> Trajectory:
    """Simulate again the `Run` a `Trajectory.summary()` (or the path of a summary.json) holds; its trajectory
    is the same.

    The file is data: a run naming a ``"module:Class"`` controller that is not registered is refused unless
    ``trust`` (importing a module runs its code; `pdip_mj.Run.from_dict`), and its controller is only ever built
    as a controller class, never called as whatever the file names."""
    if isinstance(summary, (str, pathlib.Path)):
        path = pathlib.Path(summary)
        summary = read_summary(path)
    if not isinstance(summary, Mapping) or "run" not in summary:
        raise InputError("this is not a run's summary: it holds no 'run'")
    run = Run.from_dict(summary["run"], trust)
    with controllers.untrusted(trust):
        return simulate(run)


def read_summary(path: str | os.PathLike[str]) -> Any:
    """The data of the summary.json at ``path``, else an `InputError` (unreadable, or not JSON)."""
    path = pathlib.Path(path)
    text = read_text(path)
    return json_data(text, f"{str(path)!r}, a run's summary,")


def _off_the_rails(x: np.ndarray, x_max: float) -> bool:
    """A cart is past the rail end (|x_j| > x_max)."""
    return bool(max(abs(x[i]) for i in CART_OUTPUTS) > x_max)


def _per_step(diags: list) -> dict:
    """The `Trajectory` fields read from each step's diagnostics (a policy without them gives NaN or empty)."""
    def field(name: str, missing: Any) -> list[Any]:
        return [missing if getattr(d, name, None) is None else getattr(d, name) for d in diags]

    n, m = len(STATES), len(ACTUATORS)
    return {"solve_time": np.array(field("solve_time", np.nan), dtype=float),
            "iterations": np.array(field("iterations", 0), dtype=int),
            "status": field("status", ""), "fallback": [getattr(d, "fallback", None) for d in diags],
            "x_hat": np.array(field("state_estimate", np.full(n, np.nan)), dtype=float).reshape(-1, n),
            "d_hat": np.array(field("disturbance_estimate", np.full(m, np.nan)), dtype=float).reshape(-1, m),
            "mode": [getattr(d, "mode", None) for d in diags]}
