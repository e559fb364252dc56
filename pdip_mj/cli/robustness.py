"""``pdip-mj robustness``: the robustness report (`pdip_mj.robustness`)."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from pdip_mj import robustness

__all__ = ["add_parser"]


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
    rob.add_argument("--jobs", type=int, default=1, help="local worker processes (default 1)")
    rob.add_argument("--quiet", action="store_true", help="no progress bar")
    rob.set_defaults(run=_robustness)


def _robustness(args: argparse.Namespace) -> int:
    report = robustness.report_of(args)
    result = report.run(args.out, jobs=args.jobs, progress=not args.quiet)
    print(robustness.summary_table(result), end="")
    print(f"  wrote {args.out}/report.md and report.json")
    return 0
