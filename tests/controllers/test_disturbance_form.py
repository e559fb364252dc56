"""The disturbance-model form of the OfMPC (`pdip_mj.controllers.disturbance_form`) beside the paper's velocity form."""

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, Params, controllers, paper
from pdip_mj.closed_loop import rerun
from pdip_mj.controllers import design
from pdip_mj.controllers.disturbance_form import DisturbanceMPC
from pdip_mj.controllers.observers.disturbance_models import AugmentedKalman, DeadbeatDisturbance, rank_condition
from pdip_mj.controllers.qp import Solution
from pdip_mj.errors import InputError

#: The particular disturbance model, observer and cost that make the velocity form (Pannocchia et al. 2015).
VELOCITY_AS_DISTURBANCE = {"form": "disturbance", "cost": "moves", "observer": "full",
                           "observer_options": {"model": "state"}}


def test_velocity_form_is_the_state_disturbance_model_under_T():
    """T ξ = [x − x(k−1); C x(k−1)] with x(k−1) = A⁻¹(x − B u(k−1) − d) intertwines the two models:
    T Φ = Ã T, T Γ = B̃, C_ξ = C̃ T, and the two QPs have the same Hessian and linear term Fᵀ T."""
    v, d = controllers.make("ofmpc"), controllers.make("ofmpc", **VELOCITY_AS_DISTURBANCE)
    A, B, C = v.plant.A, v.plant.B, v.plant.C
    Ainv = np.linalg.inv(A)
    T = np.block([[np.eye(8) - Ainv, Ainv, Ainv @ B], [C @ Ainv, -C @ Ainv, -C @ Ainv @ B]])
    errors = {"T Φ − Ã T": np.abs(T @ d.Phi - v.At @ T).max(), "T Γ − B̃": np.abs(T @ d.Gamma - v.Bt).max(),
              "C_ξ − C̃ T": np.abs(d.C_xi - v.Ct @ T).max(), "H": np.abs(d.pred.H - v.pred.H).max(),
              "F": np.abs(d.pred.F - T.T @ v.pred.F).max()}
    assert max(errors.values()) < 1e-9 * np.abs(v.pred.H).max(), errors
    assert (d.tail, v.tail) == ("zero", "zero")


@pytest.mark.parametrize("tail, scale", [("zero", 1.0), ("lqr", 1.5)])
def test_velocity_form_equals_its_disturbance_model_in_closed_loop(tail, scale):
    """From x̿ (1.5 x̿ for the LQR tail; the input saturates) on the MuJoCo plant, the velocity-form OfMPC and
    the disturbance-model MPC with B_d = I, C_d = 0, the deadbeat observer and the moves cost apply the same
    inputs to round-off."""
    v = controllers.make("ofmpc", tail=tail)
    d = controllers.make("ofmpc", tail=tail, **VELOCITY_AS_DISTURBANCE)
    tv = pdip_mj.simulate(v, scale * paper.X_BARBAR, duration=6)
    td = pdip_mj.simulate(d, scale * paper.X_BARBAR, duration=6)
    saturated = int((np.abs(tv.u) >= v.u_max - 1e-12).sum())
    assert saturated >= 2, f"the input limits were active at {saturated} samples; the test needs them active"
    du, dx = np.abs(tv.u - td.u).max(), np.abs(tv.x - td.x).max()
    assert du <= 1e-9 and dx <= 1e-9, f"closed loops differ: max |Δu| = {du:.2e} N, max |Δx| = {dx:.2e}"


def test_disturbance_models_pass_the_rank_condition():
    """rank [[I − A, −B_d], [C, C_d]] = n + n_d for the observers' models; offsets of the cart sensors in place
    of the angle sensors' fail it (the carts' common translation)."""
    plant = design.Plant.from_params()
    kalman = AugmentedKalman(plant)
    assert rank_condition(plant, kalman.Bd, kalman.Cd) == 12
    for model, expected in (("input", 10), ("state", 16)):
        observer = DeadbeatDisturbance(plant, model)
        assert rank_condition(plant, observer.Bd, np.zeros((8, observer.Bd.shape[1])), C=np.eye(8)) == expected
    carts = np.hstack([np.zeros((4, 2)), np.eye(4)[:, [0, 2]]])
    assert rank_condition(plant, kalman.Bd, carts) == 11


