"""The raibert controller (issue 11): tripod kinematics, hopping in place, running, and MJX = native."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mjx_model import native, params, tripod
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import THESIS_ROBOT
from mjx_model.engine import model_indices
from mjx_model.engines import get_engine
from mjx_model.mjcf import build_xml
from mjx_model.params import Design

DT_S = 0.0005
IN_PLACE = Controller("raibert")
"""The defaults: hop height 5 cm (flight 0.2 s, cycle 0.35 s: about 29 hops in 10 s; 0.10 m gives 22)."""


def thesis(**changes) -> Design:
    return Design.from_catalogue("CARE33H", **{**THESIS_ROBOT, **changes})


def _rows(res, i):
    return {k: float(v[i]) for k, v in res.metrics.items()}


# ---- kinematics --------------------------------------------------------------------------------


def test_tripod_inverse_kinematics_is_the_models_tendon_lengths_and_moments():
    d = Design(base_radius_m=0.13, leg_attach_radius_m=0.03)
    m = mujoco.MjModel.from_xml_string(build_xml(d, "3d"))
    data = mujoco.MjData(m)
    base, leg = tripod.sites(d, np)
    for qx, qy, s in ((0.0, 0.0, 0.0), (0.1, -0.2, 0.01), (-0.3, 0.25, 0.04)):
        data.qpos[m.joint("hip_x").qposadr[0]] = qx
        data.qpos[m.joint("hip_y").qposadr[0]] = qy
        data.qpos[m.joint("leg_axial").qposadr[0]] = s
        mujoco.mj_forward(m, data)
        length, jac = tripod.kinematics(base, leg, qx, qy, s, np)
        np.testing.assert_allclose(length, data.ten_length, rtol=0, atol=1e-12)
        dofs = [m.joint(n).dofadr[0] for n in ("hip_x", "hip_y", "leg_axial")]
        dense = np.zeros((m.ntendon, m.nv))
        mujoco.mju_sparse2dense(dense, data.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
        np.testing.assert_allclose(jac, dense[:, dofs], rtol=0, atol=1e-12)
        direction = data.xmat[m.body("leg_upper").id].reshape(3, 3) @ np.array([0.0, 0.0, -1.0])
        np.testing.assert_allclose(tripod.hip_angles(direction, np), (qx, qy), atol=1e-12)
    # Upright axial travel for an extension: inverse of the home geometry.
    s = tripod.axial_travel(d, 0.01, np)
    np.testing.assert_allclose(
        tripod.lengths(base, leg, 0.0, 0.0, s, np), m.tendon_length0 + 0.01, atol=1e-12
    )


def test_swing_ratio_is_the_models_leg_over_base_inertia():
    # In flight I_base w_base + I_leg w_leg = 0: I_base about the hip, I_leg the leg bodies' inertia about
    # their centre plus the base-leg reduced mass at that centre's distance from the hip (home pose).
    from mjx_model import raibert

    for d in (thesis(lead_m=0.02), Design(leg_mass_kg=0.4, actuator_mass_kg=0.2)):
        m = mujoco.MjModel.from_xml_string(build_xml(d, "3d"))
        data = mujoco.MjData(m)
        mujoco.mj_forward(m, data)
        base = m.body("base").id
        hip = data.xpos[base]
        legs = [i for i in range(m.nbody) if m.body_rootid[i] == base and i != base]
        mass = sum(m.body_mass[i] for i in legs)
        centre = sum(m.body_mass[i] * data.xipos[i] for i in legs) / mass
        own = sum(m.body_inertia[i][0] + m.body_mass[i] * (data.xipos[i] - centre)[2] ** 2 for i in legs)
        arm = float(np.linalg.norm(centre - hip))
        m_base = m.body_mass[base]
        i_leg = own + m_base * mass / (m_base + mass) * arm**2
        assert float(raibert.swing_ratio(d, np)) == pytest.approx(i_leg / m.body_inertia[base][0], rel=1e-4)


def test_liftoff_prediction_is_the_simulated_liftoff_velocity():
    # The first stance's servo predicts the lift-off velocity from the angular momentum about the foot
    # (only gravity changes it). Against MuJoCo's own first stance from a 5-degree release (given the
    # stance time left, as measured here): 6% low 20 ms after touchdown, 2% from mid-stance on. What is
    # left is the model's: the lift-off speed along the leg taken as the target apex's, the offset moving
    # at the mean of the velocities now and at lift-off. Tolerances: those, with a third to spare.
    from mjx_model import raibert

    d = thesis(lead_m=0.02, initial_tilt_deg=5.0)
    st = model_indices("3d", DT_S)
    rows = []

    def record(s):
        f = s.f
        rows.append(
            (s.t[0], s.on_ground[0], s.hs.n_liftoffs[0])
            + tuple(f[k][0, i].copy() for k, i in (("subtree_com", st.base_body), ("xpos", st.base_body)))
            + (f["geom_xpos"][0, st.foot_geom].copy(),)
        )

    native.simulate(Design.stack([d]), IN_PLACE, EngineOptions("3d", 0.3, DT_S), trace=record)
    t, ground, n_lo = (np.array([r[i] for r in rows]) for i in range(3))
    com, hip, foot = (np.array([r[i] for r in rows]) for i in range(3, 6))
    vel = np.gradient(com, DT_S, axis=0)
    first = np.flatnonzero(ground & (n_lo == 0))
    td, lo = first[0], first[-1]
    actual = vel[lo + 2, 1]  # just after the last contact
    assert abs(actual) > 0.15  # thrown off sideways (y: the release tilts about x)
    for k, tol in ((td + 40, 0.08), ((td + lo) // 2, 0.03)):
        leg = (foot[k] - hip[k]) / np.linalg.norm(foot[k] - hip[k])
        v_lo, _ = raibert.liftoff_prediction(
            com[k], vel[k], leg, np.float64(d.leg_rest_length_m), np.float64(t[lo] - t[k]), 0.05, np
        )
        assert v_lo[1] == pytest.approx(actual, rel=tol)


def test_hip_torque_limit_is_the_weakest_axis_of_the_force_box():
    # Linear programme over every horizontal axis: maximise the torque J_axis . F with |F_i| <= F and
    # no net axial force; the weakest axis is what params.hip_torque_limit_n_m reports.
    from scipy.optimize import linprog

    d = Design()
    base, leg = tripod.sites(d, np)
    _, jac = tripod.kinematics(base, leg, 0.0, 0.0, 0.0, np)
    force = float(params.actuator_force_n(d))
    best = []
    for psi in np.linspace(0, 2 * np.pi, 73):
        arm = math.cos(psi) * jac[:, 0] + math.sin(psi) * jac[:, 1]
        lp = linprog(-arm, A_eq=jac[:, 2][None], b_eq=[0.0], bounds=[(-force, force)] * 3)
        best.append(-lp.fun)
    assert min(best) == pytest.approx(float(params.hip_torque_limit_n_m(d)), rel=1e-9)
    assert max(best) == pytest.approx(min(best) * 2 / math.sqrt(3), rel=1e-6)
    assert params.tip_angle_deg(d) == pytest.approx(math.degrees(math.atan(0.23 / 0.10)))


def test_controller_settings_are_validated():
    with pytest.raises(ValueError, match="pump"):
        Controller("raibert", pump="bang")
    with pytest.raises(params.DesignError, match="foot_placement_gain_s"):
        Design(foot_placement_gain_s=-1.0).validated()  # the gains are per-variant design fields
    assert Controller("raibert").target_apex_m == 0.05 and Controller("energy").target_apex_m == 0.10
    with pytest.raises(ValueError, match="target_velocity_m_per_s"):
        Controller("raibert", target_velocity_m_per_s=(0.1,))
    assert Controller("raibert", target_velocity_m_per_s=[0.1, 0]).target_velocity_m_per_s == (0.1, 0.0)


# ---- hopping -------------------------------------------------------------------------------------


def test_thesis_robot_hops_in_place_from_one_degree_short():
    # The fast suite's version of the 10 s floor test below: 2.5 s, the same law.
    res = native.simulate(
        Design.stack([thesis(initial_tilt_deg=1.0)]), IN_PLACE, EngineOptions("3d", 2.5, DT_S)
    )
    m = _rows(res, 0)
    assert m["status"] == 0 and m["n_hops"] >= 6
    assert m["drift_m"] < 0.05 and m["max_tilt_deg"] < 10.0
    assert m["swing_speed_limited_share"] > 0  # the CARE33H's 34 deg/s binds in flight
    vertical = get_engine("native")(Design.stack([thesis()]), IN_PLACE, EngineOptions("vertical", 0.5, DT_S))
    assert np.isnan(vertical.metrics["drift_m"]).all()  # 3D-only columns are NaN in vertical mode


SHORT_LEG = dict(leg_rest_length_m=0.25, actuator_attach_depth_m=0.1)


class ReleaseFlight:
    """An `on_step` hook recording each variant's release flight (to its first touchdown): the base's and
    the leg's angle in the world about x (the release tilts about x; signed, degrees) at release and at the
    flight's last step, and the base's largest tilt in it."""

    def __init__(self):
        self.st = model_indices("3d", DT_S)
        self.start = self.end = self.peak = None

    def __call__(self, f, hs) -> None:
        flying = hs.n_touchdowns == 0
        if not flying.any():
            return
        up = f["xmat"][:, self.st.base_body].reshape(-1, 3, 3)[:, :, 2]
        leg = f["xpos"][:, self.st.base_body] - f["geom_xpos"][:, self.st.foot_geom]
        angles = np.degrees(np.stack([np.arctan2(-up[:, 1], up[:, 2]), np.arctan2(-leg[:, 1], leg[:, 2])], 1))
        tilt = np.degrees(np.arccos(np.clip(up[:, 2], -1.0, 1.0)))
        if self.start is None:
            self.start, self.end, self.peak = angles.copy(), angles.copy(), tilt.copy()
        self.end[flying] = angles[flying]
        self.peak[flying] = np.maximum(self.peak[flying], tilt[flying])

    def turns(self, i: int) -> tuple[float, float]:
        """Variant i's (base, leg) turn in the world over the release flight, degrees."""
        base, leg = self.end[i] - self.start[i]
        return float(base), float(leg)


