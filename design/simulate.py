"""`hopsweep simulate`: one or a few designs of a config at full time resolution, as parquet and plots."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd

from design import figures, figures3d, keyvalue
from design.space import DesignSpace
from mjx_model import params, trajectory
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.params import Design

SHOWN_WHEN_ONE = ("body_mass_kg", "spring_k_n_per_m", "lead_m")
"""What a plot's title names of a design when only one is simulated (nothing varies between designs)."""
MAX_DESIGNS = 8
"""Designs per call: each is stepped in native MuJoCo and every step is kept."""


class SimulateError(ValueError):
    """A --design or --row argument that does not name a design of the config."""


def parse_design(text: str) -> dict[str, float | str]:
    """Parse one --design argument (`FIELD=VALUE[,FIELD=VALUE...]`, design.keyvalue) into
    {field: float, or actuator: catalogue name}.

    Raises:
      SimulateError: naming the bad item and what is allowed.
    """
    try:
        out = keyvalue.design_values([text], "--design")
    except keyvalue.KeyValueError as e:
        raise SimulateError(str(e)) from None
    if not out:
        raise SimulateError(f"--design {text!r} sets no field: give FIELD=VALUE[,FIELD=VALUE...]")
    return out


def design_from(space: DesignSpace, values: dict[str, float | str]) -> Design:
    """The config's fixed values (on its catalogue actuator), then `values`.

    Args:
      space: the config's design space.
      values: field values (every field the config varies must be here), and maybe `actuator`.

    Returns:
      The (validated) scalar design.

    Raises:
      SimulateError: a varied field left unset.
      DesignError: a non-physical value.
    """
    varied = [name for name, _ in space.axes] + list(space.sampled)
    unset = [f for f in varied if f not in values]
    if unset:
        raise SimulateError(
            f"{unset[0]} varies in the config; give its value with --design {unset[0]}=VALUE, or pick "
            f"a row of the design space with --row N (0 <= N < {space.n_variants})"
        )
    actuator = values.get("actuator", space.fixed_actuator)
    base = Design.from_catalogue(actuator) if actuator is not None else Design()
    numbers = {k: v for k, v in values.items() if k != "actuator"}
    return dataclasses.replace(base, **{**space.fixed, **numbers}).validated()


def run(
    space: DesignSpace,
    controller: Controller,
    options: EngineOptions,
    name: str,
    designs: list[str],
    rows: list[int],
    out: str | Path,
    every_n_steps: int = 1,
    video: bool = False,
) -> list[Path]:
    """Simulate the named designs of a config and write their series, hops, metrics and plots.

    Args:
      space: the config's design space (its fixed values, and the rows --row picks from).
      controller: the config's controller.
      options: the config's mode, duration, timestep and solver settings.
      name: the config's name (a title when the design has nothing varied to show).
      designs: `FIELD=VALUE[,...]` strings, one design each.
      rows: row numbers of the config's design space, one design each.
      out: output folder.
      every_n_steps: keep one step in this many.
      video: also render each design's motion to video-<i>.mp4 and a filmstrip-<i>.png
        (`design.video`, headless OpenGL).

    Returns:
      The files written.

    Raises:
      SimulateError, DesignError: bad arguments.
      video.GLUnavailable: --video where no headless OpenGL backend works.
    """
    chosen = [design_from(space, parse_design(t)) for t in designs]
    for r in rows:
        if not 0 <= r < space.n_variants:
            raise SimulateError(f"--row {r} is not allowed: 0 <= N < {space.n_variants}")
        cols, _ = space.rows(np.asarray([r]))
        chosen.append(Design.from_columns(cols, 1).row(0))
    if not chosen:
        chosen = [design_from(space, {})]
    if len(chosen) > MAX_DESIGNS:
        raise SimulateError(f"{len(chosen)} designs asked for; at most {MAX_DESIGNS} per call")
    if every_n_steps < 1:
        raise SimulateError(f"--every {every_n_steps} is not allowed: an integer >= 1")
    batch = Design.stack(chosen)
    tr = trajectory.simulate(batch, controller, options, every_n_steps)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    design_table = pd.DataFrame(batch.columns()).assign(
        **{k: np.asarray(v) for k, v in params.derived(batch).items()}
    )
    design_table.insert(0, "design", np.arange(len(chosen)))
    written = []
    for name, frame in (
        ("series", tr.series),
        ("hops", tr.hops),
        ("metrics", design_table.merge(tr.metrics, on="design")),
    ):
        path = folder / f"{name}.parquet"
        frame.to_parquet(path, index=False)
        written.append(path)
    varied = [c for c in Design.field_names() if design_table[c].nunique() > 1]
    shown = varied[:4] or list(SHOWN_WHEN_ONE)  # one design: its key values, not the config's name
    titles = [
        f"design {i}: " + ", ".join(f"{figures.label(c)} {design_table[c].iloc[i]:.4g}" for c in shown)
        for i in range(len(chosen))
    ]
    plots = [
        (
            "trajectories",
            figures.trajectories(
                tr.series,
                titles,
                f"Hop trajectories of {name}'s chosen designs (native MuJoCo, every timestep)",
            ),
        )
    ]
    for i in range(len(chosen)):
        s = tr.series[tr.series["design"] == i]
        plots.append(
            (
                f"actuation-{i}",
                figures.actuation(s, float(design_table["actuator_force_n"].iloc[i]), titles[i]),
            )
        )
        hops = tr.hops[tr.hops["design"] == i]
        if np.isfinite(hops["delta_energy_j"]).any():
            plots.append(
                (
                    f"energy_budget-{i}",
                    figures.energy_budget(
                        hops, float(design_table["thesis_energy_estimate_j"].iloc[i]), titles[i]
                    ),
                )
            )
    if options.mode == "3d":
        plots += _plots_3d(tr, design_table, controller)
    for name, fig in plots:
        path = folder / f"{name}.png"
        fig.savefig(path, dpi=110)
        written.append(path)
    if video:
        written += _videos(batch, options, tr, design_table, controller, folder)
    return written


