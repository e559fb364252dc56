"""Speed of the control loop, each number beside a reference measured in the same run (the machines are
shared and noisy), variants interleaved.  Run: ``make bench`` or ``.venv/bin/python bench/bench_control.py``.

Reference: the bare physics loop, ``mujoco.mj_step(model, data, nstep=T_s / 2.5 ms)`` once per control step
for 10 s, the same model and integrator, which no closed loop can beat.  Floors:

* ``pdip_mj.simulate``, 10 s OfMPC (exact backend) from x̿: ≤ 1.2× the reference;
* stepping the dm_control environment by hand with the same controller: ≤ 1.5×;
* a step or a gust disturbance: ≤ 1.1× the same run without one;
* the whole OfMPC step: median ≤ 25 µs (exact), ≤ 60 µs (OSQP); p99 ≤ 5× the median; NMPC ≤ 1 ms;
* ``controllers.make("ofmpc")`` ≤ 3 ms, ``pdip_mj.load()`` ≤ 4 ms.
"""

import os
import platform
import statistics
import time

import mujoco
import numpy as np

import pdip_mj
from pdip_mj import Disturbance, controllers, paper
from pdip_mj.params import control_substeps

DURATION, REPEATS = 10.0, 7


def bare_physics() -> float:
    model = pdip_mj.build_model()
    data = mujoco.MjData(model)
    data.qpos[:] = paper.X_BARBAR[:4]
    start = time.perf_counter()
    substeps = control_substeps(pdip_mj.CONTROL_TIMESTEP)
    for _ in range(int(round(DURATION / pdip_mj.CONTROL_TIMESTEP))):
        mujoco.mj_step(model, data, substeps)
    return time.perf_counter() - start


def run_simulate(controller, **kwargs) -> float:
    start = time.perf_counter()
    pdip_mj.simulate(controller, paper.X_BARBAR, DURATION, **kwargs)
    return time.perf_counter() - start


def run_by_hand(controller) -> float:
    """What a dm_control user writes."""
    start = time.perf_counter()
    env = pdip_mj.load(task_kwargs={"initial_state": paper.X_BARBAR, "time_limit": DURATION})
    ts = env.reset()
    while not ts.last():
        ts = env.step(controller(ts))
    return time.perf_counter() - start


def step_times(name: str, **options) -> np.ndarray:
    controller = controllers.make(name, **options)
    times = []
    for _ in range(REPEATS):
        tr = pdip_mj.simulate(controller, paper.X_BARBAR, DURATION)
        times.extend(tr.solve_time[1:])
    return np.array(times)


def construction(build, n: int = 30) -> float:
    build()  # imports and caches warm
    values = []
    for _ in range(n):
        start = time.perf_counter()
        build()
        values.append(time.perf_counter() - start)
    return statistics.median(values)


def main():
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, mujoco {mujoco.__version__}")
    mpc = controllers.make("ofmpc")
    step = Disturbance((0.5, 0, 0, 0), "step", start=2.0)
    gust = Disturbance((1.0, 0.02, 1.0, 0.02), "gust", start=1.0, duration=1.0)
    variants = {"bare physics (reference)": bare_physics,
                "simulate, OfMPC exact": lambda: run_simulate(mpc),
                "simulate, OfMPC exact, step push": lambda: run_simulate(mpc, disturbance=step),
                "simulate, OfMPC exact, gust": lambda: run_simulate(mpc, disturbance=gust),
                "dm_control env by hand, OfMPC exact": lambda: run_by_hand(mpc)}
    walls = {name: [] for name in variants}
    for _ in range(REPEATS):  # interleaved, so that load changes hit every variant alike
        for name, run in variants.items():
            walls[name].append(run())
    median = {name: statistics.median(values) for name, values in walls.items()}
    reference = median["bare physics (reference)"]
    plain = median["simulate, OfMPC exact"]
    print(f"\n10 s from x̿ (200 control steps), median of {REPEATS}:")
    print(f"{'run':40s} {'wall':>9s} {'x real time':>12s} {'/ reference':>12s} {'/ no disturbance':>17s}")
    for name, wall in median.items():
        vs_plain = f"{wall / plain:16.2f}x" if "push" in name or "gust" in name else ""
        print(f"{name:40s} {wall * 1e3:7.1f}ms {DURATION / wall:11.0f}x {wall / reference:11.2f}x {vs_plain}")
    print("\nwhole controller step (estimate, QP data, solve, bookkeeping), after the first:")
    for label, name, options in (("OfMPC exact", "ofmpc", {}), ("OfMPC osqp", "ofmpc", {"solver": "osqp"}),
                                 ("NMPC (DAQP)", "nmpc", {})):
        t = step_times(name, **options)
        print(f"  {label:12s}: median {np.median(t) * 1e6:6.1f} us, p99 {np.percentile(t, 99) * 1e6:6.1f} us "
              f"({np.percentile(t, 99) / np.median(t):.1f}x the median); a 10 s run's steps take "
              f"{np.median(t) * 200:.3f} s")
    print("\nset-up per run, median of 30:")
    print(f"  controllers.make('ofmpc'): {construction(lambda: controllers.make('ofmpc')) * 1e3:.2f} ms")
    print(f"  pdip_mj.load():            {construction(pdip_mj.load) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
