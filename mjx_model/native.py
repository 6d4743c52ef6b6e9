"""The native engine: the MJX engine's MJCF, controller and hop logic stepped by MuJoCo C (float64).

The cross-check for `mjx_model.engine`: one `mujoco.batch.Batch` of the shared model runs every variant,
its design's fields per simulation (`variants.batch_of`), on a thread pool, and each step feeds the same
`engine.observe` quantities, computed in numpy over the whole batch, to `hopstate.update` and
`controller.command`.

mujoco.batch binds no efc_* field (their size changes every step), so the constraint power is split
from `qfrc_constraint`, which is exact for this model (checked in `_check_structure`): the only
constraint rows are the limits of the spring and of the actuators' travel (rows on one slide dof each)
and the foot's ground contacts. The contact force F on the foot then appears whole on the root joint's
translational dofs (their Jacobian columns are the identity for every point), its share of each slide
dof is F . that slide's axis, and the rest of that dof's constraint force is its stop's. Dry-friction
rows (frictionloss on the planariser and leg slides) are read from each variant's MjData of a
persistent batch and split off first (`_friction_qfrc`).
"""

from __future__ import annotations

import functools
import time
from typing import Any, NamedTuple

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from mjx_model import controller as ctl
from mjx_model import hopstate, metrics, mjcf, motor, params, raibert, timestep, travel, variants
from mjx_model.contract import EngineOptions, SimResult
from mjx_model.engine import model_indices
from mjx_model.mjcf import FOOT_RADIUS_M
from mjx_model.params import Design

_BOUND = (
    "qpos",
    "qvel",
    "ctrl",
    "time",
    "energy",
    "geom_xpos",
    "xpos",
    "xmat",
    "xaxis",
    "qfrc_actuator",
    "qfrc_constraint",
    "actuator_force",
    "ten_velocity",
    "ten_length",
    "subtree_com",
    "ten_J",  # sparse, pattern in the model's ten_J_rownnz / ten_J_colind (the DC motor's end speed)
)


def _check_structure(m: mujoco.MjModel, spring_jnt: int, axial_jnt: int) -> None:
    """Fail loudly if the model has constraints or springs that the qfrc_constraint split would miss."""
    limited_joints = np.flatnonzero(m.jnt_limited)
    contacting = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    foot_body = m.body("foot").id
    problems = []
    if m.neq or (m.ntendon and m.tendon_limited.any()) or (m.ntendon and (m.tendon_frictionloss > 0).any()):
        problems.append("equality, tendon-limit or tendon friction-loss constraints")
    slides = [m.joint(name).dofadr[0] for name in ("base_z", "spring") if name in _joint_names(m)]
    if (np.delete(m.dof_frictionloss, slides) > 0).any():
        problems.append("friction loss on dofs other than the planariser and leg slides")
    if sorted(limited_joints) != sorted([spring_jnt, axial_jnt]):
        problems.append(f"joint limits on joints {list(limited_joints)}, not only the spring and actuators")
    if any(m.geom_bodyid[g] not in (0, foot_body) for g in contacting):
        problems.append("contacting geoms other than the ground and the foot")
    if (np.delete(m.jnt_stiffness, spring_jnt) != 0).any() or (m.tendon_stiffness != 0).any():
        problems.append("springs other than the leg spring (the energy would not match engine.observe)")
    if problems:
        raise RuntimeError("native engine: the model has " + "; ".join(problems))


def _joint_names(m: mujoco.MjModel) -> set[str]:
    return {m.joint(j).name for j in range(m.njnt)}


