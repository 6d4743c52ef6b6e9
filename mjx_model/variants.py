"""Designs -> one batched mjx.Model: per-variant fields on a shared structure, derived constants included.

Editing `body_mass` or sizes on an mjx.Model leaves the constants MuJoCo derives from them stale
(`body_subtreemass`, `dof_invweight0`, `tendon_length0`, `geom_rbound`, ...; google-deepmind/mujoco#1607).
So the designs' fields are written, as arrays over the batch, into one `mujoco.batch.Batch` of the
shared template, whose `set_const` runs mj_setConst per simulation in MuJoCo's own threads, and the
fields are read back per variant. The result equals, field for field, a model compiled from each
variant's own XML (tests/test_variants.py).
"""

from __future__ import annotations

import copy
import functools
import os

import jax
import mujoco
import numpy as np
from mujoco import batch as mjbatch

from mjx_model import params
from mjx_model.mjcf import (
    ACTUATOR_END_MARGIN_M,
    FOOT_RADIUS_M,
    Mode,
    build_xml,
    dc_motor_gains,
    friction_key,
    friction_template,
    layout,
)
from mjx_model.mjx_import import mjx
from mjx_model.params import Design

# mjx.Model fields that a design can change, directly or through mj_setConst.
VARIED_FIELDS: tuple[str, ...] = (
    "qpos0",
    "qpos_spring",
    "body_pos",
    "body_quat",
    "body_ipos",
    "body_mass",
    "body_inertia",
    "body_subtreemass",
    "body_invweight0",
    "jnt_range",
    "jnt_solref",
    "jnt_stiffness",
    "dof_damping",
    "dof_frictionloss",
    "dof_invweight0",
    "dof_M0",
    "geom_size",
    "geom_pos",
    "geom_rbound",
    "geom_aabb",
    "geom_solref",
    "site_pos",
    "tendon_armature",
    "tendon_length0",
    "tendon_lengthspring",
    "tendon_invweight0",
    "actuator_gainprm",
    "actuator_biasprm",
    "actuator_forcerange",
    "actuator_length0",
    "actuator_acc0",
    "pair_friction",
    "pair_solref",
)


@functools.lru_cache(maxsize=8)
def template(
    mode: Mode,
    timestep_s: float,
    friction: tuple[bool, bool] = (False, False),
    actuator_model: str = "ideal",
    reduced: bool = False,
) -> mujoco.MjModel:
    """The compiled reference model whose structure every variant shares (`friction`: which slides have
    dry-friction rows, mjcf.friction_key; `actuator_model`: the actuators' kind; `reduced`: the vertical
    model's three actuators as one, mjcf.build_xml)."""
    return mujoco.MjModel.from_xml_string(
        build_xml(friction_template(friction), mode, timestep_s, actuator_model, reduced)
    )


def _cols(*values) -> np.ndarray:
    """Per-variant vectors from a Layout tuple: (n, len(values)), scalars broadcast."""
    return np.stack(np.broadcast_arrays(*values), axis=-1)


