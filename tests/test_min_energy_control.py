"""`controller: kind: min_energy`: the thesis's minimum-energy stance profile (chapter 4.1) as a controller.

The profile the controller plays is checked against the thesis module's own u*(t) and least cost J*; the
flights against the energy books every controller's runs close, MJX against native MuJoCo at test_native's
tolerances, and the thesis robot on the DC motor for a whole 3 s run beside the ramp and the energy law.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from design.report import controllers
from mjx_model import native, stance_profile
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import AROUND_THESIS, random_designs
from mjx_model.engines import get_engine
from mjx_model.params import GRAVITY_M_PER_S2, Design
from mjx_model.thesis import min_energy
from sweep.config import ConfigError, parse
from tests import tiny_run
from tests.conftest import THESIS_CASE
from tests.test_motor import ELECTRICAL_RESIDUAL_SHARE
from tests.test_native import (
    APEX_TOL_F32_M,
    APEX_TOL_F64_M,
    STANCE_TOL_F32_S,
    STANCE_TOL_F64_S,
    WORK_ATOL_F32_J,
    WORK_RTOL_F32,
    WORK_RTOL_F64,
    _assert_agree,
)

TARGET_M = 0.10
MIN_ENERGY = Controller("min_energy", target_apex_m=TARGET_M)
THESIS_3S = EngineOptions("vertical", 3.0, 0.0005, actuator_model="dc_motor")
"""The must-show run: the thesis robot (CARE33H, thesis masses, configs/thesis-design.yaml) on the motor."""
PROFILE_DESIGNS = {
    "thesis": THESIS_CASE,
    "default": Design(),
    "soft_ground": Design(ground_k_n_per_m=5e3, ground_damping_n_s_per_m=20.0),
    "heavy_foot": Design(foot_mass_kg=1.0, spring_k_n_per_m=6000.0),
}
"""Designs whose stance models span the ground mode from 130 to 580 rad/s and the foot from 0.1 to 1 kg."""


# ---- the profile against the thesis module -------------------------------------------------------------

PROFILE_RTOL = 1e-9
"""The modal sum against the thesis module's expm of A^T (T - t), relative to the profile's largest value:
both are float64 and exact in exact arithmetic; the eigenvector matrix of these models has a condition
number below 1e3 (checked below), so the sum carries at most 1e3 x 1e-16 x the terms' scale; measured
below 1e-12."""
COST_RTOL = 1e-6
"""1/2 int u^2 dt by the trapezoid rule on 20000 intervals against J* = 1/2 e^T W^-1 e: the rule's error is
(h^2 / 12) int u u'' dt, with the 580 rad/s ground mode (w h)^2 / 12 ~ 1e-8 of it; 1e-6 leaves the Gramian's
own round-off (its scaled condition number is about 2) room."""


@pytest.fixture(scope="module")
def profiles():
    batch = Design.stack(list(PROFILE_DESIGNS.values()))
    return batch, stance_profile.profile(batch, TARGET_M, np.zeros(()), np)


@pytest.mark.parametrize("h_prev_m", [0.03, 0.10, 0.16])
def test_profile_is_the_thesis_input(profiles, h_prev_m):
    """At any time of the stance the controller's u(t) is min_energy.input_at's u*(t), same touchdown."""
    batch, p = profiles
    alpha = stance_profile.alpha(p, np.full(len(batch), h_prev_m), np)
    for i, name in enumerate(PROFILE_DESIGNS):
        m = min_energy.stance_model(batch.row(i), h_prev_m, TARGET_M, float(p.duration_s[i]))
        want = np.asarray(
            min_energy.input_at(m, min_energy.min_energy_input(m), np.linspace(0, m.duration_s, 301))
        )
        got = np.array(
            [
                stance_profile.displacement_m(p, alpha, np.full(len(batch), t), np)[i]
                for t in np.linspace(0, float(m.duration_s), 301)
            ]
        )
        np.testing.assert_allclose(got, want, rtol=0, atol=PROFILE_RTOL * np.abs(want).max(), err_msg=name)
        assert np.abs(want).max() > 1e-4, name  # a real profile, not a vanishing one


def test_eigenvectors_are_well_conditioned(profiles):
    """The premise of PROFILE_RTOL: these stance models are far from a defective (repeated) eigenvalue."""
    batch, _ = profiles
    for i, name in enumerate(PROFILE_DESIGNS):
        m = min_energy.stance_model(batch.row(i), 0.05, TARGET_M)
        assert np.linalg.cond(np.linalg.eig(np.asarray(m.a))[1]) < 1e3, name


def test_profile_costs_the_thesis_least_effort(profiles):
    """The played profile's 1/2 int u^2 dt is the thesis module's J*, and after T the command holds u*(T)."""
    batch, p = profiles
    t = np.linspace(0.0, 1.0, 20001)
    for i, name in enumerate(PROFILE_DESIGNS):
        m = min_energy.stance_model(batch.row(i), 0.05, TARGET_M, float(p.duration_s[i]))
        j_star = float(min_energy.min_energy_input(m).cost_m2_s)
        alpha = stance_profile.alpha(p, np.full(len(batch), 0.05), np)
        ts = t * float(p.duration_s[i])
        u = np.array([stance_profile.displacement_m(p, alpha, np.full(len(batch), s), np)[i] for s in ts])
        np.testing.assert_allclose(0.5 * np.trapezoid(u**2, ts), j_star, rtol=COST_RTOL, err_msg=name)
        late = stance_profile.displacement_m(p, alpha, p.duration_s + 0.05, np)[i]
        assert late == pytest.approx(u[-1], rel=1e-12)


def test_touchdown_speed_enters_linearly(profiles):
    """alpha(v_td) is affine, as e = x_T - x_free(T) is in the touchdown state: the two-point fit at v_td = 0
    and 1 m/s reproduces the thesis's W^-1 e at a third speed (checked through u at mid-stance)."""
    batch, p = profiles
    h = 0.2
    alpha = stance_profile.alpha(p, np.full(len(batch), h), np)
    for i in range(len(batch)):
        m = min_energy.stance_model(batch.row(i), h, TARGET_M, float(p.duration_s[i]))
        mid = 0.5 * float(m.duration_s)
        want = float(min_energy.input_at(m, min_energy.min_energy_input(m), np.array([mid]))[0])
        got = stance_profile.displacement_m(p, alpha, np.full(len(batch), mid), np)[i]
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
    assert math.sqrt(2 * GRAVITY_M_PER_S2 * h) > 1.0  # outside the fit's two points