def _friction_qfrc(sims, datas: list[mujoco.MjData], ids: np.ndarray) -> np.ndarray:
    """(n, nv) the dof forces of the dry-friction (frictionloss) rows of the last step.

    They mix with the contact's and the stops' in qfrc_constraint, and mujoco.batch binds no efc_* field,
    so each stepped variant's MjData is copied out of the (persistent) batch and its friction rows read;
    a dof row's Jacobian is that dof's unit vector. Only models with friction rows pay for it.
    """
    out = np.zeros((len(datas), datas[0].qvel.size))
    for i in ids:
        d = sims.get_data(int(i), datas[i])
        rows = np.flatnonzero(d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
        np.add.at(out[i], d.efc_id[rows], d.efc_force[rows])
    return out


def _template(designs: Design, options: EngineOptions) -> mujoco.MjModel:
    """The batch's shared model: the designs' MJCF template with the MJX engine's solver settings, the
    energy computed and MuJoCo's auto-reset off."""
    friction = mjcf.friction_key(designs)
    m = variants.template(options.mode, options.timestep_s, friction, options.actuator_model)
    variants.put_options(m, options.iterations, options.ls_iterations)
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY  # potential + kinetic energy at state t
    # MJX never resets a diverged state; neither may MuJoCo, or a blow-up would look like a restart.
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    return m


def _models(designs: Design, options: EngineOptions) -> list[mujoco.MjModel]:
    """Each variant's native model as the engine steps it (tests read one alone)."""
    sims = variants.batch_of(_template(designs, options), designs, options.mode, options.actuator_model)
    return [sims.get_model(i) for i in range(len(designs))]


class Step(NamedTuple):
    """One step as `simulate`'s `trace` hook sees it, after the hop logic and the controller ran.

    Arrays have the batch's leading axis n; parked variants' entries are stale (`hs.status` says which
    are live). `f`'s derived fields (xpos, xmat, geom_xpos, energy, subtree_com, ...) are state t's,
    f["qpos"] and f["qvel"] are those of t + dt; `qpos` and `qvel` here are state t's.
    """

    f: dict[str, Any]  # the bound fields (mujoco.batch views: copy what you keep)
    t: Any  # (n,) time of state t
    qpos: Any  # (n, nq) at t
    qvel: Any  # (n, nv) at t
    ctrl: Any  # (n, nu) the actuator lengths commanded over this step
    length0: Any  # (n, nu) the actuators' home lengths
    obs: hopstate.Obs  # what the hop logic saw
    hs: hopstate.HopState  # the hop carry after this step
    on_ground: Any  # (n,) raw foot contact
    touchdown: Any  # (n,) debounced touchdown on this step
    control: Any  # the controller's state for the next step (controller.ControlState or raibert.State)


def simulate(
    designs: Design,
    controller: ctl.Controller,
    options: EngineOptions,
    nthread: int = 0,
    on_step=None,
    trace=None,
) -> SimResult:
    """Run every variant of `designs` in MuJoCo C for options.duration_s and return its metrics.

    Args:
      designs: a batch (arrays of shape (n,)); validated before it is simulated.
      controller: the control law, shared by the batch.
      options: mode, duration, timestep and solver settings, as for the MJX engine (precision is
        ignored: MuJoCo C runs float64).
      nthread: threads of the batch's pool; 0 uses every CPU.
      on_step: optional callable(bound fields, hop carry) after every step (tests and traces read the
        state through it: f["geom_xpos"] etc., shaped (n, ...), valid for state t).
      trace: optional callable(Step) at the end of every step, with state t, the command and the
        controller's new state (`trajectory` records its time series through it).

    Returns:
      SimResult with METRIC_NAMES metrics and hop records, as `engine.simulate` returns them;
      timings_s splits model building (build_s) from simulation (run_s).
    """
    designs = designs.validated()
    ctl.check_mode(controller, options.mode)
    if timestep.split_needed(designs, options):  # one call per step and friction structure
        if on_step is not None or trace is not None:
            raise ValueError("on_step and trace need a fixed timestep_s (auto_timestep=False)")
        split = functools.partial(simulate, nthread=nthread)
        return timestep.simulate_split(split, designs, controller, options)
    t0 = time.perf_counter()
    st = model_indices(options.mode, options.timestep_s)
    n, dt = len(designs), options.timestep_s
    m, sims, datas, friction = _batch(designs, options, st, nthread)
    f = {name: sims.bind(name) for name in _BOUND}
    length0 = variants.per_simulation(sims, "tendon_length0")
    # The root joint's translational dofs: x, y, z of the free joint (3D) or the base slide (vertical).
    root = slice(st.base_z_dof - 2 if st.is_3d else st.base_z_dof, st.base_z_dof + 1)
    radius = np.asarray(designs.base_radius_m, dtype=np.float64)
    damping = np.asarray(designs.leg_damping_n_s_per_m, dtype=np.float64)
    dc = options.actuator_model == "dc_motor"
    rated = motor.no_load_speed_m_per_s(designs) if dc else params.actuator_speed_m_per_s(designs)
    speed = np.asarray(rated, dtype=np.float64)
    sense = (length0.copy(), np.zeros_like(length0)) if dc else None  # the motor's length, speed
    per_actuator = _col(designs)
    stroke = np.asarray(designs.actuator_stroke_m, dtype=np.float64)
    release = np.asarray(designs.drop_height_m, dtype=np.float64)  # the release counts as an apex
    three = controller.kind == "raibert" and st.is_3d  # three lengths; in vertical mode its height law
    law = raibert.pump_law(controller) if controller.kind == "raibert" and not st.is_3d else controller
    cs, hs = (None if three else ctl.init(law, stroke, np, designs)), hopstate.init(np, (n,), release)
    tr = travel.init(np, (n,)) if st.is_3d else None
    if three:
        ri, geo, rs = _raibert_setup(designs, controller, m, sims, length0, speed, dc)
    t1 = time.perf_counter()

    with np.errstate(invalid="ignore", over="ignore"):
        for _ in range(options.n_steps):
            live = hs.status == hopstate.STATUS_OK
            if not live.any():
                break  # every variant is parked: nothing can change any more
            length_cmd = rs.ctrl_m if three else length0 + cs.extension_m[:, None]
            u = motor.duty(per_actuator, length_cmd, sense[0], sense[1], dt, np) if dc else None
            f["ctrl"][:] = u if dc else length_cmd
            v0 = f["qvel"].copy()
            q0 = f["qpos"].copy() if three or trace is not None else None
            ctrl = (length_cmd.copy() if dc else f["ctrl"].copy()) if trace is not None else None
            t = f["time"].copy()
            # Parked (diverged or fallen) variants are not stepped; their stale fields are ignored.
            sims.step(None if live.all() else np.flatnonzero(live))
            qfrc_fr = _friction_qfrc(sims, datas, np.flatnonzero(live)) if friction else None
            obs = _observe(st, f, v0, t, root, radius, damping, length0, qfrc_fr)
            el = None
            if dc:
                obs, sense, el = _motor_obs(st, obs, f, m, per_actuator, u, v0, damping, dt)
            hs, touchdown, on_ground = hopstate.update(hs, obs, dt, st.is_3d, np)
            hs = hopstate.flush(hs, np)
            if on_step is not None:
                on_step(f, hs)
            if st.is_3d:
                com = f["subtree_com"][:, st.base_body].copy()
                base_pos = f["xpos"][:, st.base_body].copy()
                live_now = hs.status == hopstate.STATUS_OK
                foot = f["geom_xpos"][:, st.foot_geom]
                flows = travel.step_flows(obs.p_actuator_w, obs.p_electrical_w, el, touchdown, np)
                half = 0.5 * options.duration_s
                tr = travel.update(tr, live_now, t, com, base_pos, foot, half, flows, dt, np)
            if three:
                ro = _raibert_obs(st, ri, f, q0, v0, base_pos, com)
                rs = raibert.command(controller, rs, ro, geo, on_ground, touchdown, hs, dt, np)
            else:
                cs = ctl.command(law, cs, on_ground, touchdown, hs.last_apex_m, speed, stroke, dt, np)
            if trace is not None:
                trace(Step(f, t, q0, v0, ctrl, length0, obs, hs, on_ground, touchdown, rs if three else cs))
    t2 = time.perf_counter()
    timings_s = {"build_s": t1 - t0, "compile_s": 0.0, "run_s": t2 - t1}
    return _result(designs, controller, hs, tr, rs if three else None, timings_s)


def _batch(
    designs: Design, options: EngineOptions, st: Any, nthread: int
) -> tuple[mujoco.MjModel, mjbatch.Batch, list[mujoco.MjData], bool]:
    """The shared model and one reset `mujoco.batch.Batch` of it with each design's fields per simulation
    (one model's memory, not one per variant: 1.3-1.5x as fast a step at 1024 3D variants); where any design
    has dry friction, the batch is persistent and each variant has an MjData to read its friction rows
    from (`_friction_qfrc`)."""
    m = _template(designs, options)
    _check_structure(m, st.spring_jnt, st.axial_jnt)
    friction = any(mjcf.friction_key(designs))  # then each step's friction rows are read (_friction_qfrc)
    sims = variants.batch_of(m, designs, options.mode, options.actuator_model, nthread, persistent=friction)
    datas = [mujoco.MjData(m) for _ in range(len(designs))] if friction else []
    sims.reset()
    return m, sims, datas, friction


def _raibert_setup(
    designs: Design,
    controller: ctl.Controller,
    m: mujoco.MjModel,
    sims: mjbatch.Batch,
    length0,
    speed,
    dc: bool,
) -> tuple[raibert.Indices, raibert.Geometry, raibert.State]:
    """The raibert controller's addresses in the model, its geometry with the batch's servo gains (`dc`:
    the duty loop's, motor.servo_equivalent), and its initial state."""
    ri = raibert.indices(m)
    kp = variants.per_simulation(sims, "actuator_gainprm")[:, 0, 0]
    kv = -variants.per_simulation(sims, "actuator_biasprm")[:, 0, 2]
    force = params.actuator_force_n(designs)
    if dc:
        kp, kv, force = motor.servo_equivalent(designs, m.opt.timestep, np)
    f64 = lambda x: np.asarray(x, dtype=np.float64)  # noqa: E731
    geo = raibert.geometry(designs, length0, f64(kp), f64(kv), speed, f64(force), np)
    return ri, geo, raibert.init(controller, geo, params.stance_time_gravity_s(designs), np)


def _raibert_obs(st, ri: raibert.Indices, f, q0, v0, base_pos, com) -> raibert.Obs:
    """State t as the raibert controller sees it (q0, v0: qpos and qvel at t)."""
    rot = f["xmat"][:, st.base_body].reshape(-1, 3, 3)
    return raibert.Obs(
        base_xmat=rot,
        base_omega=np.einsum("nij,nj->ni", rot, v0[:, list(ri.omega_dof)]),
        hip_pos=base_pos,
        com=com,
        hip_q=q0[:, list(ri.hip_qpos)],
        hip_qd=v0[:, list(ri.hip_dof)],
        axial_m=q0[:, ri.axial_qpos],
    )


def _result(designs: Design, controller: ctl.Controller, hs, tr, rs, timings_s: dict) -> SimResult:
    """The metrics (with the travel's, in 3D: `tr` set) and the hop records, as `engine.simulate` returns
    them; `rs` is the raibert controller's final state (its limit counters), or None."""
    extra = None
    if tr is not None:
        target = controller.target_velocity_m_per_s if controller.kind == "raibert" else (0.0, 0.0)
        limits = rs._asdict() if rs is not None else None
        extra = travel.summarise(tr, target, limits, params.total_mass_kg(designs), np)
    return SimResult(
        metrics=metrics.summarise(hs, designs, extra), hops=metrics.hop_table(hs), timings_s=timings_s
    )


def _col(d: Design) -> Design:
    """A batch's fields as (n, 1) columns, to broadcast against per-actuator (n, 3) arrays."""
    return Design(**{k: np.asarray(v, dtype=np.float64)[:, None] for k, v in d.columns().items()})


def _motor_obs(st, obs: hopstate.Obs, f, m: mujoco.MjModel, per_actuator: Design, u, v0, damping, dt):
    """engine._motor_obs in numpy: the books at the implicit step's end velocity, the next measurement and
    the electrics."""
    rows = np.repeat(np.arange(m.ntendon), m.ten_J_rownnz)
    cols = m.ten_J_colind[: len(rows)]
    v1 = f["qvel"]
    v_end = np.zeros((len(v1), m.ntendon))
    np.add.at(v_end.T, rows, (f["ten_J"][:, : len(rows)] * v1[:, cols]).T)
    v_mean = 0.5 * (f["ten_velocity"] + v_end)
    el = motor.electrics(per_actuator, u, v_end, v_mean, np)
    vm = 0.5 * (v0 + v1)
    obs = obs._replace(
        p_actuator_w=np.sum(el.force_n * v_mean, axis=1),
        p_damping_w=damping * v1[:, st.spring_dof] * vm[:, st.spring_dof],
        actuator_force_n=np.max(np.abs(el.force_n), axis=1),
        p_electrical_w=el.p_electrical_w,
        p_copper_w=el.p_copper_w,
        p_transmission_w=el.p_transmission_w,
        current_sq_a2=el.current_sq_a2,
        motor_current_a=el.peak_current_a,
        current_sq_each_a2=el.current_sq_each_a2 if st.copies == 1 else None,  # 3D: each screw its own motor
    )
    return obs, (f["ten_length"] + dt * v_end, v_end), el


def _observe(st, f, v0, t, root, radius, damping, length0, qfrc_friction=None) -> hopstate.Obs:
    """engine.observe in numpy over the batch: f's derived fields are state t's, f["qvel"] is v_{t+1}.

    MuJoCo's energy (mjENBL_ENERGY) is engine.observe's sum at state t: 1/2 v M v from mj_mulM, and
    gravity plus joint springs, of which the leg spring is the only one (`_check_structure`).
    `qfrc_friction` (n, nv): the dry-friction rows' dof forces (_friction_qfrc), or None for none.
    """
    v1 = f["qvel"]
    vm = 0.5 * (v0 + v1)
    qfrc_c = f["qfrc_constraint"]
    p_friction = np.zeros(len(v0))
    if qfrc_friction is not None:  # split off first: the rest is the contact's and the stops'
        qfrc_c = qfrc_c - qfrc_friction
        p_friction = -np.einsum("ij,ij->i", qfrc_friction, vm)
    # Contact force on the foot (world frame) from the root's translational dofs; its share of the
    # spring dof is F . axis; what the spring dof carries beyond it is the stop's (limit rows).
    if st.is_3d:
        force = qfrc_c[:, root]
    else:
        force = np.zeros((len(v0), 3))
        force[:, 2] = qfrc_c[:, root][:, 0]
    p_stop = np.zeros(len(v0))
    for dof, jnt in ((st.spring_dof, st.spring_jnt), (st.axial_dof, st.axial_jnt)):
        qfrc_stop = qfrc_c[:, dof] - np.einsum("ij,ij->i", force, f["xaxis"][:, jnt])
        p_stop -= qfrc_stop * vm[:, dof]
    p_constraint = -np.einsum("ij,ij->i", qfrc_c, vm)
    zz = f["xmat"][:, st.base_body, 8]
    base_z = f["xpos"][:, st.base_body, 2]
    qpos1 = f["qpos"]
    return hopstate.Obs(
        t=t,
        foot_clearance_m=f["geom_xpos"][:, st.foot_geom, 2] - FOOT_RADIUS_M,
        base_vz_m_per_s=v0[:, st.base_z_dof],
        energy_j=f["energy"][:, 0] + f["energy"][:, 1],
        p_actuator_w=np.einsum("ij,ij->i", f["qfrc_actuator"], vm),
        p_damping_w=damping * v0[:, st.spring_dof] * vm[:, st.spring_dof],
        p_contact_w=p_constraint - p_stop,
        p_stop_w=p_stop,
        actuator_force_n=np.max(np.abs(f["actuator_force"]), axis=1),
        actuator_speed_m_per_s=np.max(np.abs(f["ten_velocity"]), axis=1),
        extension_m=np.mean(f["ten_length"] - length0, axis=1),
        tilt_deg=np.degrees(np.arccos(np.clip(zz, -1.0, 1.0))),
        rim_clearance_m=base_z - radius * np.sqrt(np.maximum(1.0 - zz**2, 0.0)),
        finite=np.isfinite(qpos1).all(axis=1) & np.isfinite(v1).all(axis=1),
        max_speed_m_per_s=np.max(np.abs(v1), axis=1),
        p_friction_w=p_friction,
    )
