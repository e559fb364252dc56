"""Issue 11: the nonlinear offset-free MPC (`controllers.make("nmpc")`) on the MuJoCo plant."""

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, controllers, paper


@pytest.mark.parametrize("a", [0.02, 0.03, 0.05])
def test_opposite_cart_offsets_settle(a):
    """From x0 = [a, 0, −a, 0, …]: inside 2 cm / 0.02 rad before 10 s with 0 fallbacks (measured 1.05, 1.8,
    2.9 s), where the OfMPC falls from a = 0.03 (ERRATA 15)."""
    tr = pdip_mj.simulate(controllers.make("nmpc"), [a, 0, -a, 0, 0, 0, 0, 0], duration=10)
    t = tr.settling_time(np.full(4, 0.02))
    assert t is not None and t < 10.0 and tr.summary()["fallback_count"] == 0, t
    if a == 0.03:
        ofmpc = pdip_mj.simulate(controllers.make("ofmpc"), [a, 0, -a, 0, 0, 0, 0, 0], duration=10)
        assert np.abs(ofmpc.x[:, [1, 3]]).max() > np.pi / 2


@pytest.mark.parametrize("x0", [paper.X_BAR, paper.X_BARBAR], ids=["xbar", "xbarbar"])
def test_the_papers_starts_settle_within_the_1_cm_band(x0):
    """Measured: 0.85 s and 2.05 s, the QP's own input within ±5 N (4.75 N from x̿)."""
    c = controllers.make("nmpc")
    env = pdip_mj.runner.environment(x0, 10.0)
    ts, raw = env.reset(), 0.0
    while not ts.last():
        ts = env.step(c(ts))
        raw = max(raw, np.abs(c.diagnostics.raw_action).max())
        assert c.diagnostics.fallback is None
    tr = pdip_mj.simulate(controllers.make("nmpc"), x0, duration=10)
    assert tr.settling_time() is not None and tr.settling_time() < 5.0
    assert raw <= 5.0 + 1e-9


def test_a_constant_push_leaves_no_offset():
    """0.5 N on cart 1 from t = 2 s: the mean of every output over the last 2 s of 15 s ≤ 1e-3 (measured 9e-12):
    the velocity form cancels the push and the linearisation's affine term alike."""
    tr = pdip_mj.simulate(controllers.make("nmpc"), paper.X_BAR, duration=15,
                          disturbance=Disturbance((0.5, 0, 0, 0), "step", start=2.0))
    assert np.abs(tr.y[tr.t >= 13.0].mean(axis=0)).max() <= 1e-3
    assert tr.summary()["fallback_count"] == 0


def test_reset_repeats_a_fresh_controller():
    c = controllers.make("nmpc")
    x0 = [0.05, 0, -0.05, 0, 0, 0, 0, 0]
    a, b = pdip_mj.simulate(c, x0, duration=3), pdip_mj.simulate(c, x0, duration=3)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(pdip_mj.simulate(controllers.make("nmpc"), x0, duration=3).u, a.u)


def test_the_cli_runs_it(tmp_path, capsys):
    from pdip_mj.cli import main

    assert main(["simulate", "--controller", "nmpc", "--initial-state", "0.03,0,-0.03,0", "--duration", "5",
                 "--out", str(tmp_path), "--quiet"]) == 0
    assert "NMPC: settling" in capsys.readouterr().out


@pytest.mark.slow
def test_it_stabilises_three_times_the_ofmpcs_antisymmetric_area(tmp_path):
    """The sweep's summary on the antisymmetric plane x1 = −x2 ∈ ±0.1 m × θ1 = −θ2 ∈ ±0.2 rad, 21 × 21, 8 s:
    measured 0.0586 m·rad against 0.0114 (5.1x); the floor is 3x."""
    from pdip_mj.sweep import Sweep

    summary = Sweep.build("ofmpc,nmpc", ["x1,-x2=-0.1:0.1:21", "theta1,-theta2=-0.2:0.2:21"],
                          duration=8.0).run(tmp_path, jobs=2, progress=False)
    areas = {name: entry["area_stabilised"] for name, entry in summary["controllers"].items()}
    assert areas["nmpc"] >= 3 * areas["ofmpc"] > 0, areas


@pytest.mark.parametrize("name", ["fig6-7", "fig8-9"])
def test_with_the_papers_observer_it_settles_figs_6_to_9(name):
    """The OfMPC's observer options work here too: with the Kalman filter at 35 dB, inside 2 cm / 0.02 rad
    before 5 s (measured ≤ 1.95 s over seeds 0–4)."""
    from pdip_mj import scenarios

    for seed in range(2):
        kwargs = scenarios.get(name).run_kwargs()
        tr = pdip_mj.simulate(controllers.make("nmpc", observer="kalman"), seed=seed, **kwargs)
        t = tr.settling_time(np.full(4, 0.02))
        assert t is not None and t < 5.0 and tr.summary()["fallback_count"] == 0, (seed, t)
