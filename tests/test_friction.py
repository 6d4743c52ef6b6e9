"""The 3D foot grips: the ground stays the K_G, B_G normal spring and friction holds (issue 11)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjx_model import native
from mjx_model.controller import Controller
from mjx_model.draws import THESIS_ROBOT
from mjx_model.engine import EngineOptions
from mjx_model.mjcf import FOOT_RADIUS_M, build_xml
from mjx_model.params import Design

DT_S = 0.0005


def _stance_slips(designs: Design, controller: Controller, duration_s: float):
    """Per variant, the largest horizontal excursion of the foot from where it touched down, per stance."""
    feet = []
    res = native.simulate(
        designs,
        controller,
        EngineOptions("3d", duration_s, DT_S),
        on_step=lambda f, hs: feet.append(f["geom_xpos"][:, -1].copy()),
    )
    foot = np.stack(feet, axis=1)  # (n, steps, 3); the foot is the last geom
    slips = []
    for path in foot:
        on = path[:, 2] - FOOT_RADIUS_M < 0.0
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        spans = zip(edges[::2], edges[1::2], strict=True)
        per = [np.max(np.linalg.norm(path[a:b, :2] - path[a, :2], axis=1)) for a, b in spans]
        slips.append(np.array(per))
    return res, slips


def test_foot_slips_under_a_millimetre_per_stance_hopping_in_place():
    # The thesis robot under the raibert controller from a 1-degree release tilt: every contact holds
    # its place to < 1 mm (the bound; measured below 0.1 mm). With the normal-row impedance on
    # the friction rows (MuJoCo's pyramidal cone here) the foot slid centimetres per stance.
    d = Design.from_catalogue("CARE33H", **THESIS_ROBOT, initial_tilt_deg=1.0)
    res, slips = _stance_slips(Design.stack([d]), Controller("raibert", target_apex_m=0.05), 2.0)
    assert res.metrics["status"][0] == 0 and res.metrics["n_hops"][0] >= 4
    assert len(slips[0]) >= 5
    assert slips[0].max() < 1e-3


def _pushed_foot(mu: float, ratio: float):
    """The 3D hopper's foot contact (the same pair: normal spring, friction rows, cone, impratio, taken
    from the thesis robot's compiled model) on a sphere of the foot's mass that translates but does not
    roll (as the foot on its leg), resting on the ground and
    pushed sideways by `ratio` x its weight from 0.1 s on: its slide over the next 0.2 s, and the
    contact's tangential over normal force at the end."""
    d = Design.from_catalogue("CARE33H", **THESIS_ROBOT, foot_friction=mu)
    robot = mujoco.MjModel.from_xml_string(build_xml(d, "3d", DT_S))
    p = robot.pair("foot_ground").id
    v = lambda a: " ".join(f"{x:.17g}" for x in a)  # noqa: E731
    xml = f"""<mujoco><option timestep="{DT_S}" cone="elliptic" impratio="{robot.opt.impratio:.17g}"/>
      <worldbody><geom name="ground" type="plane" size="1 1 0.1" contype="0" conaffinity="0"/>
        <body name="foot" pos="0 0 {FOOT_RADIUS_M}"><joint type="slide" axis="1 0 0"/>
          <joint type="slide" axis="0 1 0"/><joint type="slide" axis="0 0 1"/>
          <geom name="foot" type="sphere" size="{FOOT_RADIUS_M}" mass="{d.foot_mass_kg}" contype="0"
                conaffinity="0"/></body></worldbody>
      <contact><pair geom1="ground" geom2="foot" condim="3" friction="{v(robot.pair_friction[p])}"
        solref="{v(robot.pair_solref[p])}" solreffriction="{v(robot.pair_solreffriction[p])}"
        solimp="{v(robot.pair_solimp[p])}"/></contact></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(m)
    force = np.zeros(6)
    for k in range(int(0.3 / DT_S)):
        if k == int(0.1 / DT_S):
            start = data.qpos[:2].copy()
            data.xfrc_applied[1, 0] = ratio * d.foot_mass_kg * 9.81
        mujoco.mj_step(m, data)
    mujoco.mj_contactForce(m, data, 0, force)
    return float(np.linalg.norm(data.qpos[:2] - start)), float(np.hypot(force[1], force[2]) / force[0])


@pytest.mark.parametrize("mu", [0.3, 1.0])
def test_foot_slides_only_when_friction_is_below_the_force_ratio(mu):
    # Coulomb: pushed sideways with a force below mu times the normal force the foot holds; the soft
    # friction rows creep at a eps dt / FRICTION_RATE_DT (a the push's acceleration, eps = 0.99): 1.9 mm/s
    # at 0.8 g, 0.39 mm in 0.2 s (measured), under the 1 mm per stance. Above it, it slides, and
    # the friction force is then mu times the normal force (the cone's edge).
    hold, ratio = _pushed_foot(mu, 0.8 * mu)
    assert hold < 1e-3
    assert ratio == pytest.approx(0.8 * mu, rel=0.01)
    slide, ratio = _pushed_foot(mu, 1.2 * mu)
    # Sliding at (1.2 - 1) mu g for 0.2 s: 0.1 mu g (0.2 s)^2 = 39 mu mm.
    assert slide == pytest.approx(0.5 * 0.2 * mu * 9.81 * 0.2**2, rel=0.1)
    assert ratio == pytest.approx(mu, rel=0.01)


def test_upright_3d_hop_has_the_frictionless_normal_spring():
    # Released upright, the 3D hopper has no horizontal force to grip against: its hops on the gripping
    # contact (elliptic cone, impratio, friction rows) equal those on the same pair made frictionless
    # (condim 1: the normal row alone, as in vertical mode), so the normal row is still the K_G, B_G
    # spring. (The same hops are bit-identical to the earlier pyramidal 3D contact, measured.)
    d = Design.from_catalogue("CARE33H", **THESIS_ROBOT)
    xml = build_xml(d, "3d", DT_S)
    frictionless = xml.replace('geom2="foot" condim="3"', 'geom2="foot" condim="1"')
    assert frictionless != xml
    paths = []
    for text in (xml, frictionless):
        m = mujoco.MjModel.from_xml_string(text)
        data = mujoco.MjData(m)
        data.ctrl[:] = m.tendon_length0
        z = np.empty(2000)
        for k in range(len(z)):
            mujoco.mj_step(m, data)
            z[k] = data.geom_xpos[m.geom("foot").id, 2]
        paths.append(z)
    assert (paths[0] < FOOT_RADIUS_M).sum() > 400 and (paths[0] > FOOT_RADIUS_M).sum() > 400  # hops
    np.testing.assert_allclose(paths[0], paths[1], rtol=0, atol=1e-12)
