"""Figures of 3D hopping, built without pyplot.

`path`, `attitude` and `velocity` take one design's rows of `trajectory.Trajectories.series` (its
SERIES_COLUMNS_3D columns) and a title (`hopsweep simulate` in mode 3d); `paths` and `attitudes` overlay
several designs' series, and `status_map` maps a sweep's designs over two parameters coloured by status
or binding constraint (`hopsweep report` of a 3D run). Each returns a matplotlib Figure.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from design.report.figures import (
    MAX_BINS,
    STATUS_COLOURS,
    _axis_bins,
    category_colours,
    frame_cells,
    label,
    subplots,
)
from results import constraints as cons

STANCE_COLOUR = "#dddddd"
X_COLOUR, Y_COLOUR = "#1f77b4", "#d62728"
DESIGN_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f")
"""One colour per overlaid design, in order (the first is the best)."""
DARK_LABELS = frozenset(cons.STOPPED)
"""Map categories whose colour is dark enough for white text."""


def _shade_stance(ax, s: pd.DataFrame) -> None:
    """Grey spans where the foot touches the ground (raw contact)."""
    on = s["foot_on_ground"].to_numpy(bool)
    t = s["time_s"].to_numpy(float)
    if not on.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color=STANCE_COLOUR, lw=0, zorder=0)


def hop_velocity(s: pd.DataFrame) -> pd.DataFrame:
    """Mean CoM velocity over each hop (touchdown to touchdown): columns t_start_s, t_end_s, vx, vy."""
    td = s[s["touchdown"].to_numpy(bool)]
    t, x, y = (td[c].to_numpy(float) for c in ("time_s", "com_x_m", "com_y_m"))
    dt = np.diff(t)
    return pd.DataFrame({"t_start_s": t[:-1], "t_end_s": t[1:], "vx": np.diff(x) / dt, "vy": np.diff(y) / dt})


def attitude(s: pd.DataFrame, title: str) -> Figure:
    """Body (base) tilt from upright and leg angle from the vertical against time; stance shaded."""
    fig, axes = subplots(2, 1, figsize=(8.0, 5.0), sharex=True)
    t = s["time_s"].to_numpy(float)
    for ax, column, colour, what in (
        (axes[0], "base_tilt_deg", X_COLOUR, "body tilt"),
        (axes[1], "leg_angle_deg", Y_COLOUR, "leg angle from vertical"),
    ):
        _shade_stance(ax, s)
        v = s[column].to_numpy(float)
        ax.plot(t, v, color=colour, lw=1.0)
        ax.set_ylabel(f"{what} (deg)")
        ax.grid(alpha=0.3)
        if len(v):
            ax.set_title(f"{what}: max {np.nanmax(v):.2f} deg", fontsize=9, loc="left")
    axes[1].set_xlabel("time (s)  (grey: foot on the ground)")
    fig.suptitle(title, fontsize=9)
    return fig


def velocity(s: pd.DataFrame, title: str) -> Figure:
    """CoM velocity in x and y against time (per step, and mean per hop), with the commanded velocity."""
    fig, ax = subplots(figsize=(8.0, 4.2))
    _shade_stance(ax, s)
    t = s["time_s"].to_numpy(float)
    hops = hop_velocity(s)
    for axis, colour in (("x", X_COLOUR), ("y", Y_COLOUR)):
        ax.plot(t, s[f"velocity_{axis}_m_per_s"], color=colour, lw=0.6, alpha=0.45, label=f"v{axis} per step")
        if len(hops):
            ax.hlines(
                hops[f"v{axis}"],
                hops["t_start_s"],
                hops["t_end_s"],
                color=colour,
                lw=2.2,
                label=f"v{axis} per hop",
            )
        command = s[f"command_velocity_{axis}_m_per_s"].to_numpy(float)
        if np.isfinite(command).any():
            ax.plot(t, command, color=colour, lw=1.2, ls="--", label=f"v{axis} commanded")
    ax.set_xlabel("time (s)  (grey: foot on the ground)")
    ax.set_ylabel("CoM velocity (m/s)")
    ax.grid(alpha=0.3)
    fig.legend(fontsize=8, ncols=6, loc="outside lower center")
    ax.set_title(f"velocity against its command\n{title}", fontsize=9)
    return fig


def _designs(series: pd.DataFrame) -> list:
    return list(dict.fromkeys(series["design"]))


def paths(series: pd.DataFrame, titles: list[str], suptitle: str) -> Figure:
    """Top view of several designs' centre-of-mass paths, each in its own colour, touchdowns marked.

    Args:
      series: trajectory.Trajectories.series of one or more 3D designs.
      titles: one legend entry per design, in order.
      suptitle: the figure's title.

    Returns:
      The Figure (equal axes in mm, at least +-1 mm so hops in place still read).
    """
    fig, ax = subplots(figsize=(7.0, 6.4))
    xs, ys = [], []
    for k, (i, title) in enumerate(zip(_designs(series), titles, strict=True)):
        s = series[series["design"] == i]
        colour = DESIGN_COLOURS[k % len(DESIGN_COLOURS)]
        x, y = s["com_x_m"].to_numpy(float) * 1e3, s["com_y_m"].to_numpy(float) * 1e3
        td = s[s["touchdown"].to_numpy(bool)]
        fx, fy = td["foot_x_m"].to_numpy(float) * 1e3, td["foot_y_m"].to_numpy(float) * 1e3
        drift = math.hypot(x[-1] - x[0], y[-1] - y[0]) if len(x) else float("nan")
        ax.plot(x, y, color=colour, lw=1.2, label=f"{title}: {len(td)} touchdowns, drift {drift:.1f} mm")
        ax.scatter(fx, fy, marker="x", color=colour, s=28, zorder=3)
        if len(x):
            ax.plot(x[0], y[0], "o", color=colour, ms=6, mec="black", zorder=4)
            ax.plot(x[-1], y[-1], "s", color=colour, ms=6, mec="black", zorder=4)
        xs += [x, fx]
        ys += [y, fy]
    x, y = np.concatenate(xs or [[0.0]]), np.concatenate(ys or [[0.0]])
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if len(x) and len(y):
        span = max(np.ptp(x), np.ptp(y), 2.0)
        cx, cy = 0.5 * (x.max() + x.min()), 0.5 * (y.max() + y.min())
        ax.set_xlim(cx - 0.6 * span, cx + 0.6 * span)
        ax.set_ylim(cy - 0.6 * span, cy + 0.6 * span)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.grid(alpha=0.3)
    fig.legend(
        fontsize=8,
        loc="outside lower center",
        ncols=1,
        title="circle: release, square: end, x: foot touchdown",
        title_fontsize=8,
    )
    fig.suptitle(suptitle, fontsize=10)
    return fig


def attitudes(series: pd.DataFrame, titles: list[str], suptitle: str) -> Figure:
    """Body tilt and leg angle against time of several designs, a line per design.

    Args:
      series: trajectory.Trajectories.series of one or more 3D designs.
      titles: one legend entry per design, in order.
      suptitle: the figure's title.

    Returns:
      The Figure: tilt above, leg angle below, sharing time.
    """
    fig, axes = subplots(2, 1, figsize=(9.0, 5.8), sharex=True)
    for k, (i, title) in enumerate(zip(_designs(series), titles, strict=True)):
        s = series[series["design"] == i]
        t = s["time_s"].to_numpy(float)
        colour = DESIGN_COLOURS[k % len(DESIGN_COLOURS)]
        tilt, leg = s["base_tilt_deg"].to_numpy(float), s["leg_angle_deg"].to_numpy(float)
        peak = f"max {np.nanmax(tilt):.2f} / {np.nanmax(leg):.2f} deg" if len(t) else "no data"
        axes[0].plot(t, tilt, color=colour, lw=1.0, label=f"{title} ({peak})")
        axes[1].plot(t, leg, color=colour, lw=1.0)
    for ax, what in ((axes[0], "body tilt from upright (deg)"), (axes[1], "leg angle from vertical (deg)")):
        ax.set_ylabel(what)
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
    axes[1].set_xlabel("time (s)")
    fig.legend(
        fontsize=8,
        loc="outside lower center",
        ncols=1,
        title="max body tilt / max leg angle",
        title_fontsize=8,
    )
    fig.suptitle(suptitle, fontsize=10)
    return fig


def _cell_text(cell: pd.DataFrame) -> str:
    """What a map cell says: its design's status, hops and largest tilt (or the share ok of several)."""
    tilt = cell["max_tilt_deg"].max() if "max_tilt_deg" in cell else float("nan")
    tilt_text = f"tilt {tilt:.1f}°" if np.isfinite(tilt) else ""
    if len(cell) > 1:
        ok = int((cell["status"] == cons.RowStatus.OK).sum())
        return f"{ok}/{len(cell)} ok\nmax {tilt_text}".strip()
    row = cell.iloc[0]
    if row["status"] in cons.STOPPED and np.isfinite(row.get("end_time_s", np.nan)):
        head = f"{row['status']} at {row['end_time_s']:.2f} s"
    else:
        hops = row.get("n_hops", np.nan)
        head = f"{row['status']}, {int(hops)} hops" if np.isfinite(hops) else str(row["status"])
    return f"{head}\n{tilt_text}".strip()


