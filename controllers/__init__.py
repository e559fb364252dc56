"""Controller plug-ins for pdip-mj.

``controllers.make(name, **options)`` builds one by name; ``controllers.available()`` lists them.  Built in:
``"ofmpc"`` (`controllers.ofmpc.OfMPC`) and ``"lqr"`` (`controllers.lqr.LQR`).  Third parties register
theirs through the entry-point group ``pdip_mj.controllers`` (``name = "package.module:Class"``); a
controller is any callable ``action = controller(time_step)`` with ``reset()`` (see `controllers.base`).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect

from controllers.base import Controller, Diagnostics

ENTRY_POINT_GROUP = "pdip_mj.controllers"
_BUILTIN = {"ofmpc": "controllers.ofmpc:OfMPC", "lqr": "controllers.lqr:LQR"}


def _registry() -> dict[str, str]:
    found = {ep.name: ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
    return {**found, **_BUILTIN}


def available() -> list[str]:
    """Names of every registered controller."""
    return sorted(_registry())


def _load(target: str):
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def make(name: str, **options):
    """Build controller ``name`` with ``options`` (e.g. ``params=``, ``Ts=``, ``N=``, ``observer="kalman"``).

    Raises:
      ValueError: unknown name (the message lists the registered ones).
      TypeError: an option the controller does not take (the message lists those it does).
    """
    registry = _registry()
    if name not in registry:
        raise ValueError(f"unknown controller {name!r}; available: {', '.join(sorted(registry))}")
    factory = _load(registry[name])
    parameters = inspect.signature(factory).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in parameters.values()):
        unknown = set(options) - set(parameters)
        if unknown:
            raise TypeError(f"controller {name!r} takes no option(s) {sorted(unknown)}; "
                            f"its options: {', '.join(parameters)}")
    return factory(**options)


__all__ = ["Controller", "Diagnostics", "available", "make"]
