"""The controllers hold where they can: reset repeats a fresh run, the exact QP backend never falls back and
agrees with OSQP, long horizons and other sampling periods stay well posed, out-of-range estimates fall back."""

import warnings

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, InputError, Params, controllers, paper
from pdip_mj.controllers import design
from pdip_mj.scenarios import stress_starts

HARD_START = [0.99, 0.05, -0.99, -0.05, 2.0, 0.0, -2.0, 0.0]
HARD_PLANT = Params(Fc1=0.3, Fc2=0.2, Tc1=1e-3, Tc2=2e-3).scaled_masses(1.5)
HARD_GUST = Disturbance((3.0, 0.05, -2.0, 0.0), "gust", start=0.5, duration=1.0)


@pytest.mark.parametrize("name, options", [
    ("ofmpc", {}), ("ofmpc", {"solver": "osqp"}), ("ofmpc", {"observer": "kalman"}),
    ("ofmpc", {"observer": "disturbance"}), ("ofmpc", {"N": 30, "Nu": 6, "tail": "lqr"}),
    ("lqr", {"observer": "disturbance"}),
])
def test_reset_behaves_like_a_fresh_controller(name, options):
    """After reset (time_step.first()), every controller, observer and backend repeats a fresh one's run bit for
    bit, on a hard case (rail start, dry friction, 1.5x masses, a gust, noise)."""
    kwargs = dict(initial_state=HARD_START, duration=5, params=HARD_PLANT, disturbance=HARD_GUST, seed=7,
                  noise_snr_db=40 if options.get("observer") else None)
    c = controllers.make(name, **options)
    a = pdip_mj.simulate(c, **kwargs)
    b = pdip_mj.simulate(c, **kwargs)
    fresh = pdip_mj.simulate(controllers.make(name, **options), **kwargs)
    np.testing.assert_array_equal(b.u, a.u)
    np.testing.assert_array_equal(fresh.u, a.u)


def _fallbacks_and_agreement(starts, duration=3.0):
    """Closed loop with the exact backend; at every step the OSQP backend solves the same QP (same x̃ and
    u(k−1)).  Returns (exact fallbacks, steps, worst |Δu_exact − Δu_osqp| over balanced steps both solved)."""
    fallbacks = steps = 0
    worst = 0.0
    for x0 in starts:
        tight = {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 20000}
        exact, reference = controllers.make("ofmpc"), controllers.make("ofmpc", solver="osqp", solver_settings=tight)
        env = pdip_mj.load(task_kwargs={"initial_state": x0, "time_limit": duration})
        ts = env.reset()
        while not ts.last():
            u_prev = exact.u_prev.copy()
            u = exact(ts)
            if ts.first():
                reference.reset()
            reference.u_prev = u_prev
            reference(ts)
            steps += 1
            fallbacks += exact.diagnostics.fallback is not None
            balanced = np.abs(env.physics.state()[[1, 3]]).max() < 0.5
            if balanced and reference.diagnostics.fallback is None:
                worst = max(worst, np.abs(exact.diagnostics.raw_action - reference.diagnostics.raw_action).max())
            ts = env.step(u)
    return fallbacks, steps, worst


def test_exact_backend_never_falls_back_and_agrees_with_osqp():
    """A quick version of the slow floor below: 40 random and 20 rail starts."""
    fallbacks, steps, worst = _fallbacks_and_agreement(stress_starts(40, 20, seed=1))
    assert fallbacks == 0 and steps == 60 * 60
    assert worst <= 1e-6, worst  # measured ~8e-7 at OSQP's tight tolerances 1e-8


@pytest.mark.slow
def test_exact_backend_never_falls_back_over_500_random_and_120_rail_starts():
    """The floor: 0 fallbacks; Δu within 1e-6 of OSQP (tight) at every balanced step both solved.
    OSQP itself, at its defaults, falls back on 7078 of these 30000 random-start steps and 1515 of 7200
    rail steps (`bench/bench_solvers.py`)."""
    fallbacks, steps, worst = _fallbacks_and_agreement(stress_starts(500, 120))
    assert fallbacks == 0 and steps == 620 * 60
    assert worst <= 1e-6, worst


