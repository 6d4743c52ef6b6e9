"""The report's figures: each function takes tables and returns a matplotlib Figure (built without pyplot)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from mjx_model.thesis import transfer
from results import constraints as cons
from results.sensitivity import Sensitivity

UNITS: tuple[tuple[str, str], ...] = (
    ("_n_s_per_m", "N s/m"),
    ("_n_per_m", "N/m"),
    ("_m_per_s", "m/s"),
    ("_rev_per_s", "rev/s"),
    ("_kg_m2", "kg m²"),
    ("_m_per_m", "m/m"),
    ("_n_m", "N m"),
    ("_kg", "kg"),
    ("_deg", "deg"),
    ("_j", "J"),
    ("_n", "N"),
    ("_s", "s"),
    ("_m", "m"),
    ("_w", "W"),
)
"""Column-name suffixes and the units they name (longest first, so `_n_per_m` wins over `_m`)."""
FEASIBLE_COLOUR = "#2ca02c"
STATUS_COLOURS = {
    cons.RowStatus.DIVERGED: "#222222",
    cons.RowStatus.FELL: "#8c564b",
    cons.RowStatus.TOO_FEW_HOPS: "#aaaaaa",
}
REFERENCE_COLOUR = "#ff00aa"
REFERENCE_MARKER = dict(marker="*", s=260, color=REFERENCE_COLOUR, edgecolors="black", linewidths=0.8)
"""How every figure marks the config's reference design (`report.reference` or `optimise.reference`)."""
LOG_GRID_RATIO = 8.0
"""A grid spread wider than this (max/min) whose steps are more even in log than in linear terms, or
any exactly geometric grid, is drawn on a log axis."""
CONSTRAINT_COLOURS = ("#d62728", "#1f77b4", "#ff7f0e", "#9467bd", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f")
MAX_PAIRS = 9
"""At most this many parameter pairs get a feasible-region map (the most sensitive parameters first)."""
MAX_BINS = 12
"""A sampled (not gridded) parameter is binned into this many intervals on a map."""
REFERENCE_CELL_TEXT_AT = 0.84
"""Height (share of the cell) of the feasible share in the reference's cell: above its star."""


def subplots(nrows: int = 1, ncols: int = 1, *, figsize, layout: str | None = "constrained", **kw):
    """A Figure and its axes, built without pyplot: no global backend or figure registry is touched."""
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(nrows, ncols, **kw)


def frame_cells(
    ax, ex, ey, px: str, py: str | None, logx: bool, logy: bool, xticks=None, yticks=None
) -> None:
    """Limits, scales and labels of a map of cells with edges ex (x) and ey (y); a strip when py is None."""
    if logx:
        _log_scale(ax, "x")
    ax.set_xlim(ex[0], ex[-1])
    if xticks is not None:
        ax.set_xticks(np.arange(len(xticks)), xticks)
    ax.set_xlabel(label(px))
    if py is None:
        ax.set_yticks([])
        return
    if logy:
        _log_scale(ax, "y")
    ax.set_ylim(ey[0], ey[-1])
    if yticks is not None:
        ax.set_yticks(np.arange(len(yticks)), yticks)
    ax.set_ylabel(label(py))


def label(column: str) -> str:
    """Axis label from a column name: words, then the unit in parentheses (`spring k (N/m)`)."""
    for suffix, unit in UNITS:
        if column.endswith(suffix):
            return f"{column[: -len(suffix)].replace('_', ' ')} ({unit})"
    return column.replace("_", " ")


def category_colours(categories: list[str]) -> dict[str, str]:
    """A fixed colour per category: feasible green, statuses greys, constraints from a palette."""
    out, palette = {}, iter(CONSTRAINT_COLOURS)
    for c in categories:
        if c == "feasible":
            out[c] = FEASIBLE_COLOUR
        elif c in STATUS_COLOURS:
            out[c] = STATUS_COLOURS[c]
        else:
            out[c] = next(palette, "#7f7f7f")
    return out


def log_spaced(values: pd.Series | np.ndarray) -> bool:
    """Whether a parameter's values are spread on a log scale: a geometric grid (equal ratios, like
    `logspace` or leads doubling), or a positive grid wider than LOG_GRID_RATIO whose steps are more
    even in log than in linear terms, or positive samples wider than 20x."""
    unique = np.unique(np.asarray(values, dtype=float))
    unique = unique[np.isfinite(unique)]
    if len(unique) < 3 or unique[0] <= 0:
        return False
    ratio = unique[-1] / unique[0]
    if len(unique) > 2 * MAX_BINS:  # samples: only a wide spread says log
        return bool(ratio >= 20.0)
    lin, log = np.diff(unique), np.diff(np.log(unique))
    cv_lin, cv_log = lin.std() / lin.mean(), log.std() / log.mean()
    return bool(cv_log < 0.02 or (ratio >= LOG_GRID_RATIO and cv_log < cv_lin))


def _axis_bins(values: pd.Series, log: bool | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
    """(cell edges, index of each value's cell, log scale?) for one parameter on a map."""
    v = values.to_numpy(dtype=float)
    unique = np.unique(v)
    log = log_spaced(unique) if log is None else bool(log and unique[0] > 0)
    t = np.log(v) if log else v
    tu = np.log(unique) if log else unique
    if len(unique) <= 2 * MAX_BINS:  # a grid: one cell per value, edges half-way between values
        step = np.diff(tu) if len(tu) > 1 else np.array([1.0])
        edges = np.concatenate([[tu[0] - step[0] / 2], (tu[1:] + tu[:-1]) / 2, [tu[-1] + step[-1] / 2]])
        idx = np.searchsorted(tu, t)
    else:
        edges = np.linspace(tu[0], tu[-1], MAX_BINS + 1)
        idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, MAX_BINS - 1)
    return (np.exp(edges) if log else edges), idx, log


def _log_scale(ax, which: str) -> None:
    """A log scale on axis `which` ("x" | "y"), labelled at 1, 2 and 5 per decade as plain numbers."""
    (ax.set_xscale if which == "x" else ax.set_yscale)("log")
    axis = ax.xaxis if which == "x" else ax.yaxis
    axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _mark_reference(ax, x: float, y: float, label: bool = True) -> None:
    """The reference design as a star (labelled in the legend when `label`)."""
    if np.isfinite(x) and np.isfinite(y):
        ax.scatter([x], [y], zorder=6, label="reference design" if label else None, **REFERENCE_MARKER)


def _reference_handle() -> Line2D:
    return Line2D(
        [],
        [],
        marker="*",
        ls="",
        ms=14,
        color=REFERENCE_COLOUR,
        markeredgecolor="black",
        label="reference design",
    )


def feasible_region(
    rows: pd.DataFrame,
    labels: pd.Series,
    params: list[str],
    names: dict[str, str] | None = None,
    log_params: set[str] | None = None,
    reference: pd.Series | None = None,
) -> Figure:
    """Maps over pairs of varied parameters: each cell split by its share of feasible designs.

    Cells hold every design with those two values (the other parameters vary within a cell). The lower
    part of a cell, in proportion to the share of its designs that are feasible, is green; the rest takes
    the colour of what rules its other designs out (the most common binding label among them: a
    constraint or a status). The number in a cell is that share (shown where the cells hold several
    designs).

    Args:
      rows: the designs (with the parameters' columns).
      labels: per row, "feasible", a status or the binding constraint (analyse.binding_labels).
      params: varied parameters; every pair gets a map (up to MAX_PAIRS), one alone a strip.
      names: legend text per label (e.g. a constraint key as its bound).
      log_params: parameters drawn on log axes (default: those `log_spaced` finds).
      reference: the reference design's row, marked with a star, or None.

    Returns:
      The Figure.
    """
    categories = [
        "feasible",
        *sorted(set(labels) - {"feasible", *STATUS_COLOURS}),
        *[s for s in STATUS_COLOURS if s in set(labels)],
    ]
    colours = category_colours(categories)
    code = {c: i for i, c in enumerate(categories)}
    cmap = ListedColormap([colours[c] for c in categories])
    pairs = list(itertools.combinations(params, 2))[:MAX_PAIRS] if len(params) > 1 else [(params[0], None)]
    ncols = min(3, len(pairs))
    nrows = math.ceil(len(pairs) / ncols)
    height = 3.9 * nrows + 1.1 if len(params) > 1 else 3.0  # one parameter: a strip
    fig, axes = subplots(
        nrows,
        ncols,
        figsize=(4.6 * ncols if len(params) > 1 else 7.0, height),
        squeeze=False,
        layout="constrained",
    )
    feasible = (labels == "feasible").to_numpy()
    logs = (
        {p: log_spaced(rows[p]) for p in params}
        if log_params is None
        else {p: p in log_params for p in params}
    )
    shown: set[int] = set()
    for ax, (px, py) in zip(axes.flat, pairs, strict=False):
        shown |= _feasible_map(ax, rows, labels, feasible, px, py, logs, code, cmap, reference)
    for ax in list(axes.flat)[len(pairs) :]:
        ax.set_visible(False)
    present = [c for c in categories if code[c] in shown]
    names = names or {}
    names = {"feasible": "feasible (the share of a cell, from its bottom)", **names}
    handles = [Patch(color=colours[c], label=names.get(c, c)) for c in present]
    if reference is not None:
        handles.append(_reference_handle())
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncols=min(len(handles), ncols),  # a narrow figure: stacked
        fontsize=8,
    )
    fig.suptitle("Feasible region over pairs of design parameters")
    return fig