def test_profile_has_forward_derivatives():
    """jax.jvp through the profile (as `optimise`'s gradients take it) matches a central difference in k:
    the eigenvector derivatives it rests on are valid because u does not depend on their scaling. 1e-6:
    the difference's truncation (h / k)^2 ~ 2e-8 and its round-off 1e-16 |u| / (h du/dk) ~ 1e-10."""

    def u_mid(k):
        with jax.enable_x64(True):
            d = dataclasses.replace(
                jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), THESIS_CASE), spring_k_n_per_m=k
            )
            p = stance_profile.profile(d, TARGET_M, jnp.zeros(()), jnp)
            return stance_profile.displacement_m(
                p, stance_profile.alpha(p, jnp.asarray(0.05), jnp), jnp.asarray(0.07), jnp
            )

    with jax.enable_x64(True):
        _, du_dk = jax.jvp(u_mid, (jnp.asarray(3500.0),), (jnp.asarray(1.0),))
        central = (u_mid(jnp.asarray(3500.5)) - u_mid(jnp.asarray(3499.5))) / 1.0
    assert abs(float(du_dk)) > 1e-7
    np.testing.assert_allclose(float(du_dk), float(central), rtol=1e-6)


# ---- flights: the thesis robot for 3 s, the books, MJX = native ----------------------------------------


