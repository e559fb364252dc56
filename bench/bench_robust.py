"""The robust preset's floors that ``pdip-mj robustness`` does not cover.

Run: ``.venv/bin/python bench/bench_robust.py [SEEDS]`` (default 40; about 10 min on 2 shared cores).  Every run:
noisy measured positions only, the plant the MuJoCo model; a run falls when |θ| > π/2 or a cart leaves the rail.

1. The noise-seed tail, per robust controller: `bench_observer`'s cases (from x̄ and x̿: 0.5 N and 1 N on either
   cart from t = 0; every mass ×1.2 with 0.5 N from t = 1 s), 15 s at 35 dB, seeds 0..SEEDS−1: the falls and the
   worst |mean of an output over the last 2 s|.  Floors: 0 falls, ≤ 3e-3.
2. The NMPC with its observer: from x̄ and x̿ (Figs 6–9) at 35 dB over SEEDS seeds, the latest settling inside
   2 cm / 0.02 rad (floor: before 5 s); from x1 = 3 cm, x2 = −3 cm at 35 dB over 20 seeds, the falls (floor 0).
3. The antisymmetric plane (x1 = −x2 ∈ ±0.1 m × θ1 = −θ2 ∈ ±0.2 rad, 21 × 21, 8 s) with noise σ = 1.68 mm (35 dB
   at x̿; an SNR relative to each start would give the centre no noise), robust NMPC against robust OfMPC,
   stabilised inside 2 cm / 0.02 rad over the last 2 s (floor: the NMPC's area ≥ 3× the OfMPC's).  Folders
   under out/maps/robust_antisymmetric (resumed if rerun).
"""

import sys

import numpy as np
from bench_observer import PUSHES, pushed  # bench/ is on sys.path when this script runs
from threadpoolctl import threadpool_limits

import pdip_mj
from pdip_mj import controllers, paper
from pdip_mj.sweep import Sweep

BAND = 0.02
#: σ of the measurement noise of 35 dB at x̿, m and rad.
NOISE_STD = float(np.sqrt(np.mean(paper.X_BARBAR[:4] ** 2) / 10**3.5))


def fell(tr):
    return tr.fell_at is not None or tr.off_rails_at is not None or tr.diverged


def tail(name, seeds):
    c = controllers.make(name, preset="robust")
    falls, worst, runs = 0, 0.0, 0
    for x0 in (paper.X_BAR, paper.X_BARBAR):
        for force, heavy, start in PUSHES:
            for cart in (0, 1):
                for seed in range(seeds):
                    tr = pushed(c, x0, force, cart, heavy, start, seed)
                    runs += 1
                    if fell(tr):
                        falls += 1
                    else:
                        worst = max(worst, float(np.abs(tr.y[tr.t >= 13.0].mean(axis=0)).max()))
    return runs, falls, worst


def nmpc_starts(seeds):
    c = controllers.make("nmpc", preset="robust")
    latest, falls = 0.0, 0
    for x0 in (paper.X_BAR, paper.X_BARBAR):
        for seed in range(seeds):
            tr = pdip_mj.simulate(c, x0, duration=10, noise_snr_db=35, seed=seed)
            settled = tr.settling_time(np.full(4, BAND))
            latest = max(latest, np.inf if settled is None else settled)
    for seed in range(20):
        tr = pdip_mj.simulate(c, np.array([0.03, 0, -0.03, 0, 0, 0, 0, 0]), duration=10, noise_snr_db=35, seed=seed)
        falls += fell(tr)
    return latest, falls


def antisymmetric():
    areas = {}
    for name in ("nmpc", "ofmpc"):
        sweep = Sweep.build(name, ["x1,-x2=-0.1:0.1:21", "theta1,-theta2=-0.2:0.2:21"], duration=8,
                            options={"preset": "robust"}, noise_std=NOISE_STD, band=BAND, hold=2.0)
        summary = sweep.run(f"out/maps/robust_antisymmetric/{name}", jobs=2, progress=False)["controllers"][name]
        areas[name] = (summary["stabilised"], summary["area_stabilised"])
    return areas


def main():
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    with threadpool_limits(1):
        print(f"1. noise-seed tail, seeds 0-{seeds - 1} (floors: 0 falls, worst mean <= 3e-3)")
        print("| robust preset | runs | fell | worst mean output, last 2 s |\n| --- | --- | --- | --- |")
        for name in ("ofmpc", "nmpc", "lqr"):
            runs, falls, worst = tail(name, seeds)
            print(f"| {name} | {runs} | {falls} | {worst:.2e} |", flush=True)
        latest, falls = nmpc_starts(seeds)
        print(f"2. robust NMPC: Figs 6-9 starts, {seeds} seeds each: latest settling inside 2 cm / 0.02 rad "
              f"{latest:.2f} s (floor < 5 s); opposite 3 cm offsets, 20 seeds: {falls} fell (floor 0)", flush=True)
    areas = antisymmetric()
    (n_nmpc, a_nmpc), (n_of, a_of) = areas["nmpc"], areas["ofmpc"]
    print(f"3. antisymmetric plane, noise {NOISE_STD * 1e3:.2f} mm, 2 cm / 2 s: robust NMPC {n_nmpc} of 441 "
          f"({a_nmpc:.4f} m·rad), robust OfMPC {n_of} ({a_of:.4f}); ratio {a_nmpc / a_of:.2f} (floor 3)")


if __name__ == "__main__":
    main()
