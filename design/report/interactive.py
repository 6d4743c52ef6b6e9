"""The report's interactive figures (plotly): the same tables as `figures`, drawn for report.html.

Each function returns a plotly Figure; every point carries a hover label with its design (variant, varied
parameters), its status and its constraint margins. report.md keeps the static matplotlib figures.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from design.report import figures
from design.report.figures import FEASIBLE_COLOUR, REFERENCE_COLOUR, STATUS_COLOURS, label
from results.constraints import format_value
from results.sensitivity import Sensitivity

MAX_POINTS = 3000
"""A scatter shows at most this many designs (a seeded sample beyond): each carries its hover label."""
JITTER = 0.3
"""On a gridded parameter, designs spread over this share of their cell either side of its centre, so
the designs sharing a cell stay apart (the hover label gives the exact values)."""
CROWDED = 20
"""Designs per grid value from which they spread over the whole JITTER; fewer spread less."""
FONT = dict(family="-apple-system, Segoe UI, Roboto, Helvetica Neue, Arial, sans-serif", size=12)
REFERENCE_MARKER = dict(symbol="star", size=16, color=REFERENCE_COLOUR, line=dict(color="black", width=1))
NOT_RUN = "not run"
"""Where the parallel coordinates put a margin that was never computed (the design did not run ok)."""


def hover_text(rows: pd.DataFrame, params: list[str], margins: list[str]) -> list[str]:
    """Per row, its hover label: variant, varied parameters, status and feasibility, then margins."""
    cols = [c for c in (*params, *margins) if c in rows.columns]
    variant = rows["variant"] if "variant" in rows.columns else pd.Series(np.nan, index=rows.index)
    out = []
    for v, status, feasible, *values in zip(
        variant, rows["status"], rows["feasible"], *(rows[c] for c in cols), strict=True
    ):
        head = "reference design" if pd.isna(v) else f"variant {int(v)}"
        lines = [f"<b>{head}</b>"] + [f"{c} = {format_value(x)}" for c, x in zip(cols, values, strict=True)]
        lines.insert(
            1 + len([c for c in cols if c in params]), f"status {status}, feasible {format_value(feasible)}"
        )
        out.append("<br>".join(lines))
    return out


def _layout(fig: go.Figure, title: str, height: int) -> go.Figure:
    """The shared look: `title` as the figure's name for screen readers and exports (the page's
    caption says what it shows), the legend above the plot, plotly's plain white template."""
    fig.update_layout(
        meta=dict(title=title),
        height=height,
        font=FONT,
        template="plotly_white",
        hovermode="closest",
        margin=dict(l=60, r=50, t=40, b=60),
        legend=dict(orientation="h", yanchor="bottom", y=1.01, xanchor="center", x=0.5),
        modebar=dict(orientation="v"),  # down the right edge, clear of the legend above the plot
    )
    return fig


def _sample(rows: pd.DataFrame) -> pd.DataFrame:
    return rows if len(rows) <= MAX_POINTS else rows.sample(MAX_POINTS, random_state=0).sort_index()


def _jittered(values: pd.Series, log: bool, rng: np.random.Generator) -> np.ndarray:
    """A gridded parameter's values spread within their cells (sampled ones as they are)."""
    v = values.to_numpy(dtype=float)
    if values.nunique() > 2 * figures.MAX_BINS:
        return v
    edges, idx, log = figures._axis_bins(values, log)
    t = np.log(edges) if log else edges
    lo, hi = t[idx], t[idx + 1]
    crowd = min(1.0, len(v) / values.nunique() / CROWDED)  # a few designs per value: kept near it
    u = 0.5 + crowd * rng.uniform(-JITTER, JITTER, len(v))
    pos = lo + u * (hi - lo)
    return np.exp(pos) if log else pos


