"""What the subcommands share: the flags of a run (`add_run_options`, `add_estimate_options`), their parsing
(numbers, sizes, starts, ``NAME=VALUE`` options, one controller's ``CONTROLLER.NAME=VALUE`` ones, bands and
holds), and the one line a run's summary prints (`summary_line`)."""

from __future__ import annotations

import argparse
import ast
import dataclasses
import re
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from pdip_mj import render
from pdip_mj.controllers.observers import OBSERVERS
from pdip_mj.errors import InputError
from pdip_mj.params import OUTPUTS, PHYSICS_TIMESTEP, Params
from pdip_mj.rig import RIGS
from pdip_mj.run_description import EFFECTS, Run
from pdip_mj.tasks import SUITE
from pdip_mj.trajectory import SETTLING_BAND, SETTLING_HOLD, as_band

__all__ = ["add_estimate_options", "add_plant_options", "add_rig_options", "add_run_options", "band_of_flag",
           "band_of_summary", "check_preset_given_once", "controller_options", "floats", "folder_name", "hold_of_flag",
           "hold_of_summary", "initial_state", "options_of", "plant_of", "rig_of", "size", "summary_line"]


def floats(text: str) -> list[float]:
    """A flag's comma-separated numbers (``0.04,-0.1``), or argparse's error naming them."""
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def size(text: str) -> tuple[int, int]:
    """``--size WIDTHxHEIGHT`` in pixels (``640x480``) as (width, height), or argparse's error naming it."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 640x480, got {text!r}") from None
    return width, height


def initial_state(values: list[float] | None) -> np.ndarray | None:
    """4 positions (velocities zero) or the full 8-state."""
    if values is None:
        return None
    if len(values) == 4:
        return np.concatenate([values, np.zeros(4)])
    if len(values) == 8:
        return np.array(values)
    raise InputError(f"--initial-state takes 4 positions x1,θ1,x2,θ2 or 8 states, got {len(values)} values")


def options_of(pairs: Iterable[str] | None, flag: str) -> dict:
    """``["N=20", "terminal=output", "Q=[[...]]"]`` → {"N": 20, "terminal": "output", ...}: Python literals
    where the value is one (numbers, lists, None, True), else the text.  A name given twice is refused.

    >>> options_of(["N=20", "terminal=output", "Q=None"], "--option")
    {'N': 20, 'terminal': 'output', 'Q': None}
    """
    options: dict[str, Any] = {}
    for pair in pairs or ():
        key, sep, text = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError(f"{flag} takes NAME=VALUE, e.g. {flag} N=20; got {pair!r}")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError, MemoryError, RecursionError):
            value = text
        if key in options:
            raise InputError(f"{flag} {key} is given twice ({key}={options[key]!r} and {key}={value!r}); give it once")
        options[key] = value
    return options


def controller_options(pairs: Iterable[str] | None, flag: str, names: list[str],
                       takes: Callable[[str], Iterable[str]]) -> tuple[dict, dict[str, dict]]:
    """(options for every controller, {controller: its own options}) of ``--option`` pairs: ``NAME=VALUE`` for
    every controller of the command, ``CONTROLLER.NAME=VALUE`` for one (the controller as named on the command
    line, ``mylaw:MyLQR.q_theta=200`` too).  ``takes(controller)`` lists the options a controller takes: a plain
    option that one of them does not take is refused, with the per-controller form to use instead."""
    shared: dict[str, Any] = {}
    own: dict[str, dict] = {}
    for key, value in options_of(pairs, flag).items():
        head, dot, name = key.rpartition(".")
        if dot:
            if head not in names:
                raise InputError(f"{flag} {key}={value!r}: {head!r} is not a controller of this command "
                                 f"({', '.join(names)}); give CONTROLLER.NAME=VALUE with one of them")
            own.setdefault(head, {})[name] = value
        else:
            shared[key] = value
    for key in shared:
        lacking = [n for n in names if key not in takes(n)]
        if lacking and len(names) > 1:
            raise InputError(f"{flag} {key}=… applies to every controller of the command, and {', '.join(lacking)} "
                             f"take(s) no option {key!r}; give it to one controller as {flag} "
                             f"{next(n for n in names if n not in lacking) if len(lacking) < len(names) else names[0]}"
                             f".{key}=…")
    for name, mine in own.items():
        both = sorted(set(mine) & set(shared))
        if both:
            raise InputError(f"{flag} {', '.join(both)} given for every controller and for {name} alone; give it once")
    return shared, own


def check_preset_given_once(preset: str | None, shared: dict, own: dict[str, dict]) -> None:
    """``--preset`` and an ``--option preset=`` (or ``CONTROLLER.preset=``) together are refused: one names it."""
    if preset is not None and ("preset" in shared or any("preset" in mine for mine in own.values())):
        raise InputError("the preset is given by --preset and by --option ...preset=...; give it once")


def band_of_flag(text: str | None) -> np.ndarray:
    """``--band``: one number for all four outputs (m and rad), or four comma-separated; default the paper's."""
    if text is None:
        return SETTLING_BAND
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"--band takes a number (m and rad) or 4 comma-separated, got {text!r}") from None
    if len(values) not in (1, len(OUTPUTS)) or not all(np.isfinite(v) and v > 0 for v in values):
        raise InputError(f"--band takes 1 or 4 positive numbers (m, rad), got {text!r}")
    return np.broadcast_to(np.array(values), SETTLING_BAND.shape).copy()


