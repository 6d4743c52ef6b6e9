"""The MJX engine against independent physics: analytic stance times, energy conservation and balance."""

import mujoco
import numpy as np
import pytest
from conftest import ACTUATED_OPTIONS, PASSIVE_DESIGNS, finite, run_named

from mjx_model import params, runtime
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.engine import simulate
from mjx_model.mjcf import IMPEDANCE, build_xml, layout
from mjx_model.params import Design

GRAVITY = params.GRAVITY_M_PER_S2


def hop_energy(design: Design, apex_m):
    return params.total_mass_kg(design) * GRAVITY * apex_m


@pytest.mark.parametrize("name", ["light_5cm", "light_10cm"])
def test_undamped_stance_matches_spring_mass_with_gravity(passive, name):
    metrics, hops = passive[name]
    d = PASSIVE_DESIGNS[name]
    analytic = params.stance_time_gravity_s(d)
    stance = finite(hops["stance_s"])
    assert len(stance) >= 5
    # 3%: the bound. What remains is the 5 g foot's own ringing, the servo's series compliance
    # (1/300 of the spring) and the ground's: measured +0.8 to +1.2%.
    np.testing.assert_allclose(stance, analytic, rtol=0.03)
    # The thesis's pi sqrt(M/k) is the fast-touchdown limit and falls 10-40% short at these heights.
    short = 1 - params.stance_time_thesis_s(d) / stance.mean()
    assert 0.10 <= short <= 0.40


@pytest.mark.parametrize("name", ["light_5cm", "light_10cm"])
def test_undamped_apex_conserved_and_never_gained(passive, name):
    _, hops = passive[name]
    apex = finite(hops["apex_m"])[:5]
    drop = PASSIVE_DESIGNS[name].drop_height_m
    assert len(apex) == 5
    # 2% over 5 hops (the bound): the foot's impact and lift-off cost 2 m_u / m_total = 0.2%
    # per hop, the servo's damping a little more; float64 keeps integration error near 1e-5 J.
    assert apex[-1] >= 0.98 * drop
    # Never gained: no hop above its predecessor (or the drop), beyond 1 micrometre of rounding.
    assert np.all(np.diff(np.concatenate([[drop], apex])) <= 1e-6)


def test_damped_apex_decays_and_energy_is_itemised(passive):
    metrics, hops = passive["damped"]
    d = PASSIVE_DESIGNS["damped"]
    apex = finite(hops["apex_m"])
    assert len(apex) >= 3 and np.all(np.diff(apex) < 0)
    ok = np.isfinite(hops["residual_j"])
    assert ok.sum() >= 3
    # Each hop: change of mechanical energy = -(damping + contact + stop) + actuator work, to 2% of
    # that hop's energy (the bound; measured below 0.1% at this step).
    residual = np.abs(hops["residual_j"][ok])
    assert np.all(residual < 0.02 * hop_energy(d, hops["apex_m"][ok]))
    assert np.all(hops["damping_j"][ok] > 0) and np.all(hops["loss_j"][ok] > 0)
    # The itemised losses are the bulk of the energy that went missing.
    np.testing.assert_allclose(
        hops["loss_j"][ok] - hops["work_j"][ok], -hops["delta_energy_j"][ok], atol=0.0, rtol=0.05
    )


def test_ground_compliance_lengthens_stance(passive):
    # First stance: the same touchdown speed for all three grounds.
    names = ("ground_stiff", "ground_mid", "ground_soft")
    stance = [passive[n][1]["stance_s"][0] for n in names]
    assert stance[0] < stance[1] < stance[2]
    # Stiff ground (K_G = 29 K_L) stays within 3% of the rigid-ground formula (measured +0.9%); 5e3 N/m,
    # near the leg spring, is a series spring and lengthens stance by more than 10% (measured +14%).
    assert stance[0] == pytest.approx(params.stance_time_gravity_s(PASSIVE_DESIGNS["ground_stiff"]), rel=0.03)
    assert stance[2] > 1.10 * stance[0]


def native_stance_time(xml: str, solref: str | None, steps: int) -> float:
    """Stance time of the first hop with plain MuJoCo, optionally with MuJoCo's own contact defaults."""
    m = mujoco.MjModel.from_xml_string(xml)
    if solref == "default":
        for g in ("ground", "foot"):
            m.geom(g).solref[:] = (0.02, 1.0)
            m.geom(g).solimp[:] = (0.9, 0.95, 0.001, 0.5, 2.0)
    d = mujoco.MjData(m)
    d.ctrl[:] = m.tendon_length0  # actuators held at home
    foot = m.geom("foot").id
    touch = None
    for _ in range(steps):
        mujoco.mj_step(m, d)
        on = d.geom_xpos[foot, 2] - m.geom_size[foot, 0] < 0.0
        if on and touch is None:
            touch = d.time
        if touch is not None and not on and d.time - touch > 0.02:
            return d.time - touch
    raise AssertionError("no lift-off")


def test_mujoco_default_soft_contact_lengthens_stance():
    # MuJoCo's default contact (solref 0.02, solimp 0.9-0.95) against our stiff ground. Measured here:
    # +3.4% for this 10.75 kg hopper, not the 20% the issue saw on a tiny hopper: at impedance 0.95 the
    # default contact carries 95% of the load rigidly, so its softness shows only in the foot's ringing.
    d = Design(foot_mass_kg=0.3)
    xml = build_xml(d, "vertical", 0.0002)
    stiff = native_stance_time(xml, None, 5000)
    soft = native_stance_time(xml, "default", 5000)
    analytic = params.stance_time_gravity_s(d)
    assert stiff == pytest.approx(analytic, rel=0.04)
    assert soft > 1.02 * stiff