def feasible_region(
    rows: pd.DataFrame,
    labels: pd.Series,
    params: list[str],
    margins: list[str],
    names: dict[str, str],
    log_params: set[str],
    reference: pd.Series | None = None,
) -> go.Figure:
    """Every design over pairs of varied parameters, coloured by what rules it out (or feasible).

    A scatter-plot matrix (its lower half): a box or lasso drawn on one map picks the same designs on
    every other; designs of a gridded parameter spread within their grid cell; a click on a legend entry
    hides that category. One parameter alone: a strip.

    Args:
      rows: the designs.
      labels: per row, "feasible", a status or the binding constraint (analyse.binding_labels).
      params: the varied parameters to pair.
      margins: the margin columns for the hover label.
      names: legend text per label.
      log_params: parameters on log axes.
      reference: the reference design's row (a star), or None.

    Returns:
      The Figure.
    """
    shown = _sample(rows)
    lab = labels.loc[shown.index]
    categories = [
        "feasible",
        *sorted(set(lab) - {"feasible", *STATUS_COLOURS}),
        *[s for s in STATUS_COLOURS if s in set(lab)],
    ]
    colours = figures.category_colours(categories)
    rng = np.random.default_rng(0)
    pos = {p: _jittered(shown[p], p in log_params, rng) for p in params}
    if len(params) == 1:  # a strip: the designs spread over a dummy y
        pos["_strip"] = rng.uniform(0.2, 0.8, len(shown))
        params = [*params, "_strip"]
    text = np.array(hover_text(shown, params, margins), dtype=object)
    fig = go.Figure()
    for cat in categories:
        m = (lab == cat).to_numpy()
        if m.any():
            marker = dict(size=6, color=colours[cat], line=dict(width=0.4, color="white"))
            fig.add_trace(_points(pos, m, params, marker, names.get(cat, cat), text[m]))
    if reference is not None:
        at = {p: np.array([float(reference[p])]) for p in params if p != "_strip"} | {
            "_strip": np.array([0.5])
        }
        ref_text = hover_text(pd.DataFrame([reference]), params, margins)
        fig.add_trace(_points(at, np.array([True]), params, REFERENCE_MARKER, "reference design", ref_text))
    axes = {
        p: _grid_axis(shown[p], p in log_params) | dict(title=dict(text=label(p), font=dict(size=11)))
        for p in params
        if p != "_strip"
    }
    axes["_strip"] = dict(visible=False)
    if len(params) == 2:  # one map: x and y
        fig.update_layout(xaxis=axes[params[0]], yaxis=axes[params[1]])
    else:  # the lower half of a matrix: x axes are the first n-1 parameters, y axes the last n-1
        fig.update_layout({f"xaxis{i + 1 if i else ''}": axes[p] for i, p in enumerate(params[:-1])})
        fig.update_layout({f"yaxis{i + 2}": axes[p] for i, p in enumerate(params[1:])})
    height = 330 if "_strip" in params else 260 * (len(params) - 1) + 200
    fig = _layout(fig, "Feasible region over pairs of design parameters", height)
    fig.update_layout(dragmode="select")
    return fig


def _points(pos: dict, m: np.ndarray, params: list[str], marker: dict, name: str, text) -> go.BaseTraceType:
    """One category's designs: a splom trace over the parameters (a scatter for two)."""
    if len(params) == 2:
        return go.Scatter(
            x=pos[params[0]][m],
            y=pos[params[1]][m],
            mode="markers",
            marker=marker,
            name=name,
            text=text,
            hovertemplate="%{text}<extra></extra>",
        )
    return go.Splom(
        dimensions=[dict(label=label(p), values=pos[p][m]) for p in params],
        showupperhalf=False,
        diagonal=dict(visible=False),
        marker=marker,
        name=name,
        text=text,
        hovertemplate="%{text}<extra></extra>",
    )


def _grid_axis(values: pd.Series, log: bool) -> dict:
    """An axis for a parameter: its own values as ticks where it is a grid; log where it is drawn so."""
    axis: dict = dict(type="log" if log else "linear")
    unique = np.unique(values.dropna().to_numpy(dtype=float))
    if len(unique) <= 2 * figures.MAX_BINS:
        axis |= dict(tickvals=unique, ticktext=[format_value(v) for v in unique])
    return axis


def _reference_trace(
    reference: pd.Series, px: str, py: str, hover: list[str], margins: list[str]
) -> go.Scatter:
    return go.Scatter(
        x=[float(reference[px])],
        y=[float(reference[py])],
        mode="markers",
        marker=REFERENCE_MARKER,
        name="reference design",
        text=hover_text(pd.DataFrame([reference]), hover, margins),
        hovertemplate="%{text}<extra></extra>",
    )


