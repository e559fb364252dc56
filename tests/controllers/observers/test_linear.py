"""The observer-based OfMPC is offset-free under constant pushes with observer="disturbance".

Floors, on the MuJoCo plant at 35 dB: no fall, and the mean of every output over the last 2 s of a 15 s run
≤ 3e-3, from x̄ and x̿ under a constant 0.5 N and 1 N push on either cart, and with every mass +20 % under a
0.5 N push from t = 1 s; the paper's Figs 6–9 settle within 2 cm / 0.02 rad within 5 s as well.
"""

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, Params, controllers, paper, scenarios

HEAVY = Params().scaled_masses(1.2)
CASES = [(x0, F, cart, False) for x0 in ("xbar", "xbarbar") for F in (0.5, 1.0) for cart in (0, 1)]
CASES += [(x0, 0.5, cart, True) for x0 in ("xbar", "xbarbar") for cart in (0, 1)]
STARTS = {"xbar": paper.X_BAR, "xbarbar": paper.X_BARBAR}


def _worst(x0, F, cart, heavy, seeds, observer="disturbance"):
    """(falls, worst |mean of an output over the last 2 s|) over ``seeds``."""
    magnitude = [0.0] * 4
    magnitude[2 * cart] = F
    push = Disturbance(tuple(magnitude), "step", start=1.0) if heavy else Disturbance(tuple(magnitude))
    falls, worst = 0, 0.0
    for seed in seeds:
        tr = pdip_mj.simulate(controllers.make("ofmpc", observer=observer), STARTS[x0], duration=15,
                              noise_snr_db=35, seed=seed, disturbance=push, params=HEAVY if heavy else None)
        if np.abs(tr.x[:, [1, 3]]).max() > np.pi / 2:
            falls += 1
            continue
        worst = max(worst, np.abs(tr.y[tr.t >= 13.0].mean(axis=0)).max())
    return falls, worst


@pytest.mark.slow
@pytest.mark.parametrize("x0, F, cart, heavy", CASES)
def test_floors_over_20_noise_seeds(x0, F, cart, heavy):
    """Measured (seeds 0–19): 0 falls in every case; worst offsets 2.1e-4 (x̄), 2.2e-3 (x̿), 2.9e-3 (x̿, 1.2x masses)."""
    falls, worst = _worst(x0, F, cart, heavy, range(20))
    assert falls == 0 and worst <= 3e-3, (falls, worst)


@pytest.mark.parametrize("x0, F, cart, heavy", [c for c in CASES if c[1] == 1.0 or c[3]][:6])
def test_floors_on_three_seeds(x0, F, cart, heavy):
    falls, worst = _worst(x0, F, cart, heavy, range(3))
    assert falls == 0 and worst <= 3e-3, (falls, worst)


def test_the_papers_kalman_filter_is_not_offset_free_under_a_push():
    """ERRATA 16: with no disturbance state, 0.3 N on cart 1 from x̄ makes the Kalman OfMPC fall; the
    disturbance observer holds it, and the full-state OfMPC rejects 3 N."""
    assert _worst("xbar", 0.3, 0, False, range(3), observer="kalman")[0] == 3
    assert _worst("xbar", 0.3, 0, False, range(3))[0] == 0
    push = Disturbance((3.0, 0, 0, 0))
    full = pdip_mj.simulate(controllers.make("ofmpc"), paper.X_BAR, duration=15, disturbance=push)
    assert np.abs(full.y[-40:].mean(axis=0)).max() <= 1e-3


def test_the_estimates_are_recorded_and_unbiased_under_a_push():
    tr = pdip_mj.simulate(controllers.make("ofmpc", observer="disturbance"), paper.X_BAR, duration=15,
                          noise_snr_db=35, seed=1, disturbance=Disturbance((0.5, 0, 0, 0)))
    assert tr.x_hat.shape == (300, 8) and tr.d_hat.shape == (300, 2)
    np.testing.assert_allclose(tr.d_hat[-40:].mean(axis=0), [0.5, 0.0], atol=0.02)  # measured: within 1e-2
    assert np.abs(tr.estimation_error[-40:].mean(axis=0)).max() < 1e-3  # unbiased velocities and positions


@pytest.mark.parametrize("name", ["fig6-7", "fig8-9"])
def test_paper_figures_settle_with_the_disturbance_observer(name):
    """Measured over seeds 0–39: within 2 cm / 0.02 rad by 2.75 s at worst."""
    for seed in range(10):
        tr = pdip_mj.simulate(scenarios.get(name).replace(controller="ofmpc", observer="disturbance", seed=seed))
        t = tr.settling_time(np.full(4, 0.02))
        assert t is not None and t < 5.0, (seed, t)
