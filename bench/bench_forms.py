"""The velocity form against the disturbance-model form under measurement noise: ref. [19]'s claim (ERRATA 17).

Run: ``.venv/bin/python bench/bench_forms.py [SEEDS]`` (default 40; about 7 min of one core).

Every run: the four positions measured with noise at an SNR of 25, 30, 35 or 40 dB (σ = rms(y(0)) / 10^(SNR/20),
ERRATA 13), from the paper's x̿ (so σ = 3.0, 1.7, 0.94, 0.53 mm or mrad), on the MuJoCo plant with every mass
scaled by 0.8, 1.0 or 1.2 while the controllers keep the Table I design model, for 14 s, with a step of
0.5 N on cart 1 at t = 8 s.  Per run:

* the steady-state standard deviation of each (true) output over t ∈ [4, 8) s, settled and before the push;
* the rejection time: from the step until every output is back inside 2 cm / 0.02 rad and stays there to the
  end, at least 1 s (0 if it never left; ∞ if it is not back by 13 s, or fell);
* a fall: |θ_j| ≥ π/2 at some sample.

1. Tuning (seeds 0–9, SNR 25 and 35 dB, the three plants): the disturbance form (cost ``"target"``) with its
   augmented Kalman filter at the settings around the defaults, and the cost ``"moves"``; the velocity form
   with the package's ``"kalman"`` and ``"disturbance"`` observers.
2. The study, seeds 0..SEEDS−1: the velocity form with both observers and the disturbance form with its best
   setting of part 1 (fewest falls, then the least std), a markdown table per SNR and plant, and one over all.

Columns: the std per output (mean over the runs still standing at the push), the upper median and the p90 of
the rejection times (a fall or no return counts ∞), the runs that rejected the push, and the falls (in
brackets, those before the push: the noise alone).
"""

import math
import sys

import numpy as np

import pdip_mj
from pdip_mj import Disturbance, Params, controllers, paper

SNRS = (25, 30, 35, 40)
MASS_SCALES = (0.8, 1.0, 1.2)
DURATION, PUSH_AT, WINDOW, HOLD = 14.0, 8.0, (4.0, 8.0), 1.0
BAND = np.array([0.02, 0.02, 0.02, 0.02])  # m, rad, m, rad
PUSH = Disturbance((0.5, 0.0, 0.0, 0.0), "step", start=PUSH_AT)
TUNING_SEEDS, TUNING_SNRS = 10, (25, 35)

#: (label, controllers.make options) of the study.
VELOCITY = [("velocity + kalman", {"observer": "kalman"}),
            ("velocity + disturbance", {"observer": "disturbance"})]


def disturbance_form(label, cost=None, **observer_options):
    return (label, {"form": "disturbance", "cost": cost, "observer": "disturbance",
                    "observer_options": observer_options or None})


TUNING = VELOCITY + [
    disturbance_form("disturbance, defaults"),
    disturbance_form("disturbance, Qd = 3e2", Qd=3e2),
    disturbance_form("disturbance, Qd = 3e3", Qd=3e3),
    disturbance_form("disturbance, Qd = 3e4 (the velocity form's)", Qd=3e4),
    disturbance_form("disturbance, Rn = 0.001", Rn=1e-3),
    disturbance_form("disturbance, Rn = 0.1", Rn=0.1),
    disturbance_form("disturbance, Rn = 1 (the paper's)", Rn=1.0),
    disturbance_form("disturbance, Qb = 1e-8", Qb=1e-8),
    disturbance_form("disturbance, Qb = 1e-4", Qb=1e-4),
    disturbance_form("disturbance, cost moves", cost="moves"),
]