def pareto(
    rows: pd.DataFrame,
    objectives: list[tuple[str, str]],
    front: np.ndarray,
    top: pd.DataFrame,
    params: list[str],
    margins: list[str],
    reference: pd.Series | None = None,
) -> go.Figure:
    """The first two objectives of every design that ran ok, the feasible ones green, the front joined,
    the top designs labelled by rank.

    Args:
      rows: the designs.
      objectives: (column, sense) pairs, at least two.
      front: boolean mask of the Pareto-front rows.
      top: the top designs, best first.
      params: varied parameters (hover label).
      margins: margin columns (hover label).
      reference: the reference design's row (a star), or None.

    Returns:
      The Figure.
    """
    (cx, sx), (cy, sy) = objectives[:2]
    ok = (rows["status"] == "ok").to_numpy()
    feas = rows["feasible"].to_numpy(dtype=bool)
    fig = go.Figure()
    hover = [c for c in dict.fromkeys([*params, cx, cy]) if c in rows.columns]
    for name, m, colour, size in (
        ("infeasible", ok & ~feas, "#bbbbbb", 6),
        ("feasible", feas, FEASIBLE_COLOUR, 8),
    ):
        sub = _sample(rows[m])
        fig.add_trace(
            go.Scatter(
                x=sub[cx],
                y=sub[cy],
                mode="markers",
                marker=dict(size=size, color=colour),
                name=name,
                text=hover_text(sub, hover, margins),
                hovertemplate="%{text}<extra></extra>",
            )
        )
    f = rows[front].sort_values(cx)
    fig.add_trace(
        go.Scatter(
            x=f[cx],
            y=f[cy],
            mode="lines+markers" if len(objectives) == 2 else "markers",
            line=dict(color="#d62728", width=2),
            marker=dict(size=9, color="rgba(0,0,0,0)", line=dict(color="#d62728", width=2)),
            name="Pareto front" + ("" if len(objectives) == 2 else f" (all {len(objectives)} objectives)"),
            text=hover_text(f, hover, margins),
            hovertemplate="%{text}<extra></extra>",
        )
    )
    if len(top):  # ranks whose points coincide share a label, as on the static figure
        groups = figures._rank_groups(rows.loc[ok, [cx, cy]], top, cx, cy)
        fig.add_trace(
            go.Scatter(
                x=[g[1] for g in groups],
                y=[g[2] for g in groups],
                mode="text",
                text=["  " + ", ".join(g[0]) for g in groups],
                textposition="middle right",
                textfont=dict(color="#d62728", size=11),
                showlegend=False,
                hoverinfo="skip",
            )
        )
    if reference is not None:
        fig.add_trace(_reference_trace(reference, cx, cy, hover, margins))
    fig.update_xaxes(title_text=f"{label(cx)}: {sx}")
    fig.update_yaxes(title_text=f"{label(cy)}: {sy}")
    return _layout(fig, "Pareto front of the feasible designs (#n: rank in the table below)", 560)


def parallel(
    rows: pd.DataFrame,
    labels: pd.Series,
    params: list[str],
    margins: list[str],
    log_params: set[str],
) -> go.Figure:
    """Parallel coordinates from the varied parameters to the constraint margins, one line per design,
    coloured by what rules it out; dragging along an axis brushes (keeps the lines in that range).

    Log parameters are drawn as log10 with their values as ticks; a margin that was never computed (the
    design did not run ok) sits at the foot of its axis, at NOT_RUN.

    Args:
      rows: the designs.
      labels: per row, "feasible", a status or the binding constraint.
      params: varied parameters (the first axes).
      margins: margin columns (the next axes).
      log_params: parameters on log axes.

    Returns:
      The Figure.
    """
    categories = [
        "feasible",
        *sorted(set(labels) - {"feasible", *STATUS_COLOURS}),
        *[s for s in STATUS_COLOURS if s in set(labels)],
    ]
    colours = figures.category_colours(categories)
    code = labels.map({c: i for i, c in enumerate(categories)}).to_numpy(dtype=float)
    order = np.argsort(-code, kind="stable")  # feasible last: drawn on top
    rows, code = rows.iloc[order], code[order]
    n = len(categories)
    scale = []
    for i, c in enumerate(categories):  # a stepped scale: each code its own colour
        scale += [[i / n, colours[c]], [(i + 1) / n, colours[c]]]
    dims = [_parameter_axis(rows[p], p in log_params) | {"label": p} for p in params]
    dims += [_margin_axis(rows[m]) | {"label": m} for m in margins if m in rows.columns]
    dims.append(
        dict(
            label="outcome",
            values=code,
            range=[-0.5, n - 0.5],
            tickvals=list(range(n)),
            ticktext=categories,
        )
    )
    fig = go.Figure(
        go.Parcoords(
            line=dict(color=code, colorscale=scale, cmin=0, cmax=n, showscale=False),
            dimensions=dims,
            labelangle=-20,
            labelside="top",
        )
    )
    fig = _layout(fig, "From parameters to margins: every design (drag along an axis to filter)", 560)
    fig.update_layout(margin=dict(l=70, r=70, t=130, b=40))
    return fig


def _parameter_axis(values: pd.Series, log: bool) -> dict:
    v = values.to_numpy(dtype=float)
    if not log:
        return dict(values=v)
    ticks = np.unique(v) if values.nunique() <= 2 * figures.MAX_BINS else _log_ticks(v)
    return dict(values=np.log10(v), tickvals=np.log10(ticks), ticktext=[format_value(t) for t in ticks])


def _log_ticks(v: np.ndarray) -> np.ndarray:
    lo, hi = np.floor(np.log10(v.min())), np.ceil(np.log10(v.max()))
    ticks = np.array([m * 10**e for e in np.arange(lo, hi + 1) for m in (1, 2, 5)])
    return ticks[(ticks >= v.min()) & (ticks <= v.max())]


