"""Controllers that know the plant's input delay (`pdip_mj.controllers.delay`): the maths against independent
constructions (the continuous plant with its input delayed, the undelayed designs, the QP built from arrays),
delay=0 being today's controllers bit for bit, the options (defaults by the delay, presets, settings, the
listing), bad input, and (once the plant has its delay) the closed loops."""

import dataclasses
import math

import dm_env
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import pdip_mj
from pdip_mj import InputError, controllers, lagrangian, paper, scenarios
from pdip_mj.cli.listing import option_lines
from pdip_mj.controllers import design
from pdip_mj.controllers.delay import DelayModel, split_zoh
from pdip_mj.controllers.mpc_qp import MAX_PARAMETER, build_qp
from pdip_mj.controllers.nmpc import NMPC
from pdip_mj.controllers.qp import INFINITY
from pdip_mj.params import Params

TS = 0.05
#: Delays on and off the control grid: 1/4 period, 1, 1.5, 2, 2.75 and 3 periods.
DELAYS = (0.0125, 0.05, 0.075, 0.1, 0.1375, 0.15)
#: Every controller (and form) that takes a delay, with the options that choose it.
DELAY_AWARE = [("lqr", {}), ("ofmpc", {}), ("ofmpc", {"form": "disturbance"}), ("nmpc", {}), ("nmpc-rti", {}),
               ("swingup", {})]
PHYSICS_STEP = 0.0025

#: The plant side of issue 26 (the rig's effects on `pdip_mj.Run`) is not in this branch yet.
HAS_DELAYED_PLANT = "input_delay" in {f.name for f in dataclasses.fields(pdip_mj.Run)}
needs_delayed_plant = pytest.mark.skipif(
    not HAS_DELAYED_PLANT, reason="needs the delayed plant: pdip_mj.Run(input_delay=...) (issue 26's plant side)")


def time_step(x, first=False, measured=None):
    """A time step of the state x read in full (``measured`` = the positions unless given)."""
    obs = {"position": x[:4].copy(), "velocity": x[4:].copy(),
           "measured": x[:4].copy() if measured is None else measured}
    return dm_env.TimeStep(dm_env.StepType.FIRST if first else dm_env.StepType.MID, 0.0, 1.0, obs)


# --- the augmented model -----------------------------------------------------------------------------------

def delayed_response(A, B, Ts, delay, inputs, x0):
    """x(k) of ẋ = A x + B u(t − delay), u held over each period (0 before the first), by solve_ivp."""
    def u_at(t):
        k = math.floor((t - delay) / Ts + 1e-12)
        return inputs[k] if 0 <= k < len(inputs) else np.zeros(B.shape[1])

    xs, x = [x0], x0
    for k in range(len(inputs)):
        # piece by piece between the input's switching times inside [kTs, (k+1)Ts)
        t0, t1 = k * Ts, (k + 1) * Ts
        cuts = sorted({t0, t1, *(j * Ts + delay for j in range(len(inputs) + 1) if t0 < j * Ts + delay < t1)})
        for a, b in zip(cuts[:-1], cuts[1:]):
            u = u_at(0.5 * (a + b))
            x = scipy.integrate.solve_ivp(lambda t, z, u=u: A @ z + B @ u, (a, b), x, rtol=1e-12, atol=1e-14).y[:, -1]
        xs.append(x)
    return np.array(xs)


@pytest.mark.parametrize("delay", DELAYS)
def test_augmented_model_is_the_delayed_plant(delay):
    """The design model ξ(k+1) = A_ξ ξ + B_ξ u of a controller told the delay reproduces the continuous linear plant
    with its input delayed (solve_ivp, 12 random inputs): to 1e-9 of the state's largest entry."""
    c = controllers.make("lqr", delay=delay)
    A, B = lagrangian.linearize(Params())
    rng = np.random.default_rng(1)
    inputs = rng.uniform(-1, 1, (12, 2))
    x0 = 0.01 * rng.standard_normal(8)
    exact = delayed_response(A, B, TS, delay, inputs, x0)
    n_q = math.ceil(delay / TS - 1e-9)
    assert c.delay_model.n_q == n_q and c.design_plant.A.shape == (8 + 2 * n_q, 8 + 2 * n_q)
    xi = np.concatenate([x0, np.zeros(2 * n_q)])
    worst = 0.0
    for k, u in enumerate(inputs):
        xi = c.design_plant.A @ xi + c.design_plant.B @ u
        worst = max(worst, np.abs(xi[:8] - exact[k + 1]).max())
        assert np.array_equal(xi[8:10], u)  # u(k) is the queue's first block
    assert worst < 1e-9 * max(1.0, np.abs(exact).max()), worst
    np.testing.assert_allclose(c.delay_model.Gamma0 + c.delay_model.Gamma1, c.plant.B, rtol=0, atol=1e-12)


