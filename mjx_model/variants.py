"""Designs -> one batched mjx.Model: per-variant fields on a shared structure, derived constants included.

Editing `body_mass` or sizes on an mjx.Model leaves the constants MuJoCo derives from them stale
(`body_subtreemass`, `dof_invweight0`, `tendon_length0`, `geom_rbound`, ...; google-deepmind/mujoco#1607).
So each variant is written into one native MjModel, `mj_setConst` recomputes every derived constant,
and the fields that differ between variants are stacked. The result equals, field for field, a model
compiled from each variant's own XML (tests/test_variants.py).
"""

from __future__ import annotations

import contextlib
import copy
import functools
import io

import jax
import mujoco
import numpy as np

from mjx_model import params
from mjx_model.mjcf import (
    ACTUATOR_END_MARGIN_M,
    Mode,
    build_xml,
    dc_motor_gains,
    friction_key,
    friction_template,
    layout,
)
from mjx_model.params import Design

with contextlib.redirect_stdout(io.StringIO()):  # mujoco.mjx prints a notice when Warp is absent
    from mujoco import mjx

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


def apply_design(
    m: mujoco.MjModel,
    d: Design,
    mode: Mode,
    actuator_model: str = "ideal",
    scratch: mujoco.MjData | None = None,
) -> None:
    """Write scalar design d into native model m in place, then recompute its derived constants (m has
    three actuators, or one standing for the three: mjcf.build_xml's reduced model). `scratch`: an MjData
    of m's structure for mj_setConst to work in, reset first (making one costs 0.45 ms, 93% of the rest)."""
    lay = layout(d, m.opt.timestep)
    copies = params.N_ACTUATORS // m.nu
    base, leg, foot = m.body("base"), m.body("leg_upper"), m.body("foot")
    base.mass[:] = lay.base_mass_kg
    base.inertia[:] = lay.base_inertia_kg_m2
    base.pos[:] = (0.0, 0.0, lay.base_height_m)
    leg.mass[:] = d.leg_mass_kg + 1e-6
    leg.inertia[:] = lay.leg_inertia_kg_m2
    leg.ipos[:] = (0.0, 0.0, lay.leg_com_z_m)
    foot.mass[:] = d.foot_mass_kg
    foot.inertia[:] = lay.foot_inertia_kg_m2
    foot.pos[:] = (0.0, 0.0, lay.foot_z_m)
    if mode == "3d":
        base.quat[:] = lay.base_quat
        adr = m.joint("base_free").qposadr[0]
        m.qpos0[adr : adr + 3] = base.pos
        m.qpos0[adr + 3 : adr + 7] = base.quat
        m.qpos_spring[adr : adr + 7] = m.qpos0[adr : adr + 7]
        pair = m.pair("foot_ground")
        pair.friction[:2] = d.foot_friction
        pair.solref[:] = lay.ground_solref
        m.pair_solreffriction[pair.id] = lay.friction_solref
    axial = m.joint("leg_axial")
    axial.range[:] = (-ACTUATOR_END_MARGIN_M, d.actuator_max_stroke_m)
    axial.solref[:] = lay.end_stop_solref
    spring = m.joint("spring")
    spring.stiffness[:] = d.spring_k_n_per_m
    spring.range[:] = (0.0, d.spring_travel_m)
    spring.solref[:] = lay.stop_solref
    m.dof_damping[spring.dofadr[0]] = d.leg_damping_n_s_per_m
    m.dof_frictionloss[spring.dofadr[0]] = d.leg_friction_n  # a row only where the template has one
    if mode == "vertical":
        m.dof_frictionloss[m.joint("base_z").dofadr[0]] = d.planariser_friction_n
    for name in ("ground", "foot"):
        m.geom(name).solref[:] = lay.ground_solref
    ring = m.geom("base_ring")
    ring.size[0] = d.base_radius_m
    tube = m.geom("leg_tube")
    half = (d.leg_rest_length_m - 2.0 * 0.02) / 2.0
    tube.size[1] = half
    tube.pos[:] = (0.0, 0.0, -half)
    for i in range(m.nu):
        m.site(f"base_site{i}").pos[:] = lay.base_sites[i]
        m.site(f"leg_site{i}").pos[:] = lay.leg_sites[i]
        m.tendon_armature[m.tendon(f"actuator{i}").id] = copies * lay.armature_kg
        act = m.actuator(f"actuator{i}")
        act.gainprm[0] = copies * lay.servo_kp
        act.biasprm[1] = -copies * lay.servo_kp
        act.biasprm[2] = -copies * lay.servo_kv
        act.forcerange[:] = (-copies * lay.force_n, copies * lay.force_n)
        if actuator_model == "dc_motor":  # force = G u - B v (mjcf.dc_motor_actuators)
            gain, damping = dc_motor_gains(d)
            act.gainprm[0], act.biasprm[1], act.biasprm[2] = copies * gain, 0.0, -copies * damping
            act.forcerange[:] = 0.0  # not force-limited: the current limit bounds the duty
    if scratch is None:
        scratch = mujoco.MjData(m)
    else:
        mujoco.mj_resetData(m, scratch)
    mujoco.mj_setConst(m, scratch)
    m.tendon_lengthspring[:] = m.tendon_length0[:, None]  # the compiler's rest length; unused (no stiffness)


def native_models(
    designs: Design, mode: Mode, timestep_s: float, actuator_model: str = "ideal", reduced: bool = False
) -> list[mujoco.MjModel]:
    """One native MjModel per variant, from the shared template (for the native engine and tests)."""
    base = template(mode, timestep_s, friction_key(designs), actuator_model, reduced)
    scratch = mujoco.MjData(base)  # one structure: any of the copies can work in it
    out = []
    for i in range(len(designs)):
        m = copy.deepcopy(base)
        apply_design(m, designs.row(i), mode, actuator_model, scratch)
        out.append(m)
    return out


def varied_arrays(
    designs: Design, mode: Mode, timestep_s: float, actuator_model: str = "ideal", reduced: bool = False
) -> dict[str, np.ndarray]:
    """Field name -> (n_variants, ...) array for every VARIED_FIELDS entry."""
    m = copy.deepcopy(template(mode, timestep_s, friction_key(designs), actuator_model, reduced))
    n = len(designs)
    out = {f: np.empty((n,) + getattr(m, f).shape) for f in VARIED_FIELDS}
    scratch = mujoco.MjData(m)
    for i in range(n):
        apply_design(m, designs.row(i), mode, actuator_model, scratch)
        for f in VARIED_FIELDS:
            out[f][i] = getattr(m, f)
    return out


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