def _margin_axis(values: pd.Series) -> dict:
    v = values.to_numpy(dtype=float)
    finite = np.isfinite(v)
    if finite.all():
        return dict(values=v)
    if not finite.any():
        return dict(values=np.zeros(len(v)), tickvals=[0], ticktext=[NOT_RUN])
    lo, hi = float(v[finite].min()), float(v[finite].max())
    floor = lo - 0.12 * ((hi - lo) or abs(lo) or 1.0)
    ticks = np.linspace(lo, hi, 5)
    return dict(
        values=np.where(finite, v, floor),
        range=[floor, hi],
        tickvals=[floor, *ticks],
        ticktext=[NOT_RUN, *(format_value(t) for t in ticks)],
    )


def sensitivity(table: pd.DataFrame) -> go.Figure:
    """Spearman rank correlation of each target with each varied parameter (beta in brackets), as a
    heatmap whose cells name both and the number of designs behind them."""
    params = list(dict.fromkeys(table["parameter"]))
    targets = list(dict.fromkeys(table["target"]))
    rho = table.pivot(index="parameter", columns="target", values="spearman_rho").loc[params, targets]
    beta = table.pivot(index="parameter", columns="target", values="src_beta").loc[params, targets]
    n = table.groupby("target")["n"].first()
    over = table.groupby("target")["over"].first() if "over" in table else pd.Series(dtype=object)
    cells = [
        [
            "-" if not np.isfinite(r) else f"{r:+.2f}" + ("" if not np.isfinite(b) else f"<br>({b:+.2f})")
            for r, b in zip(rho.loc[p], beta.loc[p], strict=True)
        ]
        for p in params
    ]
    hover = [
        [
            f"{p} → {t}<br>Spearman rho {format_value(rho.at[p, t])}<br>regression beta "
            f"{format_value(beta.at[p, t])}<br>over {n[t]} designs ({over.get(t, 'ok')})"
            for t in targets
        ]
        for p in params
    ]
    fig = go.Figure(
        go.Heatmap(
            z=rho.to_numpy(dtype=float),
            x=[label(t) for t in targets],
            y=[label(p) for p in params],
            zmin=-1,
            zmax=1,
            colorscale="RdBu_r",
            text=cells,
            texttemplate="%{text}",
            customdata=hover,
            hovertemplate="%{customdata}<extra></extra>",
            colorbar=dict(title=dict(text="Spearman rho", side="right")),
        )
    )
    fig.update_yaxes(autorange="reversed")
    return _layout(fig, "How each metric moves with each parameter", 60 * len(params) + 240)


def global_sensitivity(s: Sensitivity) -> go.Figure:
    """Sobol S1 and ST (or Morris mu* and sigma) per output as bars with their bootstrap intervals,
    failure's first; the hover gives each index and its interval."""
    outputs = list(s.outputs)
    params = list(next(iter(s.outputs.values()))) if outputs else []
    first, second = ("S1", "ST") if s.method == "sobol" else ("mu_star", "sigma")
    titles = [
        f"{ {'failed': 'failure (status not ok)', 'feasible': 'feasibility'}.get(o, label(o)) } "
        f"(kept {s.kept.get(o, 1.0):.0%} of blocks)"
        for o in outputs
    ]
    ncols = min(3, max(len(outputs), 1))
    nrows = -(-len(outputs) // ncols) or 1
    fig = make_subplots(
        nrows, ncols, subplot_titles=titles, horizontal_spacing=0.16, vertical_spacing=0.3 / nrows
    )
    for k, name in enumerate(outputs):
        per = s.outputs[name]
        for index, colour in ((first, "#4c72b0"), (second, "#dd8452")):
            v = [per[p][index] for p in params]
            err = [per[p].get(index + "_conf", 0.0) for p in params]
            fig.add_trace(
                go.Bar(
                    x=v,
                    y=[label(p) for p in params],
                    orientation="h",
                    error_x=dict(type="data", array=err, thickness=1),
                    marker_color=colour,
                    name=index,
                    legendgroup=index,
                    showlegend=k == 0,
                    customdata=err,
                    hovertemplate=f"{name}: %{{y}}<br>{index} %{{x:.3f}} ± %{{customdata:.3f}}"
                    "<extra></extra>",
                ),
                row=k // ncols + 1,
                col=k % ncols + 1,
            )
        fig.update_yaxes(autorange="reversed", row=k // ncols + 1, col=k % ncols + 1)
    fig.update_layout(barmode="group")
    title = "Sobol indices per output" if s.method == "sobol" else "Morris effects per output"
    for a in fig.layout.annotations:
        a.font = dict(size=11)
    return _layout(fig, title, (40 * len(params) + 120) * nrows + 120)
