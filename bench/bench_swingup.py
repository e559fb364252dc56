"""The swing-up (`controllers.make("swingup")`) over 100 seeds per case, its step times, and the choices behind
its switch.  Run: ``.venv/bin/python bench/bench_swingup.py [SEEDS]`` (default 100; about 3 min on 2 cores).

All runs: the ``swingup`` task (hanging start, θ_j = π + 0.01 N(0, 1), the rest 0.01 N(0, 1)), full state,
10 s unless said.  "settled": `Trajectory.settling_time` (1 cm / 0.01 rad, angles modulo 2π) before the end;
"caught": the first sample with both |wrap θ_j| ≤ `pdip_mj.tasks.CATCH_ANGLE`; "fell": the task's rule
(`Trajectory.fell_at`: past horizontal after a catch, which a run that passes the catch region without a
feasible catch and is caught on a later swing does too).

1. Step times (``Diagnostics.solve_time``, the whole step), 20 seeds: median and p99 while pumping, at the
   switch step (two balancer steps: the priming one and its own), over the catch (the first 1 s of
   balancing, the switch included) and balancing after it.  Floor: ≤ 1 ms median while pumping and over the
   catch.
2. Cases: the nominal plant; M1, M2, m1, m2, ks each ±10 % (uniform per seed, as the tests); ±2.5 N
   (``Params(u_max=2.5)`` for plant and design, 10 s and 20 s); starts 10× larger (hanging + 0.1 N(0, 1),
   masses ±10 %, 20 s); T_s = 0.02 s; a constant 0.5 N push on either cart (15 s, mean goal error over the
   last 2 s).
3. The switch: primed (the default: the balancer sees x̂(k−1) first, then its u(k−1) is the applied input)
   against a plain reset (the balancer's first step at x̂(k), u(k−1) = 0, Δx̂ = 0), and handing over at the
   first step in the catch region even if the balancer falls back; the balancer's weight `BALANCER_Q` against
   the NMPC's own (``balancer_options={}``).
"""

import statistics
import sys
import time

import dm_env
import numpy as np

import pdip_mj
from pdip_mj import Disturbance, Params, controllers
from pdip_mj.controllers.base import Diagnostics
from pdip_mj.controllers.swingup import SwingUp
from pdip_mj.tasks import CATCH_ANGLE

MASSES = ("M1", "M2", "m1", "m2")


class PlainReset(SwingUp):
    """At the switch, the balancer reset at x̂(k) itself: its first step takes the plant at rest with u(k−1) = 0."""

    def _balance(self, x_hat, catching):
        if not catching:
            return super()._balance(x_hat, catching)
        u = np.asarray(self.balancer(self._time_step(x_hat, dm_env.StepType.FIRST)), dtype=float)
        inner = self.balancer.diagnostics
        if inner.fallback is not None:
            return self._pump(x_hat)
        self.mode = "balance"
        return u, Diagnostics(0.0, inner.iterations, inner.status, inner.fallback, mode="balance")


class NoWait(SwingUp):
    """Primed, but handing over at the first step in the catch region whatever the balancer's step did."""

    def _balance(self, x_hat, catching):
        if catching:
            self.balancer(self._time_step(self._x_prev if self._x_prev is not None else x_hat,
                                          dm_env.StepType.FIRST))
            self.balancer.u_prev = self.u_prev.copy()
        u = np.asarray(self.balancer(self._time_step(x_hat, dm_env.StepType.MID)), dtype=float)
        inner = self.balancer.diagnostics
        self.mode = "balance"
        return u, Diagnostics(0.0, inner.iterations, inner.status, inner.fallback, mode="balance")


def mismatched(seed, p=None, keys=MASSES + ("ks",)):
    """The tests' draw: each of ``keys`` ±10 %, uniform, from ``default_rng(seed)``."""
    rng, p = np.random.default_rng(seed), p or Params()
    return p.replace(**{k: getattr(p, k) * rng.uniform(0.9, 1.1) for k in keys})


def caught_at(tr):
    inside = np.flatnonzero(np.abs(tr.goal_error[:, [1, 3]]).max(axis=1) <= CATCH_ANGLE)
    return float(tr.t[inside[0]]) if inside.size else None


def run(seed, controller, duration=10.0, **facts):
    return pdip_mj.simulate(controller, facts.pop("initial_state", None), duration, task="swingup", seed=seed,
                            **facts)