def design_fields(
    d: Design, m: mujoco.MjModel, mode: Mode, actuator_model: str = "ideal"
) -> dict[str, np.ndarray]:
    """Field name -> (n, ...) values of every field of template m that the batch of designs d writes, the
    inputs mj_setConst derives the rest from (m has three actuators, or one standing for the three:
    mjcf.build_xml's reduced model). Entries a design does not set keep the template's values."""
    n = len(d)
    lay = layout(d, m.opt.timestep)
    copies = params.N_ACTUATORS // m.nu
    out: dict[str, np.ndarray] = {}

    def field(name: str) -> np.ndarray:
        if name not in out:
            out[name] = np.repeat(getattr(m, name)[None], n, axis=0)
        return out[name]

    base, leg, foot = (m.body(name).id for name in ("base", "leg_upper", "foot"))
    base_pos = _cols(0.0, 0.0, lay.base_height_m)
    field("body_mass")[:, base] = lay.base_mass_kg
    field("body_inertia")[:, base] = _cols(*lay.base_inertia_kg_m2)
    field("body_pos")[:, base] = base_pos
    field("body_mass")[:, leg] = d.leg_mass_kg + 1e-6
    field("body_inertia")[:, leg] = _cols(*lay.leg_inertia_kg_m2)
    field("body_ipos")[:, leg] = _cols(0.0, 0.0, lay.leg_com_z_m)
    field("body_mass")[:, foot] = d.foot_mass_kg
    field("body_inertia")[:, foot] = _cols(*lay.foot_inertia_kg_m2)
    field("body_pos")[:, foot] = _cols(0.0, 0.0, lay.foot_z_m)
    if mode == "3d":
        quat = _cols(*lay.base_quat)
        field("body_quat")[:, base] = quat
        adr = m.joint("base_free").qposadr[0]
        for name in ("qpos0", "qpos_spring"):
            field(name)[:, adr : adr + 3] = base_pos
            field(name)[:, adr + 3 : adr + 7] = quat
        pair = m.pair("foot_ground").id
        field("pair_friction")[:, pair, :2] = d.foot_friction[:, None]
        field("pair_solref")[:, pair] = _cols(*lay.ground_solref)
        field("pair_solreffriction")[:, pair] = _cols(*lay.friction_solref)
    axial, spring = m.joint("leg_axial"), m.joint("spring")
    field("jnt_range")[:, axial.id] = _cols(-ACTUATOR_END_MARGIN_M, d.actuator_max_stroke_m)
    field("jnt_solref")[:, axial.id] = _cols(*lay.end_stop_solref)
    field("jnt_stiffness")[:, spring.id] = d.spring_k_n_per_m
    field("jnt_range")[:, spring.id] = _cols(0.0, d.spring_travel_m)
    field("jnt_solref")[:, spring.id] = _cols(*lay.stop_solref)
    field("dof_damping")[:, spring.dofadr[0]] = d.leg_damping_n_s_per_m
    field("dof_frictionloss")[:, spring.dofadr[0]] = d.leg_friction_n  # a row only where the template has one
    if mode == "vertical":
        field("dof_frictionloss")[:, m.joint("base_z").dofadr[0]] = d.planariser_friction_n
    for name in ("ground", "foot"):
        field("geom_solref")[:, m.geom(name).id] = _cols(*lay.ground_solref)
    field("geom_size")[:, m.geom("base_ring").id, 0] = d.base_radius_m
    tube = m.geom("leg_tube").id
    half = (d.leg_rest_length_m - 2.0 * FOOT_RADIUS_M) / 2.0  # the capsule from the hip to the foot's top
    field("geom_size")[:, tube, 1] = half
    field("geom_pos")[:, tube] = _cols(0.0, 0.0, -half)
    if actuator_model == "dc_motor":  # force = G u - B v (mjcf.dc_motor_actuators), no force limit
        gain, damping = dc_motor_gains(d)
        kp, bias_kp, bias_kv, force = copies * gain, 0.0, copies * damping, 0.0
    else:
        kp, bias_kp, bias_kv, force = (
            copies * x for x in (lay.servo_kp, lay.servo_kp, lay.servo_kv, lay.force_n)
        )
    for i in range(m.nu):
        field("site_pos")[:, m.site(f"base_site{i}").id] = _cols(*lay.base_sites[i])
        field("site_pos")[:, m.site(f"leg_site{i}").id] = _cols(*lay.leg_sites[i])
        field("tendon_armature")[:, m.tendon(f"actuator{i}").id] = copies * lay.armature_kg
        act = m.actuator(f"actuator{i}").id
        field("actuator_gainprm")[:, act, 0] = kp
        field("actuator_biasprm")[:, act, 1] = -bias_kp
        field("actuator_biasprm")[:, act, 2] = -bias_kv
        field("actuator_forcerange")[:, act] = _cols(-force, force)
    return out


def apply_design(m: mujoco.MjModel, d: Design, mode: Mode, actuator_model: str = "ideal") -> None:
    """Write scalar design d into native model m in place, derived constants included (batch_of)."""
    batch_of(m, Design.stack([d]), mode, actuator_model).get_model(0, m)