def _feasible_map(
    ax,
    rows: pd.DataFrame,
    labels: pd.Series,
    feasible: np.ndarray,
    px: str,
    py: str | None,
    logs: dict[str, bool],
    code: dict[str, int],
    cmap: ListedColormap,
    reference: pd.Series | None,
) -> set[int]:
    """One map of `feasible_region` on `ax`: px against py (None: a strip over px). Returns the codes of
    the categories it shows."""
    ex, ix, logx = _axis_bins(rows[px], logs[px])
    if py is None:
        ey, iy, logy = np.array([0.0, 1.0]), np.zeros(len(rows), dtype=int), False
    else:
        ey, iy, logy = _axis_bins(rows[py], logs[py])
    frame = pd.DataFrame({"x": ix, "y": iy, "label": labels.to_numpy(), "ok": feasible})
    grid, share, shown = _cells(frame, ex, ey, code)
    ax.pcolormesh(
        ex,
        ey,
        np.ma.masked_invalid(grid),
        cmap=cmap,
        vmin=-0.5,
        vmax=len(code) - 0.5,
        edgecolors="white",
        linewidth=0.5,
    )
    _feasible_shares(ax, ex, ey, share, logy)
    crowded = grid.shape[0] > 12 or grid.shape[1] > 12
    ref_cell = None
    if reference is not None:
        rx, ry = float(reference[px]), 0.5 if py is None else float(reference[py])
        ref_cell = (int(np.searchsorted(ey, ry) - 1), int(np.searchsorted(ex, rx) - 1))
        _mark_reference(ax, rx, ry, label=False)
    if frame.groupby(["x", "y"]).size().max() > 1 and not crowded:
        _share_numbers(ax, ex, ey, share, logx, logy, ref_cell)
    frame_cells(ax, ex, ey, px, py, logx, logy)
    return shown


