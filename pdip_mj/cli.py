"""The ``pdip-mj`` command line (also ``python -m pdip_mj``).

Bad input (`pdip_mj.InputError`) is one line on stderr and exit status 2; no video for want of OpenGL is
exit 3; Ctrl-C or SIGTERM ends the command with one line, exit 130 or 143, leaving no partial file.
Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import hashlib
import inspect
import json
import os
import pathlib
import sys
import warnings
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from pdip_mj import (
    controllers,
    crosschecks,
    headless_gl,
    interrupts,
    lagrangian,
    output_folders,
    paper,
    plots,
    render,
    robustness,
    scenarios,
)
from pdip_mj.closed_loop import rerun, simulate
from pdip_mj.controllers import design, presets
from pdip_mj.controllers import observer as observers
from pdip_mj.controllers.observer import OBSERVERS
from pdip_mj.controllers.ofmpc import PAPER_LAW_HORIZON
from pdip_mj.errors import InputError
from pdip_mj.model import export
from pdip_mj.params import OUTPUTS, STATES, Params
from pdip_mj.run_description import Run
from pdip_mj.sweep import BASE_RUN, Sweep, check_preset
from pdip_mj.tasks import SUITE, task_class
from pdip_mj.trajectory import SETTLING_BAND, SETTLING_HOLD, STEADY_WINDOW, Trajectory, as_band, band_text
from pdip_mj.version import __version__

__all__ = ["build_parser", "main", "runs_of", "sweep_of"]


def _check_model(args: argparse.Namespace) -> int:
    heavy = Params().replace(M1=2.0, M2=1.5, ks=60.0)
    print("MuJoCo against the analytic Lagrangian (exact 3-D spring geometry), 200 random states")
    print(f"  {crosschecks.describe_box()}")
    print(f"  max relative qacc error, Table I params:          {crosschecks.max_relative_qacc_error():.2e}")
    print(f"  max relative qacc error, heavy carts, ks = 60:    {crosschecks.max_relative_qacc_error(heavy):.2e}")
    print("Paper spring geometry l_d = sqrt(d^2 + w^2) against the exact one (ERRATA 6), max relative qacc:")
    for box in (crosschecks.NEAR_UPRIGHT, crosschecks.FAR_FROM_UPRIGHT):
        print(f"  {crosschecks.describe_box(box)}:  {crosschecks.paper_geometry_deviation(box):.2%}")
    A, B = lagrangian.linearize()
    A_fd, B_fd = crosschecks.mujoco_linearization()
    Ap, _ = lagrangian.linearize(geometry="paper")
    print("Linearisation about the upright (analytic Jacobian)")
    print(f"  against MuJoCo finite differences: max |dA| = {np.abs(A - A_fd).max():.1e}, "
          f"max |dB| = {np.abs(B - B_fd).max():.1e}")
    print(f"  paper geometry against exact:      max |dA| = {np.abs(A - Ap).max():.1e}")
    cmp = crosschecks.linearization_vs_paper()
    print(f"  against the paper's printed A, B:  stiffness columns {cmp.stiffness:.4f}, B {cmp.B:.1e}: "
          f"{'agree' if cmp.agrees else 'DISAGREE'} within {crosschecks.PRINTED_STIFFNESS_RTOL:.2%} plus the printed "
          f"rounding (ERRATA 7); damping columns {cmp.damping:.4f} off")
    with np.printoptions(precision=4, suppress=True, linewidth=120):
        print("  rows qddot = [x1'' th1'' x2'' th2''] of A, columns [x1 th1 x2 th2 x1' th1' x2' th2']:")
        print("  " + str(A[4:]).replace("\n", "\n  "))
        print(f"  B lower block: {B[4:, 0][:2]} (per cart)")
        poles = np.linalg.eigvals(A)
        print("  open-loop poles:", np.array2string(poles[np.argsort(-poles.real)], precision=4))
    _print_kalman()
    return 0


def _print_kalman() -> None:
    """The steady-state Kalman gain (Q_n = I8, R_n = I4, T_s = 0.05 s) in both forms beside the printed L (25)."""

    L_f, L_p, _ = design.kalman_gains(design.Plant.from_params())
    print("Kalman gain L (ERRATA 12), columns: filter form (used) | predictor form | printed (25), first column:")
    for i, name in enumerate(STATES):
        print(f"  {name:>10s}: {L_f[i, 0]:8.4f} | {L_p[i, 0]:8.4f} | {paper.L_KALMAN[i, 0]:8.4f}")
    print(f"  L[5,1] (theta1' from theta1): filter {L_f[5, 1]:.4f}, predictor {L_p[5, 1]:.4f}, "
          f"printed {paper.L_KALMAN[5, 1]:.4f}")


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 640x480, got {text!r}") from None
    return width, height


def _initial_state(values: list[float] | None) -> np.ndarray | None:
    """4 positions (velocities zero) or the full 8-state."""
    if values is None:
        return None
    if len(values) == 4:
        return np.concatenate([values, np.zeros(4)])
    if len(values) == 8:
        return np.array(values)
    raise InputError(f"--initial-state takes 4 positions x1,θ1,x2,θ2 or 8 states, got {len(values)} values")


def _options(pairs: Iterable[str] | None, flag: str) -> dict:
    """``["N=20", "terminal=output", "Q=[[...]]"]`` → {"N": 20, "terminal": "output", ...}: Python literals
    where the value is one (numbers, lists, None, True), else the text.  A name given twice is refused."""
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
    for key, value in _options(pairs, flag).items():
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


def runs_of(args: argparse.Namespace) -> tuple[list[Run], str]:
    """The runs a ``simulate`` or ``compare`` command asks for, each a checked `Run`, and the plots' title."""
    if args.command == "compare":
        names = [n for n in args.controllers.split(",") if n]
        if len(names) < 2:
            raise InputError(f"--controllers needs at least two comma-separated names, got {args.controllers!r}")
        args.controller, args.compare = names[0], ",".join(names[1:])
    if args.scenario:
        base, title = scenarios.get(args.scenario), scenarios.DESCRIPTIONS[args.scenario]
        if args.task is not None and args.task != base.task:
            raise InputError(f"--scenario {args.scenario} is a run of the {base.task!r} task, and --task says "
                             f"{args.task!r}: give one of them")
    else:
        task = args.task or Run().task
        base, title = Run(task_class(task).default_controller, task=task,
                          initial_state=tuple(paper.X_BARBAR) if task == Run().task else None), ""
    changes: dict = {} if args.seed is None else {"seed": args.seed}
    if args.task is not None:
        changes["task"] = args.task
    if args.preset is not None:  # the preset's observer, unless --observer names another
        changes.update(observer=None, observer_options=None)
    if args.observer is not None:
        changes["observer"] = args.observer
    if args.observer_option:
        changes["observer_options"] = _options(args.observer_option, "--observer-option")
    if args.noise_snr_db is not None:
        changes.update(noise_snr_db=args.noise_snr_db, noise_std=None)
    if args.noise_std is not None:
        changes.update(noise_std=args.noise_std, noise_snr_db=None)
    if args.initial_state is not None:
        changes["initial_state"] = _initial_state(args.initial_state)
    if args.duration is not None:
        changes["duration"] = args.duration
    name = args.controller or base.controller
    names = [name] + [c.strip() for c in (args.compare.split(",") if args.compare else []) if c.strip()]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"controller(s) {', '.join(twice)} named twice: each controller of a comparison runs once")
    options, own = controller_options(args.option, "--option", names, lambda n: controllers.describe(n)[1])
    if args.preset is not None:
        check_preset(names, {"preset": args.preset})
        options["preset"] = args.preset
    runs = [base.replace(controller=n, options={**(base.options or {}), **options, **own.get(n, {})}, **changes)
            for n in names]
    x0 = runs[0].initial_state
    shown = None if x0 is None else np.round(x0 if any(x0[len(OUTPUTS):]) else x0[:len(OUTPUTS)], 4).tolist()
    start = "a random start" if shown is None else f"x0 = {shown}"
    if args.scenario and (len(runs) > 1 or runs[0].controller != base.controller):
        title = f"{args.scenario} ({base.task}, from {start})"  # its description names its own controller
    return runs, title or f"{', '.join(names)} from {start}"