SWING_RATIO_RTOL = 1e-3
"""The release flight's base turn over the leg's against raibert.swing_ratio (I_leg / I_base at the home
pose): nothing outside turns the robot in flight, so only the pose's drift from home and the swing out of
the release plane can part them. Measured 2.42063 (ideal servo) and 2.42065 (DC motor) against 2.42062,
at most 1.3e-5 apart: the tolerance leaves 75 times that."""
RELEASE_BUDGET_TOL_DEG = 0.1
"""The base's tilt at the first touchdown against raibert.RELEASE_TILT_BUDGET_DEG, which the release
flight's swing is held within (from a prediction of the touchdown tilt): measured 10.94 deg (ideal
servo) and 11.00 (DC motor) against the 11 deg budget."""


def assert_release_flight_finding(release: ReleaseFlight, i: int, d: Design, release_tilt_deg: float) -> None:
    """The release flight of variant i (design d, released at release_tilt_deg about x): the leg swings back
    towards upright but stops short, and the light base turns the other way by I_leg / I_base times the
    leg's turn, up to the release budget. (Bringing the leg all the way upright would take the base to
    release_tilt_deg (1 + ratio): 17.1 deg from 5 on the 20 mm robot, so no law that sets the leg under the
    centre of mass in this flight holds 10 deg.)"""
    from mjx_model import raibert

    base, leg = release.turns(i)
    ratio = float(raibert.swing_ratio(d, np))
    assert -release_tilt_deg < leg < 0.0, leg  # back towards upright, but not all the way
    assert -base / leg == pytest.approx(ratio, rel=SWING_RATIO_RTOL)
    touchdown_tilt = release_tilt_deg + base
    assert touchdown_tilt == pytest.approx(raibert.RELEASE_TILT_BUDGET_DEG, abs=RELEASE_BUDGET_TOL_DEG)


