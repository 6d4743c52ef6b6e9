"""Full-resolution time series of a few designs, recorded through the native engine's own loop.

The engines return summary metrics only (memory grows with the batch, not with steps). For plots of
a handful of designs this module runs `native.simulate` (the same models, controllers and hop logic
as a native sweep: whatever controller the engine runs works here too) and records every step through
its `trace` hook: the quantities of `engine.observe`, the command, and the state t's qpos (for
`design.report.video`). Metrics and hop records are the native engine's own.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from mjx_model import controller as ctl
from mjx_model import hopstate, native, timestep
from mjx_model.contract import EngineOptions
from mjx_model.engine import model_indices
from mjx_model.params import Design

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
    "friction_loss_j",
)
"""Columns of `Trajectories.series`, one row per design and timestep. `foot_on_ground` is raw contact
(what the controller sees), `in_stance` the hop logic's debounced stance (it ends LIFTOFF_DEBOUNCE_S
after the last contact); the work and losses are cumulative from release."""

SERIES_COLUMNS_3D: tuple[str, ...] = (
    "touchdown",
    "com_x_m",
    "com_y_m",
    "com_z_m",
    "foot_x_m",
    "foot_y_m",
    "base_tilt_deg",
    "leg_angle_deg",
    "velocity_x_m_per_s",
    "velocity_y_m_per_s",
    "command_velocity_x_m_per_s",
    "command_velocity_y_m_per_s",
)
"""Further columns of `Trajectories.series` (NaN in vertical mode, but `touchdown`): the hop logic's
debounced touchdown step, the whole robot's centre of mass, the foot's ground position, the base's tilt
from upright, the leg's angle from the vertical (hip to foot, as `travel`), the CoM velocity over the
last step (NaN on the first; as the raibert controller sees it) and the commanded velocity (the raibert
controller's `target_velocity_m_per_s`; NaN for other controllers)."""

ALL_COLUMNS: tuple[str, ...] = SERIES_COLUMNS + SERIES_COLUMNS_3D


@dataclass
class Trajectories:
    """Time series, hop records and summary metrics of a few designs.

    series: ALL_COLUMNS (SERIES_COLUMNS, then SERIES_COLUMNS_3D), one row per design and recorded
      step, until the design stops (diverged or fell).
    hops: one row per design and completed hop: `design`, `hop`, and every `metrics.hop_table` field.
    metrics: one row per design: `design` and every `metrics.METRIC_NAMES` entry (status as a name).
    qpos: (len(series), nq) the model's qpos at each series row's time (state t), row for row.
    """

    series: pd.DataFrame
    hops: pd.DataFrame
    metrics: pd.DataFrame
    qpos: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


class _Recorder:
    """native.simulate's trace hook: keeps every `every`-th step of the batch as arrays (n,)."""

    def __init__(self, options: EngineOptions, controller: ctl.Controller, designs: Design, every: int):
        self.st = model_indices(options.mode, options.timestep_s)
        self.dt = options.timestep_s
        self.every = every
        self.k = np.asarray(designs.spring_k_n_per_m, dtype=np.float64)
        n = len(designs)
        target = controller.target_velocity_m_per_s if controller.kind == "raibert" else (np.nan, np.nan)
        self.target = np.broadcast_to(np.asarray(target, dtype=np.float64), (n, 2))
        self.step = 0
        self.com_prev = None
        self.cols: dict[str, list] = {k: [] for k in ALL_COLUMNS if k != "design"}
        self.live: list[np.ndarray] = []
        self.qpos: list[np.ndarray] = []

    def __call__(self, s: native.Step) -> None:
        st, f = self.st, s.f
        com = f["subtree_com"][:, st.base_body].copy()
        vel = (com - self.com_prev) / self.dt if self.com_prev is not None else np.full_like(com, np.nan)
        self.com_prev = com
        step, self.step = self.step, self.step + 1
        if step % self.every:
            return
        n = len(s.t)
        hs, obs = s.hs, s.obs
        q_spring = s.qpos[:, st.spring_qpos]
        pe_spring = 0.5 * self.k * q_spring**2
        nan = np.full(n, np.nan)
        values = {
            "time_s": s.t,
            "base_height_m": f["xpos"][:, st.base_body, 2],
            "foot_clearance_m": obs.foot_clearance_m,
            "spring_compression_m": q_spring,
            "actuator_command_m": np.mean(s.ctrl - s.length0, axis=1),
            "actuator_extension_m": obs.extension_m,
            "actuator_force_n": np.mean(f["actuator_force"], axis=1),
            "foot_on_ground": s.on_ground,
            "in_stance": hs.in_stance,
            "kinetic_energy_j": f["energy"][:, 1],
            "gravity_energy_j": f["energy"][:, 0] - pe_spring,
            "spring_energy_j": pe_spring,
            "mechanical_energy_j": obs.energy_j,
            "actuator_work_j": hs.work_j,
            "damping_loss_j": hs.damping_j,
            "contact_loss_j": hs.contact_j,
            "stop_loss_j": hs.stop_j,
            "friction_loss_j": hs.friction_j,
            "touchdown": s.touchdown,
        }
        if st.is_3d:
            foot = f["geom_xpos"][:, st.foot_geom]
            leg = f["xpos"][:, st.base_body] - foot
            cos = leg[:, 2] / np.maximum(np.linalg.norm(leg, axis=1), 1e-12)
            values |= {
                "com_x_m": com[:, 0],
                "com_y_m": com[:, 1],
                "com_z_m": com[:, 2],
                "foot_x_m": foot[:, 0],
                "foot_y_m": foot[:, 1],
                "base_tilt_deg": obs.tilt_deg,
                "leg_angle_deg": np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))),
                "velocity_x_m_per_s": vel[:, 0],
                "velocity_y_m_per_s": vel[:, 1],
                "command_velocity_x_m_per_s": self.target[:, 0],
                "command_velocity_y_m_per_s": self.target[:, 1],
            }
        for k in self.cols:
            self.cols[k].append(np.array(values.get(k, nan), copy=True))
        self.live.append(hs.status == hopstate.STATUS_OK)  # a stopped design's series ends before it
        self.qpos.append(s.qpos.copy())