def _simulate(args: argparse.Namespace) -> int:
    runs, title = runs_of(args)
    policies = [_make(run) for run in runs]  # every option checked before any output exists
    band = _band(args.band)
    hold = _hold(args.hold, min(run.duration for run in runs), SETTLING_HOLD)
    out = pathlib.Path(args.out or _default_folder(args, runs))
    records = [run.to_dict() for run in runs]
    output_folders.check_claim(out, records, args.overwrite)
    render.check_settings(args.fps, args.size, args.camera, args.quality)
    if args.video:  # the path too, before anything runs
        render.check_video_args(args.video, args.fps, args.size, args.camera, args.quality, args.poster,
                                runs[0].duration)
    if args.seed is not None and all(r.initial_state is not None and not (r.noise_snr_db or r.noise_std)
                                     for r in runs):
        print("pdip-mj: note: --seed seeds the random start and the measurement noise; with a given start and "
              "no noise it changes nothing", file=sys.stderr)
    trajectories = [simulate(run, progress=not args.quiet, policy=policy) for run, policy in zip(runs, policies)]
    stems = ["" if k == 0 else f"{tr.controller}_" for k, tr in enumerate(trajectories)]
    figures = {}
    if args.plot:
        figures = {"outputs.png": plots.plot_outputs, "control.png": plots.plot_controls}
        if any(np.isfinite(tr.x_hat).all() and tr.run.observer not in (None, "full") for tr in trajectories):
            figures["estimation.png"] = plots.plot_estimation_error
    names = [f"{stem}{kind}" for stem in stems for kind in ("trajectory.csv", "summary.json")] + list(figures)
    output_folders.claim(out, records, names, args.overwrite)  # the folder now holds these runs' outputs only
    for tr, stem in zip(trajectories, stems):
        paths = tr.write_files(out, stem, band, hold)
        print(f"{tr.label}: {_summary_line(tr.summary(band, hold))}")
        print(f"  wrote {paths['trajectory']} and {paths['summary']}")
    if len(trajectories) > 1:  # every run compared, not only the scenario's own controller
        title = f"{title}: {' vs '.join(tr.label for tr in trajectories)}"
    for name, plot in figures.items():
        plot(trajectories, out / name, title)
        print(f"  wrote {out / name}")
    if args.video:
        return _video(trajectories, args)
    return 0


