"""Sweep throughput: runs per second with 1 and 2 workers, and one worker's cost per run
against calling `pdip_mj.simulate` for the same runs.  Run: ``.venv/bin/python bench/bench_sweep.py``.

The grid is θ1 × θ2 in ±0.3 rad, 15 × 15 = 225 runs of 8 s per controller (fallen runs stop early).
"""

import shutil
import statistics
import tempfile
import time

import pdip_mj
from pdip_mj import controllers
from pdip_mj.sweep import Sweep

AXES = ["theta1=-0.3:0.3:15", "theta2=-0.3:0.3:15"]


def sweep_seconds(name: str, jobs: int) -> float:
    folder = tempfile.mkdtemp()
    try:
        start = time.perf_counter()
        Sweep.build(name, AXES, duration=8.0).run(folder, jobs=jobs, progress=False)
        return time.perf_counter() - start
    finally:
        shutil.rmtree(folder)


def simulate_seconds(name: str) -> float:
    """The same runs as a user would write them: one simulate per run, a controller made for each."""
    rows = Sweep.build(name, AXES, duration=8.0).runs()
    start = time.perf_counter()
    for row in rows:
        run = row["run"]
        pdip_mj.simulate(controllers.make(name), run.initial_state, run.duration, stop_on_fall=True)
    return time.perf_counter() - start


def main():
    runs = 225
    print(f"{runs} runs of 8 s per controller (θ1 × θ2 in ±0.3 rad), median of 3:")
    for name in ("ofmpc", "lqr"):
        one = statistics.median(sweep_seconds(name, 1) for _ in range(3))
        two = statistics.median(sweep_seconds(name, 2) for _ in range(3))
        single = statistics.median(simulate_seconds(name) for _ in range(3))
        print(f"  {name:5s}: 1 worker {runs / one:6.0f} runs/s, 2 workers {runs / two:6.0f} runs/s "
              f"({one / two:.2f}x); 1 worker / simulate per run = {one / single:.2f}")


if __name__ == "__main__":
    main()
