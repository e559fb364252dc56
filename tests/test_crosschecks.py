"""MuJoCo against the analytic Lagrangian and the paper's printed numbers: cross-checks 1–6, numbered below."""

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pdip_mj import Params, build_model, crosschecks, lagrangian
from pdip_mj.model import PIVOT_HEIGHT

HEAVY_STIFF = Params(M1=2.0, M2=1.5, m1=0.2, ks=60.0, lo=0.15)  # heavier carts, a stiffer spring


# 1. Accelerations: relative error ≤ 1e-9 at 200 random states and inputs (round-off, ~1e-14, is seen).
@pytest.mark.parametrize("params", [Params(), HEAVY_STIFF, Params(h=0.3, d=0.25, l1=0.3, mu1=0.05, v2=0.02)],
                         ids=["table1", "heavy-stiff", "other-geometry"])
def test_mujoco_qacc_equals_exact_lagrangian(params):
    assert crosschecks.max_relative_qacc_error(params, n=200, seed=1) <= 1e-9


def test_qacc_check_detects_a_wrong_model():
    """The check is not vacuous: MuJoCo built for other parameters fails it."""
    assert crosschecks.max_relative_qacc_error(Params(), model=build_model(Params(ks=25.0))) > 1e-4


# 2. Mass matrix: mj_fullM equals M(q) to 1e-12 (absolute, kg and kg·m).
def test_mass_matrix():
    mj = crosschecks.MujocoDynamics(build_model(HEAVY_STIFF))
    for q, _, _ in zip(*crosschecks.sample(np.random.default_rng(2), 50, **crosschecks.CHECK_BOX)):
        np.testing.assert_allclose(mj.mass_matrix(q), lagrangian.mass_matrix(q, HEAVY_STIFF), atol=1e-12, rtol=0)


# 3. Energy with damping off: MuJoCo's and the analytic energy agree to 1e-12 J at every step, and RK4 at
#    the model's 2.5 ms step conserves it to 1e-7 J over a 5 s free swing (3.1e-8 J is seen, on E ≈ 0.52 J).
def test_energy_agrees_and_is_conserved():
    p = Params(mu1=0, mu2=0, v1=0, v2=0)
    model = build_model(p)
    model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    data = mujoco.MjData(model)
    data.qpos[:] = [0.05, 0.3, -0.1, -0.2]
    mujoco.mj_forward(model, data)
    offset = (p.M1 + p.M2 + p.m1 + p.m2) * p.g * PIVOT_HEIGHT  # MuJoCo's potential is from the floor
    E0 = lagrangian.energy(data.qpos, data.qvel, p)
    agree, drift = 0.0, 0.0
    while data.time < 5.0:
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)  # energy of the state after the step, not of RK4's last stage
        E = lagrangian.energy(data.qpos, data.qvel, p)
        agree = max(agree, abs(data.energy.sum() - offset - E))
        drift = max(drift, abs(E - E0))
    assert E0 > 0.1  # a real swing: the spring and gravity exchange energy
    assert agree <= 1e-12
    assert drift <= 1e-7


# 4. Trajectory: a 3 s passive run from a tilted start matches solve_ivp (DOP853, rtol = atol = 1e-12) within
#    1e-6 at the model's RK4 2.5 ms step (~2e-9 is seen) and within 1e-9 at 0.25 ms.
@pytest.mark.parametrize("timestep, bound", [(None, 1e-6), (0.00025, 1e-9)])
def test_passive_trajectory_matches_solve_ivp(timestep, bound):
    x0 = np.array([0.04, -0.1, 0.04, -0.15, 0.1, 0.0, -0.1, 0.2])
    model = build_model()
    if timestep is not None:
        model.opt.timestep = timestep
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = x0[:4], x0[4:]
    times = np.arange(1, 31) * 0.1
    sol = solve_ivp(lambda t, x: lagrangian.dynamics(x, np.zeros(2)), (0, 3.0), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=times)
    steps = int(round(0.1 / model.opt.timestep))
    worst = 0.0
    for k, t in enumerate(times):
        mujoco.mj_step(model, data, steps)
        assert data.time == pytest.approx(t, abs=1e-12)
        worst = max(worst, np.abs(np.concatenate([data.qpos, data.qvel]) - sol.y[:, k]).max())
    assert np.abs(sol.y[1]).max() > 0.2  # the pendulums actually fell away from the upright
    assert worst <= bound


