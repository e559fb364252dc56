"""What a scorecard costs: the standard balance card (1018 runs, 975 distinct) of each controller given, timed
from nothing (a fresh folder) with ``--jobs`` local workers, as ``pdip-mj score`` makes it.

Run: ``.venv/bin/python bench/bench_score.py [--jobs 2] [CONTROLLER:PRESET ...]`` (default the robust OfMPC, NMPC
and LQR; about 5 min on 2 cores).  Printed: each card's wall time, its runs' summed simulation time (what one core
would take) and its overall score; the budget is the OfMPC's card within 5 min on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import tempfile
import time

import pdip_mj

#: The time budget of the OfMPC's balance card, s.
FLOOR_S = 300.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("entries", nargs="*", default=["ofmpc:robust", "nmpc:robust", "lqr:robust"])
    args = parser.parse_args()
    for text in args.entries:
        name, _, preset = text.partition(":")
        with tempfile.TemporaryDirectory() as folder:
            out = pathlib.Path(folder) / "card"
            start = time.perf_counter()
            card = pdip_mj.score(name, "balance", preset=preset or None, out=out, jobs=args.jobs)
            wall = time.perf_counter() - start
            simulated = sum(json.loads(line)["wall_s"] for line in (out / "runs.jsonl").read_text().splitlines())
        floor = f" (floor {FLOOR_S:.0f} s: {'met' if wall <= FLOOR_S else 'MISSED'})" if name == "ofmpc" else ""
        print(f"{text:14s} {card.runs} runs: {wall:6.1f} s with --jobs {args.jobs}{floor}; the runs' own time "
              f"{simulated:6.1f} s; overall {card.overall:.3f}")


if __name__ == "__main__":
    main()
