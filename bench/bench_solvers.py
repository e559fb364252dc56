"""The QP backends side by side: fallbacks from hard starts, long horizons, and step times.

Run: ``.venv/bin/python bench/bench_solvers.py`` (about 3 min).  Starts: 500 random ones in |x_j| ≤ 0.9,
|θ_j| ≤ 0.15, |ẋ_j| ≤ 0.6, |θ̇_j| ≤ 0.5, and 120 with both carts at ±0.9 m heading outward at 0.6 m/s
(most cannot be saved within ±5 N: this measures the solvers, not the balance), 3 s each.
"""

import time
import warnings

import pdip_mj
from pdip_mj import controllers, paper
from pdip_mj.controllers.mpc_qp import PAPER_LAW_HORIZON, REFUSED_HORIZON
from pdip_mj.scenarios import stress_starts


def fallbacks(x0s, **options):
    count = steps = 0
    for x0 in x0s:
        tr = pdip_mj.simulate(controllers.make("ofmpc", **options), x0, duration=3.0)
        count, steps = count + tr.summary()["fallback_count"], steps + len(tr.u)
    return count, steps


def main():
    both = stress_starts(500, 120)
    random_starts, rail_starts = both[:500], both[500:]
    print("fallback steps / steps, 3 s runs:")
    for label, options in (("exact (default)", {}), ("OSQP", {"solver": "osqp"})):
        for name, x0s in (("500 random starts", random_starts), ("120 rail starts", rail_starts)):
            t0 = time.perf_counter()
            count, steps = fallbacks(x0s, **options)
            print(f"  {label:16s} {name:18s} {count:5d} / {steps}  ({time.perf_counter() - t0:.0f} s)")
    print("\nlong horizons from x̿, 10 s:")
    for N, Nu in ((10, 3), (50, 10), (100, 20)):
        for solver in ("exact", "osqp"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                c = controllers.make("ofmpc", N=N, Nu=Nu, solver=solver)
            tr = pdip_mj.simulate(c, paper.X_BARBAR, 10.0)
            s = tr.summary()
            settle = "never" if s["settling_time_s"] is None else f"{s['settling_time_s']:.2f} s"
            print(f"  N={N:3d} Nu={Nu:2d} tail={c.tail:4s} cond {c.condition_number:8.2e} {solver:5s}: "
                  f"settles {settle}, fallbacks {s['fallback_count']:3d}, "
                  f"step median {s['solve_time_us']['median']:6.0f} us")
    print("\nthe paper's law's QP Hessian, condition number by horizon N·Ts (tail=None takes it up to "
          f"{PAPER_LAW_HORIZON:g} s; tail='zero' is refused beyond {REFUSED_HORIZON:g} s):")
    for Ts, N in ((0.05, 10), (0.025, 20), (0.1, 10), (0.05, 20), (0.125, 10), (0.05, 30), (0.15, 10), (0.05, 40),
                  (0.125, 20), (0.05, 50)):
        c = controllers.make("ofmpc", N=N, Ts=Ts, tail="zero")
        print(f"  N·Ts = {N * Ts:4.2f} s (N={N:2d}, Ts={Ts:5.3f} s): {c.condition_number:8.2e}")


if __name__ == "__main__":
    main()
