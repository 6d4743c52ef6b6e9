"""Full-resolution time series of a few designs, stepped in native MuJoCo with the engines' own logic.

The engines return summary metrics only (memory grows with the batch, not with steps). For plots of
a handful of designs this module steps `variants.native_models` one step at a time with the same
controller (`controller.command`) and hop logic (`hopstate.update`), both over numpy, measuring the
same quantities as `engine.observe`, and records every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pandas as pd

from mjx_model import controller as ctl
from mjx_model import hopstate, metrics, params
from mjx_model.contract import EngineOptions
from mjx_model.mjcf import FOOT_RADIUS_M
from mjx_model.params import Design
from mjx_model.variants import native_models, put_options

SERIES_COLUMNS: tuple[str, ...] = (
    "design",
    "time_s",
    "base_height_m",
    "foot_clearance_m",
    "spring_compression_m",
    "actuator_command_m",
    "actuator_extension_m",
    "actuator_force_n",
    "foot_on_ground",
    "in_stance",
    "kinetic_energy_j",
    "gravity_energy_j",
    "spring_energy_j",
    "mechanical_energy_j",
    "actuator_work_j",
    "damping_loss_j",
    "contact_loss_j",
    "stop_loss_j",
)
"""Columns of `Trajectories.series`, one row per design and timestep. `foot_on_ground` is raw contact
(what the controller sees), `in_stance` the hop logic's debounced stance (it ends LIFTOFF_DEBOUNCE_S
after the last contact); the work and losses are cumulative from release."""

_LIMIT_TYPES = (int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT), int(mujoco.mjtConstraint.mjCNSTR_LIMIT_TENDON))
_CONTACT_TYPES = (
    int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS),
    int(mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL),
    int(mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC),
)


@dataclass
class Trajectories:
    """Time series, hop records and summary metrics of a few designs.

    series: SERIES_COLUMNS, one row per design and step, until the design stops (diverged or fell).
    hops: one row per design and completed hop: `design`, `hop`, and every `metrics.hop_table` field.
    metrics: one row per design: `design` and every `metrics.METRIC_NAMES` entry (status as a name).
    """

    series: pd.DataFrame
    hops: pd.DataFrame
    metrics: pd.DataFrame


@dataclass(frozen=True)
class _Index:
    """Model indices the observation needs (same roles as `engine._Static`)."""

    foot_geom: int
    base_body: int
    spring_dof: int
    spring_qpos: int
    spring_k_n_per_m: float
    base_z_dof: int


def _index(m: mujoco.MjModel, is_3d: bool) -> _Index:
    spring = m.joint("spring")
    base_z = m.joint("base_free").dofadr[0] + 2 if is_3d else m.joint("base_z").dofadr[0]
    return _Index(
        foot_geom=m.geom("foot").id,
        base_body=m.body("base").id,
        spring_dof=int(spring.dofadr[0]),
        spring_qpos=int(spring.qposadr[0]),
        spring_k_n_per_m=float(spring.stiffness[0]),
        base_z_dof=int(base_z),
    )


def _observe(ix: _Index, m, d, q_spring0: float, v0: np.ndarray, t0: float, d_design: Design):
    """`engine.observe` on native data: `d` has just stepped from (q0, v0) at t0, so its forward
    quantities (positions, inertia, constraint rows) are those of time t0 and its qvel is v(t0 + dt).

    Returns (hopstate.Obs with (1,)-shaped fields, dict of extra series values).
    """
    v1 = d.qvel.copy()
    vm = 0.5 * (v0 + v1)
    mv = np.zeros(m.nv)
    mujoco.mj_mulM(m, d, mv, v0)
    ke = 0.5 * float(v0 @ mv)
    pe = -float(np.sum(m.body_mass * (d.xipos @ m.opt.gravity)))
    pe_spring = 0.5 * ix.spring_k_n_per_m * q_spring0**2
    jv = np.zeros(d.nefc)
    if d.nefc:
        mujoco.mj_mulJacVec(m, d, jv, vm)
    row_power = -d.efc_force[: d.nefc] * jv
    types = d.efc_type[: d.nefc]
    zz = float(d.xmat[ix.base_body, 8])
    tilt = float(np.degrees(np.arccos(np.clip(zz, -1.0, 1.0))))
    rim = float(d.xpos[ix.base_body, 2]) - d_design.base_radius_m * np.sqrt(max(1.0 - zz**2, 0.0))
    clearance = float(d.geom_xpos[ix.foot_geom, 2]) - FOOT_RADIUS_M
    act_force = d.actuator_force.copy()
    extension = float(np.mean(d.ten_length - m.tendon_length0))
    finite = bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(v1)))
    one = lambda x: np.asarray([x], dtype=np.float64)  # noqa: E731 (hopstate works on (n,) arrays)
    obs = hopstate.Obs(
        t=one(t0),
        foot_clearance_m=one(clearance),
        base_vz_m_per_s=one(v0[ix.base_z_dof]),
        energy_j=one(ke + pe + pe_spring),
        p_actuator_w=one(float(d.qfrc_actuator @ vm)),
        p_damping_w=one(d_design.leg_damping_n_s_per_m * v0[ix.spring_dof] * vm[ix.spring_dof]),
        p_contact_w=one(float(np.sum(row_power[np.isin(types, _CONTACT_TYPES)]))),
        p_stop_w=one(float(np.sum(row_power[np.isin(types, _LIMIT_TYPES)]))),
        actuator_force_n=one(float(np.max(np.abs(act_force)))),
        actuator_speed_m_per_s=one(float(np.max(np.abs(d.ten_velocity)))),
        extension_m=one(extension),
        tilt_deg=one(tilt),
        rim_clearance_m=one(rim),
        finite=np.asarray([finite]),
        max_speed_m_per_s=one(float(np.max(np.abs(v1))) if finite else np.inf),
    )
    extra = {
        "base_height_m": float(d.xpos[ix.base_body, 2]),
        "spring_compression_m": float(q_spring0),
        "actuator_extension_m": extension,
        "actuator_force_n": float(np.mean(act_force)),
        "kinetic_energy_j": ke,
        "gravity_energy_j": pe,
        "spring_energy_j": pe_spring,
    }
    return obs, extra


def _one(m: mujoco.MjModel, d_design: Design, c: ctl.Controller, options: EngineOptions, every: int):
    """Step one native model for options.duration_s; returns (rows dict of lists, final HopState)."""
    is_3d = options.mode == "3d"
    ix = _index(m, is_3d)
    d = mujoco.MjData(m)
    dt = float(m.opt.timestep)
    speed = np.asarray([float(params.actuator_speed_m_per_s(d_design))])
    stroke = np.asarray([d_design.actuator_stroke_m], dtype=np.float64)
    cs = ctl.init(c, stroke, np)
    hs = hopstate.init(np, (1,), d_design.drop_height_m)  # as the engine: the release counts as an apex
    rows: dict[str, list] = {k: [] for k in SERIES_COLUMNS if k != "design"}
    for step in range(options.n_steps):
        command_m = float(cs.extension_m[0])
        d.ctrl[:] = m.tendon_length0 + command_m
        t0, q_spring0, v0 = float(d.time), float(d.qpos[ix.spring_qpos]), d.qvel.copy()
        mujoco.mj_step(m, d)
        obs, extra = _observe(ix, m, d, q_spring0, v0, t0, d_design)
        hs, touchdown, on_ground = hopstate.update(hs, obs, dt, is_3d, np)
        if hs.status[0] != hopstate.STATUS_OK:
            break  # the engine parks such a variant; its series ends here
        cs = ctl.command(c, cs, on_ground, touchdown, hs.last_apex_m, speed, stroke, dt, np)
        if step % every:
            continue
        values = dict(
            extra,
            time_s=t0,
            foot_clearance_m=float(obs.foot_clearance_m[0]),
            actuator_command_m=command_m,
            foot_on_ground=bool(on_ground[0]),
            in_stance=bool(hs.in_stance[0]),
            mechanical_energy_j=float(obs.energy_j[0]),
            actuator_work_j=float(hs.work_j[0]),
            damping_loss_j=float(hs.damping_j[0]),
            contact_loss_j=float(hs.contact_j[0]),
            stop_loss_j=float(hs.stop_j[0]),
        )
        for k, v in values.items():
            rows[k].append(v)
    return rows, hs


def simulate(
    designs: Design, controller: ctl.Controller, options: EngineOptions, every_n_steps: int = 1
) -> Trajectories:
    """Step each design of a (small) batch in native MuJoCo and record its time series.

    Args:
      designs: a batch (arrays of shape (n,)); keep n small, every step of every design is kept.
      controller: the control law (as in the sweep that chose these designs).
      options: mode, duration, timestep and solver iterations (as the engines use them).
      every_n_steps: keep one step in this many (1 = full resolution).

    Returns:
      Trajectories with series, hop records and metrics per design (`design` = index in the batch).
    """
    if every_n_steps < 1:
        raise ValueError(f"every_n_steps = {every_n_steps!r} is not allowed: an integer >= 1")
    designs = designs.validated()
    series, hop_frames, metric_frames = [], [], []
    for i, m in enumerate(native_models(designs, options.mode, options.timestep_s)):
        put_options(m, options.iterations, options.ls_iterations)
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET  # as the native engine: no silent restart
        row = designs.row(i)
        rows, hs = _one(m, row, controller, options, every_n_steps)
        frame = pd.DataFrame(rows)
        frame.insert(0, "design", i)
        series.append(frame)
        table = metrics.hop_table(hs)
        n_hops = int(np.isfinite(table["stance_s"][0]).sum())
        hop_frame = pd.DataFrame({k: v[0, :n_hops] for k, v in table.items()})
        hop_frame.insert(0, "hop", np.arange(n_hops))
        hop_frame.insert(0, "design", i)
        hop_frames.append(hop_frame)
        summary = metrics.summarise(hs, Design.stack([row]))
        values = {k: v[0] for k, v in summary.items()}
        values["status"] = hopstate.STATUS_NAMES[int(values["status"])]
        metric_frames.append(pd.DataFrame([dict(design=i, **values)]))
    return Trajectories(
        series=pd.concat(series, ignore_index=True)[list(SERIES_COLUMNS)],
        hops=pd.concat(hop_frames, ignore_index=True),
        metrics=pd.concat(metric_frames, ignore_index=True),
    )