def _make(run: Run) -> Any:
    """The run's controller; each warning of its design (a long horizon's tail) is shown (`_show_warning`),
    even one an earlier run gave."""
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        return run.make_controller()


def _band(text: str | None) -> np.ndarray:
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


def _hold(value: float | None, duration: float, default: float) -> float:
    """``--hold``: seconds >= 0, at most the runs' duration; default ``default``."""
    if value is None:
        return default
    if not (np.isfinite(value) and 0 <= value <= duration):
        raise InputError(f"--hold takes seconds in [0, {duration:g}] (the runs' duration), got {value:g}")
    return float(value)


def _default_folder(args: argparse.Namespace, runs: list[Run]) -> str:
    """out/<command>/<what ran>-<hash>: the scenario or the task and start, every controller, and a hash of
    every fact of the runs (options, observer, noise, plant, ...), so two different commands never share a
    folder and the same command always finds its own."""
    first = runs[0]
    names = "-".join(r.controller for r in runs)
    if args.scenario:
        what = f"{args.scenario}_{names}"
    else:
        x0 = first.initial_state
        if x0 is None:
            start = f"random{first.seed}"
        else:
            shown = x0 if any(x0[len(OUTPUTS):]) else x0[:len(OUTPUTS)]
            start = "x0=" + ",".join(f"{v:g}" for v in shown)
        what = f"{names}_{start}" if first.task == Run().task else f"{first.task}_{names}_{start}"
    facts = hashlib.sha256(json.dumps([run.to_dict() for run in runs], sort_keys=True).encode()).hexdigest()
    return f"out/{args.command}/{what}-{facts[:8]}"


