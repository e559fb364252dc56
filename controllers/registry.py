"""The controller registry: `make` builds a controller by name, `available` lists the names, `describe` gives one's
options, `check` checks options without building, `untrusted` guards data read from a file.

Built in (`BUILTIN`): ``"ofmpc"`` (`pdip_mj.controllers.velocity_form.OfMPC`; with ``form="disturbance"``,
`pdip_mj.controllers.disturbance_form.DisturbanceMPC`: the form is chosen here, where controllers are made,
`FORMS`), ``"nmpc"`` and ``"nmpc-rti"`` (`pdip_mj.controllers.nmpc`), ``"lqr"`` and ``"swingup"``, and the
``bench`` extra's references, ``"converged-nmpc"``, ``"do-mpc"`` and ``"nmpc-iterated"``
(`pdip_mj.controllers.reference`).  Third parties
register theirs through the entry-point group ``pdip_mj.controllers`` (``name = "package.module:Class"``), or
name it directly as ``"module:Class"`` (imported on use, as Gymnasium's ``"module:Env-v0"`` ids are; a sweep's
spawned workers import it too, so the module must be importable there: on ``PYTHONPATH``).  Such a name must
resolve to a controller class (a `Controller`, or a class with ``__call__`` and ``reset``, the `Policy` protocol),
checked before anything is called.  Data read from a file (`pdip_mj.Run.from_dict`, ``rerun``) may name one only
when trusted (`untrusted`): importing a module runs its code.

A class with an ``Options`` dataclass (every `Controller`) is described and checked from it
(`pdip_mj.controllers.options`); any other factory from its signature, and checked by building it.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import importlib
import importlib.metadata
import inspect
import numbers
import warnings
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from pdip_mj.controllers.base import Controller
from pdip_mj.controllers.presets import OBSERVER_BOUND, PRESETS, preset_options
from pdip_mj.errors import InputError
from pdip_mj.frozen import freeze, plain
from pdip_mj.params import Params

__all__ = ["BUILTIN", "ENTRY_POINT_GROUP", "FORMS", "available", "check", "describe", "is_controller_class", "make",
           "options_class", "untrusted"]

ENTRY_POINT_GROUP = "pdip_mj.controllers"
#: The built-in controllers: name → "module:Class".
BUILTIN = {"ofmpc": "pdip_mj.controllers.velocity_form:OfMPC", "lqr": "pdip_mj.controllers.lqr:LQR",
           "nmpc": "pdip_mj.controllers.nmpc:NMPC", "nmpc-rti": "pdip_mj.controllers.nmpc:RTINMPC",
           "swingup": "pdip_mj.controllers.swingup:SwingUp",
           # the bench extra's (CasADi, do-mpc): the package NMPC's problem solved to convergence, and iterated
           "converged-nmpc": "pdip_mj.controllers.reference.converged:ConvergedNMPC",
           "do-mpc": "pdip_mj.controllers.reference.dompc:DoMPC",
           "nmpc-iterated": "pdip_mj.controllers.reference.iterated:IteratedNMPC"}
#: A controller's other forms, chosen by its ``form`` option: name → form → "module:Class".
FORMS = {"ofmpc": {"disturbance": "pdip_mj.controllers.disturbance_form:DisturbanceMPC"}}


def _registry() -> dict[str, str]:
    found = {ep.name: ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}
    return {**found, **BUILTIN}


def available() -> list[str]:
    """Names of every registered controller."""
    return sorted(_registry())


def _load(target: str) -> Any:
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


#: False while data from a file is read (`untrusted`): a ``"module:Class"`` name it holds is then refused.
_trusted: contextvars.ContextVar[bool] = contextvars.ContextVar("pdip_mj_controllers_trusted", default=True)


@contextlib.contextmanager
def untrusted(trust: bool = False) -> Iterator[None]:
    """Within it (unless ``trust``), a ``"module:Class"`` name that is not registered is an `InputError` instead
    of an import: how `pdip_mj.Run.from_dict` and ``rerun`` read a file, so that a summary.json received from
    someone else cannot run code (importing a module runs it).  Registered names are unaffected."""
    token = _trusted.set(bool(trust))
    try:
        yield
    finally:
        _trusted.reset(token)


def is_controller_class(obj: Any) -> bool:
    """``obj`` is a class whose instances are controllers: a `Controller`, or one defining ``__call__`` and
    ``reset`` (the `Policy` protocol; ``name`` and ``label`` may be set by its constructor)."""
    if not inspect.isclass(obj):
        return False
    if issubclass(obj, Controller):
        return True
    own = [vars(k) for k in obj.__mro__ if k is not object]
    return all(any(callable(v.get(method)) for v in own) for method in ("__call__", "reset"))


def _factory(name: str, form: str | None = None) -> Any:
    """The class (or function) registered as ``name`` (its ``form``'s, `FORMS`), or named by ``"module:Class"`` (a
    controller class, `is_controller_class`), else an `InputError` listing the registered ones."""
    if not isinstance(name, str) or not name:
        raise InputError(f"a controller is named by text, got {name!r}")
    if ":" in name and name not in BUILTIN and name not in _registry():
        if not _trusted.get():
            raise InputError(f"controller {name!r} is not registered, and this run was read from a file: importing "
                             "its module would run code the file names; pass trust=True (pdip-mj: --trust) if you "
                             "trust where the file came from")
        try:
            found = _load(name)
        except (ImportError, AttributeError, ValueError) as error:
            raise InputError(f"controller {name!r}: cannot import it ({error}); a 'module:Class' name needs the "
                             f"module importable (installed, or on PYTHONPATH)") from None
        if not is_controller_class(found):
            raise InputError(f"controller {name!r} is not a controller class ({type(found).__name__} "
                             f"{getattr(found, '__qualname__', '')}): a 'module:Class' name must name a class with "
                             "__call__(time_step) and reset() (the Policy protocol), or a Controller subclass")
        return found
    registry = BUILTIN if name in BUILTIN else _registry()  # the entry-point scan costs ~2 ms: only when needed
    if name not in registry:
        raise InputError(f"unknown controller {name!r}; available: {', '.join(sorted(registry))}")
    other = FORMS.get(name, {}).get(form) if isinstance(form, str) else None
    return _load(other if other is not None else registry[name])


def options_class(name: str, form: str | None = None) -> type | None:
    """The ``Options`` dataclass of controller ``name`` (of its ``form``), or None for a factory without one."""
    options = getattr(_factory(name, form), "Options", None)
    return options if isinstance(options, type) and dataclasses.is_dataclass(options) else None


def describe(name: str) -> tuple[str, dict[str, Any]]:
    """(first line of its docstring, {option: default}) of controller ``name``, from its ``Options`` dataclass (or
    its signature); a required option's default is `inspect.Parameter.empty`.  A controller with `PRESETS` also
    takes ``preset`` (default None).  ``pdip-mj controllers`` prints these."""
    factory = _factory(name)
    doc = (inspect.getdoc(factory) or "").splitlines()
    options_type = options_class(name)
    if options_type is not None:
        options = {f.name: f.default for f in dataclasses.fields(options_type) if f.init}
    else:
        options = {option: p.default for option, p in inspect.signature(factory).parameters.items()
                   if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
    if name in PRESETS:
        options["preset"] = None
    return (doc[0] if doc else ""), options


def _with_preset(name: str, preset: str | None, options: dict[str, Any]) -> dict[str, Any]:
    """``options`` over the defaults of controller ``name``'s ``preset`` (see `make`)."""
    if preset is None:
        return options
    delay = options.get("delay", 0.0)  # a bad value is the options' to refuse (any but 0 counts as a delay here)
    delayed = not (isinstance(delay, numbers.Real) and delay == 0)
    defaults = preset_options(name, preset, options.pop("params", None), delayed=delayed)
    if options.get("observer", defaults.get("observer")) != defaults.get("observer"):
        for key in OBSERVER_BOUND:  # the preset's settings of its observer fit no other observer
            defaults.pop(key, None)
    elif options.get("observer_options") is not None and "observer_options" in defaults:
        options["observer_options"] = {**defaults["observer_options"], **options["observer_options"]}
    return {**defaults, **options}


