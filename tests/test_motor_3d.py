"""The DC motor in 3D: each tripod screw on its own motor (mjx_model.motor) under the raibert controller.

The thesis robot hopping in place and the 20 mm lead running on the motor, the books per hop and per motor,
the 3D speed-load line per screw against vertical mode's, and MJX against native MuJoCo."""

from __future__ import annotations

import numpy as np
import pytest
import test_motor
from test_motor import DYNO_WINDOW_S, LINE_RTOL
from test_native import WORK_RTOL_F64
from test_raibert import (
    APEX_TOL_F64_M,
    DT_S,
    STANCE_TOL_F64_S,
    ReleaseFlight,
    assert_release_flight_finding,
    thesis,
)

from mjx_model import hopstate, motor, native, params, thermal, travel
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.engines import get_engine
from mjx_model.params import Design

IN_PLACE = Controller("raibert")


def _dc(duration_s: float) -> EngineOptions:
    return EngineOptions("3d", duration_s, DT_S, actuator_model="dc_motor")


def _rows(res, i):
    return {k: float(v[i]) for k, v in res.metrics.items()}


ELECTRICAL_RESIDUAL_SHARE_3D = 0.03
"""|electrical - (work + copper + transmission)| per hop in 3D, as a share of the hop's electrical energy,
over the hops after the first (the release hop draws 0.04 J, and its residual of 2 mJ is 4-7 %). The
term is test_motor's: the step takes the back-EMF at the end speed and the work at the mean speed, and
the motor's 30 us mechanical time constant moves the screw's speed within one step whenever the load
changes. In 3D the load changes more often (lift-off, the swing's start, the attitude servo), and it is
not a step error: measured 1.3-2.7 % per hop in place at 0.5 ms and 1.3-2.9 % at 0.25 ms (thesis robot,
CARE33H and 20 mm lead, 2 s from 1 degree), at most 2.3 % running at 0.1 m/s (20 mm lead, 10 s, 0.5 ms);
the largest steps are the first ones of each flight. Vertical mode's 2 % is test_motor's
ELECTRICAL_RESIDUAL_SHARE."""


def _assert_books(res) -> None:
    """Per hop after the first: battery energy above the work, electrical = work + copper + transmission
    within ELECTRICAL_RESIDUAL_SHARE_3D of the hop's electrical energy, and the same for the most loaded
    motor's books over the judged window; the peak current within the drive's limit."""
    h, m = res.hops, res.metrics
    electrical = h["electrical_j"][:, 1:]
    ok = np.isfinite(electrical)
    assert ok.sum() >= 3
    residual = electrical - (h["work_j"] + h["copper_j"] + h["transmission_j"])[:, 1:]
    assert np.all(np.abs(residual[ok]) <= ELECTRICAL_RESIDUAL_SHARE_3D * electrical[ok])
    assert np.all(electrical[ok] > h["work_j"][:, 1:][ok])
    assert np.all(h["copper_j"][:, 1:][ok] > 0) and np.all(h["transmission_j"][:, 1:][ok] > 0)
    limit = motor.current_limit_a(Design.stack([thesis()]), np)[0]
    assert np.all(m["peak_motor_current_a"] <= limit * (1 + 1e-9))
    each = m["motor_electrical_residual_j"]
    assert np.all(each <= ELECTRICAL_RESIDUAL_SHARE_3D * m["max_motor_electrical_energy_per_hop_j"])
    assert np.all(m["max_motor_rms_current_a"] <= m["peak_motor_current_a"])


def _per_motor_mean_sq(res) -> np.ndarray:
    """Each motor's I_rms^2 over the hops after the first (n, 3), from the per-motor hop records, as the
    heat columns judge it: the hops' mean squared-current integral over the mean hop duration."""
    hop_s = res.metrics["stance_time_s"] + res.metrics["flight_time_s"]
    each = [np.nanmean(res.hops[key][:, 1:], axis=1) for key in hopstate.MOTOR_CURRENT_FIELDS]
    return np.stack(each, axis=1) / hop_s[:, None]


HEAT_RTOL = 1e-9
"""The heat columns against the same hop records averaged here: float64 summation order only."""