@pytest.fixture(scope="session")
def min_energy_runs():
    """The thesis robot and two random designs around it, 3 s on the motor, on MJX and native MuJoCo."""
    designs = Design.stack([THESIS_CASE, *(random_designs(2, 5, AROUND_THESIS).row(i) for i in range(2))])
    last: dict = {}
    nat = native.simulate(designs, MIN_ENERGY, THESIS_3S, trace=lambda s: last.update(step=s))
    return designs, get_engine("mjx")(designs, MIN_ENERGY, THESIS_3S), nat, last["step"]


@pytest.mark.slow
def test_thesis_robot_flies_min_energy_for_3s(min_energy_runs):
    """Status ok to the end of the 3 s, hopping (its apex climbing from the 5 cm drop towards the target)."""
    _, _, nat, _ = min_energy_runs
    m = {k: np.asarray(v)[0] for k, v in nat.metrics.items()}
    assert m["status"] == 0 and np.isnan(m["end_time_s"])
    assert m["n_hops"] >= 6  # 3 s of 0.1-0.2 s flights and 0.14 s stances
    apex = nat.hops["apex_m"][0][np.isfinite(nat.hops["apex_m"][0])]
    assert apex[-1] > apex[0] and apex.max() < TARGET_M * 1.05  # pumping up, not past the target


@pytest.mark.slow
def test_min_energy_books_close(min_energy_runs):
    """Per hop, battery energy = work + copper + transmission to test_motor's stated share, and the
    mechanical books to the 2 % of the hop energy every controller's runs keep."""
    _, _, nat, _ = min_energy_runs
    h, m = nat.hops, nat.metrics
    ok = np.isfinite(h["electrical_j"])
    assert ok.sum() >= 10
    residual = h["electrical_j"] - (h["work_j"] + h["copper_j"] + h["transmission_j"])
    assert np.all(np.abs(residual[ok]) <= ELECTRICAL_RESIDUAL_SHARE * h["electrical_j"][ok])
    assert np.all(h["electrical_j"][ok] > h["work_j"][ok])
    assert np.all(m["energy_residual_ratio"] < 0.02)


@pytest.mark.slow
def test_mjx_and_native_agree_on_min_energy(min_energy_runs):
    """The same law over xp in both engines: test_native's float64 tolerances, and the motor's books."""
    _, mjx_res, nat, _ = min_energy_runs
    _assert_agree(mjx_res, nat, STANCE_TOL_F64_S, APEX_TOL_F64_M, WORK_RTOL_F64)
    for key in ("electrical_j", "copper_j", "transmission_j"):
        np.testing.assert_allclose(mjx_res.hops[key], nat.hops[key], rtol=WORK_RTOL_F64, err_msg=key)


@pytest.mark.slow
def test_float32_profile_suffices():
    """MJX's float32 option (the profile computed in float64, then cast) against float64 native MuJoCo, at
    test_native's float32 tolerances, on the ideal servo (float32 on the DC motor is test_native's)."""
    designs = random_designs(2, 9, AROUND_THESIS)
    opts = EngineOptions("vertical", 1.5, 0.0005)
    f32 = get_engine("mjx")(designs, MIN_ENERGY, EngineOptions("vertical", 1.5, 0.0005, precision="float32"))
    _assert_agree(
        f32,
        native.simulate(designs, MIN_ENERGY, opts),
        STANCE_TOL_F32_S,
        APEX_TOL_F32_M,
        WORK_RTOL_F32,
        WORK_ATOL_F32_J,
    )


@pytest.mark.slow
def test_limits_are_counted_and_bind(min_energy_runs):
    """The stroke clip and the speed limit: the counters add stance time only, and on the CARE33H the
    profile asks far more speed than the screw has (speed_needed_m_per_s), so the limit binds most of it."""
    _, _, _, last = min_energy_runs
    cs = last.control
    assert np.all(cs.clipped_s <= cs.stance_s + 1e-12) and np.all(cs.speed_limited_s <= cs.stance_s + 1e-12)
    assert np.all(cs.stance_s > 0.5)  # >= 6 stances of about 0.14 s
    need = stance_profile.speed_needed_m_per_s(Design.stack([THESIS_CASE]), TARGET_M)
    assert need[0] > 10 * 0.045  # the CARE33H's no-load speed is 45 mm/s
    assert cs.speed_limited_s[0] / cs.stance_s[0] > 0.3


