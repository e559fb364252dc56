"""Acceptance on the MuJoCo plant: the paper's experiments, offset-freeness, LQR side by side, robustness."""

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, Params, controllers, paper, scenarios


def _within_from(tr, band, before):
    """Every output within ±band from some time before ``before`` onward."""
    t = tr.settling_time(np.array([band[0], band[1], band[0], band[1]]))
    return t is not None and t < before, t


def _limits(tr):
    """The plant stayed finite and both carts on the rails (the inputs are clipped by construction)."""
    assert tr.summary()["finite"]
    assert np.abs(tr.x[:, [0, 2]]).max() <= 1.0


@pytest.mark.parametrize("x0", [paper.X_BAR, paper.X_BARBAR], ids=["xbar", "xbarbar"])
def test_full_state_ofmpc_reproduces_figs_2_to_5(x0):
    tr = pdip_mj.simulate(controllers.make("ofmpc"), x0)
    ok, t = _within_from(tr, (0.01, 0.01), 5.0)
    assert ok, f"settling time {t}"
    _limits(tr)
    assert tr.summary()["fallback_count"] == 0
    if x0 is paper.X_BARBAR:
        assert np.abs(tr.u).max() == pytest.approx(5.0, abs=1e-9)  # the input reaches its limit


@pytest.mark.parametrize("x0", [paper.X_BAR, paper.X_BARBAR], ids=["xbar", "xbarbar"])
def test_observer_ofmpc_at_35_db_reproduces_figs_6_to_9(x0):
    tr = pdip_mj.simulate(controllers.make("ofmpc", observer="kalman"), x0, noise_snr_db=35, seed=3)
    ok, t = _within_from(tr, (0.02, 0.02), 5.0)
    assert ok, f"settling time {t}"
    _limits(tr)
    assert np.abs(tr.measured - tr.y).max() > 0  # it really read noisy measurements


def test_constant_push_ofmpc_is_offset_free_lqr_is_not():
    mpc, lqr = pdip_mj.simulate(scenarios.get("push")), pdip_mj.simulate(scenarios.get("push-lqr"))
    assert (mpc.controller, lqr.controller) == ("ofmpc", "lqr")
    assert np.abs(mpc.y[-20:]).max() <= 1e-3  # all four outputs at steady state
    assert mpc.summary()["max_abs_steady_state_offset"] <= 1e-3
    # Side by side: LQR under the same force cannot hold zero; it drifts to the rail end or keeps an offset.
    assert lqr.summary()["max_abs_steady_state_offset"] > 1e-2


def test_heavier_plant_ofmpc_stays_offset_free():
    run = scenarios.get("mass+20")
    assert run.params.M1 == pytest.approx(1.2 * Params().M1) and run.controller == "ofmpc" and not run.options
    tr = pdip_mj.simulate(run)  # designed on the nominal model
    assert tr.summary()["max_abs_steady_state_offset"] <= 1e-3
    _limits(tr)


def test_gust_and_dry_friction_runs_stay_within_limits():
    for name in ("gust", "dry-friction"):
        tr = pdip_mj.simulate(scenarios.get(name))
        _limits(tr)
        assert np.abs(tr.x[-1, [1, 3]]).max() < 0.05  # still balancing


HOPELESS = [
    [0.0, 1.2, 0.0, -1.2, 0, 0, 0, 0],  # pendulums far beyond recovery
    [0.95, 0.3, 0.95, 0.3, 3.0, 0, 3.0, 0],  # carts racing into the rail ends
    [-1.0, 0.5, 1.0, -0.5, -2.0, 4.0, 2.0, -4.0],
]
HARD_CASES = [dict(initial_state=x0) for x0 in HOPELESS] + [
    dict(initial_state=paper.X_BARBAR, disturbance=Disturbance((5.0, 0.5, -5.0, 0.0), "step", 0.5)),
    dict(initial_state=paper.X_BARBAR, noise_snr_db=5.0),
    dict(initial_state=paper.X_BAR, params=Params(Fc1=1.0, Tc2=0.05)),
]