@pytest.fixture(scope="module")
def in_place_10s_traced():
    designs = [
        thesis(initial_tilt_deg=1.0),
        thesis(initial_tilt_deg=5.0, lead_m=0.02),
        thesis(initial_tilt_deg=1.0, base_radius_m=0.01),  # too narrow: a light base
        thesis(initial_tilt_deg=1.0, **SHORT_LEG, base_radius_m=0.5),  # too wide for a short leg
        thesis(initial_tilt_deg=1.0, **SHORT_LEG, base_radius_m=0.15),  # between: hops
    ]
    release = ReleaseFlight()
    options = EngineOptions("3d", 10.0, DT_S)
    return native.simulate(Design.stack(designs), IN_PLACE, options, on_step=release), release


@pytest.fixture(scope="module")
def in_place_10s(in_place_10s_traced):
    return in_place_10s_traced[0]


@pytest.mark.slow
def test_thesis_robot_hops_in_place_for_10_s(in_place_10s):
    m = _rows(in_place_10s, 0)
    assert m["status"] == 0 and m["n_hops"] >= 25
    assert m["drift_m"] < 0.2 and m["max_tilt_deg"] < 10.0


@pytest.mark.slow
def test_twenty_mm_lead_recovers_from_five_degrees(in_place_10s):
    m = _rows(in_place_10s, 1)
    assert m["status"] == 0 and m["n_hops"] >= 25 and m["drift_m"] < 0.2


