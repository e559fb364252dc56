"""What the rig's effects cost: `pdip_mj.simulate` of 10 s from x̿ under the OfMPC on the ideal plant, with the
delay and lag only, and with the whole ``typical`` bundle (`pdip_mj.rig.RIGS`), interleaved in one process.

Run: ``.venv/bin/python bench/bench_rig.py [--rounds R]`` (default 15, about 30 s).  The controller is told
nothing in every case (the same controller code), so only the plant's stepping differs.  Printed: each case's
median wall time and its ratio to the ideal plant's (the budget: the bundle within 1.15×); the ideal
plant against the code before the effects is ``bench/bench_versions.py COMMIT`` (within 1.05×).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import pdip_mj
from pdip_mj import Run, paper
from pdip_mj.rig import RIGS

CASES = {"ideal": {}, "delay + lag": {"input_delay": 0.01, "actuator_tau": 0.02},
         "typical rig": dataclasses.asdict(RIGS["typical"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=15)
    rounds = parser.parse_args().rounds
    base = Run("ofmpc", initial_state=tuple(paper.X_BARBAR), duration=10.0)
    policy = base.make_controller()
    runs = {name: base.replace(**effects) for name, effects in CASES.items()}
    for run in runs.values():  # warm-up: the physics cache, the controller's first solves
        pdip_mj.simulate(run, policy=policy)
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(rounds):
        for name, run in runs.items():
            start = time.perf_counter()
            pdip_mj.simulate(run, policy=policy)
            times[name].append(time.perf_counter() - start)
    ideal = statistics.median(times["ideal"])
    print(f"simulate, OfMPC, 10 s from x̿, median of {rounds} interleaved rounds")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"  {name:12s} {1e3 * median:7.1f} ms  {median / ideal:5.3f}× the ideal plant")


if __name__ == "__main__":
    main()