def _cells(
    frame: pd.DataFrame, ex: np.ndarray, ey: np.ndarray, code: dict[str, int]
) -> tuple[np.ndarray, np.ndarray, set[int]]:
    """Per cell of a map, the category code of what rules out its other designs (feasible if nothing
    does) and its feasible share (NaN: an empty cell), and the codes shown."""
    grid = np.full((len(ey) - 1, len(ex) - 1), np.nan)
    share = np.full_like(grid, np.nan)
    shown: set[int] = set()
    for (cx, cy), cell in frame.groupby(["x", "y"]):
        share[cy, cx] = cell["ok"].mean()
        failed = cell.loc[~cell["ok"], "label"]
        rest = "feasible" if failed.empty else failed.value_counts().index[0]
        grid[cy, cx] = code[rest]
        shown.add(code[rest])
        if share[cy, cx] > 0:
            shown.add(code["feasible"])
    return grid, share, shown


def _feasible_shares(ax, ex: np.ndarray, ey: np.ndarray, share: np.ndarray, logy: bool) -> None:
    """Each cell's feasible share as a green bar from its bottom."""
    for cy, cx in zip(*np.nonzero(share > 0), strict=True):
        y0, y1 = ey[cy], ey[cy + 1]
        top = y0 * (y1 / y0) ** share[cy, cx] if logy else y0 + share[cy, cx] * (y1 - y0)
        ax.add_patch(
            Rectangle(
                (ex[cx], y0),
                ex[cx + 1] - ex[cx],
                top - y0,
                facecolor=FEASIBLE_COLOUR,
                edgecolor="white",
                linewidth=0.5,
                zorder=2,
            )
        )


def _share_numbers(
    ax,
    ex: np.ndarray,
    ey: np.ndarray,
    share: np.ndarray,
    logx: bool,
    logy: bool,
    ref_cell: tuple[int, int] | None = None,
) -> None:
    """Each non-empty cell's feasible share as a percentage at its centre; in the reference's cell
    (row, column) near its top, clear of the star."""
    for cy, cx in zip(*np.nonzero(np.isfinite(share)), strict=True):
        xc = math.sqrt(ex[cx] * ex[cx + 1]) if logx else (ex[cx] + ex[cx + 1]) / 2
        f = REFERENCE_CELL_TEXT_AT if (cy, cx) == ref_cell else 0.5
        yc = ey[cy] * (ey[cy + 1] / ey[cy]) ** f if logy else ey[cy] + f * (ey[cy + 1] - ey[cy])
        ax.text(
            xc,
            yc,
            f"{share[cy, cx]:.0%}",
            ha="center",
            va="center",
            fontsize=7,
            zorder=3,
            color="white" if share[cy, cx] == 0 else "black",
            bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.6)
            if 0 < share[cy, cx] < 1
            else None,
        )