def _video(trajectories: list[Trajectory], args: argparse.Namespace) -> int:
    try:
        path = render.write_video(trajectories, args.video, args.fps, args.size, args.camera, args.quality,
                                  poster=args.poster, progress=not args.quiet)
    except headless_gl.RenderingUnavailable as error:
        print(f"pdip-mj: error: no video written: {error}\n"
              "  (the trajectories and summaries above were written)", file=sys.stderr)
        return 3
    print(f"  wrote {path} ({len(trajectories)} panel{'s' if len(trajectories) > 1 else ''}, "
          f"{args.size[0]}x{args.size[1]} each, {args.fps:g} fps, camera {args.camera}, "
          f"MUJOCO_GL={os.environ['MUJOCO_GL']})")
    if args.poster is not None:
        print(f"  wrote {path.with_suffix('.png')} (frame{'s' if len(args.poster) > 1 else ''} at t = "
              f"{', '.join(f'{t:g}' for t in args.poster)} s)")
    return 0


def _summary_line(s: dict) -> str:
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


def _compare(args: argparse.Namespace) -> int:
    return _simulate(args)


#: Summary keys that differ between two simulations of the same run (wall times, the software's versions).
_VARYING = ("solve_time_us", "versions")


def _rerun(args: argparse.Namespace) -> int:
    """Simulate the run a summary.json holds again; write its outputs; say whether they agree with the file's."""
    path = pathlib.Path(args.summary)
    try:
        old = json.loads(path.read_text())
    except OSError as error:
        raise InputError(f"cannot read {str(path)!r}: {error.strerror or error}") from None
    except ValueError as error:
        raise InputError(f"{str(path)!r} is not a run's summary: it is not JSON ({error})") from None
    if not isinstance(old, dict) or "run" not in old:
        raise InputError(f"{str(path)!r} is not a run's summary: it holds no 'run'")
    run = Run.from_dict(old["run"], trust=args.trust)
    band, hold = _band_of(old), float(old.get("settling_hold_s", SETTLING_HOLD))
    record = [run.to_dict()]
    name = run.name or run.controller.replace(":", "-")
    out = pathlib.Path(args.out or f"out/rerun/{name}-{hashlib.sha256(json.dumps(record).encode()).hexdigest()[:8]}")
    output_folders.check_claim(out, record, args.overwrite)
    tr = rerun(old, trust=args.trust)
    new = tr.summary(band, hold)
    differ = [k for k in new if k not in _VARYING and k in old and json.loads(json.dumps(new[k])) != old[k]]
    output_folders.claim(out, record, ["trajectory.csv", "summary.json"], args.overwrite)
    paths = tr.write_files(out, "", band, hold)
    print(f"{tr.label}: {_summary_line(new)}")
    print(f"  wrote {paths['trajectory']} and {paths['summary']}")
    if differ:
        made = (old.get("versions") or {}).get("pdip-mj", "unknown")
        print(f"pdip-mj: warning: the rerun differs from {str(path)!r} in {', '.join(differ)} (that file was made by "
              f"pdip-mj {made}, this is {__version__})", file=sys.stderr)
    else:
        print(f"  the same as {path}, every number but the wall times")
    return 0


def _band_of(summary: dict) -> np.ndarray:
    """A summary's settling band, checked."""
    try:
        return as_band(summary.get("settling_band", SETTLING_BAND))
    except (TypeError, ValueError):
        raise InputError(f"the summary's settling_band is not 1 or 4 positive numbers: "
                         f"{summary.get('settling_band')!r}") from None


def _scenarios(args: argparse.Namespace) -> int:
    width = max(map(len, scenarios.SCENARIOS))
    if not args.run_all:
        for name in scenarios.SCENARIOS:
            print(f"{name:<{width}}  {scenarios.DESCRIPTIONS[name]}")
        return 0
    for name, run in scenarios.SCENARIOS.items():
        print(f"{name:<{width}}  {_summary_line(simulate(run).summary())}")
    return 0


def sweep_of(args: argparse.Namespace) -> Sweep:
    """The `Sweep` a ``sweep`` command describes, every input checked."""
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    shared, own = controller_options(args.option, "--option", names, lambda n: controllers.describe(n)[1])
    facts = {"task": args.task, "duration": args.duration, "initial_state": _initial_state(args.initial_state),
             "observer": args.observer, "noise_snr_db": args.noise_snr_db, "noise_std": args.noise_std,
             "seed": args.seed, "options": {**shared, **({"preset": args.preset} if args.preset else {})} or None,
             "observer_options": _options(args.observer_option, "--observer-option") or None}
    duration = args.duration if args.duration is not None else BASE_RUN.duration
    return Sweep.build(names, args.axis or (), args.param or (), samples=args.samples, vary=args.vary,
                       spread=args.spread, band=tuple(_band(args.band).tolist()),
                       hold=None if args.hold is None else _hold(args.hold, duration, STEADY_WINDOW),
                       controller_options=own, **facts)


