"""Design parameters: the thesis's numbers, derived quantities and validation."""

import math

import numpy as np
import pytest

from mjx_model import catalogue, params
from mjx_model.params import Design, DesignError


def test_thesis_numbers():
    # PHYSICS.md: pi sqrt(5.1066 / 3500) = 0.1200 s; 1/2 * 3500 * 0.005^2 = 0.04375 J.
    d = Design.from_catalogue("CARE33H", body_mass_kg=5.1066, actuator_mass_kg=0.0, leg_mass_kg=0.0)
    assert params.stance_time_thesis_s(d) == pytest.approx(0.1200, abs=5e-5)
    # The CARE33H's 5 mm lead at 500 rpm moves 5.0 mm in that stance: the thesis's x.
    assert params.stroke_per_stance_m(d) == pytest.approx(0.005, rel=1e-3)
    assert params.thesis_energy_estimate_j(d) == pytest.approx(0.04375, rel=2e-3)


def test_energy_estimate_is_free_of_k():
    # 1/2 k (v pi sqrt(M/k))^2 = (pi^2 / 2) M v^2 for every k.
    d = Design.from_columns({"spring_k_n_per_m": [1000.0, 3500.0, 20000.0]})
    expected = math.pi**2 / 2 * params.sprung_mass_kg(d) * params.actuator_speed_m_per_s(d) ** 2
    np.testing.assert_allclose(params.thesis_energy_estimate_j(d), expected, rtol=1e-12)


def test_gravity_stance_tends_to_thesis_for_fast_touchdowns():
    d = Design.from_columns({"drop_height_m": [0.01, 0.05, 0.2, 1e6]})
    ratio = params.stance_time_gravity_s(d) / params.stance_time_thesis_s(d)
    assert np.all(np.diff(ratio) < 0) and ratio[-1] == pytest.approx(1.0, abs=1e-3)
    # PHYSICS.md: M = 5 kg, k = 3500, 5 cm drop: 0.119 s by the thesis, 0.146 s with gravity.
    e = Design(body_mass_kg=5.0, actuator_mass_kg=0.0, leg_mass_kg=0.0, drop_height_m=0.05)
    assert params.stance_time_thesis_s(e) == pytest.approx(0.119, abs=1e-3)
    assert params.stance_time_gravity_s(e) == pytest.approx(0.146, abs=1e-3)


def test_actuator_arithmetic():
    d = Design(
        lead_m=0.004,
        motor_torque_n_m=0.5,
        screw_efficiency=0.9,
        push_load_n=1e6,
        motor_rotor_inertia_kg_m2=2e-6,
        motor_speed_rev_per_s=10.0,
    )
    assert params.actuator_force_n(d) == pytest.approx(2 * math.pi * 0.9 * 0.5 / 0.004)
    assert params.reflected_inertia_kg(d) == pytest.approx(2e-6 * (2 * math.pi / 0.004) ** 2)
    assert params.actuator_speed_m_per_s(d) == pytest.approx(0.04)
    capped = d.replace(push_load_n=300.0)
    assert params.actuator_force_n(capped) == 300.0


def test_catalogue_speeds_inside_figure_6_5_ranges():
    for act in catalogue.CATALOGUE.values():
        lo, hi = act.speed_range_m_per_s
        assert lo <= act.speed_m_per_s <= hi, act.name
        d = Design.from_catalogue(act.name)
        assert params.actuator_force_n(d) == pytest.approx(act.push_load_n, rel=1e-6)


@pytest.mark.parametrize(
    "field, value",
    [
        ("body_mass_kg", 0.0),
        ("spring_k_n_per_m", -1.0),
        ("lead_m", 0.0),
        ("base_radius_m", -0.1),
        ("foot_mass_kg", float("nan")),
    ],
)
def test_non_physical_values_name_field_and_value(field, value):
    with pytest.raises(DesignError) as err:
        Design(**{field: value}).validated()
    assert err.value.field_name == field and field in str(err.value) and repr(value) in str(err.value)


def test_stroke_beyond_actuator():
    with pytest.raises(DesignError, match="actuator_stroke_m"):
        Design.from_catalogue("CARE33A", actuator_stroke_m=0.4)  # CARE33A strokes at most 0.3 m


def test_unknown_catalogue_name():
    with pytest.raises(DesignError, match="CARE33X.*CARE33A"):
        Design.from_catalogue("CARE33X")


def test_batch_round_trip():
    rows = [Design(body_mass_kg=m) for m in (3.0, 4.0)]
    batch = Design.stack(rows)
    assert len(batch) == 2 and batch.row(1) == rows[1]
    cols = Design.from_columns({"body_mass_kg": [3.0, 4.0]})
    np.testing.assert_array_equal(cols.body_mass_kg, batch.body_mass_kg)
