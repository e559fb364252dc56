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
    check_preset_given_once,
    controller_options,
    folder_name,
    hold_of_flag,
    hold_of_summary,
    initial_state,
    options_of,
    plant_of,
    rig_of,
    summary_line,
)
from pdip_mj.closed_loop import read_summary, rerun, simulate
from pdip_mj.errors import InputError
from pdip_mj.excitation import parse_excitation
from pdip_mj.params import OUTPUTS
from pdip_mj.run_description import Run
from pdip_mj.sweep import check_preset
from pdip_mj.tasks import task_class
from pdip_mj.trajectory import SETTLING_HOLD, output_settings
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
    changes.update(rig_of(args))
    plant, design = plant_of(args)
    changes.update(plant)
    if args.excite is not None:
        changes["excitation"] = parse_excitation(args.excite, seed=base.seed if args.seed is None else args.seed)
    if args.duration is not None:
        changes["duration"] = args.duration
    name = args.controller or base.controller
    names = [name] + [c.strip() for c in (args.compare.split(",") if args.compare else []) if c.strip()]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"controller(s) {', '.join(twice)} named twice: each controller of a comparison runs once")
    options, own = controller_options(args.option, "--option", names, lambda n: controllers.describe(n)[1])
    if design and ("params" in options or any("params" in mine for mine in own.values())):
        raise InputError("the design model is given by --design-params and by --option ...params=...; give it once")
    options.update(design)
    check_preset_given_once(args.preset, options, own)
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
    if args.poster is not None and not args.video:
        raise InputError("--poster saves frames of the video: give --video PATH.mp4 too")
    runs, title = runs_of(args)
    policies = [_make(run) for run in runs]  # every option checked before any output exists
    band = band_of_flag(args.band)
    hold = hold_of_flag(args.hold, min(run.duration for run in runs), SETTLING_HOLD)
    out = pathlib.Path(args.out or _default_folder(args, runs))
    records, settings = [run.to_dict() for run in runs], output_settings(band, hold)
    stems = ["" if k == 0 else f"{run.controller}_" for k, run in enumerate(runs)]
    figures = {}
    if args.plot:
        figures = {"outputs.png": plots.plot_outputs, "control.png": plots.plot_controls}
        if any(run.observer not in (None, "full") for run in runs):
            figures["estimation.png"] = plots.plot_estimation_error
    names = [f"{stem}{kind}" for stem in stems for kind in ("trajectory.csv", "summary.json")] + list(figures)
    video = _video_files(args, out, runs[0].duration)
    inside = [path.name for path in video if path.parent.resolve() == out.resolve()]
    names += inside
    output_folders.check_claim(out, records, names, settings, args.overwrite)
    if args.seed is not None and all(r.initial_state is not None and not (r.noise_snr_db or r.noise_std)
                                     for r in runs):
        print("pdip-mj: note: --seed seeds the random start and the measurement noise; with a given start and "
              "no noise it changes nothing", file=sys.stderr)
    trajectories = [simulate(run, progress=not args.quiet, policy=policy) for run, policy in zip(runs, policies)]
    if len(trajectories) > 1:  # every run compared, not only the scenario's own controller
        title = f"{title}: {' vs '.join(tr.label for tr in trajectories)}"
    unavailable = None
    with output_folders.staged(out, records, names, settings, args.overwrite) as stage:
        for tr, stem in zip(trajectories, stems):
            tr.write_files(stage.folder, stem, band, hold)
        for name, plot in figures.items():
            plot(trajectories, stage.folder / name, title)
        if args.video:
            where = stage.folder / video[0].name if inside else stage.beside(video[0])
            if not inside and args.poster is not None:
                stage.beside(video[1])
            try:
                render.write_video(trajectories, where, args.fps, args.size, args.camera, args.quality,
                                   poster=args.poster, progress=not args.quiet)
            except headless_gl.RenderingUnavailable as error:
                unavailable = error
                for name in inside:
                    stage.drop(name)
    for tr, stem in zip(trajectories, stems):
        print(f"{tr.label}: {summary_line(tr.summary(band, hold))}")
        print(f"  wrote {out / f'{stem}trajectory.csv'} and {out / f'{stem}summary.json'}")
    for name in figures:
        print(f"  wrote {out / name}")
    if unavailable is not None:
        print(f"pdip-mj: error: no video written: {unavailable}\n"
              "  (the trajectories and summaries above were written)", file=sys.stderr)
        return 3
    if args.video:
        print(f"  wrote {video[0]} ({len(trajectories)} panel{'s' if len(trajectories) > 1 else ''}, "
              f"{args.size[0]}x{args.size[1]} each, {args.fps:g} fps, camera {args.camera}, "
              f"MUJOCO_GL={os.environ['MUJOCO_GL']})")
        if args.poster is not None:
            print(f"  wrote {video[1]} (frame{'s' if len(args.poster) > 1 else ''} at t = "
                  f"{', '.join(f'{t:g}' for t in args.poster)} s)")
    return 0


