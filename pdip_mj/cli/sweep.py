"""``pdip-mj sweep``: where each controller works, over starts, parameters or samples (`pdip_mj.sweep`)."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numpy as np

from pdip_mj import controllers, interrupts
from pdip_mj.cli.common import (
    add_estimate_options,
    add_rig_options,
    band_of_flag,
    check_preset_given_once,
    controller_options,
    floats,
    hold_of_flag,
    initial_state,
    options_of,
    rig_of,
)
from pdip_mj.errors import InputError
from pdip_mj.sweep import BASE_RUN, MAX_JOBS, Sweep
from pdip_mj.tasks import SUITE
from pdip_mj.trajectory import SETTLING_BAND, STEADY_WINDOW, band_text

__all__ = ["add_parser", "sweep_of"]


def add_parser(sub: Any) -> None:
    """The ``sweep`` subcommand."""
    sw = sub.add_parser("sweep", help="map where each controller stabilises, over starts, parameters or samples",
                        description="Runs each controller over the grid of --axis (starts) and --param (plant), "
                                    "or --samples Monte-Carlo draws; writes results.csv, timings.csv, summary.json "
                                    "and roa.png into --out. Rerunning the same command resumes.")
    sw.add_argument("--controllers", required=True, help="comma-separated, e.g. ofmpc,lqr")
    sw.add_argument("--axis", action="append", metavar="NAME=START:STOP:COUNT",
                    help="a state axis, e.g. theta1=-0.3:0.3:13, or linked: x1,-x2=-0.1:0.1:21 (repeatable)")
    sw.add_argument("--param", action="append", metavar="NAME=START:STOP:COUNT",
                    help="a plant axis: a Params field (M1=0.8:1.6:9), a rig effect (input_delay, actuator_tau, "
                         "force_noise_std) or the controllers' delay option, linked ones by commas "
                         "(input_delay,delay=0:0.15:7: each controller told the plant's delay) (repeatable)")
    defaults: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(Sweep)}
    sw.add_argument("--samples", type=int, default=defaults["samples"],
                    help="Monte-Carlo draws per grid point (default %(default)s: none)")
    sw.add_argument("--vary", help=f"with --samples: the parameters each sample scales by 1 + U(-spread, spread) "
                                   f"(default {','.join(defaults['vary'])})")
    sw.add_argument("--spread", type=float,
                    help=f"with --samples: relative spread of the draws (default {defaults['spread']:g})")
    sw.add_argument("--task", choices=list(SUITE), help=f"the task (default {BASE_RUN.task})")
    sw.add_argument("--initial-state", type=floats,
                    help="the states no axis sets (default: the task's nominal start, upright or hanging)")
    sw.add_argument("--duration", type=float, help=f"seconds per run (default {BASE_RUN.duration:g})")
    add_estimate_options(sw)
    add_rig_options(sw)
    sw.add_argument("--seed", type=int, default=BASE_RUN.seed,
                    help="noise seed (and Monte-Carlo seed) (default %(default)s)")
    sw.add_argument("--band", metavar="B", help="success: every output within this band over the last --hold s: one "
                                                "number for all four outputs (m and rad), or 4 comma-separated "
                                                "(default 0.01; results.csv also gives the 1 cm / 1 s verdict)")
    sw.add_argument("--hold", type=float, metavar="S",
                    help=f"success: the band holds over the last S seconds (default {STEADY_WINDOW:g})")
    sw.add_argument("--jobs", type=int, help=f"local worker processes, at most {MAX_JOBS} (default 1)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://host:8786, instead of --jobs")
    sw.add_argument("--out", required=True, help="results folder (reused: only missing runs are computed)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(run=_sweep)


def sweep_of(args: argparse.Namespace) -> Sweep:
    """The `Sweep` a ``sweep`` command describes, every input checked."""
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    if not args.samples and (args.vary is not None or args.spread is not None):
        raise InputError("--vary and --spread shape the Monte-Carlo draws: give --samples N too")
    if args.scheduler and args.jobs is not None:
        raise InputError("--scheduler runs the sweep on a Dask cluster's workers, --jobs on local ones: give one")
    shared, own = controller_options(args.option, "--option", names, lambda n: controllers.describe(n)[1])
    facts = {"task": args.task, "duration": args.duration, "initial_state": initial_state(args.initial_state),
             "observer": args.observer, "noise_snr_db": args.noise_snr_db, "noise_std": args.noise_std,
             "seed": args.seed, "options": {**shared, **({"preset": args.preset} if args.preset else {})} or None,
             "observer_options": options_of(args.observer_option, "--observer-option") or None, **rig_of(args)}
    duration = args.duration if args.duration is not None else BASE_RUN.duration
    check_preset_given_once(args.preset, shared, own)
    drawn = {k: v for k, v in (("vary", args.vary), ("spread", args.spread)) if v is not None}
    return Sweep.build(names, args.axis or (), args.param or (), samples=args.samples, **drawn,
                       band=tuple(band_of_flag(args.band).tolist()),
                       hold=None if args.hold is None else hold_of_flag(args.hold, duration, STEADY_WINDOW),
                       controller_options=own, **facts)


def _sweep(args: argparse.Namespace) -> int:
    sweep = sweep_of(args)
    interrupts.keep(f"the runs finished are kept in {args.out}/runs.jsonl: the same command resumes")
    summary = sweep.run(args.out, jobs=1 if args.jobs is None else args.jobs, scheduler=args.scheduler,
                        progress=not args.quiet)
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
