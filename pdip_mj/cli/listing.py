"""``pdip-mj controllers`` (every registered controller with its options, defaults and presets, and the
observers) and ``pdip-mj scenarios`` (the named runs, and with ``--run`` their outcomes)."""

from __future__ import annotations

import argparse
import inspect
import warnings
from typing import Any

import numpy as np

from pdip_mj import controllers, scenarios
from pdip_mj.cli.common import summary_line
from pdip_mj.closed_loop import simulate
from pdip_mj.controllers import observer as observers
from pdip_mj.controllers import presets
from pdip_mj.controllers.ofmpc import PAPER_LAW_HORIZON

__all__ = ["add_parsers"]


def add_parsers(sub: Any) -> None:
    """The ``controllers`` and ``scenarios`` subcommands."""
    ctl = sub.add_parser("controllers", help="list the registered controllers with their options, defaults and "
                                             "presets")
    ctl.set_defaults(run=_controllers)
    scen = sub.add_parser("scenarios", help="list the named scenarios")
    scen.add_argument("--run", dest="run_all", action="store_true", help="run every scenario and print a table")
    scen.set_defaults(run=_scenarios)


#: Controller arguments with a flag of their own (or none: a Params object cannot be typed).
_OWN_FLAGS = ("params", "observer", "observer_options", "preset")


def _resolved_defaults(name: str, options: dict) -> dict:
    """The values a controller resolves its None defaults to (Q, R, Ts, tail, ...), read from one built with
    its defaults; {} for a controller that needs options or records no settings."""
    if any(default is inspect.Parameter.empty for default in options.values()):
        return {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        controller = controllers.make(name)
    settings = dict(getattr(controller, "settings", None) or {})
    for option in options:
        if settings.get(option) is None and getattr(controller, option, None) is not None:
            settings[option] = getattr(controller, option)
    return settings


#: Options whose None default is decided from the others when the controller is built, not one value.
_AUTOMATIC = {"tail": f"None: 'zero', the paper's law, while N*Ts <= {PAPER_LAW_HORIZON:g} s, else 'lqr'"}


def _value(value: Any) -> str:
    """A resolved default as the CLI takes it back: a diagonal matrix as diag(...), numbers in short form."""
    array = np.asarray(value) if isinstance(value, (list, tuple, np.ndarray)) else None
    if array is not None and array.ndim == 2 and array.shape[0] == array.shape[1] and \
            np.array_equal(array, np.diag(np.diag(array))):
        return f"diag({', '.join(f'{v:g}' for v in np.diag(array))})"
    if array is not None:
        return repr(array.tolist())
    return "none" if value is None else repr(value)


def _controllers(args: argparse.Namespace) -> int:
    """Every registered controller with its options and defaults, and the observers with theirs."""
    for name in controllers.available():
        summary, options = controllers.describe(name)
        print(f"{name}: {summary}")
        resolved = _resolved_defaults(name, options)
        for option, default in options.items():
            if option not in _OWN_FLAGS:
                text = ("required" if default is inspect.Parameter.empty else
                        _AUTOMATIC[option] if default is None and option in _AUTOMATIC else
                        _value(resolved.get(option)) if default is None else repr(default))
                print(f"    --option {option}=…  (default {text})")
        for preset, values in controllers.PRESETS.get(name, {}).items():
            shown = [f"{k}={_value(v) if not isinstance(v, str) else v}" for k, v in values.items()]
            scales = getattr(presets, "DESIGN_SCALES", {}).get((name, preset), {})
            if scales:
                shown.append("design model " + ", ".join(f"{k} x{v:g}" for k, v in scales.items()))
            print(f"    --preset {preset}  ({', '.join(shown) or 'the defaults'})")
    print("observers (--observer NAME, --observer-option KEY=VALUE; a covariance c means c*I):")
    for name in observers.OBSERVERS:
        options = observers.describe_observer(name)
        print(f"    {name}: {', '.join(f'{k}={v:g}' for k, v in options.items()) or 'no options'}")
    return 0


def _scenarios(args: argparse.Namespace) -> int:
    width = max(map(len, scenarios.SCENARIOS))
    if not args.run_all:
        for name in scenarios.SCENARIOS:
            print(f"{name:<{width}}  {scenarios.DESCRIPTIONS[name]}")
        return 0
    for name, run in scenarios.SCENARIOS.items():
        print(f"{name:<{width}}  {summary_line(simulate(run).summary())}")
    return 0