def pareto(
    rows: pd.DataFrame,
    objectives: list[tuple[str, str]],
    front: np.ndarray,
    top: pd.DataFrame,
    reference: pd.Series | None = None,
) -> Figure:
    """The first two objectives of every 'ok' design, the feasible ones coloured, the front joined.

    With one objective: its distribution over feasible and infeasible designs, the best marked. Top
    designs are numbered by rank; ranks whose points print on top of each other share one label.

    Args:
      rows: the designs.
      objectives: (column, sense) pairs, at least one.
      front: boolean mask of the Pareto-front rows.
      top: the top designs, best first (numbered on the plot).
      reference: the reference design's row (a star), or None.

    Returns:
      The Figure.
    """
    ok = rows["status"] == cons.RowStatus.OK
    feas = rows["feasible"].to_numpy(dtype=bool)
    if len(objectives) == 1:
        return _objective_histogram(rows, ok, objectives[0], top, reference)
    (cx, sx), (cy, sy) = objectives[:2]
    fig, ax = subplots(figsize=(8, 5.6), layout="constrained")
    _designs_scatter(fig, ax, rows, ok, feas, objectives)
    f = rows[front].sort_values(cx)
    if len(objectives) == 2:
        ax.plot(f[cx], f[cy], "-o", color="#d62728", ms=5, lw=1.5, label="Pareto front", zorder=3)
    else:  # the front over every objective is not a line in these two
        ax.scatter(
            f[cx],
            f[cy],
            s=46,
            facecolors="none",
            edgecolors="#d62728",
            linewidths=1.5,
            zorder=3,
            label=f"Pareto front (all {len(objectives)} objectives)",
        )
    if reference is not None:
        _mark_reference(ax, float(reference[cx]), float(reference[cy]))
    for names, x, y in _rank_groups(rows.loc[ok, [cx, cy]], top, cx, cy):
        ax.annotate(
            ", ".join(names),
            (x, y),
            textcoords="offset points",
            xytext=(7, -12),
            fontsize=8,
            color="#d62728",
            weight="bold",
            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.75),
            zorder=5,
        )
    ax.set_xlabel(f"{label(cx)}: {sx}")
    ax.set_ylabel(f"{label(cy)}: {sy}")
    fig.legend(loc="outside lower center", ncols=4, fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title("Pareto front of the feasible designs (#n: rank in the table below)")
    return fig


def _objective_histogram(
    rows: pd.DataFrame, ok: pd.Series, objective: tuple[str, str], top: pd.DataFrame, reference
) -> Figure:
    """`pareto` with one objective: its distribution over feasible and infeasible designs, the best marked."""
    col, sense = objective
    fig, ax = subplots(figsize=(7, 4.4), layout="constrained")
    values = [rows.loc[ok & ~rows["feasible"], col].dropna(), rows.loc[rows["feasible"], col].dropna()]
    ax.hist(
        values,
        bins=30,
        stacked=True,
        color=["#bbbbbb", FEASIBLE_COLOUR],
        label=["infeasible", "feasible"],
    )
    if len(top):
        ax.axvline(top[col].iloc[0], color="#d62728", lw=2, label=f"best ({sense})")
    if reference is not None and np.isfinite(reference[col]):
        ax.axvline(reference[col], color=REFERENCE_COLOUR, lw=2, ls="--", label="reference design")
    ax.set_xlabel(label(col))
    ax.set_ylabel("designs")
    fig.legend(loc="outside lower center", ncols=4, fontsize=8)
    ax.set_title(f"Objective: {sense} {label(col)}")
    return fig


def _designs_scatter(
    fig: Figure, ax, rows: pd.DataFrame, ok: pd.Series, feas: np.ndarray, objectives: list[tuple[str, str]]
) -> None:
    """The 'ok' designs over the first two objectives: infeasible grey, feasible green (coloured by the
    third objective where there is one)."""
    (cx, _), (cy, _) = objectives[:2]
    ax.scatter(
        rows.loc[ok & ~rows["feasible"], cx],
        rows.loc[ok & ~rows["feasible"], cy],
        s=10,
        color="#bbbbbb",
        label="infeasible",
        zorder=1,
    )
    if len(objectives) > 2:
        cz = objectives[2][0]
        sc = ax.scatter(
            rows.loc[feas, cx],
            rows.loc[feas, cy],
            s=16,
            c=rows.loc[feas, cz],
            cmap="viridis",
            label="feasible",
            zorder=2,
        )
        fig.colorbar(sc, ax=ax, label=label(cz))
    else:
        ax.scatter(
            rows.loc[feas, cx], rows.loc[feas, cy], s=16, color=FEASIBLE_COLOUR, label="feasible", zorder=2
        )


def _rank_groups(ok_rows: pd.DataFrame, top: pd.DataFrame, cx: str, cy: str) -> list[list]:
    """[rank labels, x, y] per group of the top designs: a rank joins the first group within 3% of the
    'ok' designs' span (`ok_rows`) in both objectives, else starts a group of its own."""
    shown = ok_rows.replace([np.inf, -np.inf], np.nan).dropna()
    sx_span = float(np.ptp(shown[cx])) if len(shown) else 1.0
    sy_span = float(np.ptp(shown[cy])) if len(shown) else 1.0
    groups: list[list] = []
    for rank, (_, r) in enumerate(top.iterrows(), start=1):
        x, y = float(r[cx]), float(r[cy])
        for g in groups:
            if abs(x - g[1]) <= 0.03 * (sx_span or 1.0) and abs(y - g[2]) <= 0.03 * (sy_span or 1.0):
                g[0].append(f"#{rank}")
                break
        else:
            groups.append([[f"#{rank}"], x, y])
    return groups


def sensitivity(table: pd.DataFrame) -> Figure:
    """Spearman rank correlation of each target metric with each varied parameter (beta in brackets).

    Args:
      table: analyse.sensitivities' long table.

    Returns:
      The Figure.
    """
    params = list(dict.fromkeys(table["parameter"]))
    targets = list(dict.fromkeys(table["target"]))
    rho = table.pivot(index="parameter", columns="target", values="spearman_rho").loc[params, targets]
    beta = table.pivot(index="parameter", columns="target", values="src_beta").loc[params, targets]
    fig, ax = subplots(figsize=(1.7 * len(targets) + 3.2, 0.55 * len(params) + 1.8), layout="constrained")
    im = ax.imshow(rho.to_numpy(dtype=float), cmap="RdBu_r", vmin=-1, vmax=1, aspect="auto")
    for i, j in itertools.product(range(len(params)), range(len(targets))):
        r, b = rho.iat[i, j], beta.iat[i, j]
        text = "-" if not np.isfinite(r) else f"{r:+.2f}" + ("" if not np.isfinite(b) else f"\n({b:+.2f})")
        ax.text(
            j,
            i,
            text,
            ha="center",
            va="center",
            fontsize=8,
            color="white" if np.isfinite(r) and abs(r) > 0.6 else "black",
        )
    n = table.groupby("target")["n"].first()
    over = table.groupby("target")["over"].first() if "over" in table else pd.Series(dtype=object)
    ax.set_xticks(
        range(len(targets)),
        [f"{label(t)}\n{n[t]} designs" + (" (all)" if over.get(t) == "all" else " (ok)") for t in targets],
        rotation=20,
        ha="right",
    )
    ax.set_yticks(range(len(params)), [label(p) for p in params])
    fig.colorbar(im, ax=ax, label="Spearman rank correlation")
    ax.set_title(
        "How each metric moves with each parameter\n(rank correlation; standardised regression "
        "coefficient in brackets; over the ok designs, or all)",
        fontsize=10,
    )
    return fig


def trajectories(
    series: pd.DataFrame,
    titles: list[str],
    suptitle: str = "Hop trajectories of the top designs (native MuJoCo, every timestep)",
) -> Figure:
    """Height against time of each re-simulated design (as thesis figures 7.3, 7.6, 7.10, 7.13).

    Args:
      series: trajectory.Trajectories.series of one or more designs.
      titles: one title per design, in order.
      suptitle: the figure's title.

    Returns:
      The Figure, one panel per design, contact shaded.
    """
    designs = list(dict.fromkeys(series["design"]))
    fig, axes = subplots(
        len(designs),
        1,
        figsize=(9, 2.6 * len(designs) + 0.6),
        sharex=True,
        squeeze=False,
        layout="constrained",
    )
    for ax, i, title in zip(axes[:, 0], designs, titles, strict=True):
        s = series[series["design"] == i]
        t = s["time_s"].to_numpy()
        ax.plot(t, s["base_height_m"], color="#1f77b4", lw=1.4, label="base height")
        ax.plot(t, s["foot_clearance_m"], color="#ff7f0e", lw=1.4, label="foot clearance")
        ax.fill_between(
            t,
            0,
            1,
            where=s["foot_on_ground"].to_numpy(),
            transform=ax.get_xaxis_transform(),
            color="#2ca02c",
            alpha=0.12,
            lw=0,
            label="foot on the ground",
        )
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_ylabel("height (m)")
        ax.set_title(title, fontsize=10, loc="left")
        ax.grid(alpha=0.3)
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncols=3, fontsize=8)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(suptitle)
    return fig


