"""Named scenarios: the paper's Section IV experiments (each with its LQR counterpart) and beyond-paper tests.

``pdip-mj scenarios`` lists them; ``pdip-mj simulate --scenario NAME`` runs one.  A scenario fixes the start,
the plant, noise and disturbance; the controller is the scenario's own unless one is given.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pdip_mj import paper
from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError
from pdip_mj.params import DEFAULT_DURATION, Params

#: Dry friction used by the ``dry-friction`` scenarios: 0.05 N on each cart, 5e-4 N·m at each pivot.
DRY_FRICTION = {"Fc1": 0.05, "Fc2": 0.05, "Tc1": 5e-4, "Tc2": 5e-4}


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    controller: str
    initial_state: tuple
    observer: str | None = None
    noise_snr_db: float | None = None
    disturbance: Disturbance | None = None
    plant: Params = dataclasses.field(default_factory=Params)
    duration: float = DEFAULT_DURATION

    def run_kwargs(self) -> dict:
        """Keyword arguments of `pdip_mj.simulate` for this scenario (all but the controller)."""
        return {"initial_state": np.array(self.initial_state), "duration": self.duration, "params": self.plant,
                "noise_snr_db": self.noise_snr_db, "disturbance": self.disturbance}


def _paper_and_lqr() -> list[Scenario]:
    cases = [("fig2-3", "Figs. 2-3: full-state OfMPC from x̄", paper.X_BAR, None, None),
             ("fig4-5", "Figs. 4-5: full-state OfMPC from x̿ (input saturates)", paper.X_BARBAR, None, None),
             ("fig6-7", "Figs. 6-7: Kalman-observer OfMPC from x̄, 35 dB noise", paper.X_BAR, "kalman", 35.0),
             ("fig8-9", "Figs. 8-9: Kalman-observer OfMPC from x̿, 35 dB noise", paper.X_BARBAR, "kalman", 35.0)]
    out = []
    for name, text, x0, observer, snr in cases:
        out.append(Scenario(name, text, "ofmpc", tuple(x0), observer, snr))
        out.append(Scenario(f"{name}-lqr", text.replace("OfMPC", "saturated LQR"), "lqr", tuple(x0), observer, snr))
    return out


def _beyond_paper() -> list[Scenario]:
    push = Disturbance((0.5, 0.0, 0.0, 0.0))
    gust = Disturbance((1.0, 0.02, 1.0, 0.02), kind="gust", start=1.0, duration=1.0)
    heavy = Params().scaled_masses(1.2)
    dry = Params(**DRY_FRICTION)
    cases = [("push", "constant 0.5 N push on cart 1 from x̄", push, Params(), paper.X_BAR, 15.0),
             ("gust", "1-cos wind gust of 1 s: 1 N on each cart, 0.02 N·m on each pendulum", gust, Params(),
              paper.X_BAR, DEFAULT_DURATION),
             ("mass+20", "plant 20 % heavier (all masses) than the design model, from x̿", None, heavy,
              paper.X_BARBAR, 15.0),
             ("dry-friction", "dry friction 0.05 N on the carts, 5e-4 N·m at the pivots, from x̿", None, dry,
              paper.X_BARBAR, DEFAULT_DURATION)]
    out = []
    for name, text, dist, plant, x0, duration in cases:
        for controller in ("ofmpc", "lqr"):
            suffix = "" if controller == "ofmpc" else "-lqr"
            out.append(Scenario(f"{name}{suffix}", f"{text} ({controller})", controller, tuple(x0),
                                disturbance=dist, plant=plant, duration=duration))
    return out


SCENARIOS = {s.name: s for s in _paper_and_lqr() + _beyond_paper()}


#: The box of `stress_starts`' random starts: |x_j| ≤ 0.9 m, |θ_j| ≤ 0.15 rad, |ẋ_j| ≤ 0.6 m/s, |θ̇_j| ≤ 0.5 rad/s.
STRESS_BOX = np.array([0.9, 0.15, 0.9, 0.15, 0.6, 0.5, 0.6, 0.5])


def stress_starts(n_random: int, n_rails: int, seed: int = 2026) -> np.ndarray:
    """Hard starts for the QP solvers: ``n_random`` uniform in `STRESS_BOX`, then ``n_rails`` with both carts
    at ±0.9 m heading outward at 0.6 m/s (θ, θ̇ random in the box); most cannot be saved within ±5 N."""
    rng = np.random.default_rng(seed)
    rails = []
    for _ in range(n_rails):
        s1, s2 = rng.choice([-1.0, 1.0], 2)
        rails.append([0.9 * s1, rng.uniform(-0.15, 0.15), 0.9 * s2, rng.uniform(-0.15, 0.15),
                      0.6 * s1, rng.uniform(-0.5, 0.5), 0.6 * s2, rng.uniform(-0.5, 0.5)])
    return np.vstack([rng.uniform(-STRESS_BOX, STRESS_BOX, (n_random, 8)), np.array(rails).reshape(-1, 8)])


def get(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r}; scenarios: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
