"""``pdip-mj simulate`` and ``compare`` (runs from the flags, `runs_of`; their files, plots and video) and
``pdip-mj rerun`` (the run a summary.json holds, again)."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pathlib
import sys
import warnings
from typing import Any

import numpy as np

from pdip_mj import controllers, headless_gl, output_folders, paper, plots, render, scenarios
from pdip_mj.cli.common import (
    add_run_options,
    band_of_flag,
    band_of_summary,
    controller_options,
    hold_of_flag,
    initial_state,
    options_of,
    summary_line,
)
from pdip_mj.closed_loop import rerun, simulate
from pdip_mj.errors import InputError
from pdip_mj.params import OUTPUTS
from pdip_mj.run_description import Run
from pdip_mj.sweep import check_preset
from pdip_mj.tasks import task_class
from pdip_mj.trajectory import SETTLING_HOLD, Trajectory
from pdip_mj.version import __version__

__all__ = ["add_parsers", "runs_of"]


def add_parsers(sub: Any) -> None:
    """The ``simulate``, ``compare`` and ``rerun`` subcommands."""
    sim = sub.add_parser("simulate", help="run a controller on the MuJoCo plant; write trajectory.csv, summary.json")
    sim.add_argument("--controller", help=f"a registered controller: {', '.join(controllers.available())} (default "
                                          f"{Run().controller}, or the scenario's)")
    sim.add_argument("--compare", help="also run these controllers (comma-separated) from the same start")
    add_run_options(sim)
    sim.set_defaults(run=_simulate)
    comp = sub.add_parser("compare", help="run several controllers from the same start; video side by side")
    comp.add_argument("--controllers", required=True, help="comma-separated, e.g. ofmpc,lqr")
    add_run_options(comp)
    comp.set_defaults(run=_compare)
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
        changes["observer_options"] = options_of(args.observer_option, "--observer-option")
    if args.noise_snr_db is not None:
        changes.update(noise_snr_db=args.noise_snr_db, noise_std=None)
    if args.noise_std is not None:
        changes.update(noise_std=args.noise_std, noise_snr_db=None)
    if args.initial_state is not None:
        changes["initial_state"] = initial_state(args.initial_state)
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
    band = band_of_flag(args.band)
    hold = hold_of_flag(args.hold, min(run.duration for run in runs), SETTLING_HOLD)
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
        print(f"{tr.label}: {summary_line(tr.summary(band, hold))}")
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
    band, hold = band_of_summary(old), float(old.get("settling_hold_s", SETTLING_HOLD))
    record = [run.to_dict()]
    name = run.name or run.controller.replace(":", "-")
    out = pathlib.Path(args.out or f"out/rerun/{name}-{hashlib.sha256(json.dumps(record).encode()).hexdigest()[:8]}")
    output_folders.check_claim(out, record, args.overwrite)
    tr = rerun(old, trust=args.trust)
    new = tr.summary(band, hold)
    differ = [k for k in new if k not in _VARYING and k in old and json.loads(json.dumps(new[k])) != old[k]]
    output_folders.claim(out, record, ["trajectory.csv", "summary.json"], args.overwrite)
    paths = tr.write_files(out, "", band, hold)
    print(f"{tr.label}: {summary_line(new)}")
    print(f"  wrote {paths['trajectory']} and {paths['summary']}")
    if differ:
        made = (old.get("versions") or {}).get("pdip-mj", "unknown")
        print(f"pdip-mj: warning: the rerun differs from {str(path)!r} in {', '.join(differ)} (that file was made by "
              f"pdip-mj {made}, this is {__version__})", file=sys.stderr)
    else:
        print(f"  the same as {path}, every number but the wall times")
    return 0