def test_split_zoh():
    """Γ_0 + Γ_1 = B_d, Φ = A_d, and Γ_0 is the ZOH of the period's last (1 − f) T_s."""
    A, B = lagrangian.linearize(Params())
    Phi, G0, G1 = split_zoh(A, B, TS, 0.3)
    Ad, Bd = lagrangian.discretize(A, B, TS)
    np.testing.assert_allclose(Phi, Ad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(G0 + G1, Bd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(G0, lagrangian.discretize(A, B, 0.7 * TS)[1], rtol=0, atol=1e-13)
    assert np.abs(G1).max() > 1e-3  # (the early piece is not nothing)


@pytest.mark.parametrize("name,options", DELAY_AWARE)
def test_no_delay_designs_on_the_plant_itself(name, options):
    """delay=0 (the default): the design model is the plant, the same arrays, and no inputs are kept."""
    c = controllers.make(name, delay=0.0, **options)
    assert c.design_plant is c.plant and not c.delay_model.active and c.history.past.shape == (0, 2)
    assert c.settings["delay"] == 0.0


# --- the designs -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("delay", (0.05, 0.075, 0.15, 0.0125))
def test_lqr_keeps_the_undelayed_poles(delay):
    """The LQR of the delayed model (the weight on x alone) is the predictor: its closed loop has the undelayed
    LQR's poles, and the queue's at 0 (a nilpotent block, so only to ~ε^(1/n_q))."""
    c, undelayed = controllers.make("lqr", delay=delay), controllers.make("lqr")
    poles = np.sort(np.abs(np.linalg.eigvals(c.design_plant.A - c.design_plant.B @ c.K)))[::-1]
    poles0 = np.sort(np.abs(np.linalg.eigvals(undelayed.plant.A - undelayed.plant.B @ undelayed.K)))[::-1]
    gap = np.abs(poles[:8] - poles0).max()
    assert gap < 1e-6, gap  # measured 6e-8 at most (75 ms)
    assert poles[8:].max() < 1e-4, poles[8:].max()  # measured 1e-5 at 150 ms (a 6×6 nilpotent block)


@pytest.mark.parametrize("delay", (0.05, 0.075, 0.15))
def test_kalman_gain_of_the_augmented_model_is_the_undelayed_gain(delay):
    """The steady-state Kalman filter of [x; queue] with (almost) no process noise on the queue has the undelayed
    filter's gain on x and ~0 on the queue: why the observers keep their gains (`controllers.observers`)."""
    c = controllers.make("lqr", delay=delay)
    nz = len(c.design_plant.A) - 8
    L, _, _ = design.kalman_gains(c.plant, np.eye(8), np.eye(4))
    La, _, _ = design.kalman_gains(c.design_plant, scipy.linalg.block_diag(np.eye(8), 1e-12 * np.eye(nz)), np.eye(4))
    np.testing.assert_allclose(La[:8], L, rtol=0, atol=1e-6)
    assert np.abs(La[8:]).max() < 1e-5, np.abs(La[8:]).max()


@pytest.mark.parametrize("observer", ("kalman", "disturbance"))
def test_observers_keep_their_gains(observer):
    told, undelayed = (controllers.make("ofmpc", observer=observer, delay=d) for d in (0.075, 0.0))
    assert np.array_equal(told.observer.L, undelayed.observer.L)


def test_riccati_recursion_runs_past_the_zero_gains():
    """On the delayed velocity form the recursion's first n_q gains are exactly 0: stopping there (min_steps=0)
    gives no terminal weight; the OfMPC runs on, and its unconstrained loop on the delayed linear plant is stable."""
    c = controllers.make("ofmpc", delay=0.1, tail="lqr")
    _, K_early = design.riccati_terminal_weight(c.At, c.Bt, c.Ct.T @ c.Q @ c.Ct, c.R)
    assert np.abs(K_early).max() == 0.0
    assert np.abs(c.pred.K).max() > 10.0, np.abs(c.pred.K).max()  # the converged gain (|K| ~ 1e2)
    # the loop on z = [ξ; ξ(k−1); u(k−1)]: x̃ = [ξ − ξ(k−1); C_ξ ξ(k−1)], u = u(k−1) − K_mpc x̃, ξ⁺ = A_ξ ξ + B_ξ u
    A, B, C = c.design_plant.A, c.design_plant.B, c.design_plant.C
    n = len(A)
    x_tilde = np.block([[np.eye(n), -np.eye(n), np.zeros((n, 2))], [np.zeros((4, n)), C, np.zeros((4, 2))]])
    u = np.hstack([np.zeros((2, 2 * n)), np.eye(2)]) - c.K_mpc @ x_tilde
    loop = np.vstack([np.hstack([A, np.zeros((n, n + 2))]) + B @ u, np.hstack([np.eye(n), np.zeros((n, n + 2))]), u])
    rho = design.spectral_radius(loop)
    assert rho < 0.95, rho  # measured 0.929


# --- the observers predict through the inputs in flight -----------------------------------------------------

def run_on_linear_plant(controller, steps, x0_scale=0.3, plant_delay=0.075, inputs=None):
    """The controller on the exact delayed linear plant (the augmented model of `plant_delay`, checked against
    solve_ivp above), full state observed without noise: (state errors of x̂, the controllers' d̂ sizes); the
    inputs appended to ``inputs``."""
    plant = controllers.make("lqr", delay=plant_delay).design_plant
    xi = np.zeros(len(plant.A))
    xi[:8] = x0_scale * np.array(paper.X_BARBAR, float)
    errors, pushes = [], []
    for k in range(steps):
        u = np.asarray(controller(time_step(xi[:8], k == 0)), float)
        if inputs is not None:
            inputs.append(u)
        errors.append(np.abs(controller.diagnostics.state_estimate - xi[:8]).max())
        d_hat = getattr(controller.observer, "d_hat", controller.observer.disturbance)
        pushes.append(0.0 if d_hat is None else np.abs(d_hat).max())
        xi = plant.A @ xi + plant.B @ u
    return np.array(errors), np.array(pushes)


@pytest.mark.parametrize("name,options", [("lqr", {"observer": "kalman"}), ("lqr", {"observer": "disturbance"}),
                                          ("ofmpc", {"form": "disturbance", "observer": "disturbance"})])
def test_linear_observers_predict_through_the_inputs_in_flight(name, options):
    """On the exact delayed linear plant, started at rest (so x̂(0) = x(0)), x̂ stays x and d̂ stays 0 to round-off
    when the observer knows the delay, and not when it does not (a disturbance observer then takes the inputs in
    flight for pushes)."""
    errors, pushes = run_on_linear_plant(controllers.make(name, delay=0.075, **options), 120)
    assert errors.max() < 1e-12 and pushes.max() < 1e-12, (errors.max(), pushes.max())  # measured ≤ 2e-15
    errors, pushes = run_on_linear_plant(controllers.make(name, delay=0.0, **options), 120)
    assert max(errors.max(), pushes.max()) > 1e-1, (errors.max(), pushes.max())  # measured ≥ 0.6


def test_deadbeat_disturbance_sees_no_push_from_the_inputs_in_flight():
    """The disturbance form's deadbeat observer: the residual r(k) = x − A x(k−1) − Γ_0 u(k−1−d) − Γ_1 u(k−2−d) is
    0 on the exact delayed plant (no push invented); told no delay, it takes the inputs in flight for pushes."""
    _, pushes = run_on_linear_plant(controllers.make("ofmpc", form="disturbance", delay=0.075), 60)
    assert pushes.max() < 1e-12, pushes.max()  # measured 6e-16
    _, pushes = run_on_linear_plant(controllers.make("ofmpc", form="disturbance"), 60)
    assert pushes.max() > 0.1, pushes.max()


@pytest.mark.parametrize("delay", (0.05, 0.075, 0.1375))
def test_velocity_form_equals_its_disturbance_model_with_a_delay(delay):
    """The velocity form stays the disturbance-model MPC with B_d = I, C_d = 0, the deadbeat observer and the moves
    cost when both are built on the delayed model (independent constructions: Δz in x̃ against z in ξ): the same
    inputs to round-off on the delayed linear plant from x̿, the input limits active."""
    inputs = {}
    for form in ({}, {"form": "disturbance", "cost": "moves", "observer_options": {"model": "state"}}):
        inputs[bool(form)] = us = []
        run_on_linear_plant(controllers.make("ofmpc", delay=delay, N=20, Nu=8, **form), 80, 1.0, delay, us)
    velocity, disturbance = np.array(inputs[False]), np.array(inputs[True])
    assert (np.abs(velocity) >= 5.0 - 1e-12).sum() >= 4  # saturated (measured 4, 6, 12 samples)
    assert np.abs(velocity - disturbance).max() < 1e-9, np.abs(velocity - disturbance).max()  # measured ≤ 1.5e-10


@pytest.mark.parametrize("observer", ("ekf", "disturbance-ekf"))
def test_ekfs_predict_through_the_inputs_in_flight(observer):
    """The EKFs on the nonlinear model (its own RK4 at each 2.5 ms step, each step's force the command issued
    62.5 ms earlier, 1.25 periods): x̂ converges to x told the delay (to the RK4 discrepancy), and not untold."""
    model = lagrangian.ScalarModel(Params())
    lag_steps = round(0.0625 / PHYSICS_STEP)
    worst = {}
    for told in (0.0625, 0.0):
        c = controllers.make("lqr", observer=observer, delay=told)
        x = list(0.3 * np.array(paper.X_BARBAR, float))
        issued, errors = [], []
        for k in range(80):
            u = np.asarray(c(time_step(np.array(x), k == 0)), float)
            errors.append(np.abs(c.diagnostics.state_estimate - np.array(x)).max())
            for _ in range(round(TS / PHYSICS_STEP)):
                issued.append(u)
                force = issued[-1 - lag_steps] if len(issued) > lag_steps else np.zeros(2)
                x = model.step(x, float(force[0]), float(force[1]), PHYSICS_STEP, 1)
        worst[told] = max(errors[-20:])
    assert worst[0.0625] < 1e-8, worst  # measured 4e-10
    assert worst[0.0] > 1e-3, worst


# --- the NMPC ----------------------------------------------------------------------------------------------

def reference_delayed_qp(c, x, u, s):
    """The delayed NMPC's QP rebuilt from arrays: the Jacobian at (x, u), the split ZOH, the augmented model, the
    velocity form, `design.prediction`, `build_qp`."""
    A, B = lagrangian.jacobian(x, u, c.params)
    dm = c.delay_model
    Phi, G0, G1 = split_zoh(A, B, c.Ts, dm.f)
    local = DelayModel(dm.delay, dm.Ts, dm.d, dm.f, Phi, G0 + G1, G0, G1)
    At, Bt, Ct = design.velocity_form(design.Plant(*local.augmented(design.C_OUT), c.Ts, c.params))
    pred = design.prediction(At, Bt, Ct, c.Q, c.R, c.P_N, c.N, c.Nu, c.pred.K)
    qp, rows = build_qp(pred, c.tail, u_max=c.u_max, x_max=c.params.x_max, soft_penalty=c.soft_penalty,
                        slack_weight=c.slack_weight, input_horizon=c.input_horizon)
    q, lower, upper = qp.data(s)
    if c.workspace.relaxed:  # solved again without the input limits of the tail's moves
        tail = slice(2 * c.Nu, rows["input"].stop)
        lower[tail], upper[tail] = -INFINITY, INFINITY
    return {"H": qp.H, "q": q, "A": qp.A, "l": lower, "u": upper}


@pytest.mark.parametrize("name,delay", [("nmpc", 0.05), ("nmpc", 0.075), ("nmpc-rti", 0.1375), ("nmpc", 0.0125)])
def test_delayed_nmpc_qp_is_the_reference(monkeypatch, name, delay):
    """Every QP of a delayed NMPC run equals the construction from arrays at its linearisation point, to 1e-9
    relative (those solved without the tail's input limits too); the NMPC's point is x̂(k) advanced through the
    inputs in flight.  (On the ideal plant, from x̄: the QPs' construction does not depend on the plant.)"""
    gaps, points, steps = [], [], []
    solve = NMPC._solve

    def checked(self, s, s_scale, x_hat):
        expected = self.advance(x_hat, self.delay_model.segments_in_flight(self.history.past))
        prepared = self._prepared
        result = solve(self, s, s_scale, x_hat)
        ws = self.workspace
        if not prepared:  # prepared in this step: at x̂(k) advanced (the RTI's are prepared after the step before)
            points.append(np.array_equal(np.asarray(ws.point[0]), expected))
        if ws.point is not None and np.abs(x_hat).max() <= MAX_PARAMETER:
            ref = reference_delayed_qp(self, np.asarray(ws.point[0]), np.asarray(ws.point[1]), s)
            steps.append(ws.relaxed)
            for key, fast in {"H": ws.H, "q": ws.q, "A": ws.A, "l": ws.l, "u": ws.u}.items():
                finite = np.abs(ref[key]) < INFINITY
                assert np.array_equal(fast[~finite], ref[key][~finite]), key
                gaps.append(np.abs(fast[finite] - ref[key][finite]).max() / max(1, np.abs(ref[key][finite]).max()))
        return result

    monkeypatch.setattr(NMPC, "_solve", checked)
    pdip_mj.simulate(controllers.make(name, delay=delay), paper.X_BAR, 1.5)
    assert len(steps) == 30 and max(gaps) < 1e-9, (len(steps), max(gaps))  # measured ≤ 1e-14 (18 relaxed at 50 ms)
    assert all(points) and len(points) == (1 if name == "nmpc-rti" else 30)


def test_linearisation_point_is_advanced_through_the_queue():
    """The NMPC linearises where u(k) starts to act: x̂ advanced by the model through the inputs in flight (75 ms:
    u(k−2) for 25 ms, then u(k−1) for 50 ms), RK4 with 2 steps a period and at least one a piece."""
    c = controllers.make("nmpc", delay=0.075)
    c.history.past[:] = [[1.0, -1.0], [0.5, 0.2], [0.0, 0.0]]
    x = np.array(paper.X_BARBAR, float)
    point = c.advance(x, c.delay_model.segments_in_flight(c.history.past))
    m = lagrangian.ScalarModel(c.params)
    by_hand = m.step(m.step(x.tolist(), 0.5, 0.2, 0.025, 1), 1.0, -1.0, 0.05, 2)
    np.testing.assert_allclose(point, by_hand, rtol=0, atol=1e-15)


# --- options, defaults, presets ----------------------------------------------------------------------------

def test_horizons_follow_the_delay():
    """N, Nu left to None: the OfMPC's paper horizons (10, 3) without a delay and (20, 8) with one; the NMPC's
    N_u 8, or 8 + n_q; the disturbance form keeps 10, 3.  Given ones win; settings record the values in effect."""
    assert (controllers.make("ofmpc").N, controllers.make("ofmpc").Nu) == (10, 3)
    c = controllers.make("ofmpc", delay=0.05)
    assert (c.N, c.Nu, c.settings["N"], c.settings["Nu"]) == (20, 8, 20, 8)
    c = controllers.make("ofmpc", delay=0.05, N=12)
    assert (c.N, c.Nu) == (12, 8)
    for delay, Nu in ((0.0, 8), (0.0125, 9), (0.05, 9), (0.075, 10), (0.15, 11)):
        assert controllers.make("nmpc", delay=delay).settings["Nu"] == Nu, delay
    c = controllers.make("ofmpc", form="disturbance", delay=0.1)
    assert (c.N, c.Nu, c.settings["N"], c.settings["Nu"]) == (10, 3, 10, 3)


@pytest.mark.parametrize("name,options", [("ofmpc", {"observer": "kalman"}), ("nmpc-rti", {}),
                                          ("ofmpc", {"form": "disturbance", "cost": "moves"}),
                                          ("lqr", {"observer": "disturbance", "cancel_disturbance": True})])
def test_settings_rebuild_the_delayed_controller(name, options):
    """A delayed controller's settings (its horizons in effect) make the same controller again: the same inputs."""
    c = controllers.make(name, delay=0.075, **options)
    settings = {k: v for k, v in c.settings.items() if k != "name"}
    again = controllers.make(name, **settings)
    a = pdip_mj.simulate(c, paper.X_BARBAR, 1.0, noise_snr_db=35, seed=2)
    b = pdip_mj.simulate(again, paper.X_BARBAR, 1.0, noise_snr_db=35, seed=2)
    assert np.array_equal(a.u, b.u) and again.settings == c.settings


def test_presets_told_of_a_delay():
    """A preset with delay > 0 takes its delayed design scales and options (`DELAYED_DESIGN_SCALES`, `DELAYED_OPTIONS`);
    with delay=0 its own."""
    nominal = Params()
    c = controllers.make("ofmpc", preset="robust", delay=0.05)
    assert (c.params.M1, c.params.M2, c.params.ks) == pytest.approx((1.2 * nominal.M1, 1.2 * nominal.M2,
                                                                     0.8 * nominal.ks), rel=1e-15)
    assert (c.N, c.Nu, c.delay, c.observer.name) == (10, 3, 0.05, "disturbance")
    c = controllers.make("nmpc", preset="robust", delay=0.03)
    assert (c.params.M1, c.params.ks) == pytest.approx((1.2 * nominal.M1, 0.85 * nominal.ks), rel=1e-15)
    assert c.Nu == 9
    c = controllers.make("lqr", preset="robust", delay=0.05)
    assert c.params.M2 == pytest.approx(1.35 * nominal.M2, rel=1e-15) and np.diag(c.Q).tolist() == [5, 30, 5, 30]
    c = controllers.make("ofmpc", preset="robust", delay=0.05, N=15)  # an option given still wins
    assert (c.N, c.Nu) == (15, 3)
    for delay in (0, 0.0):
        c = controllers.make("ofmpc", preset="robust", delay=delay)
        assert c.params.M1 == pytest.approx(1.5 * nominal.M1, rel=1e-15) and (c.N, c.Nu) == (10, 3)
    assert pdip_mj.Run("nmpc", options={"preset": "robust", "delay": 0.05}).make_controller().params.ks == \
        pytest.approx(0.85 * nominal.ks, rel=1e-15)


def test_swingup_balancer_knows_the_delay():
    """The swing-up builds its balancer with its delay (and the delayed N_u as its input horizon); the balancer's
    options may not set a delay of their own."""
    c = controllers.make("swingup", delay=0.1)
    assert (c.balancer.delay, c.balancer.Nu, c.balancer.input_horizon) == (0.1, 10, 10)
    assert controllers.make("swingup").balancer.input_horizon == 8
    with pytest.raises(InputError, match=r"balancer_options may not set \['delay'\]"):
        controllers.make("swingup", balancer_options={"delay": 0.1})


def test_swingup_hands_its_inputs_in_flight_to_the_balancer():
    """At the catch the balancer takes over the swing-up's inputs in flight (`Controller.prime_inputs`): from the
    catching step on, both have issued the same inputs, pumping's among them."""
    c = controllers.make("swingup", delay=0.1)
    env = pdip_mj.load("swingup")  # hanging at rest
    ts = env.reset()
    caught = None
    for k in range(200):
        mode = c.mode
        ts = env.step(c(ts))
        if mode == "pump" and c.mode == "balance":
            caught = k
            assert np.abs(c.history.past[1:]).max() > 0.1  # the inputs in flight were the pumping's
            assert np.array_equal(c.balancer.history.past, c.history.past)
            assert np.array_equal(c.balancer.u_prev, c.u_prev)
            break
    assert caught is not None and caught > 10, caught


def test_listing_documents_the_delay():
    """``pdip-mj controllers`` lists the option, from its documentation, for each delay-aware controller."""
    for name in ("lqr", "ofmpc", "nmpc", "nmpc-rti", "swingup"):
        line = next(line for line in option_lines(name) if "--option delay=" in line)
        assert "(default 0.0)" in line and "input delay, s," in line and "fraction of a period" in line, line


# --- delay = 0 is today's controller -----------------------------------------------------------------------

@pytest.mark.parametrize("name,options", [*DELAY_AWARE, ("ofmpc", {"preset": "robust"}), ("nmpc", {"preset": "robust"}),
                                          ("lqr", {"preset": "robust"}), ("nmpc", {"observer": "ekf"}),
                                          ("nmpc-rti", {"observer": "disturbance-ekf"}),
                                          ("ofmpc", {"observer": "kalman"}),
                                          ("ofmpc", {"form": "disturbance", "observer": "disturbance"})])
def test_delay_zero_is_todays_controller(name, options):
    """delay=0 given runs exactly the controller made without it: bit for bit, 35 dB noise (the swing-up from its
    scenario's hanging start)."""
    facts = {"task": "swingup", "duration": 4.0} if name == "swingup" else {"initial_state": paper.X_BARBAR,
                                                                          "duration": 3.0}
    a, b = (pdip_mj.simulate(controllers.make(name, **given, **options), noise_snr_db=35, seed=1, **facts)
            for given in ({}, {"delay": 0.0}))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u) and np.array_equal(a.measured, b.measured)


# --- bad input ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", (-0.01, float("nan"), float("inf"), -float("inf"), 1.5, "0.05", True, None))
def test_bad_delay(value):
    """A negative, NaN, infinite, too long (> 1 s) or non-numeric delay is an InputError naming it, for every
    controller that takes one, with a preset, and when a Run is made."""
    for name, options in DELAY_AWARE:
        with pytest.raises(InputError, match="delay"):
            controllers.make(name, delay=value, **options)
    with pytest.raises(InputError, match="delay"):
        controllers.make("ofmpc", preset="robust", delay=value)
    with pytest.raises(InputError, match="delay"):
        pdip_mj.Run("nmpc", options={"delay": value})


def test_controllers_that_model_no_delay_refuse_one():
    """The reference NMPCs (the bench extra's) model no delay: a delay is refused, not ignored."""
    for name in ("converged-nmpc", "nmpc-iterated"):
        controllers.check(name, {"delay": 0.0})
        with pytest.raises(InputError, match="delay must be 0"):
            controllers.check(name, {"delay": 0.05})


# --- on the delayed plant ----------------------------------------------------------------------------------

@needs_delayed_plant
@pytest.mark.parametrize("name,options", [("lqr", {}), ("ofmpc", {}), ("nmpc", {}), ("nmpc-rti", {}),
                                          ("ofmpc", {"form": "disturbance"})])
@pytest.mark.parametrize("delay", (0.05, 0.075, 0.1, 0.15))
def test_full_state_settles_told_the_delay(name, options, delay):
    """Full state from x̿ on a plant with the input delay, the controller told it: settled within 1 cm / 0.01 rad
    in 5 s (the prototype: 2.1 to 3.9 s; the NMPCs' few tail-limit fallbacks at 150 ms allowed)."""
    run = pdip_mj.Run(name, options={"delay": delay, **options}, initial_state=tuple(paper.X_BARBAR), duration=10.0,
                      input_delay=delay)
    summary = pdip_mj.simulate(run).summary()
    assert summary["fell_at_s"] is None and summary["settling_time_s"] is not None, summary
    assert summary["settling_time_s"] < 5.0, summary["settling_time_s"]


@needs_delayed_plant
@pytest.mark.parametrize("name", ("ofmpc", "nmpc", "lqr"))
def test_robust_presets_hold_a_delay_on_outputs_only(name):
    """Outputs only at 35 dB, ``preset="robust", delay=0.05`` on a 50 ms plant, from x̄ and x̿, 3 seeds each: no
    fall, and within 2 cm / 0.02 rad by 6 s (the prototype: 0 falls in 80, the latest entry 4.15 s)."""
    band = np.full(4, 0.02)
    for x0 in (paper.X_BAR, paper.X_BARBAR):
        for seed in range(3):
            run = pdip_mj.Run(name, options={"preset": "robust", "delay": 0.05}, initial_state=tuple(x0),
                              duration=10.0, noise_snr_db=35.0, seed=seed, input_delay=0.05)
            tr = pdip_mj.simulate(run)
            assert tr.summary()["fell_at_s"] is None, (x0, seed)
            entry = tr.settling_time(band)
            assert entry is not None and entry < 6.0, (x0, seed, entry)


@needs_delayed_plant
def test_swingup_told_the_rig_settles():
    """The swing-up on the typical rig's delay and lag, told delay = input_delay + actuator_tau = 0.03 s: settles
    (the prototype: 100 of 100 seeds, at most 6.05 s; unaware 92)."""
    for seed in range(3):
        run = scenarios.get("swingup")
        run = run.replace(options={**run.options, "delay": 0.03}, seed=seed, input_delay=0.01, actuator_tau=0.02)
        assert pdip_mj.simulate(run).summary()["settling_time_s"] is not None, seed
