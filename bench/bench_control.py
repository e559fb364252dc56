"""Speed of the control loop (issue floors: OfMPC step <= 100 us median; 10 s run >= 100x real time).

Run: ``.venv/bin/python bench/bench_control.py``.  Machines here are shared and noisy, so each number is
reported beside a reference measured in the same run: bare MuJoCo stepping of the same 10 s of physics
(``mj_step`` in one call), which the closed loop can never beat.
"""

import statistics
import time

import mujoco
import numpy as np

import pdip_mj
from pdip_mj import controllers, paper


def bare_physics_seconds(duration=10.0) -> float:
    model = pdip_mj.build_model()
    data = mujoco.MjData(model)
    data.qpos[:] = paper.X_BARBAR[:4]
    start = time.perf_counter()
    mujoco.mj_step(model, data, int(round(duration / model.opt.timestep)))
    return time.perf_counter() - start


def closed_loop(name: str, x0, repeats: int = 5, **options):
    walls, steps = [], []
    for _ in range(repeats):
        controller = controllers.make(name, **options)
        start = time.perf_counter()
        tr = pdip_mj.simulate(controller, x0, 10.0)
        walls.append(time.perf_counter() - start)
        steps.extend(tr.solve_time[1:])  # the first step is the cold start
    return statistics.median(walls), np.array(steps)


def main():
    reference = statistics.median(bare_physics_seconds() for _ in range(5))
    print(f"reference: bare MuJoCo, 10 s of physics (4000 RK4 steps): {reference * 1e3:.1f} ms "
          f"= {10 / reference:.0f}x real time")
    print(f"{'run':32s} {'wall':>8s} {'x real time':>12s} {'/ reference':>12s} {'step median':>12s} {'p99':>8s}")
    for name, x0, options in (("ofmpc", paper.X_BAR, {}), ("ofmpc", paper.X_BARBAR, {}),
                              ("ofmpc", paper.X_BARBAR, {"observer": "kalman"}), ("lqr", paper.X_BARBAR, {})):
        wall, steps = closed_loop(name, x0, **options)
        label = f"{name}{'+kalman' if options else ''} from {'x̿' if x0 is paper.X_BARBAR else 'x̄'}"
        print(f"{label:32s} {wall * 1e3:6.1f}ms {10 / wall:11.0f}x {wall / reference:11.1f}x "
              f"{np.median(steps) * 1e6:9.1f} us {np.percentile(steps, 99) * 1e6:6.0f}us")


if __name__ == "__main__":
    main()
