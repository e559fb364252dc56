"""`pdip_mj.identify` on a short log of a plant unlike Table I (conftest): what it fits, what it flags, its
intervals, its held-out prediction, and its result as JSON and as a plant for the package."""

import dataclasses

import numpy as np
import pytest

import pdip_mj
from pdip_mj import InputError, Params, controllers
from pdip_mj.identification import Identification, read_log
from pdip_mj.params import PHYSICS_TIMESTEP

from .conftest import DELAY, PLANT, SIGMA


def test_the_carts_spring_and_dry_frictions_are_found_with_intervals(fitted):
    errors = {name: e.value / getattr(PLANT, name) - 1 for name, e in fitted.estimates.items()}
    assert set(fitted.estimates) == {"M1", "M2", "ks", "Fc1", "Fc2"}
    for name in ("M1", "M2", "ks"):  # achieved on 12 s: M1 -1.07 %, M2 +0.98 %, ks +0.15 %, each inside its interval
        assert abs(errors[name]) < 0.03, (name, errors[name])
        assert fitted.estimates[name].contains(getattr(PLANT, name)), name
    for name in ("Fc1", "Fc2"):  # achieved: -10 % (inside its ±24 %), -35 % (its ±28 % misses the truth)
        assert abs(errors[name]) < 0.5, (name, errors[name])
    for e in fitted.estimates.values():  # achieved: 2 % (M2) to 28 % (Fc2)
        assert 0 < e.relative < 0.5


def test_the_delay_is_found_within_one_physics_step(fitted):
    # achieved: 7.5 ms for the true 10 ms (one step short; the costs of 5, 7.5, 10, 12.5 ms: 438.8, 428.6,
    # 433.9, 453.6), from a start of 7.5 ms; the floors' 60 s logs find it exactly (bench/identify_rig.py)
    assert fitted.delay_fitted
    assert abs(fitted.input_delay - DELAY) <= PHYSICS_TIMESTEP + 1e-12
    assert fitted.input_delay == min(fitted.delay_costs, key=fitted.delay_costs.get)
    assert fitted.input_delay in fitted.delay_set
    assert len(fitted.delay_costs) >= 3  # the best and both its neighbours were fitted


def test_a_viscous_friction_swamped_by_the_dry_one_is_flagged_not_fitted(fitted):
    assert "mu1" in fitted.not_identifiable and "mu1" not in fitted.estimates
    assert fitted.params.mu1 == Params().mu1  # fixed at its start value
    assert fitted.screen_half_widths["mu1"] > 10 * Params().mu1  # achieved: 0.35 N·s/m, 177× its value
    assert "NOT IDENTIFIABLE" in fitted.summary()


def test_the_noise_level_is_recovered_and_the_held_out_windows_are_predicted(fitted):
    for name, sigma in fitted.noise.items():  # the log's noise: 1.68 mm / mrad on every channel
        assert sigma == pytest.approx(SIGMA, rel=0.15), (name, sigma)
    assert 0.8 < fitted.s2 < 1.2
    held = fitted.heldout
    assert held is not None and len(held.per_window) == 4
    assert held.rms_over_sigma < 1.5  # the floor's bound; achieved 0.95 (Table I: 1.24)
    assert held.rms_over_sigma < held.start_rms_over_sigma


def test_correlations_are_a_correlation_matrix(fitted):
    c = fitted.correlation
    assert c.shape == (5, 5)
    np.testing.assert_allclose(np.diag(c), 1.0)
    np.testing.assert_allclose(c, c.T)
    assert np.all(np.abs(c) <= 1 + 1e-12)


def test_the_result_round_trips_through_json(fitted):
    again = Identification.from_json(fitted.to_json())
    for field in dataclasses.fields(Identification):
        a, b = getattr(fitted, field.name), getattr(again, field.name)
        if field.name == "heldout":
            for f in dataclasses.fields(a):
                np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))
        elif isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b, field.name
    with pytest.raises(InputError, match="not an identification.json"):
        Identification.from_json('{"format": 1}')


def test_the_fitted_params_are_a_plant_and_a_design_model(fitted, tmp_path):
    path = tmp_path / "params.json"
    path.write_text(fitted.params.to_json())
    plant = Params.from_file(path)
    assert plant == fitted.params and plant.M1 == fitted.estimates["M1"].value
    controller = controllers.make("ofmpc", preset="paper", params=plant)
    assert controller.settings["params"]["M1"] == plant.M1
    run = pdip_mj.Run("lqr", params=plant, options={"params": plant}, duration=1.0)
    assert pdip_mj.simulate(run).fell_at is None


@pytest.mark.parametrize("kwargs, message", [
    ({"fit": "M1,mass"}, "cannot fit 'mass'"),
    ({"fit": "M1,M1"}, "fit names M1 twice"),
    ({"fit": ""}, "fit needs at least one parameter"),
    ({"threads": 0}, "threads must be an integer"),
    ({"window": 0.01}, "window"),
    ({"holdout": 15.0}, "fitted window"),
    ({"holdout": 23.0}, "holdout must be <= 16.05 s"),
])
def test_bad_requests_are_one_line(log_path, kwargs, message):
    with pytest.raises(InputError, match=message):
        pdip_mj.identify(log_path, **{"fit": "ks", **kwargs})


def test_logs_of_different_rates_are_refused(log_path):
    log = read_log(log_path)
    faster = dataclasses.replace(log, steps=10)
    with pytest.raises(InputError, match="different rates"):
        pdip_mj.identify([log, faster], fit="ks")