def actuation(series: pd.DataFrame, rated_force_n: float, title: str) -> Figure:
    """Spring compression, actuator command and extension, and actuator force of one design over time.

    Args:
      series: the design's rows of trajectory.Trajectories.series.
      rated_force_n: one actuator's force limit (drawn at +-).
      title: the figure's title.

    Returns:
      The Figure.
    """
    t = series["time_s"].to_numpy()
    fig, (a1, a2) = subplots(2, 1, figsize=(10, 5.2), sharex=True, layout="constrained")
    for ax in (a1, a2):
        ax.fill_between(
            t,
            0,
            1,
            where=series["foot_on_ground"].to_numpy(),
            transform=ax.get_xaxis_transform(),
            color="#2ca02c",
            alpha=0.12,
            lw=0,
            label="foot on the ground",
        )
        ax.grid(alpha=0.3)
    a1.plot(t, 1e3 * series["spring_compression_m"], color="#1f77b4", label="spring compression")
    a1.plot(t, 1e3 * series["actuator_command_m"], color="#d62728", ls="--", label="actuator command")
    a1.plot(t, 1e3 * series["actuator_extension_m"], color="#ff7f0e", label="actuator extension")
    a1.set_ylabel("length (mm)")
    a1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    a2.plot(t, series["actuator_force_n"], color="#9467bd", label="actuator force (mean of three)")
    a2.axhline(rated_force_n, color="black", ls=":", label="rated force")
    a2.axhline(-rated_force_n, color="black", ls=":")
    a2.set_ylabel("force (N)")
    a2.set_xlabel("time (s)")
    a2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle(title)
    return fig