def band_of_summary(summary: dict) -> np.ndarray:
    """A summary's settling band, checked."""
    try:
        return as_band(summary.get("settling_band", SETTLING_BAND))
    except (TypeError, ValueError):
        raise InputError(f"the summary's settling_band is not 1 or 4 positive numbers: "
                         f"{summary.get('settling_band')!r}") from None


def hold_of_flag(value: float | None, duration: float, default: float) -> float:
    """``--hold``: seconds >= 0, at most the runs' duration; default ``default``."""
    if value is None:
        return default
    if not (np.isfinite(value) and 0 <= value <= duration):
        raise InputError(f"--hold takes seconds in [0, {duration:g}] (the runs' duration), got {value:g}")
    return float(value)


def hold_of_summary(summary: dict, longest: float) -> float:
    """A summary's settling hold (s), checked: a number in [0, ``longest``]."""
    hold = summary.get("settling_hold_s", SETTLING_HOLD)
    if isinstance(hold, bool) or not isinstance(hold, (int, float)) or not 0 <= hold <= longest:
        raise InputError(f"the summary's settling_hold_s is not seconds in [0, {longest:g}]: {hold!r}")
    return float(hold)


def folder_name(text: str) -> str:
    """``text`` as one folder name: every character but letters, digits and ``._=,+-`` as ``-``, no leading
    dot (a summary's run name never picks another folder: ``../../x`` is ``-..-x``).

    >>> folder_name("../../x")
    '-..-x'
    """
    name = re.sub(r"[^A-Za-z0-9._=,+-]", "-", text).lstrip(".")
    return name or "run"


def summary_line(s: dict) -> str:
    """One line of a run's summary, as `simulate`, `compare` and `scenarios --run` print it: what went wrong
    first (FELL, OFF THE RAILS, DIVERGED, each with its time), then the numbers."""
    events = [f"{word} at {s[key]:g} s" for word, key in (("FELL", "fell_at_s"), ("OFF THE RAILS", "off_rails_at_s"),
                                                          ("DIVERGED", "diverged_at_s")) if s.get(key) is not None]
    band, hold = s["settling_band"], s["settling_hold_s"]
    shown = ([] if np.allclose(band, SETTLING_BAND) else [f"band {', '.join(f'{b:g}' for b in sorted(set(band)))}"]) + \
        ([] if hold == SETTLING_HOLD else [f"held {hold:g} s"])
    within = f" ({', '.join(shown)})" if shown else ""
    settle = "never" if s["settling_time_s"] is None else f"{s['settling_time_s']:.2f} s"
    median = s["solve_time_us"]["median"]
    solve = f"solve median {median:.0f} us" if np.isfinite(median) else "solve time not reported"
    return ("".join(f"{e}, " for e in events) + f"settling{within} {settle}, max|u| {s['max_abs_u_N']:.3f} N, "
            f"max|x| {s['max_abs_x_m']:.3f} m, offset {s['max_abs_steady_state_offset']:.2e}, {solve}, "
            f"fallbacks {s['fallback_count']}")


