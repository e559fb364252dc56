"""The configurations a robustness report compares (`Config`: ``CONTROLLER[:PRESET][+OBSERVER]``) and the
parameters and ranges its studies vary; see `pdip_mj.robustness`."""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable

from pdip_mj import controllers
from pdip_mj.controllers.observers import OBSERVERS
from pdip_mj.controllers.presets import PRESETS
from pdip_mj.errors import InputError
from pdip_mj.run_description import Run
from pdip_mj.sweep import check_preset

__all__ = ["ABSOLUTE", "DEFAULT_CONFIGS", "DEFAULT_PARAMS", "FIVE", "INNER", "SCALED", "SCALE_RANGE", "Config",
           "parameter_names", "parse_configs"]

#: The configurations a report compares unless told otherwise.
DEFAULT_CONFIGS = ("ofmpc:paper", "ofmpc:robust", "nmpc:robust", "lqr:robust", "ofmpc+disturbance")
#: Parameters a one-at-a-time study scales by linspace(0.5, 1.5, steps) (d and lo are allowed, not default).
SCALED = ("M1", "M2", "m1", "m2", "l1", "l2", "h", "ks", "mu1", "mu2", "v1", "v2", "d", "lo")
#: Dry friction, nominal 0: its absolute range (first, last value), N or N·m; and the plant's input delay
#: (`pdip_mj.rig`, s), whose values must be whole 2.5 ms physics steps (11 steps: 15 ms apart).
ABSOLUTE = {"Fc1": (0.0, 0.5), "Fc2": (0.0, 0.5), "Tc1": (0.0, 0.005), "Tc2": (0.0, 0.005), "input_delay": (0.0, 0.15)}
#: What a one-at-a-time study varies by default: what a real rig gets wrong.
DEFAULT_PARAMS = ("M1", "M2", "m1", "m2", "l1", "l2", "h", "ks", "mu1", "mu2", "v1", "v2", "Fc1", "Fc2", "Tc1", "Tc2")
#: The five parameters of the robust presets' floors, which the joint Monte-Carlo draws.
FIVE = ("M1", "M2", "m1", "m2", "ks")
#: The scale range of the one-at-a-time study, and the inner range whose falls are counted apart.
SCALE_RANGE, INNER = (0.5, 1.5), (0.7, 1.3)


@dataclasses.dataclass(frozen=True)
class Config:
    """A controller, optionally one of its presets and an observer: ``ofmpc:paper``, ``ofmpc+disturbance``."""

    controller: str
    preset: str | None = None
    observer: str | None = None

    def __post_init__(self) -> None:
        controllers.describe(self.controller)  # an unknown controller: InputError listing the registered ones
        if self.preset is not None:
            check_preset([self.controller], {"preset": self.preset})
        if self.observer is not None and self.observer not in OBSERVERS:
            raise InputError(f"configuration {self.text!r}: unknown observer {self.observer!r}; observers: "
                             f"{', '.join(OBSERVERS)}")

    @classmethod
    def parse(cls, text: str) -> Config:
        """``CONTROLLER[:PRESET][+OBSERVER]`` → Config (a ``module:Class`` controller takes no preset)."""
        if not isinstance(text, str) or not text.strip():
            raise InputError(f"a configuration is CONTROLLER[:PRESET][+OBSERVER], e.g. ofmpc:robust, got {text!r}")
        head, plus, observer = text.strip().partition("+")
        if plus and (not observer or "+" in observer):
            raise InputError(f"configuration {text!r}: after '+' give one observer ({', '.join(OBSERVERS)})")
        name, colon, preset = head.rpartition(":")
        known_presets = {p for presets in PRESETS.values() for p in presets}
        if not colon or not (name in controllers.available() or preset in known_presets):
            name, preset = head, ""  # no preset, or a module:Class controller
        if not name:
            raise InputError(f"configuration {text!r} names no controller")
        return cls(name, preset or None, observer or None)

    @property
    def text(self) -> str:
        """The configuration as ``--configs`` spells it: ``CONTROLLER[:PRESET][+OBSERVER]``."""
        return self.controller + (f":{self.preset}" if self.preset else "") + (f"+{self.observer}"
                                                                               if self.observer else "")

    @property
    def folder(self) -> str:
        """Its folder's name: the text with ':' and other awkward characters as '-'."""
        return re.sub(r"[^A-Za-z0-9_.+-]", "-", self.text)

    def run(self, base: Run, delay: float = 0.0) -> Run:
        """``base`` with this controller, preset and observer, told of an input ``delay`` (s) if not 0."""
        options = {**({"preset": self.preset} if self.preset else {}), **({"delay": delay} if delay else {})}
        return base.replace(controller=self.controller, options=options, observer=self.observer,
                            observer_options=None)

    def label(self) -> str:
        """How plots name it (``OfMPC + Kalman``): the built controller's label."""
        return str(self.run(Run()).make_controller().label)


def parse_configs(configs: str | Iterable[str | Config]) -> tuple[Config, ...]:
    """``--configs``: the configurations (comma-separated ``CONTROLLER[:PRESET][+OBSERVER]`` or `Config`), at
    least one and none twice, else an `InputError` naming them."""
    items = configs.split(",") if isinstance(configs, str) else list(configs)
    out = tuple(c if isinstance(c, Config) else Config.parse(c) for c in items if not isinstance(c, str) or c.strip())
    if not out:
        raise InputError("a report needs at least one configuration")
    texts = [c.text for c in out]
    twice = sorted({t for t in texts if texts.count(t) > 1})
    if twice:
        raise InputError(f"configuration(s) {', '.join(twice)} named twice")
    return out


def parameter_names(params: str | Iterable[str]) -> tuple[str, ...]:
    """``--params``: the plant parameters a report scales one at a time (comma-separated), each checked."""
    names = tuple(p.strip() for p in (params.split(",") if isinstance(params, str) else params) if p.strip())
    for name in names:
        if name not in SCALED and name not in ABSOLUTE:
            raise InputError(f"--params: {name!r} is not a parameter a report varies; those it can: "
                             f"{', '.join(SCALED + tuple(ABSOLUTE))}")
    if len(set(names)) != len(names):
        raise InputError(f"--params names a parameter twice: {','.join(names)}")
    return names