RELEASE_PEAK_DEG = (11.0, 11.5)
"""The ideal servo's peak tilt of the 20 mm lead from 5 deg, over 10 s: the release flight's, 11.22 deg
measured (native, 0.5 ms), 0.2 deg past the touchdown budget while the swing is under way."""


@pytest.mark.slow
def test_twenty_mm_lead_peaks_in_its_release_flight_by_the_swing_ratio(in_place_10s_traced):
    """The measured finding that replaced the 10-degree floor (ideal servo): from 5 degrees the release
    flight turns the base 2.42 times the leg's swing the other way, to the 11-degree budget at touchdown,
    and that flight holds the run's peak tilt, 11.2 deg; later flights stay below it."""
    res, release = in_place_10s_traced
    d = thesis(initial_tilt_deg=5.0, lead_m=0.02)
    assert_release_flight_finding(release, 1, d, 5.0)
    peak = _rows(res, 1)["max_tilt_deg"]
    assert peak == pytest.approx(float(release.peak[1]), rel=1e-12)  # the release flight's
    assert RELEASE_PEAK_DEG[0] < peak < RELEASE_PEAK_DEG[1], peak


@pytest.mark.slow
def test_too_narrow_a_base_falls(in_place_10s):
    # A 1 cm ring has almost no inertia: a flight swing turns it, not the leg, and it tips within a hop.
    m = _rows(in_place_10s, 2)
    assert m["status"] == 2 and m["end_time_s"] < 2.0
    assert m["max_tilt_deg"] > 40.0  # it tipped past the 45-degree limit, far from its ring's tip angle


@pytest.mark.slow
def test_too_wide_a_base_for_its_leg_falls_one_between_hops(in_place_10s):
    # On a 25 cm leg a 50 cm ring meets the ground at atan(0.13 / 0.5) = 14.6 degrees of tilt
    # (tip_angle_deg); the attitude servo, slow on the long lever, lets it wander that far. 15 cm hops.
    wide, between = _rows(in_place_10s, 3), _rows(in_place_10s, 4)
    tip = float(params.tip_angle_deg(thesis(**SHORT_LEG, base_radius_m=0.5)))
    assert wide["status"] == 2 and tip < wide["max_tilt_deg"] < 45.0  # the ring touched
    assert between["status"] == 0 and between["n_hops"] >= 25 and between["max_tilt_deg"] < 10.0


@pytest.mark.slow
@pytest.mark.parametrize("direction_deg", [0.0, 45.0])
def test_twenty_mm_lead_runs_at_a_tenth_of_a_metre_per_second(direction_deg):
    a = math.radians(direction_deg)
    target = (0.1 * math.cos(a), 0.1 * math.sin(a))
    c = Controller("raibert", target_apex_m=0.05, target_velocity_m_per_s=target)
    res = native.simulate(
        Design.stack([thesis(lead_m=0.02, initial_tilt_deg=1.0)]), c, EngineOptions("3d", 10.0, DT_S)
    )
    m = _rows(res, 0)
    assert m["status"] == 0
    # Mean over the second half of the run (the last 5 s): within 10% of the command.
    velocity = np.array([m["mean_velocity_x_m_per_s"], m["mean_velocity_y_m_per_s"]])
    assert np.linalg.norm(velocity - target) < 0.1 * 0.1