def simulate(
    designs: Design, controller: ctl.Controller, options: EngineOptions, every_n_steps: int = 1
) -> Trajectories:
    """Run a (small) batch of designs on the native engine and record its time series.

    Args:
      designs: a batch (arrays of shape (n,)); keep n small, every step of every design is kept.
      controller: the control law (as in the sweep that chose these designs).
      options: mode, duration, timestep and solver iterations (as the engines use them).
      every_n_steps: keep one step in this many (1 = full resolution).

    Returns:
      Trajectories with series, qpos, hop records and metrics per design (`design` = index in the batch).
    """
    if every_n_steps < 1:
        raise ValueError(f"every_n_steps = {every_n_steps!r} is not allowed: an integer >= 1")
    designs = designs.validated()
    if timestep.split_needed(designs, options):  # each design at its own step (mjx_model.timestep)
        return _each_at_its_step(designs, controller, options, every_n_steps)
    rec = _Recorder(options, controller, designs, every_n_steps)
    res = native.simulate(designs, controller, options, nthread=1, trace=rec)
    n = len(designs)
    live = np.stack(rec.live, axis=0) if rec.live else np.zeros((0, n), bool)  # (steps, n)
    cols = {k: np.stack(v, axis=0) if v else np.zeros((0, n)) for k, v in rec.cols.items()}
    qpos = np.stack(rec.qpos, axis=0) if rec.qpos else np.zeros((0, n, 0))
    series, qs, hop_frames, metric_frames = [], [], [], []
    for i in range(n):
        keep = live[:, i]
        frame = pd.DataFrame({k: v[keep, i] for k, v in cols.items()})
        for k in ("foot_on_ground", "in_stance", "touchdown"):
            frame[k] = frame[k].astype(bool)
        frame.insert(0, "design", i)
        series.append(frame)
        qs.append(qpos[keep, i])
        n_hops = int(np.isfinite(res.hops["stance_s"][i]).sum())
        hop_frame = pd.DataFrame({k: np.asarray(v)[i, :n_hops] for k, v in res.hops.items()})
        hop_frame.insert(0, "hop", np.arange(n_hops))
        hop_frame.insert(0, "design", i)
        hop_frames.append(hop_frame)
        values = {k: np.asarray(v)[i] for k, v in res.metrics.items()}
        values["status"] = hopstate.STATUS_NAMES[int(values["status"])]
        metric_frames.append(pd.DataFrame([dict(design=i, **values)]))
    return Trajectories(
        series=pd.concat(series, ignore_index=True)[list(ALL_COLUMNS)],
        hops=pd.concat(hop_frames, ignore_index=True),
        metrics=pd.concat(metric_frames, ignore_index=True),
        qpos=np.concatenate(qs, axis=0),
    )


def _each_at_its_step(
    designs: Design, controller: ctl.Controller, options: EngineOptions, every_n_steps: int
) -> Trajectories:
    """`simulate` one design at a time, each at its ladder step, with `design` numbering the batch."""
    steps = timestep.timesteps_s(designs, options)
    parts = []
    for i, dt in enumerate(steps):
        fixed = dataclasses.replace(options, timestep_s=float(dt), auto_timestep=False)
        part = simulate(Design.stack([designs.row(i)]), controller, fixed, every_n_steps)
        for frame in (part.series, part.hops, part.metrics):
            frame["design"] = i
        parts.append(part)
    return Trajectories(
        series=pd.concat([p.series for p in parts], ignore_index=True),
        hops=pd.concat([p.hops for p in parts], ignore_index=True),
        metrics=pd.concat([p.metrics for p in parts], ignore_index=True),
        qpos=np.concatenate([p.qpos for p in parts], axis=0),
    )
