"""The nonlinear offset-free MPC (`controllers.make("nmpc")`) on the MuJoCo plant, and its upright design."""

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, controllers, paper, scenarios
from pdip_mj.cli import main
from pdip_mj.sweep import Sweep


@pytest.mark.parametrize("a", [0.02, 0.03, 0.05])
def test_opposite_cart_offsets_settle(a):
    """From x0 = [a, 0, −a, 0, …]: inside 2 cm / 0.02 rad within 10 s with 0 fallbacks (measured 1.05, 1.8,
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
    env = pdip_mj.load(task_kwargs={"initial_state": x0, "time_limit": 10.0})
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
    assert main(["simulate", "--controller", "nmpc", "--initial-state", "0.03,0,-0.03,0", "--duration", "5",
                 "--out", str(tmp_path), "--quiet"]) == 0
    assert "NMPC: settling" in capsys.readouterr().out


@pytest.mark.slow
def test_it_stabilises_three_times_the_ofmpcs_antisymmetric_area(tmp_path):
    """The sweep's summary on the antisymmetric plane x1 = −x2 ∈ ±0.1 m × θ1 = −θ2 ∈ ±0.2 rad, 21 × 21, 8 s:
    measured 0.0586 m·rad against 0.0114 (5.1x); the floor is 3x."""
    summary = Sweep.build("ofmpc,nmpc", ["x1,-x2=-0.1:0.1:21", "theta1,-theta2=-0.2:0.2:21"],
                          duration=8.0).run(tmp_path, jobs=2, progress=False)
    areas = {name: entry["area_stabilised"] for name, entry in summary["controllers"].items()}
    assert areas["nmpc"] >= 3 * areas["ofmpc"] > 0, areas


@pytest.mark.parametrize("name", ["fig6-7", "fig8-9"])
def test_with_the_papers_observer_it_settles_figs_6_to_9(name):
    """The OfMPC's observer options work here too: with the Kalman filter at 35 dB, inside 2 cm / 0.02 rad
    within 5 s (measured ≤ 1.95 s over seeds 0–4)."""
    for seed in range(2):
        tr = pdip_mj.simulate(scenarios.get(name).replace(controller="nmpc", observer="kalman", seed=seed))
        t = tr.settling_time(np.full(4, 0.02))
        assert t is not None and t < 5.0 and tr.summary()["fallback_count"] == 0, (seed, t)


def test_running_leaves_the_upright_design_as_built():
    """The per-step QP is the NMPC's own: after 20 steps from opposite cart offsets its ``K_mpc``,
    ``condition_number`` and ``qp_data`` are those it was built with, the OfMPC's at the same options."""
    c = controllers.make("nmpc")
    rng = np.random.default_rng(0)
    x_tilde, u_prev = rng.normal(size=12), rng.normal(size=2)
    built = (c.K_mpc.copy(), c.condition_number, c.qp_data(x_tilde, u_prev))
    env = pdip_mj.load(task_kwargs={"initial_state": [0.05, 0, -0.05, 0, 0, 0, 0, 0], "time_limit": 1.0})
    ts = env.reset()
    for _ in range(20):
        ts = env.step(c(ts))
        assert c.diagnostics.status == "solved"
    upright = controllers.make("ofmpc", N=30, Nu=8, tail="lqr")
    for reference in (built, (upright.K_mpc, upright.condition_number, upright.qp_data(x_tilde, u_prev))):
        np.testing.assert_array_equal(c.K_mpc, reference[0])
        assert c.condition_number == reference[1]
        after = c.qp_data(x_tilde, u_prev)
        for key in ("H", "q", "A", "l", "u"):
            np.testing.assert_array_equal(after[key], reference[2][key])
        assert after["rows"] == reference[2]["rows"]