def energy_budget(hops: pd.DataFrame, estimate_j: float | None, title: str) -> Figure:
    """Per hop: actuator work in (up), each loss out (down, stacked), the net change and the residual.

    Args:
      hops: one design's rows of trajectory.Trajectories.hops.
      estimate_j: the thesis's 1/2 k x^2 (drawn as a line), or None.
      title: the figure's title.

    Returns:
      The Figure.
    """
    h = hops[np.isfinite(hops["delta_energy_j"])]
    x = h["hop"].to_numpy() + 1
    fig, ax = subplots(figsize=(9, 5.0), layout="constrained")
    w = 0.38
    ax.bar(x - w / 2, h["work_j"], w, color="#1f77b4", label="actuator work in")
    bottom = np.zeros(len(h))
    losses = (
        ("damping_j", "#ff7f0e", "damping"),
        ("contact_j", "#d62728", "contact (impact)"),
        ("stop_j", "#9467bd", "mechanical stop"),
        ("friction_j", "#8c564b", "dry friction"),
    )
    for col, colour, name in losses:
        ax.bar(x + w / 2, -h[col], w, bottom=bottom, color=colour, label=f"{name} loss")
        bottom -= h[col].to_numpy()
    ax.plot(x, h["delta_energy_j"], "kD", ms=6, label="net change of energy")
    ax.bar(x, h["residual_j"], 0.12, color="#7f7f7f", label="residual (balance error)")
    if estimate_j is not None and np.isfinite(estimate_j):
        ax.axhline(estimate_j, color="#1f77b4", ls="--", lw=1, label="thesis estimate ½ k x² (6.2)")
    ax.axhline(0, color="black", lw=0.6)
    # each bar's foot is a sticky edge: the empty friction bar at a stack's foot would pin the axis there
    ax.use_sticky_edges = False
    ax.margins(y=0.06)
    ax.set_xlabel("hop (touchdown to touchdown)")
    ax.set_ylabel("energy per hop (J)")
    ax.set_xticks(x)
    ax.set_xlim(x.min() - 1.0, x.max() + 1.0)
    fig.legend(fontsize=8, ncols=4, loc="outside lower center")
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(title)
    return fig


