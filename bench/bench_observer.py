"""The disturbance observer's floors over more noise seeds than the tests use (issue 9 §1).

Run: ``.venv/bin/python bench/bench_observer.py [SEEDS]`` (default 40; about 1 min per 10 seeds).  For each
case: how many runs fell (|θ| > π/2), and the worst |mean of an output over the last 2 s| of those that
did not, on the MuJoCo plant at 35 dB, 15 s runs.  The tests hold seeds 0–19 to 0 falls and ≤ 3e-3.
"""

import sys

import numpy as np

import pdip_mj
from pdip_mj import Disturbance, Params, controllers, paper


def main(seeds: int = 40):
    heavy = Params().scaled_masses(1.2)
    print(f"observer='disturbance', 35 dB, seeds 0-{seeds - 1}:")
    for x0_name, x0 in (("x̄", paper.X_BAR), ("x̿", paper.X_BARBAR)):
        for force, plant, start in ((0.5, None, 0.0), (1.0, None, 0.0), (0.5, heavy, 1.0)):
            for cart in (0, 1):
                magnitude = [0.0] * 4
                magnitude[2 * cart] = force
                push = Disturbance(tuple(magnitude), "step", start=start)
                falls, worst = 0, 0.0
                for seed in range(seeds):
                    tr = pdip_mj.simulate(controllers.make("ofmpc", observer="disturbance"), x0, duration=15,
                                          noise_snr_db=35, seed=seed, disturbance=push, params=plant)
                    if np.abs(tr.x[:, [1, 3]]).max() > np.pi / 2:
                        falls += 1
                    else:
                        worst = max(worst, np.abs(tr.y[tr.t >= 13.0].mean(axis=0)).max())
                label = f"{x0_name}, {force} N on cart {cart + 1}" + (", 1.2x masses from t = 1 s" if plant else "")
                print(f"  {label:46s} falls {falls:2d}/{seeds}, worst offset {worst:.2e}", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 40)
