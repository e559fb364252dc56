"""``pdip-mj controllers`` (every registered controller with its options, defaults and presets, and the
observers) and ``pdip-mj scenarios`` (the named runs, and with ``--run`` their outcomes)."""

from __future__ import annotations

import argparse
import inspect
from typing import Any

import numpy as np

from pdip_mj import controllers, scenarios
from pdip_mj.cli.common import summary_line
from pdip_mj.closed_loop import simulate
from pdip_mj.controllers import observers, presets
from pdip_mj.controllers.options import option_docs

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


def _value(value: Any) -> str:
    """A default as the CLI takes it back: a diagonal matrix as diag(...), numbers in short form."""
    array = np.asarray(value) if isinstance(value, (list, tuple, np.ndarray)) else None
    if array is not None and array.ndim == 2 and array.shape[0] == array.shape[1] and \
            np.array_equal(array, np.diag(np.diag(array))):
        return f"diag({', '.join(f'{v:g}' for v in np.diag(array))})"
    if array is not None:
        return repr(array.tolist())
    return "none" if value is None else repr(value)


def option_rows(name: str, form: str | None = None) -> list[tuple[str, str, str]]:
    """(option, default, what it is) for each option of controller ``name`` (of its ``form``), from its
    ``Options`` dataclass (a None default shown as the value in effect where that is one value), or its signature,
    leaving out the options with a flag of their own: what `option_lines` and the documentation's tables show."""
    options_type = controllers.options_class(name, form)
    if options_type is None:
        return [(option, "required" if d is inspect.Parameter.empty else _value(d), "")
                for option, d in controllers.describe(name)[1].items() if option not in _OWN_FLAGS]
    in_effect = getattr(options_type, "IN_EFFECT", {})
    return [(spec.name, _value(in_effect[spec.name]) if spec.default is None and spec.name in in_effect else
             repr(spec.default), spec.doc) for spec in option_docs(options_type) if spec.name not in _OWN_FLAGS]


def option_lines(name: str) -> list[str]:
    """``--option NAME=…  (default D)  what it is`` for each option of controller ``name`` (`option_rows`)."""
    return [f"    --option {option}=…  (default {default})  {doc}".rstrip()
            for option, default, doc in option_rows(name)]


def _scaled(scales: dict[str, float]) -> str:
    """A preset's design scales as ``design model M1 x1.5, …``."""
    return "design model " + ", ".join(f"{k} x{v:g}" for k, v in scales.items())


def _controllers(args: argparse.Namespace) -> int:
    """Every registered controller with its options and defaults, and the observers with theirs."""
    for name in controllers.available():
        summary, _ = controllers.describe(name)
        print(f"{name}: {summary}")
        for line in option_lines(name):
            print(line)
        for preset, values in controllers.PRESETS.get(name, {}).items():
            shown = [f"{k}={_value(v) if not isinstance(v, str) else v}" for k, v in values.items()]
            scales = presets.DESIGN_SCALES.get((name, preset), {})
            if scales:
                shown.append(_scaled(scales))
            print(f"    --preset {preset}  ({', '.join(shown) or 'the defaults'})")
            told = [f"{k}={_value(v)}" for k, v in presets.DELAYED_OPTIONS.get((name, preset), {}).items()]
            delayed_scales = presets.DELAYED_DESIGN_SCALES.get((name, preset), {})
            if delayed_scales:
                told.append(_scaled(delayed_scales))
            if told:
                print(f"      with --option delay=… > 0: {', '.join(told)}")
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