def pitch_problem(
    rows: pd.DataFrame, bars: dict[str, pd.Series], reference: pd.Series | None = None
) -> Figure:
    """The thesis's ½ k x² estimate (6.2) against the simulated actuator work per stance and the energy
    lost per hop, over every 'ok' design; bars for a few named designs (the reference, the best).

    Args:
      rows: the designs.
      bars: title -> design row, drawn as groups of bars (none: no bar panel).
      reference: the reference design's row (a star on the scatter), or None.

    Returns:
      The Figure (a note in place of the points when no 'ok' design has a work value).
    """
    ok = rows[(rows["status"] == cons.RowStatus.OK) & np.isfinite(rows["actuator_work_per_stance_j"])]
    fig, (a1, a2) = subplots(
        1, 2, figsize=(11.5, 5.4), layout="constrained", gridspec_kw={"width_ratios": [1.5, 1]}
    )
    feas = ok["feasible"].to_numpy(dtype=bool)
    est = ok["thesis_energy_estimate_j"]
    a1.scatter(
        est[~feas],
        ok.loc[~feas, "actuator_work_per_stance_j"],
        s=12,
        color="#bbbbbb",
        label="work per stance, infeasible",
    )
    a1.scatter(
        est[feas],
        ok.loc[feas, "actuator_work_per_stance_j"],
        s=14,
        color=FEASIBLE_COLOUR,
        label="work per stance, feasible",
    )
    a1.scatter(est, ok["energy_loss_per_hop_j"], s=10, marker="x", color="#d62728", label="loss per hop")
    finite = est[np.isfinite(est)].to_numpy()
    lo = min(float(finite.min()), 0.0) if len(finite) else 0.0
    hi = float(finite.max()) if len(finite) else 1.0
    span = np.linspace(lo, hi * 1.05 if hi > 0 else 1.0, 2)
    a1.plot(span, span, "k--", lw=1, label="simulated = estimate")
    if reference is not None:
        x = float(reference["thesis_energy_estimate_j"])
        _mark_reference(a1, x, float(reference["actuator_work_per_stance_j"]))
        a1.scatter(
            [x],
            [float(reference["energy_loss_per_hop_j"])],
            marker="X",
            s=90,
            color=REFERENCE_COLOUR,
            edgecolors="black",
            linewidths=0.8,
            zorder=6,
            label="reference design: loss per hop",
        )
    if ok.empty:
        a1.text(0.5, 0.5, "no design ran with status ok", ha="center", va="center", transform=a1.transAxes)
    ys = ok[["actuator_work_per_stance_j", "energy_loss_per_hop_j"]].to_numpy(dtype=float)
    if (
        len(finite)
        and finite.min() > 0
        and finite.max() / finite.min() >= 20
        and (ys[np.isfinite(ys)] > 0).all()
    ):
        _log_scale(a1, "x")  # the estimate spans decades: log axes keep the small designs apart
        _log_scale(a1, "y")
    a1.set_xlabel("thesis estimate ½ k x² (J)")
    a1.set_ylabel("simulated energy (J)")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.13), ncols=2)
    a1.set_title("Estimate vs simulation, every design", fontsize=10)
    if bars:
        names = ["½ k x²\n(thesis 6.2)", "actuator work\nper stance", "energy lost\nper hop"]
        keys = ["thesis_energy_estimate_j", "actuator_work_per_stance_j", "energy_loss_per_hop_j"]
        width = 0.8 / len(bars)
        x = np.arange(len(names))
        colours = ["#1f77b4", "#7f7f7f", "#ff7f0e", "#17becf"]
        for i, (title, row) in enumerate(bars.items()):
            colour = REFERENCE_COLOUR if title.startswith("reference") else colours[i % len(colours)]
            values = [float(row[k]) for k in keys]
            b = a2.bar(x + (i - (len(bars) - 1) / 2) * width, values, width, label=title, color=colour)
            a2.bar_label(b, fmt="%.3g", fontsize=7)
        a2.set_xticks(x, names, fontsize=8)
        a2.axhline(0, color="black", lw=0.6)
        a2.set_ylabel("energy (J)")
        a2.set_title("Energy per hop of the named designs", fontsize=10)
        a2.grid(alpha=0.3, axis="y")
        a2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.13))
    else:
        a2.set_visible(False)
    fig.suptitle("The pitch problem: is ½ k x² the energy the actuator puts in?")
    return fig


def time_to_fall(
    rows: pd.DataFrame,
    params: list[str],
    duration_s: float,
    log_params: set[str] | None = None,
    reference: pd.Series | None = None,
) -> Figure:
    """How long each design lasted (end_time_s) and how far it tilted, against each varied parameter.

    A design that ran to the end is drawn at the run's duration, hollow: it lasted at least that long.

    Args:
      rows: the designs (status, end_time_s, max_tilt_deg and the parameters).
      params: the varied parameters (a column of panels each; the first 6).
      duration_s: the simulated time.
      log_params: parameters drawn on log axes (default: those `log_spaced` finds).
      reference: the reference design's row (a star), or None.

    Returns:
      The Figure: time to fall on top, the largest tilt below (where it varies).
    """
    params = params[:6]
    tilt = "max_tilt_deg" in rows and rows["max_tilt_deg"].nunique(dropna=True) > 1
    shown = ["end_time_s", *(["max_tilt_deg"] if tilt else [])]
    ncols = max(len(params), 1)
    fig, axes = subplots(
        len(shown),
        ncols,
        figsize=(3.6 * ncols + 1.2, 3.0 * len(shown) + 1.0),
        squeeze=False,
        sharey="row",
        layout="constrained",
    )
    end = rows["end_time_s"].fillna(duration_s)
    ran = rows["end_time_s"].isna().to_numpy()
    statuses = list(dict.fromkeys(rows["status"]))
    colours = {st: STATUS_COLOURS.get(st, FEASIBLE_COLOUR) for st in statuses}
    logs = (
        {p: log_spaced(rows[p]) for p in params}
        if log_params is None
        else {p: p in log_params for p in params}
    )
    for j, p in enumerate(params or [None]):
        x = rows[p] if p is not None else pd.Series(np.zeros(len(rows)), index=rows.index)
        for i, m in enumerate(shown):
            ax = axes[i, j]
            y = end if m == "end_time_s" else rows[m]
            for st in statuses:
                sel = (rows["status"] == st).to_numpy()
                ax.scatter(x[sel & ~ran], y[sel & ~ran], s=22, color=colours[st], label=st, alpha=0.8)
                ax.scatter(
                    x[sel & ran],
                    y[sel & ran],
                    s=26,
                    facecolors="none",
                    edgecolors=colours[st],
                    label=f"{st} (ran to the end)",
                )
            if reference is not None and p is not None:
                value = float(reference[m])
                _mark_reference(ax, float(reference[p]), duration_s if not np.isfinite(value) else value)
            if m == "end_time_s":
                ax.axhline(duration_s, color="black", ls=":", lw=1)
            if p is not None and logs[p]:
                _log_scale(ax, "x")
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel("time to fall or diverge (s)" if m == "end_time_s" else label(m))
            if i == len(shown) - 1:
                ax.set_xlabel(label(p) if p is not None else "")
    handles, names = axes[0, 0].get_legend_handles_labels()
    unique = {n: h for n, h in zip(names, handles, strict=True) if len(getattr(h, "get_offsets", list)())}
    fig.legend(
        list(unique.values()), list(unique), loc="outside lower center", ncols=min(len(unique), 4), fontsize=8
    )
    fig.suptitle(f"How long each design lasted (dotted: the simulated {duration_s:g} s)")
    return fig