def _unsound_steps(controller, duration=3.0, **case) -> list:
    """Steps where the law itself misbehaved: a non-finite action (caught by the guard as the ``zero``
    fallback), or a solved MPC step whose own input u(k) = u(k−1) + Δu breaks the QP's limit ±u_max by more
    than OSQP's primal tolerance eps_abs = 1e-5 (measured: 3e-8 where OSQP's answer is not refined).
    """
    env = pdip_mj.closed_loop.environment(pdip_mj.Run(duration=duration, **case))
    ts, bad = env.reset(), []
    while not ts.last():
        u = controller(ts)
        diag = controller.diagnostics
        solved_mpc = diag.status == "solved" and diag.fallback is None
        if diag.fallback == "zero" or (solved_mpc and np.abs(diag.raw_action).max() > 5.0 + 1e-5):
            bad.append((env.physics.data.time, diag))
        ts = env.step(u)
    return bad


@pytest.mark.parametrize("name", ["ofmpc", "lqr"])
@pytest.mark.parametrize("observer", ["full", "kalman"])
def test_robustness_the_law_stays_sound(name, observer):
    """No start, disturbance or noise makes a controller raise, produce a non-finite action, or (MPC) solve to
    an input outside its own limits, even where the pendulums are lost (most of these cases)."""
    for case in HARD_CASES:
        assert _unsound_steps(controllers.make(name, observer=observer), **case) == [], case


def test_robustness_check_catches_a_broken_law(monkeypatch):
    """The check above fails for a law that returns NaN or breaks its input limit."""
    from pdip_mj.controllers.velocity_form import OfMPC

    real_control = OfMPC._control
    monkeypatch.setattr(OfMPC, "_control", lambda self, x, y: (np.full(2, np.nan), real_control(self, x, y)[1]))
    assert _unsound_steps(controllers.make("ofmpc"), duration=0.5, initial_state=paper.X_BAR)
    monkeypatch.setattr(OfMPC, "_control", lambda self, x, y: (lambda u, d: (u * 10, d))(*real_control(self, x, y)))
    assert _unsound_steps(controllers.make("ofmpc"), duration=0.5, initial_state=paper.X_BARBAR)


def test_figs_8_9_settle_to_2_cm_but_the_1_cm_band_is_noise_limited():
    """ERRATA 14: from x̿ at 35 dB the Kalman OfMPC is inside 2 cm / 0.02 rad by 2.1 s on every seed 0-9
    (measured 1.85-2.10 s), but the 1 cm / 0.01 rad band, held 1 s, late or never (2.15-6.75 s; never on 3)."""
    run = scenarios.get("fig8-9")
    at_2cm, at_1cm = [], []
    for seed in range(10):
        tr = pdip_mj.simulate(run.replace(seed=seed))
        at_2cm.append(tr.settling_time(np.full(4, 0.02)))
        at_1cm.append(tr.settling_time())
    assert all(t is not None and t <= 2.5 for t in at_2cm), at_2cm
    assert max(t if t is not None else np.inf for t in at_1cm) > 5.0, at_1cm


@pytest.mark.parametrize("name, holds_equal, falls_opposite", [("lqr", 0.2, 0.02), ("ofmpc", 0.2, 0.03)])
def test_opposite_cart_offsets_are_the_weak_direction(name, holds_equal, falls_opposite):
    """ERRATA 15: both paper starts have x1 ≈ x2.  Equal offsets of 20 cm settle; opposite ones of 2-3 cm fall."""
    assert abs(paper.X_BAR[0] - paper.X_BAR[2]) <= 0.005 and paper.X_BARBAR[0] == paper.X_BARBAR[2]
    a = holds_equal
    equal = pdip_mj.simulate(controllers.make(name), [a, 0, a, 0, 0, 0, 0, 0], duration=10)
    assert equal.settling_time() is not None and equal.settling_time() < 5
    a = falls_opposite
    opposite = pdip_mj.simulate(controllers.make(name), [a, 0, -a, 0, 0, 0, 0, 0], duration=10)
    assert np.abs(opposite.x[:, [1, 3]]).max() > np.pi / 2  # a pendulum fell