# ---- per-variant gains --------------------------------------------------------------------------

GAINS_A = dict(foot_placement_gain_s=0.02, attitude_kp_n_m_per_rad=8.0, attitude_kd_n_m_s_per_rad=0.5)
GAINS_B = dict(foot_placement_gain_s=0.15, attitude_kp_n_m_per_rad=40.0, attitude_kd_n_m_s_per_rad=3.0)
GAIN_KEYS = ("drift_m", "max_tilt_deg", "max_leg_angle_deg", "mean_velocity_x_m_per_s", "n_hops")


def _per_variant(engine: str, duration_s: float):
    """Variants with two sets of gains in one batch get what each gets in a batch of its own kind."""
    a = thesis(initial_tilt_deg=3.0, lead_m=0.02, **GAINS_A)
    b = thesis(initial_tilt_deg=3.0, lead_m=0.02, **GAINS_B)
    c = Controller("raibert", target_velocity_m_per_s=(0.1, 0.0))
    options = EngineOptions("3d", duration_s, DT_S)
    run = get_engine(engine)
    mixed, aa, bb = (run(Design.stack(p), c, options).metrics for p in ([a, b], [a, a], [b, b]))
    for key in GAIN_KEYS:
        np.testing.assert_allclose(mixed[key], [aa[key][0], bb[key][0]], rtol=0, atol=1e-12, err_msg=key)
    assert abs(mixed["max_tilt_deg"][0] - mixed["max_tilt_deg"][1]) > 0.1  # the gains do differ


def test_gains_are_per_variant_native():
    _per_variant("native", 1.0)


@pytest.mark.slow  # one MJX compile (all three batches share the shape)
def test_gains_are_per_variant_mjx():
    _per_variant("mjx", 1.0)


# ---- MJX against native MuJoCo -------------------------------------------------------------------

# The tolerances of tests/test_native.py's float64 cross-check (same equations, summation order only).
STANCE_TOL_F64_S = 1e-9
APEX_TOL_F64_M = 1e-7


def _agree(duration_s: float, target=(0.05, 0.02)):
    designs = Design.stack([thesis(initial_tilt_deg=1.0), thesis(initial_tilt_deg=3.0, lead_m=0.02)])
    c = Controller("raibert", target_apex_m=0.05, target_velocity_m_per_s=target)
    options = EngineOptions("3d", duration_s, DT_S)
    a, b = get_engine("mjx")(designs, c, options), get_engine("native")(designs, c, options)
    np.testing.assert_array_equal(a.metrics["status"], b.metrics["status"])
    np.testing.assert_array_equal(a.metrics["n_hops"], b.metrics["n_hops"])
    assert (b.metrics["n_hops"] >= 3).all()
    np.testing.assert_allclose(a.hops["stance_s"], b.hops["stance_s"], rtol=0, atol=STANCE_TOL_F64_S)
    np.testing.assert_allclose(a.hops["apex_m"], b.hops["apex_m"], rtol=0, atol=APEX_TOL_F64_M)
    for key in ("mean_velocity_x_m_per_s", "mean_velocity_y_m_per_s", "drift_m"):
        np.testing.assert_allclose(a.metrics[key], b.metrics[key], rtol=1e-5, atol=1e-7, err_msg=key)
    for key in ("swing_speed_limited_share", "attitude_speed_limited_share", "pump_starved_share"):
        np.testing.assert_allclose(a.metrics[key], b.metrics[key], rtol=0, atol=2e-3, err_msg=key)


@pytest.mark.slow  # MJX compiles for about 25 s here
def test_mjx_and_native_agree_in_3d_under_raibert_short():
    _agree(1.5)


@pytest.mark.slow
def test_mjx_and_native_agree_in_3d_under_raibert_5_s():
    # Hopping in place. (Asked for 0.05 m/s the CARE33H robot's apex decays, starved of speed, and
    # round-off grows to 5e-6 m by its fifth hop: the same hops, but above the float64 tolerance.)
    _agree(5.0, target=(0.0, 0.0))
