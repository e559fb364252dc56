"""The extended Kalman filter, ``observer="ekf"`` (`pdip_mj.controllers.observers.ExtendedKalman`).

Measured with the defaults at noise_std = 0.002: the OfMPC settles from x̿ within 2 cm / 0.02 rad in 1.9–2.25 s
(seeds 0–19; with the paper's Kalman filter 1.85–2.25 s); while both pendulums whirl through ~30 rad the estimate
stays within 3.3 mm / mrad and 0.046 m/s / rad/s of the true state, where the upright Kalman filter is off by
9 rad and 350 rad/s; noise-free, the estimate is the model's prediction to RK4's error.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pdip_mj
from pdip_mj import InputError, controllers, lagrangian, paper
from pdip_mj.controllers import design
from pdip_mj.controllers.observers import OBSERVERS, ExtendedKalman, Observer, describe_observer, make_observer

PLANT = design.Plant.from_params()
PARAMS = PLANT.params


def _pump(x):
    """Energy pumping on each cart (u along θ̇ cos θ) with a cart-centring PD: from hanging, both pendulums
    whirl over the top within ~2 s and keep turning, the carts within 0.35 m of the centre."""
    u = np.empty(2)
    for j in range(2):
        cart, theta, cart_v, omega = x[2 * j], x[2 * j + 1], x[4 + 2 * j], x[5 + 2 * j]
        u[j] = -6.0 * cart - 4.0 * cart_v + 4.0 * np.sign(omega * np.cos(theta) + 1e-12)
    return np.clip(u, -PARAMS.u_max, PARAMS.u_max)


def _track(noise_std, seconds=8.0, seed=0, initial_state=None):
    """The swing-up task from hanging (its random start, or ``initial_state``), inputs from `_pump` on the true
    state; the EKF and the upright Kalman filter are fed each time step.  Returns (t, true states, EKF errors,
    Kalman errors, the EKF)."""
    env = pdip_mj.load("swingup", task_kwargs={"noise_std": noise_std, "random": seed, "time_limit": seconds,
                                                "initial_state": initial_state})
    ekf, kalman = make_observer("ekf", PLANT), make_observer("kalman", PLANT)
    ts, u_prev, rows = env.reset(), np.zeros(2), []
    while not ts.last():
        x = np.concatenate([ts.observation["position"], ts.observation["velocity"]])
        rows.append((x, ekf.make_step(ts.observation, u_prev) - x, kalman.make_step(ts.observation, u_prev) - x))
        u_prev = _pump(x)
        ts = env.step(u_prev)
    x, e_ekf, e_kalman = (np.array(part) for part in zip(*rows))
    return PLANT.Ts * np.arange(len(x)), x, e_ekf, e_kalman, ekf


@pytest.mark.parametrize("seed", range(5))
def test_the_ofmpc_with_the_ekf_settles_from_xbarbar(seed):
    """Measured: 2.2, 2.0, 2.15, 2.15, 2.1 s (seeds 0–4)."""
    tr = pdip_mj.simulate(controllers.make("ofmpc", observer="ekf"), paper.X_BARBAR, 10.0, noise_std=0.002, seed=seed)
    t = tr.settling_time(np.full(4, 0.02))
    assert t is not None and t < 5.0, t
    assert np.abs(tr.estimation_error[20:]).max() < 0.05  # after 1 s; measured: 0.023 at worst (a velocity)


@pytest.mark.parametrize("name", ["lqr", "nmpc"])
def test_the_other_balancers_take_the_ekf(name):
    """Measured: LQR 2.7 s, NMPC 2.0 s (seed 1)."""
    controller = controllers.make(name, observer="ekf")
    assert controller.label.endswith("+ EKF")
    tr = pdip_mj.simulate(controller, paper.X_BARBAR, 6.0, noise_std=0.002, seed=1)
    t = tr.settling_time(np.full(4, 0.02))
    assert t is not None and t < 5.0, t


@pytest.mark.skipif("swingup" not in controllers.available(), reason="no swing-up controller registered")
def test_a_swing_up_with_the_ekf_catches_and_balances():
    """From hanging at noise_std = 0.002: caught, never fallen, within 2 cm / 0.02 rad (mod 2π) over the last 2 s."""
    tr = pdip_mj.simulate(controllers.make("swingup", observer="ekf"), None, 15.0, task="swingup", noise_std=0.002,
                          seed=0)
    assert tr.fell_at is None
    assert np.abs(tr.goal_error[-40:]).max() < 0.02  # measured: 0.0116


def test_the_ekf_tracks_pendulums_turning_through_full_circles_where_the_kalman_filter_cannot():
    """Noise σ = 2 mm / mrad.  After the first second (the unknown start velocities): EKF within 0.01 on the
    positions and 0.15 on the velocities (measured 0.0033 and 0.046); the Kalman filter's model is the upright
    linearisation, and it is off by more than 1 rad and 50 rad/s (measured 9.3 rad, 349 rad/s)."""
    t, x, e_ekf, e_kalman, ekf = _track(noise_std=0.002)
    turned = np.abs(x[:, [1, 3]] - np.pi).max(axis=0)
    assert np.all(turned > 4 * np.pi), turned  # from hanging, over the top and on round: measured 30 rad
    after = t >= 1.0
    assert np.abs(e_ekf[after, :4]).max() < 0.01
    assert np.abs(e_ekf[after, 4:]).max() < 0.15
    assert np.sqrt(np.mean(e_ekf[after, 4:] ** 2)) < 0.02  # measured: 0.008
    assert np.abs(e_kalman[after, :4]).max() > 1.0 and np.abs(e_kalman[after, 4:]).max() > 50.0
    P = ekf.covariance
    np.testing.assert_array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0


def test_noise_free_the_estimate_is_the_true_state_through_full_circles():
    """MuJoCo's plant is the analytic model (tests/test_crosschecks.py), so without noise the innovations are RK4's
    error alone: within 1e-5 and 2e-4 of the true state at every step (measured 2.1e-6 rad, 4.4e-5 rad/s), from
    rest near hanging through ~33 rad."""
    _, x, e_ekf, _, _ = _track(noise_std=0.0, initial_state=[0.0, np.pi - 0.05, 0.0, np.pi + 0.05, 0, 0, 0, 0])
    assert np.abs(x[:, [1, 3]] - np.pi).max() > 4 * np.pi
    assert np.abs(e_ekf[:, :4]).max() < 1e-5 and np.abs(e_ekf[:, 4:]).max() < 2e-4


def test_noise_free_on_the_exact_model_the_estimate_is_the_model_prediction():
    """From rest near hanging, inputs from `_pump`, no noise.  Measurements from the filter's own prediction F:
    the innovations vanish and x̂(k|k) = F(x̂(k−1|k−1), u(k−1)) to round-off (measured 0).  From the continuous
    model, `lagrangian.dynamics` integrated to 1e-11: the estimate is the truth to RK4's error (4 steps of
    12.5 ms), within 1e-5 and 2e-4 (measured 1.6e-6 rad, 4.4e-5 rad/s) through more than three turns."""
    x0 = np.array([0.0, np.pi - 0.05, 0.0, np.pi + 0.05, 0.0, 0.0, 0.0, 0.0])
    own, exact = make_observer("ekf", PLANT), make_observer("ekf", PLANT)
    x_own = x_exact = x0
    estimate = own.make_step({"measured": x0[:4]}, np.zeros(2))
    np.testing.assert_array_equal(estimate, x0)  # x̂(0|0) = [y(0); 0]
    exact.make_step({"measured": x0[:4]}, np.zeros(2))
    errors, turned = [], 0.0
    for _ in range(140):  # 7 s
        u_own, u_exact = _pump(x_own), _pump(x_exact)
        x_own = own.predict(x_own, u_own)
        estimate = own.make_step({"measured": x_own[:4]}, u_own)
        np.testing.assert_allclose(estimate, x_own, rtol=0, atol=1e-12)
        x_exact = solve_ivp(lambda _, s, u=u_exact: lagrangian.dynamics(s, u), (0.0, PLANT.Ts), x_exact,
                            method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
        errors.append(exact.make_step({"measured": x_exact[:4]}, u_exact) - x_exact)
        turned = max(turned, np.abs(x_exact[[1, 3]] - np.pi).max())
    errors = np.abs(np.array(errors))
    assert turned > 6 * np.pi, turned  # measured: 21 rad
    assert errors[:, :4].max() < 1e-5 and errors[:, 4:].max() < 2e-4, (errors[:, :4].max(), errors[:, 4:].max())


def test_the_ekf_is_an_observer_with_checked_options():
    assert "ekf" in OBSERVERS
    defaults = describe_observer("ekf")
    assert defaults == {"noise_std": 0.002, "cart_accel_std": ExtendedKalman.DEFAULT_CART_ACCEL_STD,
                        "pole_accel_std": ExtendedKalman.DEFAULT_POLE_ACCEL_STD,
                        "position_std": ExtendedKalman.DEFAULT_POSITION_STD,
                        "initial_velocity_std": ExtendedKalman.DEFAULT_INITIAL_VELOCITY_STD,
                        "substeps": ExtendedKalman.DEFAULT_SUBSTEPS}
    ekf = make_observer("ekf", PLANT)
    assert isinstance(ekf, Observer) and ekf.name == "ekf" and ekf.disturbance is None
    assert ekf.options == defaults == make_observer("ekf", PLANT, ekf.options).options  # the values in effect
    np.testing.assert_array_equal(make_observer("ekf", PLANT, {"noise_std": 0.01}).R, 1e-4 * np.eye(4))
    assert make_observer("ekf", PLANT, {"position_std": 0}).options["position_std"] == 0.0


@pytest.mark.parametrize("options, match", [
    ({"noise_std": 0}, "noise_std must be > 0"),
    ({"noise_std": "2 mm"}, "noise_std must be a number"),
    ({"cart_accel_std": -1.0}, "cart_accel_std must be > 0"),
    ({"pole_accel_std": np.nan}, "pole_accel_std must be finite"),
    ({"position_std": -1e-3}, "position_std must be >= 0"),
    ({"noise_std": 1e200}, r"noise_std must be in \[1e-06, 1000\] m and rad, got 1e\+200"),
    ({"noise_std": 1e-200}, r"noise_std must be in \[1e-06, 1000\]"),
    ({"cart_accel_std": 1e300}, r"cart_accel_std must be in \[1e-06, 1000\]"),
    ({"substeps": 10**9}, "substeps must be at most 100"),
    ({"initial_velocity_std": 0.0}, "initial_velocity_std must be > 0"),
    ({"substeps": 0}, "substeps must be an integer >= 1"),
    ({"substeps": 2.5}, "substeps must be an integer"),
    ({"Qn": 1.0}, r"observer 'ekf' takes no option\(s\) \['Qn'\]; its options: .*noise_std"),
])
def test_bad_ekf_options_are_refused(options, match):
    with pytest.raises(InputError, match=match):
        controllers.make("ofmpc", observer="ekf", observer_options=options)
