"""The task registry, `SUITE` (as ``dm_control.suite``'s): `registered` adds a factory, `load` builds a task's
viewer-less `dm_control.rl.control.Environment`, `environment` is what every factory returns, and `task_class`
says which rules (fall, goal) a task's runs follow.

`physics_from` lets a caller choose where the factories' `Physics` come from (`pdip_mj.closed_loop` reuses one
per plant and thread); by default each environment gets a new one.
"""

from __future__ import annotations

import contextlib
import contextvars
import inspect
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers

from pdip_mj.errors import InputError
from pdip_mj.params import CONTROL_TIMESTEP, Params, control_substeps
from pdip_mj.tasks.inputs import check_time_limit
from pdip_mj.tasks.physics import Physics

if TYPE_CHECKING:  # for the annotations only: the task modules register themselves here
    from pdip_mj.tasks.balance import Balance

__all__ = ["SUITE", "environment", "load", "physics_from", "registered", "task_class"]

SUITE = containers.TaggedTasks()

#: Where `environment` takes its `Physics` from: a function of the plant's `Params` (`physics_from`).
_physics_source: contextvars.ContextVar[Callable[[Params], Physics]] = contextvars.ContextVar(
    "pdip_mj_physics_source", default=Physics.from_params)


@contextlib.contextmanager
def physics_from(source: Callable[[Params], Physics]) -> Iterator[None]:
    """Within it, every factory's environment gets its `Physics` from ``source(params)``."""
    token = _physics_source.set(source)
    try:
        yield
    finally:
        _physics_source.reset(token)


def environment(task: base.Task, time_limit: float, environment_kwargs: dict | None,
                control_timestep: float = CONTROL_TIMESTEP) -> control.Environment:
    """The `control.Environment` of ``task`` on a `Physics` of its ``params``: what every factory returns.

    ``control_timestep`` is the task's default period; ``environment_kwargs`` may set another (a whole number
    of physics steps, else an `InputError` naming both) and anything else `control.Environment` takes.
    """
    kwargs = {"control_timestep": control_timestep, **(environment_kwargs or {})}
    control_substeps(kwargs["control_timestep"], "control_timestep")
    env = control.Environment(_physics_source.get()(task.params), task, time_limit=check_time_limit(time_limit),
                              **kwargs)
    task.control_timestep = env.control_timestep()
    return env


#: The rules of a factory added with ``SUITE.add`` alone, without `registered`: the balance task's (its module
#: registers it with ``default=True``).
_default_task_class: list[type[Balance]] = []


def registered(task_class: type[Balance], *tags: str, default: bool = False
               ) -> Callable[[Callable[..., control.Environment]], Callable[..., control.Environment]]:
    """``@registered(TaskClass, "tag")`` adds the decorated factory to `SUITE` under its name, recording the
    `Balance` (sub)class whose rules (`Balance.fall_rule`, `Balance.goal_error`) its runs follow; ``default``:
    those rules are also the rules of a factory added with ``SUITE.add`` alone."""
    if default:
        _default_task_class[:] = [task_class]

    def decorate(factory: Callable[..., control.Environment]) -> Callable[..., control.Environment]:
        factory.task_class = task_class  # type: ignore[attr-defined]
        return SUITE.add(*tags)(factory)
    return decorate


def task_class(task_name: str) -> type[Balance]:
    """The task class of a registered task (`Balance` for a factory registered without one)."""
    if task_name not in SUITE:
        raise InputError(f"unknown task {task_name!r}; tasks: {', '.join(SUITE)}")
    found: type[Balance] | None = getattr(SUITE[task_name], "task_class", None)
    return _default_task_class[0] if found is None else found


def load(task_name: str = "balance", task_kwargs: dict | None = None,
         environment_kwargs: dict | None = None) -> control.Environment:
    """The `control.Environment` of task ``task_name`` (see `SUITE`), like ``dm_control.suite.load``.

    ``task_kwargs`` go straight to the task's factory: ``time_limit`` (s, default 10; where
    ``dm_control.suite.load`` takes it), ``params``, ``initial_state``, ``random``, ``noise_snr_db``,
    ``noise_std``, ``disturbance``, and the rig's effects ``input_delay``, ``actuator_tau``, ``force_noise_std``,
    ``encoder_resolution`` (`pdip_mj.rig`).  ``environment_kwargs`` go to `control.Environment` (``control_timestep``,
    ``flat_observation``, ...; ``time_limit`` is accepted there too, but not in both).
    """
    if task_name not in SUITE:
        raise InputError(f"unknown task {task_name!r}; tasks: {', '.join(SUITE)}")
    factory = SUITE[task_name]
    task_kwargs, environment_kwargs = dict(task_kwargs or {}), dict(environment_kwargs or {})
    known = [name for name in inspect.signature(factory).parameters if name != "environment_kwargs"]
    unknown = set(task_kwargs) - set(known)
    if unknown:
        raise TypeError(f"unknown task_kwargs {sorted(unknown)} for task {task_name!r}; known: {known}")
    if "time_limit" in environment_kwargs:
        if "time_limit" in task_kwargs:
            raise InputError("time_limit given in both task_kwargs and environment_kwargs; give it once")
        task_kwargs["time_limit"] = environment_kwargs.pop("time_limit")
    return factory(environment_kwargs=environment_kwargs, **task_kwargs)
