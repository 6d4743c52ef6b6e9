"""The native MuJoCo engine against the MJX engine, and its own batch hygiene (no cross-talk, divergence)."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from mjx_model import engine, native
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import AROUND_THESIS, random_designs
from mjx_model.engines import get_engine
from mjx_model.params import Design

DT_S = 0.0005
DURATION_S = 1.5
RAMP = Controller("ramp")

# ---- tolerances ----------------------------------------------------------------------------------
# Float64: both engines integrate the same equations with the same solver settings and the same event
# logic; they differ only in summation order (1e-16 per operation), which the stiff servo and contact
# amplify to about 1e-8 m and 1e-7 relative over 3000 steps (measured). The tolerances sit well above that
# and well below what one step of misalignment between state and forces would cause (an apex read one
# step off moves by up to g dt^2 = 2.5e-6 m; a mismeasured power changes a hop's work by 1e-3 or more).
STANCE_TOL_F64_S = 1e-9
"""Stance is a difference of step times, summed alike in both engines: only a foot within round-off
(1e-15 m) of the ground at a step could move an event by one step."""
APEX_TOL_F64_M = 1e-7
WORK_RTOL_F64 = 1e-5
# Float32 (MJX's fast option) against float64 native MuJoCo.
STANCE_TOL_F32_S = DT_S
"""With float32 positions (ulp 3e-8 m at 0.4 m) a contact crossing can land on either side of a step."""
APEX_TOL_F32_M = 1e-5
"""The base at 0.4 m carries an ulp of 3e-8 m; a random walk of that over 3000 steps is 1.6e-6 m
(measured 3e-7 m): six times that bound."""
WORK_RTOL_F32, WORK_ATOL_F32_J = 1e-3, 1e-3
"""A hop's work is the difference of two float32 running sums of about 5 J (ulp 5e-7 J) with about 400
additions each, so up to 2e-4 J of round-off (measured 3e-5 relative); 1e-3 J + 1e-3 relative."""

TILT_F32_DEG = 1e-3
"""A float32 rotation would carry an ulp of 6e-8 rad (3.4e-6 deg) per entry; a random walk of that over 3000
steps is 2e-4 deg (raibert's attitude servo damps it: measured 1e-6 deg, the step itself running in
float64 under x64); five times the walk, far below the tenths of a degree that a wrong attitude law gives."""

TILT_DEG = 0.02
"""Initial tilt bound in 3D. The uncontrolled tripod tips over like an inverted pendulum (e-folding time
about 0.17 s), so from 0.02 deg it hops two or three times and falls (45 deg) within 1.5 s; the
engines must agree on every hop and on the fall itself."""


def _random_designs(seed: int, n: int, tilt_deg: float = 0.0) -> Design:
    """n hopping designs around the thesis robot, the 3D ones released within +-tilt_deg."""
    return random_designs(n, seed, {**AROUND_THESIS, "initial_tilt_deg": (-tilt_deg, tilt_deg)})


def _run_both(designs: Design, options: EngineOptions):
    return get_engine("mjx")(designs, RAMP, options), get_engine("native")(designs, RAMP, options)


@pytest.fixture(scope="session")
def vertical_pair():
    designs = _random_designs(7, 5)
    return (designs, *_run_both(designs, EngineOptions("vertical", DURATION_S, DT_S)))


@pytest.fixture(scope="session")
def vertical_pair_f32():
    designs = _random_designs(7, 5)
    return (designs, *_run_both(designs, EngineOptions("vertical", DURATION_S, DT_S, precision="float32")))


@pytest.fixture(scope="session")
def vertical_pair_f32_motor():
    designs = _random_designs(7, 5)
    options = EngineOptions("vertical", DURATION_S, DT_S, precision="float32", actuator_model="dc_motor")
    mjx_res = get_engine("mjx")(designs, RAMP, options)
    nat_res = get_engine("native")(designs, RAMP, dataclasses.replace(options, precision="float64"))
    return designs, mjx_res, nat_res


@pytest.fixture(scope="session")
def tilted_pair():
    designs = _random_designs(11, 5, tilt_deg=TILT_DEG)
    return (designs, *_run_both(designs, EngineOptions("3d", DURATION_S, DT_S)))


def _assert_agree(mjx_res, nat_res, stance_tol_s, apex_tol_m, work_rtol, work_atol_j=0.0) -> None:
    """Same status and hop count; every completed hop's stance, apex and actuator work within tolerance."""
    np.testing.assert_array_equal(mjx_res.metrics["status"], nat_res.metrics["status"])
    np.testing.assert_array_equal(mjx_res.metrics["n_hops"], nat_res.metrics["n_hops"])
    assert (nat_res.metrics["n_hops"] >= 2).all(), "every design should hop at least twice"
    for key in ("stance_s", "apex_m", "work_j"):
        np.testing.assert_array_equal(np.isfinite(mjx_res.hops[key]), np.isfinite(nat_res.hops[key]), key)
    np.testing.assert_allclose(mjx_res.hops["stance_s"], nat_res.hops["stance_s"], rtol=0, atol=stance_tol_s)
    np.testing.assert_allclose(mjx_res.hops["apex_m"], nat_res.hops["apex_m"], rtol=0, atol=apex_tol_m)
    for key in ("apex_first_m", "apex_last_m"):
        np.testing.assert_allclose(mjx_res.metrics[key], nat_res.metrics[key], rtol=0, atol=apex_tol_m)
    np.testing.assert_allclose(
        mjx_res.hops["work_j"], nat_res.hops["work_j"], rtol=work_rtol, atol=work_atol_j
    )
    np.testing.assert_allclose(
        mjx_res.metrics["actuator_work_per_stance_j"],
        nat_res.metrics["actuator_work_per_stance_j"],
        rtol=work_rtol,
        atol=work_atol_j,
    )