# 5. Linearisation: analytic = MuJoCo finite differences (≤ 1e-6, FD truncation) and the paper's printed
#    numbers within ERRATA 7's bounds (stiffness columns 0.02, B 1e-4).
def test_linearization_matches_mujoco_finite_differences():
    for params in (Params(), HEAVY_STIFF):
        A, B = lagrangian.linearize(params)
        A_fd, B_fd = crosschecks.mujoco_linearization(params)
        np.testing.assert_allclose(A, A_fd, atol=1e-6, rtol=0)
        np.testing.assert_allclose(B, B_fd, atol=1e-9, rtol=0)


def test_linearization_matches_the_paper():
    """ERRATA 7: the stiffness columns and B agree with the print; the damping columns do not."""
    cmp = crosschecks.linearization_vs_paper()
    assert cmp.agrees, cmp  # measured: worst stiffness entry 0.0192 (0.20 %), B 4.5e-5 (rounding 5e-5)
    assert cmp.damping > 1e-3  # the printed damping columns are off; this records it
    # The check can fail: a 2 % stiffer spring, or the uniform-rod inertia 1/3 m l² instead of 4/3 m l².
    rod = 1 / 3 * Params().m1 * Params().l1 ** 2
    for wrong in (Params(ks=25.0), Params(J1=rod, J2=rod)):
        assert not crosschecks.linearization_vs_paper(wrong).agrees


# 6. Paper geometry: same linearisation; accelerations ~0.1–0.2 % apart near the upright, a few % further out.
def test_paper_geometry_against_exact():
    near = crosschecks.paper_geometry_deviation(crosschecks.NEAR_UPRIGHT)
    far = crosschecks.paper_geometry_deviation(crosschecks.FAR_FROM_UPRIGHT)
    print(f"paper geometry deviation: near upright {near:.3%}, far {far:.3%}")
    assert 1e-4 < near < 5e-3  # ERRATA 6: about 0.2 %
    assert 1e-2 < far < 0.1  # ERRATA 6: about 6 %
    assert crosschecks.max_relative_qacc_error(Params(), geometry="paper", box=crosschecks.FAR_FROM_UPRIGHT) > 1e-2
    for params in (Params(), HEAVY_STIFF):
        A_exact, B_exact = lagrangian.linearize(params, "exact")
        A_paper, B_paper = lagrangian.linearize(params, "paper")
        np.testing.assert_allclose(A_paper, A_exact, atol=1e-15, rtol=0)
        np.testing.assert_array_equal(B_paper, B_exact)


def test_jacobian_at_any_state_matches_mujoco_finite_differences():
    """lagrangian.jacobian(x, u), analytic, against central differences of MuJoCo's q̈ at 20 states and inputs
    far from the upright, in `crosschecks.CHECK_BOX`.  Measured: 2.1e-10 relative (A), 2.7e-8 (B), the differences'
    truncation and round-off; bound 1e-7.  The upright linearisation is far off there."""
    A0, _ = lagrangian.linearize()
    far = 0.0
    for q, qdot, u in zip(*crosschecks.sample(np.random.default_rng(0), 20, **crosschecks.CHECK_BOX)):
        x = np.concatenate([q, qdot])
        A, B = lagrangian.jacobian(x, u)
        A_fd, B_fd = crosschecks.mujoco_linearization(x0=x, u0=u)
        scale = max(1.0, np.abs(A_fd).max())
        assert np.abs(A - A_fd).max() / scale <= 1e-7
        assert np.abs(B - B_fd).max() <= 1e-7
        far = max(far, np.abs(A0 - A_fd).max() / scale)
    assert far > 1e-2  # the check can tell a wrong Jacobian from the right one
    np.testing.assert_allclose(lagrangian.jacobian(np.zeros(8), np.zeros(2))[0], A0, atol=1e-14)


def test_describe_box_is_the_text_of_the_box():
    """`crosschecks.describe_box` renders the boxes the checks sample, as ``pdip-mj check-model`` prints them."""
    assert crosschecks.describe_box() == "|x| <= 0.8 m, |theta| <= 0.5 rad, |qdot| <= 2, |u| <= 5 N"
    assert crosschecks.describe_box(crosschecks.CHECK_BOX) == crosschecks.describe_box()
    assert crosschecks.describe_box(crosschecks.NEAR_UPRIGHT) == "|x| <= 0.05 m, |theta| <= 0.05 rad, qdot = 0, u = 0 N"
    assert crosschecks.describe_box({"x": 0.3, "theta": 0.2}) == "|x| <= 0.3 m, |theta| <= 0.2 rad"