def _unknown(name: str, factory: Any, options: Mapping[str, Any]) -> None:
    """An `InputError` for options controller ``name`` does not take, listing those it does."""
    options_type = getattr(factory, "Options", None)
    if isinstance(options_type, type) and dataclasses.is_dataclass(options_type):
        takes = [f.name for f in dataclasses.fields(options_type) if f.init]
    else:
        parameters = inspect.signature(factory).parameters
        if any(p.kind is p.VAR_KEYWORD for p in parameters.values()):
            return
        takes = list(parameters)
    unknown = set(options) - set(takes)
    if unknown:
        raise InputError(f"controller {name!r} takes no option(s) {sorted(unknown)}; "
                         f"its options: {', '.join(takes) or 'none'}")


def make(name: str, *, preset: str | None = None, **options: Any) -> Any:
    """Build controller ``name`` with ``options`` (e.g. ``params=``, ``Ts=``, ``N=``, ``observer="kalman"``): a
    `Controller` for the built-in ones, whatever its factory returns for a plug-in (`as_policy` takes it).

    preset: a named configuration of `PRESETS` (``"paper"``, ``"robust"``) whose options, its observer
    included, are the defaults under ``options``: an option given here wins, ``observer_options`` key by key
    (another ``observer`` drops the preset's settings of its own, `OBSERVER_BOUND`), and ``params`` is the
    rig's nominal model, which the preset's design scales apply to (`pdip_mj.controllers.presets`; with a
    ``delay``, its delayed scales and options: ``make("ofmpc", preset="robust", delay=0.05)``).

    Raises:
      InputError: unknown name (the message lists the registered ones), unknown preset (the message lists the
        controller's), or an option the controller does not take (the message lists those it does), or a bad
        option value.
    """
    _factory(name)  # an unknown name is refused before its preset is looked up
    options = _with_preset(name, preset, dict(options))
    factory = _factory(name, options.get("form"))
    _unknown(name, factory, options)
    controller = factory(**options)
    if isinstance(controller, Controller):
        controller.preset = preset
        return controller
    try:  # what summary.json records for a plug-in, so that a run can be repeated (`pdip_mj.closed_loop.rerun`)
        bound = inspect.signature(factory).bind(**options)
        bound.apply_defaults()
        controller.settings = {"name": name, **({"preset": preset} if preset is not None else {}),
                               **{k: _jsonable(v) for k, v in bound.arguments.items()}}
    except (TypeError, AttributeError):  # **kwargs factories, or objects that take no attributes
        pass
    return controller


