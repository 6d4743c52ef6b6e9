"""Figures of one 3D design's time series (`hopsweep simulate` in mode 3d), built without pyplot.

Each function takes one design's rows of `trajectory.Trajectories.series` (its SERIES_COLUMNS_3D
columns) and a title, and returns a matplotlib Figure.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from design.figures import subplots

STANCE_COLOUR = "#dddddd"
X_COLOUR, Y_COLOUR = "#1f77b4", "#d62728"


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


def path(s: pd.DataFrame, title: str) -> Figure:
    """Top view of the centre of mass's path, with the foot's touchdown points marked."""
    fig, ax = subplots(figsize=(5.6, 5.0))
    x, y = s["com_x_m"].to_numpy(float) * 1e3, s["com_y_m"].to_numpy(float) * 1e3
    ax.plot(x, y, color="#444444", lw=1.0, label="centre of mass")
    td = s[s["touchdown"].to_numpy(bool)]
    ax.scatter(
        td["foot_x_m"] * 1e3,
        td["foot_y_m"] * 1e3,
        marker="x",
        color=Y_COLOUR,
        s=30,
        zorder=3,
        label=f"foot touchdowns ({len(td)})",
    )
    if len(x):
        ax.plot(x[0], y[0], "o", color="#2ca02c", ms=7, label="release", zorder=4)
        ax.plot(
            x[-1], y[-1], "s", color="black", ms=6, label=f"end, t = {s['time_s'].iloc[-1]:.2f} s", zorder=4
        )
        ax_, ay_ = np.concatenate([x, td["foot_x_m"] * 1e3]), np.concatenate([y, td["foot_y_m"] * 1e3])
        span = max(np.ptp(ax_), np.ptp(ay_), 2.0)  # at least +-1 mm, so a hop in place still reads
        cx, cy = 0.5 * (ax_.max() + ax_.min()), 0.5 * (ay_.max() + ay_.min())
        ax.set_xlim(cx - 0.6 * span, cx + 0.6 * span)
        ax.set_ylim(cy - 0.6 * span, cy + 0.6 * span)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"horizontal path (top view)\n{title}", fontsize=9)
    return fig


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