def test_mjx_and_native_agree_vertical(vertical_pair):
    """Float64 MJX and MuJoCo C, ramp controller, slide-mounted base."""
    _, mjx_res, nat_res = vertical_pair
    _assert_agree(mjx_res, nat_res, STANCE_TOL_F64_S, APEX_TOL_F64_M, WORK_RTOL_F64)


def test_mjx_float32_and_native_agree_vertical(vertical_pair_f32):
    """MJX's float32 option against float64 MuJoCo C, within float32 round-off."""
    _, mjx_res, nat_res = vertical_pair_f32
    _assert_agree(mjx_res, nat_res, STANCE_TOL_F32_S, APEX_TOL_F32_M, WORK_RTOL_F32, WORK_ATOL_F32_J)


def test_mjx_float32_on_the_dc_motor_and_native_agree_vertical(vertical_pair_f32_motor):
    """float32 with the DC motor (the configs' default actuator) against float64 MuJoCo C: the duty and the
    motor's measurement stay in the data's precision, within the same float32 round-off."""
    _, mjx_res, nat_res = vertical_pair_f32_motor
    _assert_agree(mjx_res, nat_res, STANCE_TOL_F32_S, APEX_TOL_F32_M, WORK_RTOL_F32, WORK_ATOL_F32_J)
    np.testing.assert_allclose(
        mjx_res.metrics["electrical_energy_per_hop_j"],
        nat_res.metrics["electrical_energy_per_hop_j"],
        rtol=WORK_RTOL_F32,
        atol=WORK_ATOL_F32_J,
    )


def test_mjx_and_native_agree_3d(tilted_pair):
    """Free base with hips, friction and a small initial tilt: float64 MJX and MuJoCo C."""
    _, mjx_res, nat_res = tilted_pair
    assert (nat_res.metrics["max_tilt_deg"] > 1.0).all(), "the tilt should grow: 3D dynamics at work"
    _assert_agree(mjx_res, nat_res, STANCE_TOL_F64_S, APEX_TOL_F64_M, WORK_RTOL_F64)


def test_mjx_float32_and_native_agree_3d_under_raibert():
    """The float32 option in 3D under raibert on the DC motor (the default actuator) against float64 MuJoCo
    C: it compiles (the controller's states keep the carry's types), and every hop, the tilt and the drift
    agree within the float32 tolerances."""
    designs = _random_designs(7, 4, tilt_deg=1.0)
    options = EngineOptions("3d", DURATION_S, DT_S, precision="float32", actuator_model="dc_motor")
    raibert = Controller("raibert")
    mjx_res = get_engine("mjx")(designs, raibert, options)
    nat_res = get_engine("native")(designs, raibert, dataclasses.replace(options, precision="float64"))
    _assert_agree(mjx_res, nat_res, STANCE_TOL_F32_S, APEX_TOL_F32_M, WORK_RTOL_F32, WORK_ATOL_F32_J)
    np.testing.assert_allclose(
        mjx_res.metrics["max_tilt_deg"], nat_res.metrics["max_tilt_deg"], atol=TILT_F32_DEG
    )
    np.testing.assert_allclose(
        mjx_res.metrics["drift_m"], nat_res.metrics["drift_m"], rtol=0, atol=APEX_TOL_F32_M
    )