def test_actuated_design_sustains_its_apex_slow_actuator_decays(hopper_designs, actuated):
    # Dropped from 16 cm the ramp-controlled CARE33H hopper settles from above onto its limit cycle, where
    # actuator work equals the losses; dropped from that cycle's apex, the same design holds it.
    fast = hopper_designs["care33h"]
    cycle = float(actuated["care33h_high"][0]["apex_last_m"])
    assert actuated["care33h_high"][0]["apex_ratio"] < 1.0  # it came down to the cycle
    again = run_named(
        {**hopper_designs, "care33h": fast.replace(drop_height_m=cycle)}, Controller("ramp"), ACTUATED_OPTIONS
    )
    m, _ = again["care33h"]
    assert m["n_hops"] >= 10
    # 5%: the bound (measured 1%: the cycle apex was read one hop before convergence ends).
    assert m["apex_ratio"] == pytest.approx(1.0, abs=0.05)
    assert m["energy_margin_j"] == pytest.approx(0.0, abs=0.05 * float(hop_energy(fast, cycle)))
    # The 4x slower CARE33A from the same 5 cm drop cannot replace the losses.
    slow = actuated["care33a"][0]
    assert slow["apex_ratio"] < 0.5 and slow["energy_margin_j"] < 0


def test_thesis_case_reports_estimate_beside_simulated_work(hopper_designs, actuated):
    d = hopper_designs["thesis"]
    estimate = params.thesis_energy_estimate_j(d)
    assert estimate == pytest.approx(0.0437, rel=0.01)
    work = actuated["thesis"][0]["actuator_work_per_stance_j"]
    # The screw pushes against a spring already loaded by the body (several M g near the bottom), so it
    # does far more work than 1/2 k x^2 of an unloaded spring.
    assert work > 3 * estimate


def test_exploding_variant_is_diverged_and_leaves_the_rest_unchanged(hopper_designs, actuated):
    # A 1 g foot on the stiff default ground rings at ~7000 rad/s: unstable at a 0.5 ms step.
    boom = Design(foot_mass_kg=0.001, leg_mass_kg=0.0)
    with_boom = run_named({**hopper_designs, "care33h_high": boom}, Controller("ramp"), ACTUATED_OPTIONS)
    assert with_boom["care33h_high"][0]["status"] == 1
    for name in ("care33h", "care33a", "thesis"):
        for key, value in actuated[name][0].items():
            np.testing.assert_array_equal(with_boom[name][0][key], value, err_msg=f"{name} {key}")


def test_second_call_of_the_same_shape_does_not_recompile(hopper_designs, actuated):
    # Compilations counted through jax.monitoring's public compile events (runtime.CompileCounter): the
    # `actuated` fixture compiled this shape once, seen by the counter; other designs of the same shape
    # reuse it.
    counter = runtime.compile_counter()
    before = counter.count
    assert before >= 1
    other = {k: v.replace(spring_k_n_per_m=4000.0) for k, v in hopper_designs.items()}
    res = simulate(Design.stack(list(other.values())), Controller("ramp"), ACTUATED_OPTIONS)
    assert counter.count == before
    assert res.timings_s["compile_s"] == 0.0


def test_3d_wide_base_on_short_leg_tips():
    # No balance control, so a tilted 3D hopper falls; it has fallen when its base ring touches the ground
    # or it passes 45 degrees. The ring of a wide base on a short leg touches down at tan(tilt) ~ L / R,
    # about 39 degrees here, before the narrow base on the long leg has reached the 45-degree limit.
    designs = [
        Design(
            leg_rest_length_m=0.2,
            actuator_attach_depth_m=0.1,
            base_radius_m=0.25,
            initial_tilt_deg=5.0,
            drop_height_m=0.005,
        ),
        Design(leg_rest_length_m=0.5, base_radius_m=0.05, initial_tilt_deg=5.0, drop_height_m=0.005),
    ]
    res = simulate(Design.stack(designs), Controller("none"), EngineOptions(mode="3d", duration_s=1.5))
    assert list(res.metrics["status"]) == [2, 2]
    wide, narrow = res.metrics["max_tilt_deg"]
    assert wide < 42.0 < narrow


def test_ground_contact_is_the_stated_spring():
    # The solref/solimp mapping of mjcf.layout on a free 1 kg sphere resting on the ground: static
    # penetration (1 - d) m g / K_G and ringing at sqrt(K_G / m), within 2% (discretisation at 0.05 ms).
    d = Design(foot_mass_kg=1.0, ground_k_n_per_m=5e4, ground_damping_n_s_per_m=5.0)
    s0, s1 = layout(d, 0.00005).ground_solref
    imp = f"{IMPEDANCE} {IMPEDANCE} 0.001 0.5 2"
    xml = f"""<mujoco><option timestep="0.00005"/><worldbody>
      <geom type="plane" size="1 1 0.1" condim="1" solref="{s0} {s1}" solimp="{imp}"/>
      <body pos="0 0 0.02"><joint type="slide" axis="0 0 1"/>
        <geom type="sphere" size="0.02" mass="1" condim="1" solref="{s0} {s1}" solimp="{imp}"/></body>
    </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(m)
    z = np.empty(40000)
    for i in range(len(z)):
        mujoco.mj_step(m, data)
        z[i] = data.qpos[0]
    assert -z[-1] == pytest.approx((1 - IMPEDANCE) * 9.81 / 5e4, rel=0.02)
    ring = z[:4000] - z[-1]
    crossings = np.flatnonzero(np.diff(np.sign(ring)) != 0)
    omega = np.pi / (np.mean(np.diff(crossings)) * m.opt.timestep)
    assert omega == pytest.approx(np.sqrt(5e4 / 1.0), rel=0.02)