def design_batch(
    designs: Design, mode: Mode, timestep_s: float, actuator_model: str = "ideal", reduced: bool = False
) -> mjbatch.Batch:
    """The designs as one mujoco.batch.Batch of the shared template (batch_of)."""
    m = template(mode, timestep_s, friction_key(designs), actuator_model, reduced)
    return batch_of(m, designs, mode, actuator_model)


def batch_of(
    m: mujoco.MjModel,
    designs: Design,
    mode: Mode,
    actuator_model: str,
    nthread: int = 0,
    persistent: bool = False,
) -> mjbatch.Batch:
    """A mujoco.batch.Batch of model m (a template of `designs`' structure, its options as the caller
    wants them) with design_fields written per simulation and every derived constant recomputed by MuJoCo
    for each (Batch.set_const). `nthread`: its pool's threads, 0 for this process's cores; `persistent`:
    keep each simulation's whole MjData between steps (mujoco.batch)."""
    threads = nthread or len(os.sched_getaffinity(0))
    sims = mjbatch.Batch(m, nsim=len(designs), nthread=threads, persistent=persistent)
    for name, values in design_fields(designs, m, mode, actuator_model).items():
        sims.expand(name)[:] = values
    sims.set_const()  # expands the derived fields whose values differ between the designs
    sims.expand("tendon_lengthspring")[:] = per_simulation(sims, "tendon_length0")[..., None]  # unused
    return sims


def per_simulation(sims: mjbatch.Batch, name: str) -> np.ndarray:
    """A model field's (nsim, ...) values in a batch, whether expanded or still shared."""
    values = sims.expanded(name)
    if values is None:
        return np.repeat(getattr(sims.model, name)[None], sims.nsim, axis=0)
    return np.array(values)


def native_models(
    designs: Design, mode: Mode, timestep_s: float, actuator_model: str = "ideal", reduced: bool = False
) -> list[mujoco.MjModel]:
    """One native MjModel per variant (videos, tests, benchmarks; the native engine steps the batch)."""
    sims = design_batch(designs, mode, timestep_s, actuator_model, reduced)
    return [sims.get_model(i) for i in range(len(designs))]


def varied_arrays(
    designs: Design, mode: Mode, timestep_s: float, actuator_model: str = "ideal", reduced: bool = False
) -> dict[str, np.ndarray]:
    """Field name -> (n_variants, ...) array for every VARIED_FIELDS entry."""
    sims = design_batch(designs, mode, timestep_s, actuator_model, reduced)
    return {f: per_simulation(sims, f) for f in VARIED_FIELDS}


def put_options(m: mujoco.MjModel, iterations: int, ls_iterations: int) -> None:
    """Solver options of the MJX engine (tuned in benchmarks/bench_engine.py)."""
    m.opt.iterations = iterations
    m.opt.ls_iterations = ls_iterations


def batch_model(
    designs: Design,
    mode: Mode,
    timestep_s: float,
    iterations: int = 2,
    ls_iterations: int = 1,
    actuator_model: str = "ideal",
    reduced: bool = False,
) -> tuple[mjx.Model, mjx.Model]:
    """A batched mjx.Model for `designs` and its vmap in_axes (0 on varied fields, None elsewhere);
    `reduced`: mjcf.build_xml's vertical model with the three actuators as one."""
    base = copy.deepcopy(template(mode, timestep_s, friction_key(designs), actuator_model, reduced))
    put_options(base, iterations, ls_iterations)
    mx = mjx.put_model(base)
    arrays = varied_arrays(designs, mode, timestep_s, actuator_model, reduced)
    fields = {f.name for f in mjx.Model.fields()}
    changes = {f: a for f, a in arrays.items() if f in fields}  # numpy: see engine._cast
    batched = mx.replace(**changes)
    in_axes = jax.tree.map(lambda _: None, mx)
    in_axes = in_axes.replace(**{f: 0 for f in changes})
    return batched, in_axes
