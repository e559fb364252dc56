"""``pdip-mj robustness``: the robustness report (`pdip_mj.robustness`)."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pdip_mj import interrupts, robustness
from pdip_mj.cli.common import add_rig_options, rig_of
from pdip_mj.errors import InputError
from pdip_mj.sweep import MAX_JOBS

__all__ = ["add_parser", "report_of"]


def add_parser(sub: Any) -> None:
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
    add_rig_options(rob)
    rob.add_argument("--delay", type=float, default=0.0, metavar="S",
                     help="the input delay every configuration is told of, s (the controllers' delay option; "
                          "default 0: unaware)")
    rob.add_argument("--jobs", type=int, default=1, help=f"local worker processes, at most {MAX_JOBS} (default 1)")
    rob.add_argument("--quiet", action="store_true", help="no progress bar")
    rob.set_defaults(run=_robustness)


def _robustness(args: argparse.Namespace) -> int:
    report = report_of(args)
    interrupts.keep(f"the runs finished are kept in {args.out}: the same command resumes")
    result = report.run(args.out, jobs=args.jobs, progress=not args.quiet)
    print(robustness.summary_table(result), end="")
    print(f"  wrote {args.out}/report.md and report.json")
    return 0


def report_of(args: argparse.Namespace) -> robustness.Report:
    """The `Report` of a ``robustness`` command's arguments, every input checked."""
    try:
        low, high = (float(v) for v in args.mass_range.split(":"))
    except ValueError:
        raise InputError(f"--mass-range takes LOW:HIGH, e.g. 0.1:3, got {args.mass_range!r}") from None
    band: ArrayLike = [float(v) for v in _numbers(args.band, "--band")]
    return robustness.Report(configs=args.configs, seeds=args.seeds, samples=args.samples, params=args.params,
                             steps=args.steps, spread=args.spread, duration=args.duration,
                             noise_snr_db=args.noise_snr_db, seed=args.seed, band=tuple(np.atleast_1d(band).tolist()),
                             hold=args.hold, mass_step=args.mass_step, mass_range=(low, high), rig=rig_of(args),
                             delay=args.delay)


def _numbers(text: str, flag: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"{flag} takes a number or 4 comma-separated, got {text!r}") from None
    if len(values) not in (1, 4):
        raise InputError(f"{flag} takes 1 or 4 numbers (m, rad), got {text!r}")
    return values