def _sweep(args: argparse.Namespace) -> int:
    sweep = sweep_of(args)
    summary = sweep.run(args.out, jobs=args.jobs, scheduler=args.scheduler, progress=not args.quiet)
    default = np.allclose(sweep.band, SETTLING_BAND) and sweep.window == STEADY_WINDOW
    within = "" if default else f" within {band_text(sweep.band)} over the last {sweep.window:g} s"
    for name, entry in summary["controllers"].items():
        kinds = entry["outcomes"]
        area = f", area {entry['area_stabilised']:.4g} {entry['area_units']}" if "area_stabilised" in entry else ""
        also = "" if default else (f" ({entry['stabilised_1cm_1s']}/{entry['runs']} within 1 cm / 0.01 rad over "
                                   f"the last 1 s, {entry['fraction_stabilised_1cm_1s']:.1%})")
        print(f"{name}: {entry['stabilised']}/{entry['runs']} stabilised{within} ({entry['fraction_stabilised']:.1%})"
              f"{also}; of the others, {kinds['fell']} fell, {kinds['off_rails']} left the rails without falling, "
              f"{kinds['held']} held without settling{area}")
    print(f"  wrote {args.out}/results.csv, timings.csv, summary.json, roa.png")
    return 0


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


def _export_model(args: argparse.Namespace) -> int:
    print(f"wrote {export(args.out)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pdip-mj", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"pdip-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check-model", help="cross-check MuJoCo against the analytic model and the paper")
    check.set_defaults(run=_check_model)
    export = sub.add_parser("export-model", help="write the MJCF of the default Params (models/pdip.xml)")
    export.add_argument("--out", default=None,
                        help="path to write (default: models/pdip.xml of the source checkout; required when installed)")
    export.set_defaults(run=_export_model)
    sim = sub.add_parser("simulate", help="run a controller on the MuJoCo plant; write trajectory.csv, summary.json")
    sim.add_argument("--controller", help=f"a registered controller: {', '.join(controllers.available())} (default "
                                          f"{Run().controller}, or the scenario's)")
    sim.add_argument("--compare", help="also run these controllers (comma-separated) from the same start")
    _add_run_options(sim)
    sim.set_defaults(run=_simulate)
    comp = sub.add_parser("compare", help="run several controllers from the same start; video side by side")
    comp.add_argument("--controllers", required=True, help="comma-separated, e.g. ofmpc,lqr")
    _add_run_options(comp)
    comp.set_defaults(run=_compare)
    sw = sub.add_parser("sweep", help="map where each controller stabilises, over starts, parameters or samples",
                        description="Runs each controller over the grid of --axis (starts) and --param (plant), "
                                    "or --samples Monte-Carlo draws; writes results.csv, timings.csv, summary.json "
                                    "and roa.png into --out. Rerunning the same command resumes.")
    sw.add_argument("--controllers", required=True, help="comma-separated, e.g. ofmpc,lqr")
    sw.add_argument("--axis", action="append", metavar="NAME=START:STOP:COUNT",
                    help="a state axis, e.g. theta1=-0.3:0.3:13, or linked: x1,-x2=-0.1:0.1:21 (repeatable)")
    sw.add_argument("--param", action="append", metavar="NAME=START:STOP:COUNT",
                    help="a Params axis, e.g. M1=0.8:1.6:9 (repeatable)")
    defaults: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(Sweep)}
    sw.add_argument("--samples", type=int, default=defaults["samples"],
                    help="Monte-Carlo draws per grid point (default %(default)s: none)")
    sw.add_argument("--vary", default=",".join(defaults["vary"]),
                    help="parameters each sample scales by 1 + U(-spread, spread) (default %(default)s)")
    sw.add_argument("--spread", type=float, default=defaults["spread"],
                    help="relative spread of the draws (default %(default)s)")
    sw.add_argument("--task", choices=list(SUITE), help=f"the task (default {BASE_RUN.task})")
    sw.add_argument("--initial-state", type=_floats,
                    help="the states no axis sets (default: the task's nominal start, upright or hanging)")
    sw.add_argument("--duration", type=float, help=f"seconds per run (default {BASE_RUN.duration:g})")
    _add_estimate_options(sw)
    sw.add_argument("--seed", type=int, default=BASE_RUN.seed,
                    help="noise seed (and Monte-Carlo seed) (default %(default)s)")
    sw.add_argument("--band", metavar="B", help="success: every output within this band over the last --hold s: one "
                                                "number for all four outputs (m and rad), or 4 comma-separated "
                                                "(default 0.01; results.csv also gives the 1 cm / 1 s verdict)")
    sw.add_argument("--hold", type=float, metavar="S",
                    help=f"success: the band holds over the last S seconds (default {STEADY_WINDOW:g})")
    sw.add_argument("--jobs", type=int, default=1, help="local worker processes (default 1)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://host:8786, instead of --jobs")
    sw.add_argument("--out", required=True, help="results folder (reused: only missing runs are computed)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(run=_sweep)
    _add_robustness(sub)
    again = sub.add_parser("rerun", help="simulate the run a summary.json holds again, and say whether it agrees",
                           description="Reads the run a summary.json holds (pdip_mj.Run), simulates it, writes "
                                       "trajectory.csv and summary.json into --out, and compares the new summary with "
                                       "the file's. The file is data: a 'module:Class' controller that is not "
                                       "registered is refused unless --trust.")
    again.add_argument("summary", metavar="SUMMARY.json", help="a summary.json that pdip-mj wrote")
    again.add_argument("--trust", action="store_true",
                       help="allow a run naming an unregistered 'module:Class' controller (importing its module runs "
                            "its code: only for files you trust)")
    again.add_argument("--out", help="output folder (default out/rerun/<name>-<hash>)")
    again.add_argument("--overwrite", action="store_true", help="replace the outputs of other runs in --out whole")
    again.set_defaults(run=_rerun)
    ctl = sub.add_parser("controllers", help="list the registered controllers with their options, defaults and "
                                             "presets")
    ctl.set_defaults(run=_controllers)
    scen = sub.add_parser("scenarios", help="list the named scenarios")
    scen.add_argument("--run", dest="run_all", action="store_true", help="run every scenario and print a table")
    scen.set_defaults(run=_scenarios)
    return parser


def _add_robustness(sub: Any) -> None:
    """The ``robustness`` subcommand (`pdip_mj.robustness`)."""
    defaults: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(robustness.Report)}
    rob = sub.add_parser("robustness", help="the robustness report: one parameter at a time, a joint Monte-Carlo, "
                                            "the mass-scale limits, per controller and observer",
                         description=robustness.__doc__.split("\n\n")[0] + " Writes report.md and report.json "
                         "into --out (one sweep folder per study and configuration: rerunning resumes).")
    rob.add_argument("--out", required=True, help="report folder (reused: only missing runs are computed)")
    rob.add_argument("--configs", default=",".join(robustness.DEFAULT_CONFIGS),
                     help="CONTROLLER[:PRESET][+OBSERVER], comma-separated (default %(default)s)")
    rob.add_argument("--seeds", type=int, default=defaults["seeds"],
                     help="noise seeds per case, one at a time and mass scale (default %(default)s)")
    rob.add_argument("--samples", type=int, default=defaults["samples"],
                     help="joint Monte-Carlo plants; 0: none (default %(default)s)")
    rob.add_argument("--params", default=",".join(robustness.DEFAULT_PARAMS),
                     help="the one-at-a-time parameters (default %(default)s; also d, lo)")
    rob.add_argument("--steps", type=int, default=defaults["steps"],
                     help="values per parameter, over x0.5 .. x1.5 or the dry friction's range (default %(default)s)")
    rob.add_argument("--spread", type=float, default=defaults["spread"],
                     help="joint Monte-Carlo: relative spread of M1, M2, m1, m2, ks (default %(default)s)")
    rob.add_argument("--duration", type=float, default=defaults["duration"],
                     help="seconds per run (default %(default)s)")
    rob.add_argument("--noise-snr-db", "--noise-snr", dest="noise_snr_db", type=float,
                     default=defaults["noise_snr_db"],
                     help="measurement noise SNR, dB (default %(default)s)")
    rob.add_argument("--seed", type=int, default=defaults["seed"],
                     help="first noise seed (and Monte-Carlo seed) (default %(default)s)")
    rob.add_argument("--band", default=str(defaults["band"]), metavar="B",
                     help="the report's band: one number (m and rad) or 4 comma-separated (default %(default)s); "
                          "the 1 cm / 1 s verdict is always reported too")
    rob.add_argument("--hold", type=float, default=defaults["hold"], metavar="S",
                     help="the band holds over the last S seconds (default %(default)s)")
    rob.add_argument("--mass-step", type=float, default=defaults["mass_step"],
                     help="grid step of the mass-scale search (default %(default)s)")
    low, high = defaults["mass_range"]
    rob.add_argument("--mass-range", default=f"{low:g}:{high:g}", metavar="LOW:HIGH",
                     help="the mass-scale search stays within (default %(default)s)")
    rob.add_argument("--jobs", type=int, default=1, help="local worker processes (default 1)")
    rob.add_argument("--quiet", action="store_true", help="no progress bar")
    rob.set_defaults(run=_robustness)


