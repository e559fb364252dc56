"""Named scenarios: the paper's Section IV experiments (each with its LQR counterpart) and beyond-paper tests.

``pdip-mj scenarios`` lists them; ``pdip-mj simulate --scenario NAME`` runs one.  A scenario is a named
`pdip_mj.Run`: ``pdip_mj.simulate(scenarios.get("fig4-5"))`` runs it, and
``scenarios.get("fig4-5").replace(controller="lqr")`` runs it with another controller.
"""

from __future__ import annotations

import numpy as np

from pdip_mj import paper
from pdip_mj.disturbance import Disturbance
from pdip_mj.errors import InputError
from pdip_mj.params import DEFAULT_DURATION, Params
from pdip_mj.run_description import Run

__all__ = ["DESCRIPTIONS", "DRY_FRICTION", "SCENARIOS", "STRESS_BOX", "get", "stress_starts"]

#: Dry friction used by the ``dry-friction`` scenarios: 0.05 N on each cart, 5e-4 N·m at each pivot.
DRY_FRICTION = {"Fc1": 0.05, "Fc2": 0.05, "Tc1": 5e-4, "Tc2": 5e-4}


def _paper_and_lqr() -> list[tuple[Run, str]]:
    cases = [("fig2-3", "Figs. 2-3: full-state OfMPC from x̄", paper.X_BAR, None, None),
             ("fig4-5", "Figs. 4-5: full-state OfMPC from x̿ (input saturates)", paper.X_BARBAR, None, None),
             ("fig6-7", "Figs. 6-7: Kalman-observer OfMPC from x̄, 35 dB noise", paper.X_BAR, "kalman", 35.0),
             ("fig8-9", "Figs. 8-9: Kalman-observer OfMPC from x̿, 35 dB noise", paper.X_BARBAR, "kalman", 35.0)]
    out = []
    for name, text, x0, observer, snr in cases:
        for controller, suffix, title in (("ofmpc", "", "OfMPC"), ("lqr", "-lqr", "saturated LQR")):
            out.append((Run(controller, name=name + suffix, observer=observer, initial_state=tuple(x0),
                            noise_snr_db=snr), text.replace("OfMPC", title)))
    return out


def _beyond_paper() -> list[tuple[Run, str]]:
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
            out.append((Run(controller, name=name + suffix, initial_state=tuple(x0), disturbance=dist, params=plant,
                            duration=duration), f"{text} ({controller})"))
    return out


def _swing_up() -> list[tuple[Run, str]]:
    return [(Run("swingup", name="swingup", task="swingup", seed=0),
             "the paper's future work: both pendulums from hanging, pumped in common mode, caught by the NMPC"),
            (Run("swingup", name="swingup-ekf", task="swingup", observer="ekf", noise_std=0.002, seed=0),
             "the swing-up from noisy positions only (2 mm / 2 mrad), estimated by the extended Kalman filter")]


_ALL = _paper_and_lqr() + _beyond_paper() + _swing_up()
#: The named scenarios: each a `Run` whose ``name`` is its key.
SCENARIOS: dict[str, Run] = {run.name: run for run, _ in _ALL if run.name}
#: What each scenario shows, as ``pdip-mj scenarios`` lists it.
DESCRIPTIONS: dict[str, str] = {run.name: text for run, text in _ALL if run.name}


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


def get(name: str) -> Run:
    """The scenario ``name``, a `Run`; an `InputError` lists the scenarios if there is none."""
    if name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r}; scenarios: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