def check(name: str, options: Mapping[str, Any] | None = None, observer: str | None = None,
          observer_options: Mapping[str, Any] | None = None) -> None:
    """An `InputError` unless controller ``name`` takes ``options`` (with the observer and its options): the
    controller's own checks, its ``Options`` dataclass made (a plug-in without one, or a backend's
    ``solver_settings``, is built once per distinct set of options).  `pdip_mj.Run` calls this when it is made,
    so a bad option is named there, not when the run is simulated."""
    frozen, frozen_observer = freeze("options", dict(options or {})), freeze("observer_options", observer_options)
    key = repr((name, frozen, observer, frozen_observer, _trusted.get()))  # 20, 20.0 and True differ here
    if key in _CHECKED:
        return
    _check(name, frozen, observer, frozen_observer)
    if len(_CHECKED) < _MAX_CHECKED:
        _CHECKED.add(key)


#: The option sets already checked, by their text (each distinct set is checked once per process).
_CHECKED: set[str] = set()
_MAX_CHECKED = 4096


def _check(name: str, options: Mapping[str, Any], observer: str | None,
           observer_options: Mapping[str, Any] | None) -> None:
    given: dict[str, Any] = {k: (v if isinstance(v, Params) else plain(v)) for k, v in options.items()}
    if observer is not None:
        given["observer"] = observer
    if observer_options is not None:
        given["observer_options"] = plain(observer_options)
    preset = given.pop("preset", None)
    _factory(name)
    resolved = _with_preset(name, preset, dict(given))
    factory = _factory(name, resolved.get("form"))
    _unknown(name, factory, resolved)
    options_type = getattr(factory, "Options", None)
    if isinstance(options_type, type) and dataclasses.is_dataclass(options_type) and \
            not resolved.get("solver_settings"):
        options_type(**resolved)
        return
    with warnings.catch_warnings():  # the controller built to run warns, not its check
        warnings.simplefilter("ignore")
        try:  # a plug-in's own refusal, or a solver's refusal of its settings, named as bad input
            factory(**resolved)
        except InputError:
            raise
        except (ValueError, TypeError, ArithmeticError, np.linalg.LinAlgError) as error:
            message = " ".join(str(error).split())
            raise InputError(f"controller {name!r} refused its options {plain(options)}: {type(error).__name__}: "
                             f"{message}") from None


def _jsonable(value: Any) -> Any:
    """A setting as JSON: arrays as lists, `Params` as their fields."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value
