"""``pdip-mj score``: a controller's scorecard (`pdip_mj.scorecard`); ``pdip-mj leaderboard``: every built-in
controller's (`pdip_mj.scorecard.leaderboard`)."""

from __future__ import annotations

import argparse
import pathlib
import warnings
from typing import Any

from pdip_mj import controllers
from pdip_mj.cli.common import check_preset_given_once, controller_options, options_of
from pdip_mj.controllers.observers import OBSERVERS
from pdip_mj.errors import InputError
from pdip_mj.scorecard import QUICK, STANDARD, Entry, Scorecard, leaderboard, score_many
from pdip_mj.scorecard.protocol import PROTOCOL_VERSION, TASKS
from pdip_mj.sweep import MAX_JOBS

__all__ = ["add_parsers", "entries_of"]


def add_parsers(sub: Any) -> None:
    """The ``score`` and ``leaderboard`` subcommands."""
    sc = sub.add_parser("score", help="a controller's scorecard: performance and robustness scores by a fixed protocol",
                        description="Scores each controller by the scorecard protocol (pdip_mj.scorecard, version "
                                    f"{PROTOCOL_VERSION}) on --task; writes scores.json, scores.csv, runs.csv and "
                                    "score.png into --out (one folder per controller when several). Rerunning the "
                                    "same command resumes.")
    sc.add_argument("controllers", metavar="CONTROLLER[,CONTROLLER...]",
                    help="registered names or module:Class plug-ins (the module importable: installed, or on "
                         "PYTHONPATH), comma-separated")
    sc.add_argument("--task", required=True, choices=list(TASKS), help="the task the card is made for")
    sc.add_argument("--preset", metavar="NAME", help="a named configuration of each controller (e.g. paper, robust)")
    sc.add_argument("--option", action="append", metavar="NAME=VALUE",
                    help="a controller option, e.g. N=20, or CONTROLLER.NAME=VALUE for one of several (repeatable)")
    sc.add_argument("--observer", choices=list(OBSERVERS), help="state estimate (default: the controller's, or the "
                                                                 "preset's)")
    sc.add_argument("--observer-option", action="append", metavar="NAME=VALUE", help="an observer option (repeatable)")
    _add_running(sc)
    sc.set_defaults(run=_score)
    lb = sub.add_parser("leaderboard", help="every built-in controller's scorecard with its presets, on both tasks, "
                                            "ranked",
                        description=leaderboard.__doc__.split("\n\n")[0] if leaderboard.__doc__ else None)
    _add_running(lb)
    lb.set_defaults(run=_leaderboard)


def _add_running(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="the folder of the card(s) (reused: only missing runs are "
                                                     "computed)")
    parser.add_argument("--jobs", type=int, help=f"local worker processes, at most {MAX_JOBS} (default 1)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://host:8786, instead of "
                                                               "--jobs")
    parser.add_argument("--quick", action="store_true",
                        help=f"a first look: {QUICK.steps} values per robustness criterion, {QUICK.random_starts} "
                             f"random start, model parameters {','.join(QUICK.parameters)} (the card is marked as "
                             "not the standard protocol, and joins no leaderboard)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def entries_of(args: argparse.Namespace) -> list[Entry]:
    """The `Entry` of each controller a ``score`` command names, every input checked."""
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    if not names:
        raise InputError("pdip-mj score: name a controller, e.g. ofmpc or mymodule:MyController")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"controller(s) {', '.join(twice)} named twice")
    shared, own = controller_options(args.option, "--option", names, lambda n: controllers.describe(n)[1])
    check_preset_given_once(args.preset, shared, own)
    observer_options = options_of(args.observer_option, "--observer-option") or None
    return [Entry(name, args.preset, {**shared, **own.get(name, {})}, args.observer, observer_options)
            for name in names]


def _jobs(args: argparse.Namespace) -> int:
    if args.scheduler and args.jobs is not None:
        raise InputError("--scheduler runs the card on a Dask cluster's workers, --jobs on local ones: give one")
    return 1 if args.jobs is None else args.jobs


def _score(args: argparse.Namespace) -> int:
    entries = entries_of(args)
    jobs = _jobs(args)
    out = pathlib.Path(args.out)
    protocol = QUICK if args.quick else STANDARD
    if len(entries) == 1:
        plan = [(entries[0], args.task, out)]
        parent = None
    else:
        plan = [(e, args.task, out / e.folder) for e in entries]
        parent = (out, {"kind": "scorecards", "task": args.task, "cards": [e.text for e in entries]})
    cards = score_many(plan, jobs, args.scheduler, not args.quiet, protocol, parent=parent)
    for (entry, _, folder), card in zip(plan, cards):
        _report(card, entry.text, folder)
    return 0


def _report(card: Scorecard, text: str, folder: pathlib.Path) -> None:
    if card.errors:
        first = card.error_texts[0][0] if card.error_texts else ""
        warnings.warn(f"{text}: {card.errors} of {card.runs} runs raised or returned NaN, counted as failures "
                      f"(first: {first})", stacklevel=2)
    scores = card.scores()
    print(f"{text} on {card.task}: overall {scores['overall']:.3f} (performance {scores['performance']:.3f}, "
          f"robustness {scores['robustness']:.3f})" + ("" if card.standard else " [not the standard protocol]"))
    print("  " + ", ".join(f"{name.replace('_', ' ')} {value:.3f}" for name, value in scores.items()
                           if name not in ("overall", "performance", "robustness")))
    print(f"  wrote {folder}/scores.json, scores.csv, runs.csv, score.png")


def _leaderboard(args: argparse.Namespace) -> int:
    jobs = _jobs(args)
    board = leaderboard.build(args.out, jobs, args.scheduler, not args.quiet, QUICK if args.quick else STANDARD)
    for task, rows in board["tasks"].items():
        print(f"{task}:")
        for row in rows:
            card = Scorecard.from_dict(row["card"])
            print(f"  {row['rank']}. {row['entry']}: overall {card.overall:.3f} (performance {card.performance:.3f}, "
                  f"robustness {card.robustness:.3f})")
    print(f"  wrote {args.out}/leaderboard.md, {', '.join(f'leaderboard_{t}.png' for t in board['tasks'])}, "
          "leaderboard.json, and each entry's card in <task>/<entry>/")
    return 0
