"""Speed of the control loop, each number beside a floor and a reference measured in the same run (the
machines are shared and noisy), variants interleaved.  Run: ``make bench`` or
``.venv/bin/python bench/bench_control.py`` (about 1 min).

Reference: the bare physics loop, ``mujoco.mj_step(model, data, nstep=T_s / 2.5 ms)`` once per control step
for 10 s, the same model and integrator, which no closed loop can beat.  The controller steps are timed
whole, as the caller sees them (the BLAS thread setting, estimate, QP, solve, fallback, bookkeeping), in
10 s runs from x̿ (the first step, which builds the solver, left out), twice: on a quiet machine and beside a
busy process (a Python busy loop the bench starts, one core of the two).  Floors:

* ``pdip_mj.simulate``, 10 s OfMPC (exact backend) from x̿: ≤ 1.2× the reference;
* stepping the dm_control environment by hand with the same controller: ≤ 1.5×;
* a step or a gust disturbance: ≤ 1.1× the same run without one;
* the whole OfMPC step: median ≤ 25 µs (exact), ≤ 60 µs (OSQP); p99 ≤ 5× the median;
* the NMPC step (N = 30, N_u = 8): median ≤ 150 µs, p99 ≤ 400 µs, quiet and busy; a 10 s run's steps
  ≥ 250× real time (10 s / 200 medians); with the real-time-iteration split (``nmpc-rti``) the feedback
  latency (measurement to input, `Diagnostics.feedback_time`) median ≤ 30 µs;
* BLAS threads: the NMPC step with the default thread setting beside the busy process within 1.3× of the
  same step under ``threadpoolctl.threadpool_limits(1)``; shown beside it, the same with the package's
  one-thread guard switched off (the problem it fixes), and what the guard costs a step;
* ``controllers.make("ofmpc")`` ≤ 3 ms (quiet and busy), ``pdip_mj.load()`` ≤ 4 ms.

For scale, acados solves a 4-state pendulum-on-cart NMPC at N = 40 in 568 µs a step.
"""

import contextlib
import os
import platform
import statistics
import subprocess
import sys
import time

import mujoco
import numpy as np
from bench_json import write
from threadpoolctl import threadpool_limits

import pdip_mj
from pdip_mj import Disturbance, controllers, paper
from pdip_mj.controllers import base as controller_base
from pdip_mj.controllers.blas_threads import one_blas_thread
from pdip_mj.params import control_substeps

DURATION, REPEATS = 10.0, 7
STEPS = int(round(DURATION / pdip_mj.CONTROL_TIMESTEP))


def bare_physics() -> float:
    model = pdip_mj.build_model()
    data = mujoco.MjData(model)
    data.qpos[:] = paper.X_BARBAR[:4]
    start = time.perf_counter()
    substeps = control_substeps(pdip_mj.CONTROL_TIMESTEP)
    for _ in range(STEPS):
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


@contextlib.contextmanager
def busy_process():
    """A competing process for the block's duration: a Python busy loop on one core (killed after)."""
    process = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)  # let it start spinning
        yield process
    finally:
        process.kill()
        process.wait()


class Timed:
    """A controller as a policy that records, for each call, its whole wall time and its feedback time."""

    def __init__(self, controller):
        self.controller, self.name, self.label = controller, controller.name, controller.label
        self.calls, self.feedback = [], []

    @property
    def diagnostics(self):
        return self.controller.diagnostics

    def reset(self):
        self.controller.reset()

    def __call__(self, time_step):
        start = time.perf_counter()
        action = self.controller(time_step)
        self.calls.append(time.perf_counter() - start)
        self.feedback.append(getattr(self.controller.diagnostics, "feedback_time", None))
        return action


class Variant:
    """One way of running a controller: its timed 10 s runs accumulate over the interleaved repeats."""

    def __init__(self, name, threads=None, guard=True, **options):
        self.timed = Timed(controllers.make(name, **options))
        self.threads, self.guard = threads, guard
        self.walls = []

    def run(self):
        before = (len(self.timed.calls), len(self.timed.feedback))
        with contextlib.ExitStack() as stack:
            if self.threads is not None:  # the user's own setting
                stack.enter_context(threadpool_limits(limits=self.threads, user_api="blas"))
            if not self.guard:  # the package's one-thread guard off: what the steps cost without it
                previous = controller_base.one_blas_thread
                controller_base.one_blas_thread = contextlib.nullcontext()
                stack.callback(setattr, controller_base, "one_blas_thread", previous)
            start = time.perf_counter()
            pdip_mj.simulate(self.timed, paper.X_BARBAR, DURATION)
            self.walls.append(time.perf_counter() - start)
        for series, first in zip((self.timed.calls, self.timed.feedback), before):
            del series[first]  # the first step builds the solver

    def stats(self):
        calls, feedback = np.array(self.timed.calls), np.array(self.timed.feedback)
        return {"median": np.median(calls), "p99": np.percentile(calls, 99), "feedback": np.median(feedback),
                "wall": statistics.median(self.walls)}


