"""Params: Table I defaults, derived inertia, explicit validation."""

import math
import re

import pytest

from pdip_mj import InputError, Params
from pdip_mj.params import as_params


def test_defaults_are_table_one():
    p = Params()
    assert (p.M1, p.M2, p.m1, p.m2) == (1.096, 1.096, 0.109, 0.109)
    assert (p.l1, p.l2, p.h, p.d) == (0.25, 0.25, 0.4, 0.187)
    assert (p.ks, p.lo, p.g) == (24.5, 0.181, 9.81)
    assert (p.mu1, p.mu2, p.v1, p.v2) == (0.002, 0.002, 0.001, 0.001)
    assert (p.u_max, p.x_max) == (5.0, 1.0)
    assert (p.Fc1, p.Fc2, p.Tc1, p.Tc2) == (0.0, 0.0, 0.0, 0.0)
    # Table I prints J = 9.083e-3 kg m²; it is 4/3 m l² (ERRATA 2).
    assert p.J1 == pytest.approx(4 / 3 * 0.109 * 0.25**2, rel=1e-15)
    assert p.J1 == pytest.approx(9.083e-3, abs=1e-6)


def test_inertia_follows_mass_and_length_unless_given():
    p = Params(m1=0.2, l2=0.3)
    assert p.J1 == pytest.approx(4 / 3 * 0.2 * 0.25**2)
    assert p.J2 == pytest.approx(4 / 3 * 0.109 * 0.3**2)
    assert Params(J1=0.01).J1 == 0.01
    assert Params().replace(m1=0.2).J1 == pytest.approx(4 / 3 * 0.2 * 0.25**2)
    assert Params().replace(m1=0.2, J1=0.05).J1 == 0.05


def test_frozen():
    with pytest.raises(AttributeError):
        Params().M1 = 2.0


@pytest.mark.parametrize("field", ["M1", "M2", "m1", "m2", "l1", "l2", "h", "d", "ks", "lo", "J1", "u_max"])
@pytest.mark.parametrize("value", [-1.0, 0.0, math.nan, math.inf])
def test_physical_quantities_must_be_positive_and_finite(field, value):
    with pytest.raises(ValueError, match=f"Params.{field} must be"):
        Params(**{field: value})


@pytest.mark.parametrize("field", ["mu1", "v2", "Fc1", "Tc2"])
def test_friction_may_be_zero_not_negative(field):
    assert getattr(Params(**{field: 0.0}), field) == 0.0
    with pytest.raises(ValueError, match=f"Params.{field} must be >= 0"):
        Params(**{field: -0.1})


@pytest.mark.parametrize("value", ["stiff", None, True, [1.0]])
def test_non_numbers_rejected(value):
    with pytest.raises(InputError, match=f"Params.M1 must be a number, got {re.escape(repr(value))}"):
        Params(M1=value)


def test_replace_rejects_unknown_fields():
    with pytest.raises(InputError, match="unknown Params field"):
        Params().replace(mass=1.0)


def test_scaled_masses():
    p = Params().scaled_masses(1.2)
    assert (p.M1, p.m2) == pytest.approx((1.2 * 1.096, 1.2 * 0.109))
    assert p.J1 == pytest.approx(1.2 * Params().J1)


def test_as_params_is_the_one_normaliser():
    """None is Table I, a `Params` is itself, anything else an `InputError` with the name given."""
    assert as_params(None) == Params()
    p = Params(M1=2.0)
    assert as_params(p) is p
    with pytest.raises(InputError, match=r"plant must be a pdip_mj.Params, got list"):
        as_params([1.096], name="plant")


def test_params_round_trip_through_json_and_files(tmp_path):
    plant = Params().replace(M1=1.3, ks=27.5, Fc1=0.1)
    assert Params.from_json(plant.to_json()) == plant
    path = tmp_path / "params.json"
    path.write_text(plant.to_json(indent=2))
    assert Params.from_file(path) == plant
    assert Params.from_json('{"M2": 0.9}') == Params().replace(M2=0.9)  # fields not given: Table I's


@pytest.mark.parametrize("text, message", [
    ("M1 = 1.2", "is not JSON"),
    ("[1.2]", "a Params is a JSON object of its fields, got list"),
    ('{"mass": 1.2}', "mass"),
    ('{"M1": -1}', "M1"),
])
def test_bad_params_json_is_one_line(text, message):
    with pytest.raises(InputError, match=message):
        Params.from_json(text)


def test_an_unreadable_params_file_is_named(tmp_path):
    with pytest.raises(InputError, match="cannot read '.*nowhere.json'"):
        Params.from_file(tmp_path / "nowhere.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(InputError, match="bad.json'.*is not JSON"):
        Params.from_file(tmp_path / "bad.json")
