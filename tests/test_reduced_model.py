"""The reduced vertical model (three actuators as one, mjcf.build_xml) against the full three-tendon model.

Native MuJoCo steps both models of the same designs side by side through a drop, a stance and a hop with
the same commands; the states and the total actuator force must agree to round-off. The MJX engine steps
the reduced model in vertical mode, so this is what makes its numbers the full model's.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest
from test_variants import numeric_fields

from mjx_model import engine, mjcf
from mjx_model.draws import AROUND_THESIS, random_designs
from mjx_model.params import N_ACTUATORS, Design
from mjx_model.variants import apply_design, native_models, template

DT_S = 0.0005
STEPS = 3000  # 1.5 s: release, touchdown, stance under the ramped command, lift-off and flight
QPOS_ATOL_M = 1e-13
"""The three tendons of the full model are alike only to round-off (their sites sit at 120 degrees, cos
and sin rounded), and the reduced model sums a force once instead of three times: the two differ by
1e-16 relative per step, which contact and the stiff servo grow to 2e-15 m over the run (measured). 50x
that; a step's fall under gravity is 2.5e-6 m."""
QVEL_ATOL_M_PER_S = 1e-10
"""Measured at most 9.4e-13 m/s (velocities carry the stiff contact's forces x dt): 100x that."""
FORCE_ATOL_N = 1e-8
"""The reduced actuator's force against the sum of the three's (forces up to 390 N): measured at most
1.6e-10 N, the servo's damping (up to 9e4 N s/m under the DC motor's back-EMF) times the velocity
difference; 60x that."""


def _pairs(actuator_model: str) -> list[tuple[mujoco.MjModel, mujoco.MjModel]]:
    designs = random_designs(3, 11, AROUND_THESIS)
    full = native_models(designs, "vertical", DT_S, actuator_model)
    reduced = native_models(designs, "vertical", DT_S, actuator_model, reduced=True)
    return list(zip(full, reduced, strict=True))


@pytest.mark.parametrize("actuator_model", ["ideal", "dc_motor"])
def test_reduced_model_steps_as_the_full_one(actuator_model):
    for full, red in _pairs(actuator_model):
        assert (full.ntendon, full.nu, red.ntendon, red.nu) == (N_ACTUATORS, N_ACTUATORS, 1, 1)
        df, dr = mujoco.MjData(full), mujoco.MjData(red)
        in_contact = 0
        for k in range(STEPS):
            # The command of a pumping stance: extend over 0.5-0.7 s, retract over 0.9-1.1 s.
            ramp = 0.005 * (
                np.clip((k * DT_S - 0.5) / 0.2, 0.0, 1.0) - np.clip((k * DT_S - 0.9) / 0.2, 0.0, 1.0)
            )
            if actuator_model == "dc_motor":
                df.ctrl[:], dr.ctrl[:] = 200.0 * ramp, 200.0 * ramp  # a duty in -1..1
            else:
                df.ctrl[:] = full.tendon_length0 + ramp
                dr.ctrl[:] = red.tendon_length0 + ramp
            mujoco.mj_step(full, df)
            mujoco.mj_step(red, dr)
            np.testing.assert_allclose(dr.qpos, df.qpos, rtol=0, atol=QPOS_ATOL_M)
            np.testing.assert_allclose(dr.qvel, df.qvel, rtol=0, atol=QVEL_ATOL_M_PER_S)
            np.testing.assert_allclose(
                dr.actuator_force[0], np.sum(df.actuator_force), rtol=0, atol=FORCE_ATOL_N
            )
            in_contact += df.ncon > 0
        assert 0.3 * STEPS < in_contact < 0.9 * STEPS  # the run went through stance and flight


@pytest.mark.parametrize("actuator_model", ["ideal", "dc_motor"])
def test_reduced_template_plus_design_equals_compiled_xml(actuator_model):
    """apply_design on the reduced template gives, field for field, the reduced model compiled from XML."""
    for d in (Design(), random_designs(1, 5, AROUND_THESIS).row(0)):
        ref = numeric_fields(
            mujoco.MjModel.from_xml_string(mjcf.build_xml(d, "vertical", DT_S, actuator_model, True))
        )
        m = copy.deepcopy(template("vertical", DT_S, actuator_model=actuator_model, reduced=True))
        apply_design(m, d, "vertical", actuator_model)
        got = numeric_fields(m)
        for name, value in ref.items():
            np.testing.assert_allclose(got[name], value, rtol=1e-12, atol=1e-15, err_msg=name)


def test_engine_steps_the_reduced_model_in_vertical_mode_only():
    assert engine.model_indices("vertical", DT_S, reduce=engine.reduced("vertical")).copies == N_ACTUATORS
    assert engine.model_indices("3d", DT_S, reduce=engine.reduced("3d")).copies == 1
    with pytest.raises(ValueError, match="reduced = True is not allowed in mode '3d'"):
        mjcf.build_xml(Design(), "3d", DT_S, reduced=True)