VARIANTS = {"OfMPC exact": ("ofmpc", {}), "OfMPC osqp": ("ofmpc", {"solver": "osqp"}),
            "NMPC": ("nmpc", {}), "NMPC, threadpool_limits(1)": ("nmpc", {"threads": 1}),
            "NMPC, guard off": ("nmpc", {"guard": False}), "NMPC-RTI": ("nmpc-rti", {})}


def controller_steps() -> dict:
    """{condition: {variant: stats}} for the quiet machine and beside the busy process."""
    results = {}
    for condition in ("quiet", "busy"):
        with busy_process() if condition == "busy" else contextlib.nullcontext():
            variants = {label: Variant(name, **options) for label, (name, options) in VARIANTS.items()}
            for _ in range(REPEATS):  # interleaved, so that load changes hit every variant alike
                for variant in variants.values():
                    variant.run()
            results[condition] = {label: variant.stats() for label, variant in variants.items()}
    return results


def construction(build, n: int = 30) -> float:
    build()  # imports and caches warm
    values = []
    for _ in range(n):
        start = time.perf_counter()
        build()
        values.append(time.perf_counter() - start)
    return statistics.median(values)


def guard_cost(n: int = 20000) -> float:
    """Median over batches of one ``with one_blas_thread:`` around nothing, s."""
    def batch():
        start = time.perf_counter()
        for _ in range(n):
            with one_blas_thread:
                pass
        return (time.perf_counter() - start) / n
    return statistics.median(batch() for _ in range(7))


def verdict(ok: bool) -> str:
    return "ok" if ok else "MISSED"