def _robustness(args: argparse.Namespace) -> int:
    report = robustness.report_of(args)
    result = report.run(args.out, jobs=args.jobs, progress=not args.quiet)
    print(robustness.summary_table(result), end="")
    print(f"  wrote {args.out}/report.md and report.json")
    return 0


def _add_estimate_options(parser: argparse.ArgumentParser) -> None:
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


def _add_run_options(sim: argparse.ArgumentParser) -> None:
    """Options shared by `simulate` and `compare`."""
    sim.add_argument("--task", choices=list(SUITE), help=f"the task (default {Run().task}, or the scenario's)")
    _add_estimate_options(sim)
    sim.add_argument("--initial-state", type=_floats, help="x1,θ1,x2,θ2 (m, rad) or all 8 states (default x̿)")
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
                                   "out/<command>/<scenario or start>_<controllers>)")
    sim.add_argument("--quiet", action="store_true", help="no progress bars")
    video = sim.add_argument_group("video (off-screen EGL, else OSMesa)")
    video.add_argument("--video", metavar="PATH.mp4", help="render the run(s) to this MP4, side by side")
    video.add_argument("--fps", type=float, default=render.DEFAULT_FPS, help="frames per second (default %(default)g)")
    video.add_argument("--size", type=_size, default=render.DEFAULT_SIZE, metavar="WxH",
                       help="pixels per panel (default {}x{})".format(*render.DEFAULT_SIZE))
    video.add_argument("--camera", choices=sorted(render.VIDEO_CAMERAS), default=render.DEFAULT_CAMERA,
                       help="follow: follows the rig slowly; track: moves with the centre of mass; "
                            "fixed: both rails end to end (default %(default)s)")
    video.add_argument("--quality", choices=sorted(render.QUALITY), default=render.DEFAULT_QUALITY,
                       help="fast: no anti-aliasing, x264 ultrafast; high: 4x MSAA, x264 medium "
                            "(default %(default)s)")
    video.add_argument("--poster", type=_floats, metavar="SECONDS",
                       help="also save the frame at this time as PNG; several comma-separated times: a strip")


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """A warning as one line on stderr, as the errors are (`warnings.showwarning`'s signature)."""
    print(f"pdip-mj: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the command ``argv`` (default the process's arguments); return its exit status."""
    with interrupts.handling():
        parser = None
        show, warnings.showwarning = warnings.showwarning, _show_warning
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            return int(args.run(args))
        except InputError as error:  # bad input: one clear line, no traceback
            print(f"pdip-mj: error: {error}", file=sys.stderr)
            raise SystemExit(2) from None
        except BrokenPipeError:  # the output piped into a reader that stopped (`| head`): not an error of ours
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        except BaseException:
            # Ctrl-C in a terminal reaches ffmpeg too, so a write may fail before the interrupt is raised here:
            # whatever the order, the cleanup has run and the signal, not its side effect, is what to report.
            if not interrupts.received:
                raise
            signum = interrupts.received.pop(0)
            interrupts.received.clear()
            sys.stderr.write(interrupts.stopped_message(signum))
            raise SystemExit(128 + signum) from None
        finally:
            warnings.showwarning = show


if __name__ == "__main__":
    sys.exit(main())