@pytest.mark.parametrize("observer, noise", [("disturbance", 35.0), ("full", None)])
def test_offset_free_on_a_mismatched_plant_under_a_constant_push(observer, noise):
    """Masses +20 % in the plant, not in the design; 0.5 N on cart 1 throughout; from x̄: every output's mean
    over the last 2 s within 3e-3, with the noisy outputs (35 dB, seeds 0–2) or the full state."""
    c = controllers.make("ofmpc", form="disturbance", observer=observer)
    worst = []
    for seed in range(3 if noise else 1):
        tr = pdip_mj.simulate(c, paper.X_BAR, duration=15, noise_snr_db=noise, seed=seed,
                              params=Params().scaled_masses(1.2), disturbance=Disturbance((0.5, 0, 0, 0)))
        assert not tr.summary()["fell"], f"seed {seed} fell"
        worst.append(np.abs(tr.y[tr.t >= 13.0].mean(axis=0)).max())
    assert max(worst) <= 3e-3, f"largest |mean output| over the last 2 s per seed: {np.round(worst, 5)}"
    assert abs(tr.d_hat[-1, 0] - 0.5) < 0.05, f"the estimated push on cart 1 is {tr.d_hat[-1, 0]:.3f} N, not 0.5"


def test_form_and_cost_options():
    """`describe` lists form and cost; a bad form, a cost the form has not, an observer without disturbances
    and unknown observer options are refused by name."""
    _, options = controllers.describe("ofmpc")
    assert (options["form"], options["cost"]) == ("velocity", None)
    c = controllers.make("ofmpc", form="disturbance")
    assert isinstance(c, DisturbanceMPC) and (c.cost, c.observer.name) == ("target", "full")
    assert c.settings["form"] == "disturbance" and c.label == "OfMPC (disturbance model)"
    refused = [({"form": "incremental"}, r"form must be one of 'velocity', 'disturbance', got 'incremental'"),
               ({"cost": "target"}, r"velocity form's cost is 'moves'.*needs form='disturbance'"),
               ({"form": "disturbance", "cost": "output"}, r"cost must be one of 'moves', 'target'"),
               ({"form": "disturbance", "observer": "kalman"}, r"observer must be one of 'full', 'disturbance'"),
               ({"form": "disturbance", "observer": "disturbance", "observer_options": {"Qx": 1.0}},
                r"takes no option\(s\) \['Qx'\]; its options: Qn, Rn, Qd, Qb"),
               ({"form": "disturbance", "observer_options": {"model": "output"}}, r"model must be one of"),
               ({"form": "disturbance", "observer": "disturbance", "observer_options": {"Qd": -1.0}}, r"Qd"),
               ({"form": "disturbance", "N": 2, "Nu": 3}, r"1 <= Nu <= N")]
    for kwargs, message in refused:
        with pytest.raises(InputError, match=message):
            controllers.make("ofmpc", **kwargs)


def test_a_disturbance_form_run_reruns_from_its_summary():
    """The summary records form, cost and the observer's options, so `rerun` builds the same controller."""
    c = controllers.make("ofmpc", form="disturbance", observer="disturbance", observer_options={"Qd": 1e3})
    tr = pdip_mj.simulate(c, paper.X_BAR, duration=1.0, noise_snr_db=35, seed=3)
    again = rerun(tr.summary())
    assert tr.summary()["run"]["options"]["form"] == "disturbance"
    np.testing.assert_array_equal(again.u, tr.u)


def test_a_failed_solve_is_never_applied():
    """A failed solve falls back to the shifted plan, then to the LQR about the target; u stays finite."""
    c = controllers.make("ofmpc", form="disturbance")
    solve = c.backend.solve
    calls = {"n": 0}

    def failing(s, s_scale):
        calls["n"] += 1
        return solve(s, s_scale) if calls["n"] <= 3 else Solution(None, "injected failure")

    c.backend.solve = failing
    tr = pdip_mj.simulate(c, paper.X_BAR, duration=1.0)
    assert tr.fallback[:3] == [None] * 3 and tr.fallback[3:5] == ["shifted_plan"] * 2
    assert set(tr.fallback[5:]) == {"lqr"} and np.isfinite(tr.u).all()