def _map_axis(values: pd.Series, log: bool) -> tuple[np.ndarray, np.ndarray, bool, list[str] | None]:
    """(cell edges, each value's cell, log scale?, tick labels): a grid of up to MAX_BINS values gets one
    evenly wide cell per value, labelled with it (so uneven grids such as 0.01, 0.1, 0.15 read); more
    values are binned as the feasible-region maps bin them."""
    unique = np.unique(values.to_numpy(dtype=float))
    if len(unique) <= MAX_BINS:
        idx = np.searchsorted(unique, values.to_numpy(dtype=float))
        return np.arange(len(unique) + 1) - 0.5, idx, False, [f"{v:g}" for v in unique]
    edges, idx, log = _axis_bins(values, log)
    return edges, idx, log, None


def status_map(
    rows: pd.DataFrame,
    labels: pd.Series,
    px: str,
    py: str | None,
    names: dict[str, str] | None = None,
    log_params: set[str] | None = None,
) -> Figure:
    """One map of a sweep over two parameters: each cell coloured by its designs' most common label.

    Args:
      rows: the designs (with px, py, status and, where present, n_hops, end_time_s, max_tilt_deg).
      labels: per row, "feasible", a status or the binding constraint (analyse.binding_labels).
      px, py: the parameters on x and y (py None: a strip over px).
      names: legend text per label.
      log_params: parameters drawn on log axes.

    Returns:
      The Figure; each cell says its design's status, hop count and largest tilt (or, holding several
      designs, how many ran ok and their largest tilt).
    """
    log_params = log_params or set()
    categories = [
        "feasible",
        *sorted(set(labels) - {"feasible", *STATUS_COLOURS}),
        *[s for s in STATUS_COLOURS if s in set(labels)],
    ]
    colours = category_colours(categories)
    code = {c: i for i, c in enumerate(categories)}
    fig, ax = subplots(figsize=(7.2, 5.4 if py else 2.9))
    ex, ix, logx, xticks = _map_axis(rows[px], px in log_params)
    if py is None:
        ey, iy, logy, yticks = np.array([0.0, 1.0]), np.zeros(len(rows), dtype=int), False, None
    else:
        ey, iy, logy, yticks = _map_axis(rows[py], py in log_params)
    grid = np.full((len(ey) - 1, len(ex) - 1), np.nan)
    frame = rows.assign(_x=ix, _y=iy, _label=labels.to_numpy())
    texts = []
    for (cx, cy), cell in frame.groupby(["_x", "_y"]):
        top = cell["_label"].value_counts().index[0]
        grid[cy, cx] = code[top]
        texts.append((cx, cy, top, _cell_text(cell)))
    ax.pcolormesh(
        ex,
        ey,
        np.ma.masked_invalid(grid),
        cmap=ListedColormap([colours[c] for c in categories]),
        vmin=-0.5,
        vmax=len(categories) - 0.5,
        edgecolors="white",
        linewidth=1.0,
    )
    small = len(ex) > 7 or len(ey) > 7
    for cx, cy, top, text in texts:
        xc = math.sqrt(ex[cx] * ex[cx + 1]) if logx else (ex[cx] + ex[cx + 1]) / 2
        yc = math.sqrt(ey[cy] * ey[cy + 1]) if logy else (ey[cy] + ey[cy + 1]) / 2
        ax.text(
            xc,
            yc,
            text,
            ha="center",
            va="center",
            fontsize=7 if small else 9,
            color="white" if top in DARK_LABELS else "black",
        )
    frame_cells(ax, ex, ey, px, py, logx, logy, xticks, yticks)
    names = names or {}
    present = [c for c in categories if code[c] in set(np.unique(grid[np.isfinite(grid)]).astype(int))]
    handles = [Patch(color=colours[c], label=names.get(c, c)) for c in present]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 2), fontsize=8)
    fig.suptitle(
        f"Status or binding constraint over {label(px)}" + (f" x {label(py)}" if py else ""), fontsize=10
    )
    return fig