def main():
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, mujoco {mujoco.__version__}, load average "
          f"{os.getloadavg()[0]:.2f} (1 min) at the start")
    mpc = controllers.make("ofmpc")
    step = Disturbance((0.5, 0, 0, 0), "step", start=2.0)
    gust = Disturbance((1.0, 0.02, 1.0, 0.02), "gust", start=1.0, duration=1.0)
    variants = {"bare physics (reference)": bare_physics,
                "simulate, OfMPC exact": lambda: run_simulate(mpc),
                "simulate, OfMPC exact, step push": lambda: run_simulate(mpc, disturbance=step),
                "simulate, OfMPC exact, gust": lambda: run_simulate(mpc, disturbance=gust),
                "dm_control env by hand, OfMPC exact": lambda: run_by_hand(mpc)}
    floors = {"simulate, OfMPC exact": 1.2, "dm_control env by hand, OfMPC exact": 1.5}
    walls = {name: [] for name in variants}
    for _ in range(REPEATS):
        for name, run in variants.items():
            walls[name].append(run())
    median = {name: statistics.median(values) for name, values in walls.items()}
    reference = median["bare physics (reference)"]
    plain = median["simulate, OfMPC exact"]
    print(f"\n10 s from x̿ ({STEPS} control steps), median of {REPEATS}:")
    print(f"{'run':40s} {'wall':>9s} {'x real time':>12s} {'/ reference':>12s} {'floor':>7s} "
          f"{'/ no disturbance':>17s} {'floor':>6s}")
    loop_rows = []
    for name, wall in median.items():
        ratio = wall / reference
        loop_rows.append([name, f"{wall * 1e3:.1f} ms", f"{DURATION / wall:.0f}×", f"{ratio:.2f}×",
                          f"≤ {floors[name]:g}×" if name in floors else ""])
        floor = f"{floors[name]:5.1f}x {verdict(ratio <= floors[name]):6s}" if name in floors else " " * 14
        pushed = "push" in name or "gust" in name
        vs_plain = f"{wall / plain:16.2f}x {'1.1x':>5s} {verdict(wall / plain <= 1.1)}" if pushed else ""
        print(f"{name:40s} {wall * 1e3:7.1f}ms {DURATION / wall:11.0f}x {ratio:11.2f}x {floor}{vs_plain}")

    results = controller_steps()
    us = 1e6
    print(f"\nwhole controller step as the caller sees it, median of {REPEATS} interleaved 10 s runs "
          f"({REPEATS * (STEPS - 1)} steps):")
    print(f"{'':28s} {'condition':9s} {'median':>8s} {'p99':>8s} {'p99/med':>8s} {'feedback':>9s} "
          f"{'steps x real time':>18s} {'simulate wall':>14s}")
    step_rows = []
    for condition, table in results.items():
        for label, r in table.items():
            step_rows.append([label, condition, f"{r['median'] * us:.1f} µs", f"{r['p99'] * us:.1f} µs",
                              f"{r['feedback'] * us:.1f} µs", f"{DURATION / (STEPS * r['median']):.0f}×"])
            print(f"{label:28s} {condition:9s} {r['median'] * us:6.1f}us {r['p99'] * us:6.1f}us "
                  f"{r['p99'] / r['median']:7.1f}x {r['feedback'] * us:7.1f}us "
                  f"{DURATION / (STEPS * r['median']):17.0f}x {r['wall'] * 1e3:11.1f}ms")
    print("\nfloors (measured | floor):")
    for condition, table in results.items():
        ofmpc, osqp, nmpc, rti = (table[k] for k in ("OfMPC exact", "OfMPC osqp", "NMPC", "NMPC-RTI"))
        checks = [
            ("OfMPC exact median", ofmpc["median"] * us, 25, "us"),
            ("OfMPC exact p99 / median", ofmpc["p99"] / ofmpc["median"], 5, "x"),
            ("OfMPC osqp median", osqp["median"] * us, 60, "us"),
            ("OfMPC osqp p99 / median", osqp["p99"] / osqp["median"], 5, "x"),
            ("NMPC median", nmpc["median"] * us, 150, "us"),
            ("NMPC p99", nmpc["p99"] * us, 400, "us"),
            ("NMPC-RTI feedback median", rti["feedback"] * us, 30, "us"),
        ]
        for name, value, floor, unit in checks:
            print(f"  {condition:6s} {name:36s} {value:8.2f} {unit:2s} | <= {floor} {unit:2s}  "
                  f"{verdict(value <= floor)}")
        steps_rate = DURATION / (STEPS * nmpc["median"])
        print(f"  {condition:6s} {'NMPC 10 s run, steps x real time':36s} {steps_rate:8.0f} x  | >= 250 x   "
              f"{verdict(steps_rate >= 250)}")
        print(f"  {condition:6s} {'NMPC 10 s simulate x real time':36s} {DURATION / nmpc['wall']:8.0f} x  | "
              f"(physics and all; the bare physics alone: {DURATION / reference:.0f} x)")
    busy = results["busy"]
    ratio = busy["NMPC"]["median"] / busy["NMPC, threadpool_limits(1)"]["median"]
    off = busy["NMPC, guard off"]["median"] / busy["NMPC, threadpool_limits(1)"]["median"]
    print(f"  busy   {'NMPC default / threadpool_limits(1)':36s} {ratio:8.2f} x  | <= 1.3 x   {verdict(ratio <= 1.3)}")
    print(f"  busy   {'  (guard off / threadpool_limits(1))':36s} {off:8.2f} x  | (the problem it fixes)")
    cost = guard_cost()
    print(f"  the one-thread guard costs {cost * us:.2f} us a step (an enter and an exit, both BLAS libraries), "
          f"{cost / results['quiet']['OfMPC exact']['median']:.0%} of the OfMPC's quiet step")

    print("\nset-up per run, median of 30 (quiet | beside the busy process):")
    make_quiet, load_quiet = construction(lambda: controllers.make("ofmpc")), construction(pdip_mj.load)
    nmpc_quiet = construction(lambda: controllers.make("nmpc"), 10)
    with busy_process():
        make_busy, load_busy = construction(lambda: controllers.make("ofmpc")), construction(pdip_mj.load)
        nmpc_busy = construction(lambda: controllers.make("nmpc"), 10)
    print(f"  controllers.make('ofmpc'): {make_quiet * 1e3:5.2f} | {make_busy * 1e3:5.2f} ms  (floor 3 ms: "
          f"{verdict(max(make_quiet, make_busy) <= 3e-3)})")
    print(f"  controllers.make('nmpc'):  {nmpc_quiet * 1e3:5.2f} | {nmpc_busy * 1e3:5.2f} ms")
    print(f"  pdip_mj.load():            {load_quiet * 1e3:5.2f} | {load_busy * 1e3:5.2f} ms  (floor 4 ms: "
          f"{verdict(max(load_quiet, load_busy) <= 4e-3)})")
    setup_rows = [[what, f"{quiet * 1e3:.2f} ms", f"{busy * 1e3:.2f} ms"] for what, quiet, busy in (
        ("controllers.make('ofmpc')", make_quiet, make_busy), ("controllers.make('nmpc')", nmpc_quiet, nmpc_busy),
        ("pdip_mj.load()", load_quiet, load_busy))]
    write("control", "bench/bench_control.py", {
        "loop": {"headers": [f"10 s from x̿ ({STEPS} control steps), median of {REPEATS}", "wall", "× real time",
                             "/ bare physics", "floor"], "rows": loop_rows},
        "steps": {"headers": ["controller step", "machine", "median", "p99", "measurement to input",
                              "a 10 s run's steps, × real time"], "rows": step_rows},
        "setup": {"headers": ["building per run, median of 30", "quiet", "beside a busy process"],
                  "rows": setup_rows}})


if __name__ == "__main__":
    main()