def describe(row: pd.Series, controller: Controller) -> str:
    """A title naming a design's values (those that matter in 3D) and the commanded velocity."""
    parts = [
        f"R = {1e3 * row['base_radius_m']:.0f} mm",
        f"lead {1e3 * row['lead_m']:.3g} mm ({1e3 * row['actuator_speed_m_per_s']:.3g} mm/s)",
        f"k = {row['spring_k_n_per_m']:.4g} N/m",
        f"M = {row['sprung_mass_kg']:.4g} kg",
        f"L = {1e3 * row['leg_rest_length_m']:.0f} mm",
        f"tilt0 = {row['initial_tilt_deg']:.3g} deg",
    ]
    if controller.kind == "raibert":
        vx, vy = controller.target_velocity_m_per_s
        parts.append(f"raibert v_d = ({vx:.3g}, {vy:.3g}) m/s, apex {1e3 * controller.target_apex_m:.0f} mm")
    else:
        parts.append(f"controller {controller.kind}")
    return ", ".join(parts[:4]) + "\n" + ", ".join(parts[4:])


def _plots_3d(tr: trajectory.Trajectories, table: pd.DataFrame, controller: Controller) -> list:
    """Top-view path, tilt and leg angle, velocity against its command: per design (3D mode)."""
    out = []
    for i in range(len(table)):
        s = tr.series[tr.series["design"] == i]
        status = tr.metrics["status"].iloc[i]
        title = describe(table.iloc[i], controller) + f" [{status}]"
        out += [
            (f"path-{i}", figures3d.paths(s, ["centre of mass"], title)),
            (f"attitude-{i}", figures3d.attitude(s, title)),
            (f"velocity-{i}", figures3d.velocity(s, title)),
        ]
    return out


def _videos(batch: Design, options: EngineOptions, tr, table: pd.DataFrame, controller: Controller, folder):
    """video-<i>.mp4 (real time, 30 frames/s) and filmstrip-<i>.png (8 frames) of each design."""
    from design import video

    written = []
    for i in range(len(table)):
        title = describe(table.iloc[i], controller)
        _, images = video.frames(batch, options, tr, i)
        written.append(video.write(folder / f"video-{i}.mp4", images))
        path = folder / f"filmstrip-{i}.png"
        video.filmstrip(batch, options, tr, i, n_frames=8, title=title).savefig(path, dpi=110)
        written.append(path)
    return written