def bode(
    mass_kg: float = 50.0, damping_n_s_per_m: float = 500.0, stiffness_n_per_m: float = 1000.0
) -> Figure:
    """Bode plot of the thesis's transfer function (7.8), H(s) = 1 / (M s² + c s + k) (figure 7.7), from
    mjx_model.thesis.transfer (the one definition of it).

    Args:
      mass_kg, damping_n_s_per_m, stiffness_n_per_m: M, c, k (the thesis's by default).

    Returns:
      The Figure: magnitude and phase, poles marked.
    """
    w = np.logspace(-2, 3, 600)
    h = transfer.SecondOrder(mass_kg, damping_n_s_per_m, stiffness_n_per_m)
    response = transfer.bode(h, w)
    poles = np.sort(np.abs(np.asarray(transfer.poles_rad_per_s(h))))
    phase = np.degrees(np.unwrap(np.radians(np.asarray(response.phase_deg))))
    fig, (a1, a2) = subplots(2, 1, figsize=(8, 5.6), sharex=True, layout="constrained")
    a1.semilogx(w, np.asarray(response.magnitude_db), color="#1f77b4")
    a1.set_ylabel("magnitude (dB)")
    a2.semilogx(w, phase, color="#1f77b4")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (rad/s)")
    a2.set_yticks([0, -45, -90, -135, -180])
    for ax in (a1, a2):
        for p in poles:
            ax.axvline(p, color="#d62728", ls=":", lw=1)
        ax.grid(alpha=0.3, which="both")
    a1.annotate(
        f"poles at -{poles[0]:.2f} and -{poles[1]:.2f} rad/s",
        xy=(poles[1], 0.92),
        xycoords=("data", "axes fraction"),
        xytext=(6, 0),
        textcoords="offset points",
        color="#d62728",
        va="top",
        fontsize=9,
    )
    fig.suptitle(
        f"Thesis transfer function (7.8): H(s) = 1 / ({mass_kg:g} s² + {damping_n_s_per_m:g} s + "
        f"{stiffness_n_per_m:g})"
    )
    return fig


def global_sensitivity(s: Sensitivity) -> Figure:
    """Sobol indices (S1 and ST) or Morris effects (mu_star, sigma) per output, failure's first, with the
    bootstrap intervals as error bars."""
    outputs = list(s.outputs)
    params = list(next(iter(s.outputs.values()))) if outputs else []
    first, second = ("S1", "ST") if s.method == "sobol" else ("mu_star", "sigma")
    cols = min(3, max(len(outputs), 1))
    rows = -(-len(outputs) // cols) or 1
    fig, axes = subplots(
        rows,
        cols,
        figsize=(4.2 * cols, 0.42 * len(params) * rows + 1.6 * rows),
        layout="constrained",
        squeeze=False,
    )
    y = np.arange(len(params))
    for ax, name in zip(axes.flat, outputs, strict=False):
        per = s.outputs[name]
        for k, dy, colour in ((first, -0.2, "#4c72b0"), (second, 0.2, "#dd8452")):
            v = np.array([per[p][k] for p in params])
            err = np.array([per[p].get(k + "_conf", 0.0) for p in params])
            ax.barh(
                y + dy, v, height=0.38, xerr=err, color=colour, label=k, error_kw={"lw": 0.8, "capsize": 2}
            )
        ax.set_yticks(y, [label(p) for p in params], fontsize=8)
        ax.invert_yaxis()
        ax.axvline(0, color="0.3", lw=0.6)
        if s.method == "sobol":
            ax.set_xlim(-0.1, 1.1)
        title = {"failed": "failure (status not ok)", "feasible": "feasibility"}.get(name, label(name))
        ax.set_title(f"{title}\n(kept {s.kept[name]:.0%} of blocks)", fontsize=9)
        ax.tick_params(axis="x", labelsize=8)
    for ax in list(axes.flat)[len(outputs) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8, loc="lower right")
    return fig