def _row_powers(m: mujoco.MjModel, d: mujoco.MjData, vm: np.ndarray) -> tuple[float, float]:
    """MuJoCo's own per-row constraint power by efc_type: (stop rows, contact rows), losses positive."""
    rows = -d.efc_force * (d.efc_J.reshape(d.nefc, m.nv) @ vm)
    limit = d.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT
    contact = np.isin(
        d.efc_type,
        (
            mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS,
            mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL,
            mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC,
        ),
    )
    assert (limit | contact).all(), "only stop and contact rows expected"
    return float(rows[limit].sum()), float(rows[contact].sum())


@pytest.mark.parametrize("mode", ["vertical", "3d"])
def test_constraint_split_matches_efc_rows(mode):
    """The engine splits stop and contact power from qfrc_constraint (mujoco.batch binds no efc_*):
    it must equal the per-row split of MuJoCo's own efc_J and efc_force at every step."""
    design = Design(initial_tilt_deg=5.0, drop_height_m=0.1)
    options = EngineOptions(mode, 0.5, DT_S)
    m = native._models(Design.stack([design]), options)[0]
    st = engine.model_indices(mode, DT_S)
    root = slice(st.base_z_dof - 2 if st.is_3d else st.base_z_dof, st.base_z_dof + 1)
    d = mujoco.MjData(m)
    got, want = [], []
    for k in range(options.n_steps):
        d.ctrl[:] = m.tendon_length0 + 0.01 * np.sin(0.02 * k)  # an actuator that moves, so the stop works
        v0, t = d.qvel.copy(), np.array([d.time])
        mujoco.mj_step(m, d)
        fields = {name: np.asarray(getattr(d, name)).reshape(1, -1).copy() for name in native._BOUND}
        for name in ("geom_xpos", "xpos", "xaxis"):
            fields[name] = fields[name].reshape(1, -1, 3)
        fields["xmat"] = fields["xmat"].reshape(1, -1, 9)
        obs = native._observe(
            st,
            fields,
            v0[None],
            t,
            root,
            np.array([design.base_radius_m]),
            np.array([design.leg_damping_n_s_per_m]),
            m.tendon_length0[None],
        )
        got.append((obs.p_stop_w[0], obs.p_contact_w[0]))
        want.append(_row_powers(m, d, 0.5 * (v0 + d.qvel)))
    got, want = np.array(got), np.array(want)
    scale = np.abs(want).max(axis=0)
    assert (scale > 1.0).all(), "both the stop and the ground must carry power in this drop"
    # Same sum of the same products in another order: round-off of the largest power, 1e-9 of it.
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale.max())


def test_batch_matches_single_runs():
    """Per-simulation models in one mujoco.batch: each variant's result is bit-identical to it alone."""
    designs = _random_designs(3, 3)
    options = EngineOptions("vertical", 1.0, DT_S)
    together = native.simulate(designs, RAMP, options)
    for i in range(len(designs)):
        alone = native.simulate(Design.stack([designs.row(i)]), RAMP, options)
        for key, value in alone.metrics.items():
            np.testing.assert_array_equal(together.metrics[key][i], value[0], key)
        for key, value in alone.hops.items():
            np.testing.assert_array_equal(together.hops[key][i], value[0], key)


def test_exploding_variant_is_diverged_and_others_unchanged():
    """A 1 g foot on the 5e4 N/m ground rings at sqrt(k/m) dt = 3.5 rad per 0.5 ms step: explicit
    integration of that contact explodes. The batch flags it and leaves its neighbours untouched."""
    good = _random_designs(5, 2)
    bad = Design(foot_mass_kg=0.001)
    assert np.sqrt(bad.ground_k_n_per_m / bad.foot_mass_kg) * DT_S > 2.0
    options = EngineOptions("vertical", 1.0, DT_S)
    with_bad = native.simulate(Design.stack([good.row(0), bad, good.row(1)]), RAMP, options)
    without = native.simulate(good, RAMP, options)
    np.testing.assert_array_equal(with_bad.metrics["status"], [0, 1, 0])
    for key, value in without.metrics.items():
        np.testing.assert_array_equal(with_bad.metrics[key][[0, 2]], value, key)
