"""The disturbance observer over more noise seeds than the tests use, and the trials behind its defaults.

Run: ``.venv/bin/python bench/bench_observer.py [SEEDS]`` (default 40; about 3 min).  All runs: the OfMPC with
``observer="disturbance"`` on the MuJoCo plant at 35 dB, 15 s; a run falls when |θ| > π/2.

1. Floors, seeds 0..SEEDS−1: from x̄ and x̿ under a constant 0.5 N and 1 N push on either cart, and with every
   mass +20 % under 0.5 N from t = 1 s: the falls, and the worst |mean of an output over the last 2 s| of the
   runs that did not fall.  The tests hold seeds 0–19 to 0 falls and ≤ 3e-3.
2. Tuning, seeds 0–19, the hard cases (from x̿: 1 N on either cart; 1.2× masses with 0.5 N and 0.6 N from
   t = 1 s on either cart): the falls per case for the defaults (Q_d, R_n) = (`DEFAULT_QD`, `DEFAULT_RN` I₄),
   for settings around them, for the raw measurements in place of the filtered outputs C x̂ in x̃, and for
   the model that also estimates constant pendulum torques (observable, rank 12).
3. The OfMPC's own margin: the spectral radius of its full-state loop on the nominal and the 1.2× linear model.
"""

import sys

import numpy as np

import pdip_mj
from pdip_mj import Disturbance, Params, controllers, lagrangian, paper
from pdip_mj.controllers import design
from pdip_mj.controllers.observers import DisturbanceKalman, Kalman

HEAVY = Params().scaled_masses(1.2)
TUNING_SEEDS = 20


class RawOutputs(DisturbanceKalman):
    """The disturbance observer with the raw measurements as the y(k) of x̃."""

    outputs = Kalman.outputs


class TorqueKalman(DisturbanceKalman):
    """The disturbance observer with a constant generalised force on every coordinate: the cart forces and the
    pendulum torques, d = [F1, τ1, F2, τ2], entering through M(0)⁻¹ like the inputs."""

    def __init__(self, plant, Qd=DisturbanceKalman.DEFAULT_QD, Rn=DisturbanceKalman.DEFAULT_RN):
        A, B = lagrangian.linearize(plant.params)
        E = np.vstack([np.zeros((4, 4)), np.linalg.inv(lagrangian.mass_matrix(np.zeros(4), plant.params))])
        Ad, BE = lagrangian.discretize(A, np.hstack([B, E]), plant.Ts)
        Bd, Ed = BE[:, :2], BE[:, 2:]
        n, m = 8, 4
        self.A = np.block([[Ad, Ed], [np.zeros((m, n)), np.eye(m)]])
        self.B = np.vstack([Bd, np.zeros((m, 2))])
        self.C = np.hstack([plant.C, np.zeros((4, m))])
        self.C_out = plant.C
        augmented = design.Plant(self.A, self.B, self.C, plant.Ts, plant.params)
        assert np.linalg.matrix_rank(np.vstack([self.C @ np.linalg.matrix_power(self.A, k) for k in range(n + m)])) \
            == n + m
        self.options = {"Qd": Qd, "Rn": Rn}
        self.L, _, _ = design.kalman_gains(augmented, np.diag(np.r_[np.ones(n), np.full(m, Qd)]), Rn * np.eye(4))
        self._x = None

    @property
    def disturbance(self):
        return None if self._x is None else self._x[[8, 10]].copy()  # the cart forces, as the trajectory records


#: The floors' pushes: (force on one cart, N; every mass ×1.2?; from t, s).
PUSHES = ((0.5, False, 0.0), (1.0, False, 0.0), (0.5, True, 1.0))


def pushed(c, x0, force, cart, heavy, start, seed):
    """Controller ``c`` for 15 s at 35 dB from ``x0``, ``force`` N on ``cart`` from ``start`` s (every mass ×1.2
    if ``heavy``): the trajectory."""
    magnitude = [0.0] * 4
    magnitude[2 * cart] = force
    push = Disturbance(tuple(magnitude), "step", start=start)
    return pdip_mj.simulate(c, x0, duration=15, noise_snr_db=35, seed=seed, disturbance=push,
                            params=HEAVY if heavy else None)


def run(x0, force, cart, heavy, start, seed, observer=None, **options):
    """One 15 s run: (fell, |mean of the outputs over the last 2 s|.max())."""
    c = controllers.make("ofmpc", observer="disturbance", observer_options=options or None)
    if observer is not None:
        c.observer = observer(c.plant)
    tr = pushed(c, x0, force, cart, heavy, start, seed)
    if np.abs(tr.x[:, [1, 3]]).max() > np.pi / 2:
        return True, np.nan
    return False, np.abs(tr.y[tr.t >= 13.0].mean(axis=0)).max()


def floors(seeds):
    print(f"1. floors, seeds 0-{seeds - 1}:")
    for x0_name, x0 in (("x̄", paper.X_BAR), ("x̿", paper.X_BARBAR)):
        for force, heavy, start in PUSHES:
            for cart in (0, 1):
                results = [run(x0, force, cart, heavy, start, seed) for seed in range(seeds)]
                falls = sum(fell for fell, _ in results)
                worst = max((offset for fell, offset in results if not fell), default=np.nan)
                label = f"{x0_name}, {force} N on cart {cart + 1}" + (", 1.2x masses from t = 1 s" if heavy else "")
                print(f"   {label:46s} falls {falls:2d}/{seeds}, worst offset {worst:.2e}", flush=True)


def tuning():
    cases = [(1.0, cart, False, 0.0) for cart in (0, 1)] + \
            [(force, cart, True, 1.0) for force in (0.5, 0.6) for cart in (0, 1)]
    qd, rn = DisturbanceKalman.DEFAULT_QD, DisturbanceKalman.DEFAULT_RN
    settings = [(f"Q_d = {qd:.0e}, R_n = {rn:g} (default)", None, {}),
                (f"Q_d = {qd:.0e}, R_n = 1 (the paper's)", None, {"Rn": 1.0})]
    settings += [(f"Q_d = {q:.0e}, R_n = {rn:g}", None, {"Qd": q}) for q in (1e4, 6e4)]
    settings += [(f"Q_d = {qd:.0e}, R_n = {r:g}", None, {"Rn": r}) for r in (10.0, 100.0, 1000.0)]
    settings += [("raw measurements as y(k)", RawOutputs, {}), ("cart forces and pendulum torques", TorqueKalman, {})]
    print(f"\n2. tuning, seeds 0-{TUNING_SEEDS - 1}, falls per hard case (from x̿: 1 N on cart 1, cart 2; 1.2x masses "
          "with 0.5 N on cart 1, cart 2, 0.6 N on cart 1, cart 2):")
    for label, observer, options in settings:
        falls = [sum(run(paper.X_BARBAR, force, cart, heavy, start, seed, observer, **options)[0]
                     for seed in range(TUNING_SEEDS)) for force, cart, heavy, start in cases]
        print(f"   {label:40s} {' '.join(f'{f:2d}' for f in falls)}", flush=True)


def margin():
    c = controllers.make("ofmpc")
    print("\n3. the OfMPC's full-state loop on the linear model, spectral radius:")
    for label, params in (("nominal", Params()), ("1.2x masses", HEAVY)):
        plant = design.Plant.from_params(params, c.Ts)
        print(f"   {label:12s} {design.spectral_radius(design.velocity_closed_loop(plant, c.K_mpc)):.3f}")


def main(seeds: int = 40):
    floors(seeds)
    tuning()
    margin()


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 40)