# ---- where it does not run -----------------------------------------------------------------------------


def test_3d_is_refused_by_the_engines():
    for name in ("mjx", "native"):
        with pytest.raises(ValueError, match="min_energy.*mode 'vertical' only"):
            get_engine(name)(Design.stack([Design()]), MIN_ENERGY, EngineOptions("3d", 0.01, 0.0005))


def test_3d_is_refused_by_the_config():
    text = "name: x\nmode: 3d\nduration_s: 1.0\ndesign:\n  spring_k_n_per_m: 3500.0\n"
    text += "controller:\n  kind: min_energy\n"
    with pytest.raises(ConfigError) as e:
        parse(text, "cfg.yaml")
    assert "cfg.yaml:7: controller.kind: min_energy is not allowed in mode 3d" in str(e.value)
    assert "allowed: one of none, ramp, energy, raibert" in str(e.value)


# ---- the three laws side by side (design.report.controllers, the report's section) ----------------------

RUN_CONFIG = """\
name: me
mode: vertical
engine: native
duration_s: 1.5
timestep_s: 0.0005
chunk_size: 2
design:
  actuator: CARE33H
  body_mass_kg: {values: [4.0, 5.1066]}
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3
  spring_k_n_per_m: 3500.0
  drop_height_m: 0.05
controller:
  kind: min_energy
  target_apex_m: 0.08
objectives:
  - minimise: electrical_energy_per_hop_j
report:
  top_designs: 1
"""
"""A min_energy sweep of two designs, short enough for a test, reported with its three-law section."""


@pytest.mark.slow
def test_thesis_robot_three_laws_at_the_same_apex():
    """Battery energy per hop of ramp, energy and min_energy, the latter two aimed at the ramp's apex, each
    number the run's own (books closed, status ok), compared at an apex all three runs' hops reach."""
    table = controllers.compare(Design.stack([THESIS_CASE]), THESIS_3S)
    assert list(table["controller"]) == ["ramp", "energy", "min_energy"]
    assert set(table["status"]) == {"ok"}
    ramp = table.iloc[0]
    np.testing.assert_allclose(table["target_apex_m"].iloc[1:], ramp["apex_last_m"], rtol=1e-12)
    common = table["common_apex_m"].iloc[0]
    assert np.isfinite(common) and (table["apex_last_m"] >= common).all()
    e = table["electrical_energy_at_common_apex_j"]
    assert np.all(np.isfinite(e)) and np.all(e > table["actuator_work_per_stance_j"] * 0.5)
    # The measured finding (docs/guide/control-3d.md): played at the CARE33H's speed, the thesis's profile
    # draws less battery per hop than the ramp at the same apex, and banks less of it.
    (me,) = table.index[table["controller"] == "min_energy"]
    assert e[me] < e[0] and table["energy_margin_j"][me] < ramp["energy_margin_j"]
    assert table["profile_speed_limited_share"][me] > 0.3 and np.isnan(ramp["profile_speed_limited_share"])


@pytest.mark.slow
def test_report_of_a_min_energy_run_shows_the_three_laws(tmp_path):
    (tmp_path / "me.yaml").write_text(RUN_CONFIG)
    assert tiny_run.invoke("check", tmp_path / "me.yaml").exit_code == 0
    result = tiny_run.invoke("run", tmp_path / "me.yaml", "--output", tmp_path / "run")
    assert result.exit_code == 0, result.stderr
    result = tiny_run.invoke("report", tmp_path / "run", "--output", tmp_path / "out")
    assert result.exit_code == 0, result.stderr
    md = (tmp_path / "out" / "report.md").read_text()
    assert "Three height laws on the top design" in md
    section = md.split("Three height laws on the top design", 1)[1]
    for kind in ("ramp", "energy", "min_energy"):
        assert f"| {kind} |" in section, kind
    assert "electrical_energy_at_common_apex_j" in section
