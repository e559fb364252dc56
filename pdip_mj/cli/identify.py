"""``pdip-mj identify``: the rig's parameters from its logs (`pdip_mj.identify`), written as ``params.json`` (the
fitted plant, for ``--params`` and ``--design-params``), ``identification.json`` (intervals, correlations,
residuals, what is not identifiable) and ``heldout.png`` (the fitted model over the held-out windows)."""

from __future__ import annotations

import argparse
from typing import Any

from pdip_mj import identification
from pdip_mj.params import Params

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """The ``identify`` subcommand."""
    parser = sub.add_parser(
        "identify", help="fit the rig's masses, spring, frictions and input delay to its logs",
        description="Fits the plant to logs of a rig (a CSV with the columns t,u1,u2,x1,theta1,x2,theta2 in s, N, "
                    "m, rad, or a pdip-mj trajectory.csv) by multiple shooting over short windows on MuJoCo's "
                    "batched rollouts; writes params.json, identification.json and heldout.png into --out. See "
                    "docs/identify.md.")
    parser.add_argument("logs", nargs="+", metavar="LOG", help="a log CSV (several: one rate, fitted together)")
    others = [name for name in identification.PARAMETERS if name not in identification.DEFAULT_FIT]
    parser.add_argument("--fit", default=",".join(identification.DEFAULT_FIT),
                        help=f"the parameters to fit, comma-separated (default %(default)s; also {', '.join(others)})")
    parser.add_argument("--params", metavar="START.json",
                        help="the start, and the value of every parameter not fitted (a params.json; default "
                             "Table I)")
    parser.add_argument("--input-delay", type=float, metavar="S",
                        help="the delay's start if it is fitted (default 0.025), else its value (default 0), s")
    parser.add_argument("--holdout", type=float, metavar="S",
                        help="seconds at the end of each log kept out of the fit and predicted (default a sixth, in "
                             "whole windows; 0: none)")
    parser.add_argument("--window", type=float, default=1.0, metavar="S",
                        help="seconds per shooting window (default %(default)g)")
    parser.add_argument("--max-delay", type=float, default=0.1, metavar="S",
                        help="the longest input delay searched, s (default %(default)g)")
    parser.add_argument("--threads", type=int, default=2, help="rollout threads (default %(default)s)")
    parser.add_argument("--out", required=True, help="output folder (new, or one an identification wrote)")
    parser.add_argument("--quiet", action="store_true", help="no progress")
    parser.set_defaults(run=_identify)


def _identify(args: argparse.Namespace) -> int:
    out = identification.check_folder(args.out)
    start = None if args.params is None else Params.from_file(args.params)
    result = identification.identify(args.logs, fit=args.fit, params=start, input_delay=args.input_delay,
                                     holdout=args.holdout, window=args.window, max_delay=args.max_delay,
                                     threads=args.threads, progress=not args.quiet)
    written = identification.write(result, out)
    print(result.summary())
    for path in written:
        print(f"  wrote {path}")
    print(f"  use it: pdip-mj simulate --controller ofmpc {result.rig_flags(out / 'params.json')}")
    return 0