@pytest.mark.parametrize("x0", [paper.X_BAR, paper.X_BARBAR], ids=["xbar", "xbarbar"])
def test_backends_agree_along_the_paper_runs(x0):
    """Δu of the exact and the OSQP backend agree to 1e-9 at every step of the paper's runs (OSQP's active
    set is certified there on every step)."""
    exact, reference = controllers.make("ofmpc"), controllers.make("ofmpc", solver="osqp")
    env = pdip_mj.load(task_kwargs={"initial_state": x0, "time_limit": 10.0})
    ts, worst = env.reset(), 0.0
    while not ts.last():
        u_prev = exact.u_prev.copy()
        u = exact(ts)
        reference.u_prev = u_prev
        reference(ts)
        assert exact.diagnostics.fallback is None and reference.diagnostics.fallback is None
        worst = max(worst, np.abs(exact.diagnostics.raw_action - reference.diagnostics.raw_action).max())
        ts = env.step(u)
    assert worst <= 1e-9, worst


@pytest.mark.parametrize("N, Nu", [(50, 10), (100, 20)])
def test_long_horizons_settle_with_the_default_backend(N, Nu):
    """N = 50 and 100 settle from x̿ within 5 s with 0 fallbacks; the paper's law would be ill-conditioned
    there (condition 4.8e10 at N = 50, refused at N = 100), so the default switches to the LQR tail and says so."""
    with pytest.warns(UserWarning, match="pre-stabilised"):
        c = controllers.make("ofmpc", N=N, Nu=Nu)
    assert c.tail == "lqr" and c.condition_number < 10  # measured 1.22
    tr = pdip_mj.simulate(c, paper.X_BARBAR, duration=10)
    assert tr.summary()["fallback_count"] == 0
    assert tr.settling_time() is not None and tr.settling_time() < 5.0, tr.settling_time()


def test_the_paper_horizons_keep_the_paper_law():
    c = controllers.make("ofmpc")
    assert c.tail == "zero" and 900 < c.condition_number < 1000  # measured 9.6e2
    with pytest.raises(InputError, match=r"over N·Ts = 5 s \(> 2.5 s\).*use tail='lqr'"):  # condition ~1e20
        controllers.make("ofmpc", N=100, Nu=20, tail="zero")


@pytest.mark.parametrize("Ts", [0.005, 0.01, 0.1, 0.2])
def test_a_reasonable_sampling_period_gives_a_stable_design(Ts):
    """The Riccati recursion converges at short periods as at long ones (Ts = 0.005 s takes ~1500 steps)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        c = controllers.make("ofmpc", Ts=Ts)
    # at Ts = 0.2 s, N = 10 spans 2 s of the unstable plant: the paper's law is ill-conditioned, and it says so
    assert bool(caught) == (Ts == 0.2) and c.tail == ("lqr" if Ts == 0.2 else "zero")
    assert design.spectral_radius(design.velocity_closed_loop(c.plant, c.K_mpc)) < 1


@pytest.mark.parametrize("solver", ["exact", "osqp"])
def test_an_estimate_beyond_the_solvers_range_is_a_fallback_not_a_stale_plan(solver):
    """A state estimate of ~1e30 is a recorded fallback, not a solve: OSQP would reject the update (it prints an
    error and keeps its old data), and a controller that reported "solved" would apply the previous plan."""

    class Step:
        def __init__(self, x, first=False):
            self.observation = {"position": x[:4], "velocity": x[4:], "measured": x[:4]}
            self._first = first

        def first(self):
            return self._first

    c = controllers.make("ofmpc", solver=solver)
    c(Step(paper.X_BARBAR, first=True))
    assert c.diagnostics.status == "solved"
    c(Step(np.r_[1e30, 0, 0, 0, 0, 0, 0, 0]))
    assert c.diagnostics.status != "solved" and c.diagnostics.fallback in ("shifted_plan", "lqr")