def _video_files(args: argparse.Namespace, out: pathlib.Path, duration: float) -> list[pathlib.Path]:
    """The video and its poster that the command writes (none without --video), checked: a video goes into
    the run's own folder or into a folder that holds no other pdip-mj outputs."""
    render.check_settings(args.fps, args.size, args.camera, args.quality)
    if not args.video:
        return []
    path = render.check_video_args(args.video, args.fps, args.size, args.camera, args.quality, args.poster,
                                   duration)
    files = [path] + ([path.with_suffix(".png")] if args.poster is not None else [])
    if path.parent.resolve() != out.resolve():
        held = [what for marker, what in output_folders.KINDS.items() if (path.parent / marker).exists()]
        if held:
            raise InputError(f"--video {str(path)!r}: its folder holds {held[0]}; write the video into the run's "
                             f"own --out folder or elsewhere")
    return files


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
    return f"out/{args.command}/{folder_name(what)}-{facts[:8]}"


def _compare(args: argparse.Namespace) -> int:
    return _simulate(args)


#: Summary keys that differ between two simulations of the same run (wall times, the software's versions).
_VARYING = ("solve_time_us", "versions")


def _rerun(args: argparse.Namespace) -> int:
    """Simulate the run a summary.json holds again; write its outputs; say whether they agree with the file's."""
    path = pathlib.Path(args.summary)
    old = read_summary(path)
    if not isinstance(old, dict) or "run" not in old:
        raise InputError(f"{str(path)!r} is not a run's summary: it holds no 'run'")
    run = Run.from_dict(old["run"], trust=args.trust)
    band, hold = band_of_summary(old), hold_of_summary(old, max(run.duration, SETTLING_HOLD))
    record, settings = [run.to_dict()], output_settings(band, hold)
    name = folder_name(run.name or run.controller)
    out = pathlib.Path(args.out or f"out/rerun/{name}-{hashlib.sha256(json.dumps(record).encode()).hexdigest()[:8]}")
    files = ["trajectory.csv", "summary.json"]
    output_folders.check_claim(out, record, files, settings, args.overwrite)
    tr = rerun(old, trust=args.trust)
    new = tr.summary(band, hold)
    differ = [k for k in new if k not in _VARYING and k in old and json.loads(json.dumps(new[k])) != old[k]]
    with output_folders.staged(out, record, files, settings, args.overwrite) as stage:
        tr.write_files(stage.folder, "", band, hold)
    print(f"{tr.label}: {summary_line(new)}")
    print(f"  wrote {out / files[0]} and {out / files[1]}")
    if differ:
        made = (old.get("versions") or {}).get("pdip-mj", "unknown")
        print(f"pdip-mj: warning: the rerun differs from {str(path)!r} in {', '.join(differ)} (that file was made by "
              f"pdip-mj {made}, this is {__version__})", file=sys.stderr)
    else:
        print(f"  the same as {path}, every number but the wall times")
    return 0