def add_estimate_options(parser: argparse.ArgumentParser) -> None:
    """The flags of the controller, its observer and the sensor noise, shared by `simulate`, `compare` and
    `sweep` (each controller of a command takes the same options)."""
    parser.add_argument("--observer", choices=list(OBSERVERS), help="state estimate (default: full state, or the "
                                                                     "preset's)")
    parser.add_argument("--preset", metavar="NAME",
                        help="a named configuration of each controller, e.g. paper or robust (see `pdip-mj "
                             "controllers`); --option and --observer override its values")
    noise = parser.add_mutually_exclusive_group()
    noise.add_argument("--noise-snr-db", "--noise-snr", dest="noise_snr_db", type=float,
                       help="measurement noise SNR in dB (e.g. 35)")
    noise.add_argument("--noise-std", type=float, help="measurement noise standard deviation (m and rad)")
    parser.add_argument("--option", action="append", metavar="NAME=VALUE",
                        help="a controller option, e.g. N=20 or terminal=output (repeatable; see "
                             "`pdip-mj controllers`)")
    parser.add_argument("--observer-option", action="append", metavar="NAME=VALUE",
                        help="an observer option, e.g. Qd=1e5 (repeatable)")


def add_rig_options(parser: argparse.ArgumentParser) -> None:
    """The flags of the rig's effects on the plant (`pdip_mj.rig`), shared by `simulate`, `compare`, `sweep` and
    `robustness`; `rig_of` reads them."""
    rig = parser.add_argument_group("the rig's effects on the plant (default: none, the ideal plant)")
    bundles = "; ".join(f"{name}: " + ", ".join(f"{k} {_text(v)}" for k, v in dataclasses.asdict(effects).items())
                        for name, effects in RIGS.items())
    rig.add_argument("--rig", choices=sorted(RIGS), help=f"a named bundle of the effects below ({bundles}); a flag "
                                                         "below replaces its value")
    rig.add_argument("--input-delay", type=float, metavar="S",
                     help=f"the force commanded at t acts from t + S, s (a whole number of {PHYSICS_TIMESTEP:g} s "
                          "physics steps, at most 1 s); 0 N before the first command arrives")
    rig.add_argument("--actuator-tau", type=float, metavar="S",
                     help="the applied force follows the delayed command through a first-order lag of this time "
                          "constant, s")
    rig.add_argument("--force-noise-std", type=float, metavar="N",
                     help="white noise on each cart's applied force, N, drawn once per control step (a stream of "
                          "its own: the sensor noise of a seed is unchanged)")
    rig.add_argument("--encoder-resolution", type=floats, metavar="M,RAD",
                     help="the measured cart positions and angles rounded to these steps, after the sensor noise, "
                          "e.g. 1e-4,0.0015")


def _text(value: Any) -> str:
    """A number, or several comma-separated, to 3 significant digits."""
    return ",".join(f"{v:.3g}" for v in value) if isinstance(value, tuple) else f"{value:.3g}"


def rig_of(args: argparse.Namespace) -> dict:
    """The `pdip_mj.Run` fields of the rig flags: the ``--rig`` bundle's, each replaced by its own flag if
    given; checked when the run is made."""
    effects: dict[str, Any] = dataclasses.asdict(RIGS[args.rig]) if getattr(args, "rig", None) else {}
    for name in EFFECTS:
        value = getattr(args, name, None)
        if value is not None:
            effects[name] = value
    resolution = effects.get("encoder_resolution")
    if resolution is not None:
        if len(resolution) != 2:
            raise InputError(f"--encoder-resolution takes 2 steps M,RAD (the carts' in m, the angles' in rad), got "
                             f"{len(resolution)} values")
        effects["encoder_resolution"] = tuple(resolution)
    return effects