def step_times(seeds=20):
    groups = {"pump": [], "switch": [], "catch": [], "balance": []}
    controller = controllers.make("swingup")
    for seed in range(seeds):
        tr = run(seed, controller)
        mode = np.array(tr.mode)
        switch = int(np.argmax(mode == "balance"))
        catch = slice(switch, switch + int(round(1.0 / tr.Ts)))
        groups["pump"] += tr.solve_time[mode == "pump"].tolist()
        groups["switch"].append(tr.solve_time[switch])
        groups["catch"] += tr.solve_time[catch].tolist()
        groups["balance"] += tr.solve_time[catch.stop:].tolist()
    print(f"1. step times over {seeds} seeds, µs (median / p99):")
    for name, values in groups.items():
        v = np.array(values) * 1e6
        print(f"   {name:7s} {np.median(v):7.0f} / {np.percentile(v, 99):7.0f}   ({len(v)} steps)")


def med(values):
    return statistics.median(values) if values else float("nan")


def summary(name, runs, duration=10.0):
    settled = [tr.settling_time() for tr in runs]
    ok = [t for t in settled if t is not None and t < duration]
    caught = [caught_at(tr) for tr in runs]
    caught_ok = [c for c in caught if c is not None]
    max_x = max(np.abs(tr.x[:, [0, 2]]).max() for tr in runs)
    max_u = max(np.abs(tr.u).max() for tr in runs)
    fell = sum(tr.fell_at is not None for tr in runs)
    print(f"   {name:48s} settled {len(ok):3d}/{len(runs)}  caught median {med(caught_ok):5.2f} worst "
          f"{max(caught_ok, default=float('nan')):5.2f} s  settled median {med(ok):5.2f} worst "
          f"{max(ok, default=float('nan')):5.2f} s  max|x| {max_x:.2f} m  max|u| {max_u:.2f} N  fell {fell}")
    return len(ok)


def cases(seeds):
    print(f"2. cases, seeds 0..{seeds - 1}:")
    make = controllers.make
    summary("nominal", [run(s, make("swingup")) for s in range(seeds)])
    summary("M1, M2, m1, m2, ks ±10 %", [run(s, make("swingup"), params=mismatched(s)) for s in range(seeds)])
    weak = Params(u_max=2.5)
    runs = [run(s, make("swingup", params=weak), 20.0, params=weak) for s in range(seeds)]
    print(f"   {'±2.5 N: settled within 10 s':48s} "
          f"{sum(t is not None and t < 10.0 for t in (tr.settling_time() for tr in runs)):3d}/{seeds}")
    summary("±2.5 N, 20 s", runs, 20.0)
    big = []
    for s in range(seeds):
        rng = np.random.default_rng(10_000 + s)
        x0 = 0.1 * rng.standard_normal(8)
        x0[[1, 3]] += np.pi
        big.append(run(s, make("swingup"), 20.0, initial_state=x0, params=mismatched(s, keys=MASSES)))
    summary("start 10x larger, masses ±10 %, 20 s", big, 20.0)
    print(f"   {'  of those, seeds 0..49':48s} "
          f"{sum(t is not None and t < 20.0 for t in (tr.settling_time() for tr in big[:50])):3d}/50")
    summary("Ts = 0.02 s", [run(s, make("swingup", Ts=0.02)) for s in range(seeds)])
    summary("Ts = 0.02 s, ±10 %", [run(s, make("swingup", Ts=0.02), params=mismatched(s)) for s in range(seeds)])
    for push in ((0.5, 0, 0, 0), (0, 0, 0.5, 0)):
        offsets = [np.abs(tr.goal_error[tr.t >= 13.0].mean(axis=0)).max()
                   for tr in (run(s, make("swingup"), 15.0, disturbance=Disturbance(push)) for s in range(20))]
        print(f"   {f'0.5 N on cart {1 if push[0] else 2}, seeds 0..19, 15 s':48s} worst offset {max(offsets):.1e}")


def switch_choices(seeds):
    print(f"3. the switch, seeds 0..{seeds - 1} (nominal | ±10 %):")
    variants = {"primed, waits for a solution": lambda: controllers.make("swingup"),
                "plain reset": lambda: PlainReset(), "primed, no wait": lambda: NoWait(),
                "NMPC's own Q": lambda: controllers.make("swingup", balancer_options={})}
    for name, make in variants.items():
        summary(f"{name}, nominal", [run(s, make()) for s in range(seeds)])
        summary(f"{name}, ±10 %", [run(s, make(), params=mismatched(s)) for s in range(seeds)])


def main(seeds=100):
    start = time.perf_counter()
    step_times()  # first, in a quiet process
    cases(seeds)
    switch_choices(seeds)
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