def _assert_heat_is_the_most_loaded_motors(res) -> np.ndarray:
    """The per-motor records add up to the three's total, and the heat columns are the most loaded motor's
    (the highest I_rms^2), not the three's mean; returns each motor's I_rms^2."""
    h, m = res.hops, res.metrics
    total = sum(h[key] for key in hopstate.MOTOR_CURRENT_FIELDS)
    np.testing.assert_allclose(total, h["current_sq_a2_s"], rtol=HEAT_RTOL, atol=1e-12)
    each = _per_motor_mean_sq(res)
    hottest = each.max(axis=1)
    d = Design.stack([thesis()])
    np.testing.assert_allclose(m["duty_cycle_used"], hottest / d.motor_rated_current_a**2, rtol=HEAT_RTOL)
    loss = d.motor_resistance_ohm * hottest
    np.testing.assert_allclose(m["motor_copper_loss_w"], loss, rtol=HEAT_RTOL)
    rise = loss * d.motor_thermal_resistance_k_per_w
    np.testing.assert_allclose(m["winding_temperature_c"], d.ambient_temperature_c + rise, rtol=HEAT_RTOL)
    np.testing.assert_allclose(m["rms_motor_current_a"] ** 2, each.mean(axis=1), rtol=HEAT_RTOL)
    return each


# ---- quick -------------------------------------------------------------------------------------


def test_thesis_robot_on_the_motor_hops_in_place_short():
    """The fast suite's version of the 10 s floor below (native, 2 s): the CARE33H and the 20 mm lead on
    the motor hop from 1 degree, their books close, every 3D motor column is set."""
    designs = Design.stack([thesis(initial_tilt_deg=1.0), thesis(initial_tilt_deg=1.0, lead_m=0.02)])
    res = native.simulate(designs, IN_PLACE, _dc(2.0))
    for i in range(2):
        m = _rows(res, i)
        assert m["status"] == 0 and m["n_hops"] >= 5 and m["drift_m"] < 0.05, m
        for key in travel.METRIC_NAMES_3D:
            if key not in ("cost_of_transport", "mechanical_cost_of_transport"):
                assert np.isfinite(m[key]), key
        assert np.isnan(m["cost_of_transport"])  # in place: it does not travel
        for key in thermal.METRIC_NAMES_HEAT:
            assert np.isfinite(m[key]), key
    _assert_books(res)
    _assert_heat_is_the_most_loaded_motors(res)
    ideal = native.simulate(Design.stack([thesis()]), IN_PLACE, EngineOptions("3d", 0.3, DT_S))
    assert np.isnan(ideal.metrics["electrical_energy_per_hop_j"]).all()
    assert np.isnan(ideal.metrics["max_motor_rms_current_a"]).all()


DYNO_LOAD_SHARES_3D = (0.0, 0.5, 0.9)
"""test_motor's dyno loads, but 0.9 for its 0.98: in 3D the current limit leaves that 2 % to lift the
530 kg base, which has not reached its speed by the window (27.4 against 32.1 mm/s on the CARE33H)."""


