"""The batched model equals, field for field, models compiled from each variant's own XML."""

import contextlib
import copy
import io

import mujoco
import numpy as np
import pytest

from mjx_model.draws import WIDE, random_designs
from mjx_model.mjcf import build_xml
from mjx_model.params import Design
from mjx_model.variants import VARIED_FIELDS, apply_design, batch_model, native_models, template

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx


def wide_designs(n: int, seed: int) -> list[Design]:
    batch = random_designs(n, seed, WIDE)
    return [batch.row(i) for i in range(n)]


def numeric_fields(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(m):
        a = getattr(m, name) if not name.startswith("_") else None
        if isinstance(a, np.ndarray) and a.dtype.kind in "fiu" and a.size:
            out[name] = a
    return out


@pytest.mark.parametrize("mode", ["vertical", "3d"])
def test_template_plus_design_equals_compiled_xml(mode):
    # Every numeric MjModel field, derived constants (subtreemass, invweight0, rbound, ...) included.
    for d in wide_designs(4, seed=1 if mode == "vertical" else 2):
        ref = numeric_fields(mujoco.MjModel.from_xml_string(build_xml(d, mode)))
        m = copy.deepcopy(template(mode, 0.0005))
        apply_design(m, d, mode)
        got = numeric_fields(m)
        for name, a in ref.items():
            np.testing.assert_allclose(got[name], a, rtol=1e-9, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("mode", ["vertical", "3d"])
def test_batched_mjx_model_equals_put_model_of_each_xml(mode):
    designs = wide_designs(3, seed=3)
    batched, in_axes = batch_model(Design.stack(designs), mode, 0.0005)
    mjx_fields = {f.name for f in mjx.Model.fields()}
    varied = [f for f in VARIED_FIELDS if f in mjx_fields]
    assert all(getattr(in_axes, f) == 0 for f in varied)
    assert "body_subtreemass" in varied and "dof_invweight0" in varied and "geom_rbound" in varied
    for i, d in enumerate(designs):
        ref = mjx.put_model(mujoco.MjModel.from_xml_string(build_xml(d, mode)))
        for name in varied:
            np.testing.assert_allclose(
                np.asarray(getattr(batched, name))[i],
                np.asarray(getattr(ref, name)),
                rtol=1e-9,
                atol=1e-12,
                err_msg=name,
            )


@pytest.mark.parametrize(
    ("mode", "actuator_model"), [("vertical", "dc_motor"), ("3d", "ideal"), ("3d", "dc_motor")]
)
def test_native_models_of_a_batch_equal_compiled_xml(mode, actuator_model):
    # The native engine's models: one mujoco.batch.Batch of the template, its derived constants from
    # Batch.set_const, a model per simulation; every numeric field, shared or per simulation.
    designs = wide_designs(3, seed=4)
    models = native_models(Design.stack(designs), mode, 0.0005, actuator_model)
    for d, m in zip(designs, models, strict=True):
        ref = numeric_fields(mujoco.MjModel.from_xml_string(build_xml(d, mode, 0.0005, actuator_model)))
        got = numeric_fields(m)
        for name, a in ref.items():
            np.testing.assert_allclose(got[name], a, rtol=1e-9, atol=1e-12, err_msg=name)
