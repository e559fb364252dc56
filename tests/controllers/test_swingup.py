"""The swing-up controller (`controllers.make("swingup")`) on the ``swingup`` task: pumping in common mode, the
switch to the NMPC, its options.  The studies over 100 seeds are marked slow; `bench/bench_swingup.py` measures
the rest (step times, ±2.5 N, larger starts, T_s = 0.02 s)."""

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, InputError, Params, controllers
from pdip_mj.controllers.observers import OBSERVERS
from pdip_mj.controllers.swingup import BALANCER_Q, SwingUp
from pdip_mj.tasks import CATCH_ANGLE

SEEDS = range(100)


def swing(seed, duration=10.0, controller=None, **facts):
    return pdip_mj.simulate(controller or controllers.make("swingup"), None, duration, task="swingup", seed=seed,
                            **facts)


def caught_at(tr):
    """The first sample at which both pendulums are within the catch region, s (None: never)."""
    inside = np.flatnonzero(np.abs(tr.goal_error[:, [1, 3]]).max(axis=1) <= CATCH_ANGLE)
    return float(tr.t[inside[0]]) if inside.size else None


def mismatched(seed):
    """±10 % on M1, M2, m1, m2 and ks, uniform, drawn per seed: the plant unlike the controller's design model."""
    rng, p = np.random.default_rng(seed), Params()
    return p.replace(**{k: getattr(p, k) * rng.uniform(0.9, 1.1) for k in ("M1", "M2", "m1", "m2", "ks")})


def test_one_seed_swings_up_and_settles_with_its_switches_recorded():
    """Seed 0: pumping from t = 0, the NMPC from the catch on (measured: at 3.35 s), settled in the 1 cm / 0.01 rad
    band (measured 5.25 s), within ±5 N and ±1 m (measured |x| ≤ 0.48 m); the balancer's solver status and
    iterations in balance mode."""
    tr = swing(0)
    switches = tr.switches
    assert [s["to"] for s in switches] == ["pump", "balance"] and switches[0]["t"] == 0.0
    assert 2.5 < switches[1]["t"] < 4.5, switches
    assert tr.settling_time() is not None and tr.settling_time() < 7.0
    assert tr.summary()["switches"] == switches and not tr.summary()["fell"]
    assert np.abs(tr.u).max() <= 5.0 and np.abs(tr.x[:, [0, 2]]).max() <= 1.0
    modes = np.array(tr.mode)
    assert set(modes) == {"pump", "balance"}
    assert all(s == "closed-form" for s in np.array(tr.status)[modes == "pump"])
    assert all(s == "solved" for s in np.array(tr.status)[modes == "balance"])
    assert tr.iterations[modes == "balance"].min() >= 1 and tr.iterations[modes == "pump"].max() == 0
    caught = caught_at(tr)
    assert caught is not None and caught <= switches[1]["t"]


def test_it_runs_through_simulate_by_name():
    run = pdip_mj.Run("swingup", task="swingup", seed=3, duration=10.0)
    tr = pdip_mj.simulate(run)
    assert tr.label == "Swing-up + NMPC" and tr.settling_time() is not None
    assert tr.summary()["stabilised"]


def test_reset_gives_the_same_run():
    c = controllers.make("swingup")
    a, b = swing(1, 6.0, c), swing(1, 6.0, c)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(swing(1, 6.0).u, a.u)
    assert a.switches == b.switches


@pytest.mark.parametrize("push", [(0.5, 0, 0, 0), (0, 0, 0.5, 0)], ids=["cart1", "cart2"])
def test_a_constant_push_leaves_no_offset(push):
    """0.5 N on one cart over the whole 15 s run: caught and held, mean goal error over the last 2 s ≤ 1e-3
    (measured ≤ 5e-7)."""
    tr = swing(2, 15.0, disturbance=Disturbance(push))
    assert tr.fell_at is None and tr.settling_time() is not None
    assert np.abs(tr.goal_error[tr.t >= 13.0].mean(axis=0)).max() <= 1e-3


@pytest.mark.parametrize("balancer", ["ofmpc", "lqr"])
def test_another_balancer_by_name(balancer):
    c = controllers.make("swingup", balancer=balancer, balancer_options={"R": 0.05 * np.eye(2)})
    assert c.balancer.name == balancer and c.balancer.Ts == c.Ts
    tr = swing(4, controller=c)
    assert tr.settling_time() is not None and [s["to"] for s in tr.switches] == ["pump", "balance"]


def test_the_balancer_is_built_at_the_swing_ups_period_and_design_model():
    p = Params(u_max=2.5)
    c = controllers.make("swingup", Ts=0.02, params=p)
    assert c.balancer.Ts == 0.02 and c.balancer.params == p and c.balancer.u_max == 2.5
    np.testing.assert_array_equal(c.balancer.Q, BALANCER_Q)
    np.testing.assert_array_equal(controllers.make("swingup", balancer_options={}).balancer.Q,
                                  controllers.make("nmpc").Q)
    assert c.max_acceleration == pytest.approx(0.5 * controllers.make("swingup").max_acceleration)


