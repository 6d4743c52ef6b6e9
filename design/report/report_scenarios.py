"""The report's "Margins across scenarios" section: for the top designs, each constraint's margin under
every scenario beside its nominal and robust values (a run with a `scenarios:` section only)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from design.report import figures
from design.report.document import Document
from results import constraints as cons
from results import robust, scenario_files
from results.analyse import Run

SPREAD_QUANTILES = (0.1, 0.5, 0.9)
"""The quantiles of each margin over the scenarios that the table lists beside the worst and best."""


def spread_table(run: Run, top: pd.DataFrame, per: pd.DataFrame) -> pd.DataFrame:
    """Per top design and constraint: nominal, robust, worst, quantiles and best margin over the scenarios,
    and how many scenarios miss it."""
    out = []
    for rank, (_, row) in enumerate(top.iterrows(), start=1):
        mine = per[per["variant"] == row["variant"]]
        for key in run.constraints:
            name = cons.margin_name(key)
            m = mine[name].to_numpy(dtype=np.float64)
            finite = m[np.isfinite(m)]
            q = (
                np.quantile(finite, SPREAD_QUANTILES)
                if finite.size
                else np.full(len(SPREAD_QUANTILES), np.nan)
            )
            out.append(
                {
                    "rank": f"#{rank}",
                    "variant": int(row["variant"]),
                    "constraint": key,
                    "nominal": row[robust.nominal_name(name)],
                    "robust": row[name],
                    "worst": float(finite.min()) if finite.size else np.nan,
                    **{f"q{int(p * 100)}": v for p, v in zip(SPREAD_QUANTILES, q, strict=True)},
                    "best": float(finite.max()) if finite.size else np.nan,
                    "scenarios_missed": int((~(m >= 0.0)).sum()),
                }
            )
    return pd.DataFrame(out)


def spread_figure(run: Run, top: pd.DataFrame, per: pd.DataFrame) -> Figure:
    """One panel per constraint: each top design's margins over its scenarios (dots), nominal (diamond)
    and robust value (bar), against the bound (0)."""
    keys = list(run.constraints)
    fig, axes = figures.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.2), squeeze=False)
    for ax, key in zip(axes[0], keys, strict=True):
        name = cons.margin_name(key)
        for i, (_, row) in enumerate(top.iterrows()):
            m = per.loc[per["variant"] == row["variant"], name].to_numpy(dtype=np.float64)
            jitter = np.linspace(-0.15, 0.15, len(m)) if len(m) > 1 else np.zeros(1)
            ax.scatter(i + jitter, m, s=10, color="tab:blue", alpha=0.6, label="scenario" if i == 0 else None)
            ax.scatter(
                i,
                row[robust.nominal_name(name)],
                marker="D",
                color="black",
                s=24,
                label="nominal" if i == 0 else None,
            )
            ax.hlines(row[name], i - 0.3, i + 0.3, color="tab:red", label="robust" if i == 0 else None)
        ax.axhline(0.0, color="grey", lw=0.8, ls="--")
        ax.set_xticks(range(len(top)), [f"#{i}" for i in range(1, len(top) + 1)])
        ax.set_title(figures.label(name), fontsize=9)
        ax.set_xlabel("top design")
    axes[0][0].legend(fontsize=7, loc="best")
    return fig


def section(doc: Document, run: Run, top: pd.DataFrame) -> None:
    """The section, or nothing for a run without scenarios (or without constraints or top designs)."""
    if robust.COUNT not in run.rows.columns or not run.constraints or top.empty:
        return
    per = scenario_files.read(run.path, run.manifest, set(top["variant"].tolist()))
    s = int(top[robust.COUNT].iloc[0])
    cfg = run.config.get("scenarios") or {}
    q = float((cfg.get("robust") or {}).get("quantile", 0.0))
    judged = "the worst case" if q == 0 else f"the {robust.order_rank(q, s)}-th worst (quantile {q:g})"
    doc.heading("Margins across scenarios")
    doc.text(
        f"Every design ran under {s} scenarios (scenario 0 the nominal one) and is judged by {judged} of "
        "each margin, never by a better value than its nominal one. For the top designs, each constraint's "
        "margin in every scenario; `hopsweep analyse RUN --scenarios` lists the rows."
    )
    doc.figure(
        "scenario-margins",
        spread_figure(run, top, per),
        "Margins of the top designs over their scenarios (dots), the nominal margin (diamond) and the "
        "robust one (bar); below the dashed line a scenario misses the constraint.",
    )
    doc.table(spread_table(run, top, per))