def _dyno(mode: str, monkeypatch):
    monkeypatch.setattr(test_motor, "DYNO_LOAD_SHARES", DYNO_LOAD_SHARES_3D)
    designs, labels = test_motor._dyno_designs()
    rec = []

    def trace(s: native.Step) -> None:
        rec.append((float(s.t[0]), s.f["ten_length"].copy(), s.f["actuator_force"].copy()))

    options = EngineOptions(mode, test_motor.DYNO_S, actuator_model="dc_motor")
    res = native.simulate(designs, Controller("ramp"), options, trace=trace)
    assert (res.metrics["status"] == 0).all()
    t = np.array([r[0] for r in rec])
    length, force = np.stack([r[1] for r in rec]), np.stack([r[2] for r in rec])
    i0, i1 = np.flatnonzero((t >= DYNO_WINDOW_S[0]) & (t <= DYNO_WINDOW_S[1]))[[0, -1]]
    speed = (length[i1] - length[i0]) / (t[i1] - t[i0])  # (n, screws)
    load = force[i0 : i1 + 1].mean(axis=0) / (params.N_ACTUATORS // force.shape[2])  # per screw
    return designs, labels, speed, load


def test_speed_load_line_per_screw_matches_vertical_mode(monkeypatch):
    """test_motor's dyno in 3D (the free base released upright on its foot, the ramp on all three screws):
    each screw's speed sits on v_0 (1 - F / G) at its own measured load, and equals vertical mode's screw
    speed at the same share of the push load, within test_motor's LINE_RTOL."""
    designs, labels, speed3, load3 = _dyno("3d", monkeypatch)
    _, _, speed1, load1 = _dyno("vertical", monkeypatch)
    assert speed3.shape[1] == 3
    for i, _ in enumerate(labels):
        d = designs.row(i)
        for j in range(3):
            line = float(motor.speed_at_load_m_per_s(d, load3[i, j], np))
            assert speed3[i, j] == pytest.approx(line, rel=LINE_RTOL), (labels[i], j)
            assert speed3[i, j] == pytest.approx(speed1[i, 0], rel=LINE_RTOL), (labels[i], j)
            assert load3[i, j] == pytest.approx(load1[i, 0], rel=LINE_RTOL, abs=0.1), (labels[i], j)


# ---- the floors (slow: 10 s of native 3D each) ---------------------------------------------------


@pytest.fixture(scope="module")
def in_place_10s_traced():
    """The thesis robot from 1 degree and the 20 mm lead from 5, 10 s on the motor, release flights traced."""
    designs = Design.stack([thesis(initial_tilt_deg=1.0), thesis(initial_tilt_deg=5.0, lead_m=0.02)])
    release = ReleaseFlight()
    return native.simulate(designs, IN_PLACE, _dc(10.0), on_step=release), release


@pytest.mark.slow
def test_thesis_robot_on_the_motor_hops_in_place_for_10_s(in_place_10s_traced):
    res, _ = in_place_10s_traced
    m = _rows(res, 0)
    assert m["status"] == 0 and m["n_hops"] >= 25 and m["drift_m"] < 0.2, m
    _assert_books(res)
    _assert_heat_is_the_most_loaded_motors(res)


MOTOR_RELEASE_PEAK_DEG = (22.0, 30.0)
"""The 20 mm lead's peak tilt from 5 deg on the motor, 10 s: 26.0 deg measured (native, 0.5 ms), in the
third hop (18.9, 25.8 and 26.0 deg over the first three hops after the release flight's 11.0); the band
is a regression alarm around it, the fall limit (45 deg) far above."""


@pytest.mark.slow
def test_twenty_mm_lead_on_the_motor_recovers_from_five_degrees(in_place_10s_traced):
    """On the motor the release flight is the same physics as on the ideal servo (the base turns 2.42 x the
    leg's swing the other way, to the 11-degree budget), and the robot recovers; but the peak tilt is no
    longer the release flight's: raibert's attitude servo, tuned on the ideal servo, treats the hip as a
    torque source, and the voltage-driven motor lets the next stances tilt the base to 26 deg."""
    res, release = in_place_10s_traced
    m = _rows(res, 1)
    assert m["status"] == 0 and m["n_hops"] >= 25 and m["drift_m"] < 0.2, m
    assert_release_flight_finding(release, 1, thesis(initial_tilt_deg=5.0, lead_m=0.02), 5.0)
    assert m["max_tilt_deg"] > release.peak[1] + 5.0  # after the release flight
    assert MOTOR_RELEASE_PEAK_DEG[0] < m["max_tilt_deg"] < MOTOR_RELEASE_PEAK_DEG[1], m["max_tilt_deg"]


RUN_RTOL = 0.15
"""The issue's floor for the 20 mm lead on the motor at 0.1 m/s: the mean CoM velocity over the second half
within 15 % of the command (the ideal servo's test holds 10 %)."""
RUN_PLACEMENT_GAIN_S = 0.1
"""The foot-placement gain k_x the run floor is met with: twice the default 0.05 s. On the motor at the
default the robot holds 0.079 m/s (measured, 10 s; the ideal servo 0.093), at 0.1 s 0.088: the
speed-load line and the back-EMF leave a steady speed error that the larger k_x narrows."""


@pytest.mark.slow
def test_twenty_mm_lead_on_the_motor_runs_at_a_tenth_of_a_metre_per_second():
    target = (0.1, 0.0)
    c = Controller("raibert", target_apex_m=0.05, target_velocity_m_per_s=target)
    design = thesis(lead_m=0.02, initial_tilt_deg=1.0, foot_placement_gain_s=RUN_PLACEMENT_GAIN_S)
    res = native.simulate(Design.stack([design]), c, _dc(10.0))
    m = _rows(res, 0)
    assert m["status"] == 0
    velocity = np.array([m["mean_velocity_x_m_per_s"], m["mean_velocity_y_m_per_s"]])
    assert np.linalg.norm(velocity - target) < RUN_RTOL * 0.1, velocity
    _assert_books(res)
    each = _assert_heat_is_the_most_loaded_motors(res)  # running, one screw does most of the work
    assert (each.max(axis=1) > HEAT_UNEQUAL * each.mean(axis=1)).all(), each
    # It travels: the cost of transport is the window's battery energy over m g d.
    assert m["distance_m"] > 0.5 * 0.1 * 5.0
    assert m["cost_of_transport"] > m["mechanical_cost_of_transport"] > 0


# ---- MJX against native MuJoCo -------------------------------------------------------------------

HEAT_UNEQUAL = 1.02
"""The least ratio of the most loaded motor's I_rms^2 to the three's mean that shows the loads unequal in the
cross-check's run (measured 1.068 and 1.040, native, 1.5 s): far above the 1e-9 the heat is checked to, so
the heat taken from the mean would fail the check."""


@pytest.mark.slow  # MJX compiles the 3D motor model for about 30 s
def test_mjx_and_native_agree_in_3d_on_the_motor():
    """test_raibert's 3D cross-check on the motor: same hops, stance and apex to its float64 tolerances,
    and the motor's books per hop to test_native's WORK_RTOL_F64 plus the energy of the apex tolerance,
    m g APEX_TOL_F64_M = 5.3e-6 J (the 3D stance's round-off, which test_raibert allows in the apex, reaches
    the energies too: measured 4.5e-6 J, 1.2e-5 relative, on one 0.39 J hop of 96 with a variant of the
    attitude servo's damping; with this one all within 1e-5)."""
    designs = Design.stack([thesis(initial_tilt_deg=1.0), thesis(initial_tilt_deg=3.0, lead_m=0.02)])
    c = Controller("raibert", target_apex_m=0.05, target_velocity_m_per_s=(0.05, 0.02))
    a, b = (get_engine(name)(designs, c, _dc(1.5)) for name in ("mjx", "native"))
    np.testing.assert_array_equal(a.metrics["status"], b.metrics["status"])
    np.testing.assert_array_equal(a.metrics["n_hops"], b.metrics["n_hops"])
    assert (b.metrics["n_hops"] >= 3).all()
    np.testing.assert_allclose(a.hops["stance_s"], b.hops["stance_s"], rtol=0, atol=STANCE_TOL_F64_S)
    np.testing.assert_allclose(a.hops["apex_m"], b.hops["apex_m"], rtol=0, atol=APEX_TOL_F64_M)
    atol = APEX_TOL_F64_M * float(params.total_mass_kg(thesis())) * params.GRAVITY_M_PER_S2
    for key in ("work_j", "electrical_j", "copper_j", "transmission_j"):
        np.testing.assert_allclose(a.hops[key], b.hops[key], rtol=WORK_RTOL_F64, atol=atol, err_msg=key)
    # Running sideways loads the three screws unequally (measured: the most loaded motor's I_rms^2 1.04-1.07
    # times the three's mean): the heat columns follow the most loaded one, in both engines alike.
    each = _assert_heat_is_the_most_loaded_motors(b)
    np.testing.assert_allclose(_assert_heat_is_the_most_loaded_motors(a), each, rtol=WORK_RTOL_F64)
    assert (each.max(axis=1) > HEAT_UNEQUAL * each.mean(axis=1)).all(), each
    for key in (
        "electrical_energy_per_hop_j",
        "peak_motor_current_a",
        "rms_motor_current_a",
        "max_motor_electrical_energy_per_hop_j",
        "max_motor_rms_current_a",
        "distance_m",
        "drift_m",
        *thermal.METRIC_NAMES_HEAT,
    ):
        np.testing.assert_allclose(a.metrics[key], b.metrics[key], rtol=WORK_RTOL_F64, err_msg=key)