def test_pumping_feeds_energy_to_both_pendulums_alike():
    """Ė_j = m_j l_j cos θ_j θ̇_j ẍ_j: from hanging the energy still missing, ẽ = 2, falls (measured 0.64 at
    2.5 s) with the carts together (measured |x1 − x2| ≤ 0.02 m)."""
    tr = swing(5, 2.5)
    c = controllers.make("swingup")
    energies = np.array([c.energies(x) for x in tr.x])
    missing = -(energies / c._mgl).mean(axis=1)
    assert missing[0] == pytest.approx(2.0, abs=1e-3) and missing[-1] < 0.8
    assert np.abs(tr.x[:, 0] - tr.x[:, 2]).max() < 0.03


@pytest.mark.parametrize("options, named", [
    ({"catch_angle": 0.0}, "catch_angle"), ({"catch_angle": "0.3"}, "catch_angle"),
    ({"release_angle": 0.3}, "release_angle"), ({"catch_angle": 0.5, "release_angle": 0.4}, "release_angle"),
    ({"release_angle": 4.0}, "release_angle"), ({"energy_gain": 0}, "energy_gain"),
    ({"max_acceleration": -1.0}, "max_acceleration"), ({"rail_gain": float("nan")}, "rail_gain"),
    ({"rail_damping": -1}, "rail_damping"), ({"rail_range": 0}, "rail_range"), ({"sync_gain": True}, "sync_gain"),
    ({"sync_damping": -2}, "sync_damping"), ({"top_share": 1.5}, "top_share"), ({"Ts": 0.051}, "Ts"),
    ({"balancer": "swingup"}, "balancer"), ({"balancer": 3}, "balancer"), ({"balancer": "nope"}, "nope"),
    ({"balancer_options": {"Ts": 0.1}}, "Ts"), ({"balancer_options": {"observer": "kalman"}}, "observer"),
    ({"balancer_options": {"N": 0}}, "N must"), ({"balancer_options": {"horizon": 3}}, "horizon"),
    ({"balancer_options": [1]}, "balancer_options"), ({"observer": "psychic"}, "psychic"),
    ({"swing": 1}, "swing"),
])
def test_bad_options_are_refused_by_name(options, named):
    with pytest.raises(InputError, match=named):
        controllers.make("swingup", **options)


def test_describe_lists_its_options():
    doc, options = controllers.describe("swingup")
    assert doc.startswith("Energy-pumping swing-up")
    assert {"catch_angle", "release_angle", "balancer", "balancer_options", "observer"} <= set(options)
    assert options["catch_angle"] == CATCH_ANGLE and options["balancer"] == "nmpc"
    assert isinstance(controllers.make("swingup"), SwingUp) and "swingup" in controllers.available()


@pytest.mark.skipif("ekf" not in OBSERVERS, reason="no EKF observer")
def test_with_the_ekf_observer():
    """The EKF's estimate (angles unwrapped, as the hinges measure them) drives both laws: noise-free, seed 0
    settles as with the full state."""
    c = controllers.make("swingup", observer="ekf")
    assert c.label == "Swing-up + NMPC + EKF"
    tr = swing(0, controller=c)
    assert tr.settling_time() is not None and [s["to"] for s in tr.switches] == ["pump", "balance"]


# --- over 100 seeds -----------------------------------------------------------------------------------
@pytest.mark.slow
def test_nominal_plant_100_seeds():
    """Measured: 100/100 settle (median 5.4 s, worst 8.5 s), caught at 3.35 s (median; worst 3.45 s), max |x|
    0.75 m."""
    runs = [swing(seed) for seed in SEEDS]
    settled = [tr.settling_time() for tr in runs]
    assert sum(t is not None and t < 10.0 for t in settled) >= 99
    assert sum(tr.stabilised() for tr in runs) >= 99  # measured 100: none passes the catch region and falls
    assert max(np.abs(tr.x[:, [0, 2]]).max() for tr in runs) <= 1.0
    assert max(np.abs(tr.u).max() for tr in runs) <= 5.0
    assert np.median([caught_at(tr) or np.inf for tr in runs]) <= 4.5
    assert np.median([t if t is not None else np.inf for t in settled]) <= 7.0


@pytest.mark.slow
def test_masses_and_spring_10_percent_off_100_seeds():
    """The plant's M1, M2, m1, m2, ks each ±10 % (uniform, per seed) off the design model: measured 100/100."""
    settled = [swing(seed, params=mismatched(seed)).settling_time() for seed in SEEDS]
    assert sum(t is not None and t < 10.0 for t in settled) >= 97


@pytest.mark.slow
@pytest.mark.parametrize("push", [(0.5, 0, 0, 0), (0, 0, 0.5, 0)], ids=["cart1", "cart2"])
def test_a_constant_push_leaves_no_offset_over_seeds(push):
    offsets = [np.abs(tr.goal_error[tr.t >= 13.0].mean(axis=0)).max()
               for tr in (swing(seed, 15.0, disturbance=Disturbance(push)) for seed in range(20))]
    assert max(offsets) <= 1e-3


@pytest.mark.slow
def test_outputs_only_with_the_ekf_100_seeds():
    """Noisy positions only (σ = 2 mm / 2 mrad) through the EKF: ≥ 95 of 100 seeds settle within the 2 cm /
    0.02 rad band before 10 s, with no fallback."""
    runs = [swing(seed, controller=controllers.make("swingup", observer="ekf"), noise_std=0.002) for seed in SEEDS]
    settled = [tr.settling_time(np.full(4, 0.02)) for tr in runs]
    assert sum(t is not None and t < 10.0 for t in settled) >= 95, settled
    assert sum(tr.summary()["fallback_count"] for tr in runs) == 0