def add_plant_options(parser: argparse.ArgumentParser) -> None:
    """``--params`` (the plant) and ``--design-params`` (the controllers' design model), each a params.json
    (`pdip_mj.Params.from_file`; what ``pdip-mj identify`` writes); `plant_of` reads them."""
    parser.add_argument("--params", metavar="PARAMS.json",
                        help="the plant's parameters, a JSON object of Params fields (e.g. the params.json of "
                             "pdip-mj identify; fields not given keep Table I's; default Table I)")
    parser.add_argument("--design-params", metavar="PARAMS.json",
                        help="the controllers' design model, as --params (their option params; default Table I)")


def plant_of(args: argparse.Namespace) -> tuple[dict, dict]:
    """(the `pdip_mj.Run` fields, the controller options) of ``--params`` and ``--design-params``."""
    run = {} if args.params is None else {"params": Params.from_file(args.params)}
    options = {} if args.design_params is None else {"params": Params.from_file(args.design_params)}
    return run, options


def add_run_options(sim: argparse.ArgumentParser) -> None:
    """Options shared by `simulate` and `compare`."""
    sim.add_argument("--task", choices=list(SUITE), help=f"the task (default {Run().task}, or the scenario's)")
    add_estimate_options(sim)
    add_plant_options(sim)
    add_rig_options(sim)
    sim.add_argument("--initial-state", type=floats, help="x1,θ1,x2,θ2 (m, rad) or all 8 states (default x̿)")
    sim.add_argument("--excite", nargs="?", const="prbs", metavar="KIND[:NAME=VALUE,...]",
                     help="add an identification excitation to each controller's command (pdip_mj.excitation): prbs "
                          "(the default: ±1 N common and ±0.3 N differential mode, held 1-3 periods) or chirp, e.g. "
                          "prbs:common=0.5,differential=0.1; seeded by --seed unless seed= is given")
    sim.add_argument("--scenario", help="a named scenario (see `pdip-mj scenarios`)")
    sim.add_argument("--duration", type=float,
                     help=f"simulated time, s, a whole number of control periods Ts (default {Run().duration:g})")
    sim.add_argument("--plot", action="store_true", help="draw outputs.png and control.png (paper style)")
    sim.add_argument("--seed", type=int, help=f"seed of the random start and of the measurement noise (default "
                                               f"{Run().seed}); with a given start and no noise it changes nothing")
    sim.add_argument("--band", metavar="B", help="report settling within this band instead: one number for all four "
                                                 "outputs (m and rad), or 4 comma-separated (default 0.01)")
    sim.add_argument("--hold", type=float, metavar="S",
                     help=f"settled: inside the band for at least the last S seconds (default {SETTLING_HOLD:g})")
    sim.add_argument("--overwrite", action="store_true",
                     help="replace the outputs of other runs in --out whole (default: refuse)")
    sim.add_argument("--out", help="output folder, holding one run's or one comparison's outputs (default "
                                   "out/<command>/<controllers>_<start>-<hash> or <scenario>_<controllers>-<hash>, "
                                   "the hash of every fact of the runs)")
    sim.add_argument("--quiet", action="store_true", help="no progress bars")
    video = sim.add_argument_group("video (off-screen EGL, else OSMesa)")
    video.add_argument("--video", metavar="PATH.mp4", help="render the run(s) to this MP4, side by side")
    video.add_argument("--fps", type=float, default=render.DEFAULT_FPS, help="frames per second (default %(default)g)")
    video.add_argument("--size", type=size, default=render.DEFAULT_SIZE, metavar="WxH",
                       help="pixels per panel (default {}x{})".format(*render.DEFAULT_SIZE))
    video.add_argument("--camera", choices=sorted(render.VIDEO_CAMERAS), default=render.DEFAULT_CAMERA,
                       help="follow: follows the rig slowly; track: moves with the centre of mass; "
                            "fixed: both rails end to end (default %(default)s)")
    video.add_argument("--quality", choices=sorted(render.QUALITY), default=render.DEFAULT_QUALITY,
                       help="fast: no anti-aliasing, x264 ultrafast; high: 4x MSAA, x264 medium "
                            "(default %(default)s)")
    video.add_argument("--poster", type=floats, metavar="SECONDS",
                       help="also save the frame at this time as PNG; several comma-separated times: a strip")
