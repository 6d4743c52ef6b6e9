"""The thesis engine and MJX take every design-dependent number from the same functions (issue 9).

The thesis engine once recomputed the servo itself and missed the timestep cap that mjcf applies, so the
optimiser searched a stiffer model than MJX re-checked. Here the numbers each engine actually uses are
compared, for designs where the cap binds (a fast, light screw at a coarse step) and where it does not.
Exact equality: both come from one float64 formula, so any difference is a second formula.
"""

from __future__ import annotations

import numpy as np
import pytest

from mjx_model import mjcf, params, variants
from mjx_model.params import Design
from mjx_model.thesis import engine as thesis
from mjx_model.thesis import models

DESIGNS = {
    # 20 mm lead, a tiny rotor and a light foot: the servo would ring faster than 0.3 / dt at 1 ms.
    "capped": (Design(lead_m=0.02, motor_rotor_inertia_kg_m2=1e-8, foot_mass_kg=0.05), 0.001),
    "uncapped": (Design(), 0.0005),
}


@pytest.mark.parametrize("case", sorted(DESIGNS))
def test_servo_and_masses_match_the_mjx_model(case):
    d, dt = DESIGNS[case]
    capped = mjcf.servo_axial_stiffness_n_per_m(d, dt) < mjcf.SERVO_STIFFNESS_RATIO * d.spring_k_n_per_m
    assert capped == (case == "capped")
    m = variants.native_models(Design.stack([d]), "vertical", dt)[0]
    kp, kv, force = (float(x) for x in thesis.servo_gains(d, dt))
    for i in range(params.N_ACTUATORS):
        act = m.actuator(f"actuator{i}")
        assert (kp, kv, force) == (act.gainprm[0], -act.biasprm[2], act.forcerange[1])
    par = thesis.model_params(d)
    assert par.armature_kg == m.tendon_armature[0]
    assert par.body_mass_kg == m.body("base").mass[0]
    assert par.slide_mass_kg + 1e-6 == m.body("leg_upper").mass[0]
    assert par.foot_mass_kg == m.body("foot").mass[0]
    assert par.spring_k_n_per_m == m.joint("spring").stiffness[0]
    assert par.damping_n_s_per_m == m.dof_damping[m.joint("spring").dofadr[0]]
    assert float(models.ch4_actuator_length_m(0.0, par)) == pytest.approx(m.tendon_length0[0], rel=1e-12)
    np.testing.assert_array_equal(
        [par.ground_k_n_per_m / par.foot_mass_kg, par.ground_damping_n_s_per_m / par.foot_mass_kg],
        -m.geom("foot").solref,
    )
