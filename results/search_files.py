"""Grid and random search results: the feasible set, its Pareto front and the best designs, beside the rows.

Written at the end of `hopsweep run` under `<run>/_search/` (a leading '_': `pandas.read_parquet(run)`
still reads only the sweep's rows), each file atomically, each holding whole sweep rows.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pyarrow as pa

from results import constraints as cons
from results import dataset, layout, step_check
from results.analyse import pareto_mask

FOLDER = layout.SEARCH_DIR
"""Subfolder of a run folder for the search results."""


def pareto_front(rows: pd.DataFrame, objectives: list[cons.Objective]) -> pd.DataFrame:
    """The feasible rows no other feasible row dominates over the objectives (all feasible rows if none)."""
    feasible = rows[rows["feasible"]]
    if not objectives:
        return feasible
    mask = pareto_mask(feasible, [(o.column, o.sense) for o in objectives])
    return feasible[mask]


def best_rows(summary: cons.Summary) -> pd.DataFrame:
    """One row per objective with a feasible best: `objective`, `sense`, then the whole sweep row."""
    out = [
        pd.DataFrame([row]).assign(objective=obj.column, sense=obj.sense)
        for obj, row in summary.best
        if row is not None
    ]
    if not out:
        return pd.DataFrame(columns=["objective", "sense"])
    df = pd.concat(out, ignore_index=True)
    return df[["objective", "sense", *[c for c in df.columns if c not in ("objective", "sense")]]]


def reported_variants(
    rows: pd.DataFrame, objectives: list[cons.Objective], summary: cons.Summary
) -> list[int]:
    """The variants the search files report: the best by each objective, then the Pareto set's."""
    best = [int(row["variant"]) for _, row in summary.best if row is not None]
    return best + [int(v) for v in pareto_front(rows, objectives)["variant"]]


def write(
    folder: str | Path,
    rows: pd.DataFrame,
    objectives: list[cons.Objective],
    summary: cons.Summary,
    checked: pd.DataFrame | None = None,
) -> dict[str, Path]:
    """Write feasible.parquet, pareto.parquet and best.parquet under <folder>/_search/ (and, after a step
    check, step_check.parquet, with a `step_converged` column in pareto and best: null where not re-checked).

    Args:
      folder: the run folder.
      rows: every row of the run (as results.dataset.read_run returns them).
      objectives: the run's objectives.
      summary: cons.summarise of the rows (its best designs).
      checked: the step check's table (results.step_check.compare), or None (no check ran).

    Returns:
      name -> path of each file written.
    """
    out = Path(folder) / FOLDER
    tables = {
        "feasible": rows[rows["feasible"]],
        "pareto": pareto_front(rows, objectives),
        "best": best_rows(summary),
    }
    written = {}
    if checked is None:  # a file left by an earlier session's check is not this one's
        (out / layout.table_name(step_check.TABLE)).unlink(missing_ok=True)
    else:
        written["step_check"] = step_check.write(folder, checked)
        for name in ("pareto", "best"):
            df = tables[name]
            variants = df["variant"] if "variant" in df else pd.Series([], dtype="int64")
            tables[name] = df.assign(step_converged=step_check.converged_column(checked, variants))
    return written | {
        name: dataset.write_table(
            out / layout.table_name(name), pa.Table.from_pandas(df, preserve_index=False)
        )
        for name, df in tables.items()
    }