def run(options, snr, scale, seed):
    """One run: (steady-state std of each output, rejection time in s, fell, fell before the push)."""
    c = controllers.make("ofmpc", **options)
    tr = pdip_mj.simulate(c, paper.X_BARBAR, duration=DURATION, noise_snr_db=snr, seed=seed, disturbance=PUSH,
                          params=Params().scaled_masses(scale))
    down = np.flatnonzero(np.abs(tr.x[:, [1, 3]]).max(axis=1) >= math.pi / 2)
    fell_at = tr.t[down[0]] if len(down) else (tr.t[-1] if len(tr.t) < round(DURATION / c.Ts) + 1 else None)
    fell = fell_at is not None
    window = (tr.t >= WINDOW[0] - 1e-9) & (tr.t < WINDOW[1] - 1e-9)
    std = tr.y[window].std(axis=0)
    after = tr.t >= PUSH_AT - 1e-9
    outside = np.flatnonzero((np.abs(tr.y[after]) > BAND).any(axis=1))
    if not len(outside):
        rejection = 0.0
    else:  # back at the sample after the last one outside, held at least HOLD to the end
        back = tr.t[after][outside[-1] + 1] if outside[-1] + 1 < after.sum() else math.inf
        rejection = back - PUSH_AT if back <= DURATION - HOLD + 1e-9 else math.inf
    if fell:
        rejection = math.inf
    return std, rejection, fell, fell and fell_at < PUSH_AT


def runs(options, snrs, scales, seeds):
    return [run(options, snr, scale, seed) for snr in snrs for scale in scales for seed in seeds]


def summary(results):
    """(mean std per output over the runs standing at t = 8 s, upper median and p90 of the rejection times (a
    fall counts ∞), runs rejected, falls, falls before the push) of ``results``."""
    standing = [r for r in results if not r[3]]
    std = np.mean([r[0] for r in standing], axis=0) if standing else np.full(4, np.nan)
    rejection = np.array([r[1] for r in results])
    median, p90 = (float(np.quantile(rejection, q, method="higher")) for q in (0.5, 0.9))
    return std, median, p90, int(np.isfinite(rejection).sum()), sum(r[2] for r in results), sum(r[3] for r in results)


def row(label, results):
    std, median, p90, rejected, falls, early = summary(results)
    fmt = lambda t: "∞" if math.isinf(t) else f"{t:.2f}"  # noqa: E731
    return (f"| {label} | {' | '.join(f'{1e3 * s:.2f}' for s in std)} | {fmt(median)} | {fmt(p90)} | "
            f"{rejected}/{len(results)} | {falls} ({early}) |")


HEADER = ("| controller | std x1 (mm) | std θ1 (mrad) | std x2 (mm) | std θ2 (mrad) | rejection median (s) | "
          "rejection p90 (s) | rejected | falls (before the push) |\n|---|---|---|---|---|---|---|---|---|")


def tuning():
    """Print the tuning table; return the disturbance form's best setting: fewest falls, then the least
    steady-state std (summed over the outputs)."""
    seeds = range(TUNING_SEEDS)
    print(f"## 1. Tuning: seeds 0-{TUNING_SEEDS - 1}, SNR {TUNING_SNRS} dB, masses {MASS_SCALES}\n")
    print(HEADER)
    scores = {}
    for label, options in TUNING:
        results = runs(options, TUNING_SNRS, MASS_SCALES, seeds)
        print(row(label, results), flush=True)
        if options.get("form") == "disturbance":
            std, *_, falls, _ = summary(results)
            scores[label] = (falls, float(std.sum()), options)
    best = min(scores, key=lambda label: scores[label][:2])
    print(f"\nBest disturbance-form setting: {best}")
    return scores[best][2]


def study(seeds, best):
    configs = VELOCITY + [("disturbance form + augmented Kalman", best)]
    results = {label: {(snr, scale): runs(options, (snr,), (scale,), range(seeds))
                       for snr in SNRS for scale in MASS_SCALES} for label, options in configs}
    print(f"\n## 2. The study: seeds 0-{seeds - 1}, from x̿, 0.5 N on cart 1 at t = {PUSH_AT:g} s\n")
    for snr in SNRS:
        print(f"\n### SNR {snr} dB\n")
        print(HEADER.replace("| controller |", "| controller, masses |"))
        for scale in MASS_SCALES:
            for label, _ in configs:
                print(row(f"{label}, {scale:g}x", results[label][snr, scale]))
    print("\n### All SNRs and plants\n")
    print(HEADER)
    for label, _ in configs:
        print(row(label, [r for cell in results[label].values() for r in cell]))


def main(seeds: int = 40):
    study(seeds, tuning())


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 40)
