"""An Analysis as rich terminal tables, CSV or JSON (the latter two clean on stdout, for scripts)."""

from __future__ import annotations

import io
import json
import math
from typing import Any

import numpy as np
import pandas as pd
from rich.console import Console
from rich.table import Table

from results import constraints as cons
from results.analyse import Analysis
from results.sensitivity import CONF_LEVEL, Sensitivity

TABLES: tuple[str, ...] = ("counts", "best", "constraints", "sensitivity", "rows")
"""Tables one can ask for by name (`--table`); "all" means every one but the raw rows."""
FORMATS: tuple[str, ...] = ("table", "csv", "json")


def tables(a: Analysis) -> dict[str, pd.DataFrame]:
    """Name -> table, for every name in TABLES."""
    return {
        "counts": a.counts,
        "best": a.best,
        "constraints": a.constraints,
        "sensitivity": a.sensitivity,
        "rows": a.rows,
    }


def _json_value(v: Any) -> Any:
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return None if not math.isfinite(float(v)) else float(v)
    return v


def _records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    return [{k: _json_value(v) for k, v in r.items()} for r in frame.to_dict(orient="records")]


def to_json(a: Analysis, table: str = "all") -> str:
    """The analysis as JSON text (NaN as null).

    Args:
      a: the analysis.
      table: one of TABLES, or "all" (every table but the raw rows).

    Returns:
      {run, where, n_rows, notes, <table>: [records], ...}.
    """
    names = [t for t in TABLES if t != "rows"] if table == "all" else [table]
    doc: dict[str, Any] = {"run": str(a.run.path), "where": a.where, "n_rows": len(a.rows), "notes": a.notes}
    doc.update({name: _records(tables(a)[name]) for name in names})
    return json.dumps(doc, indent=2)


def to_csv(a: Analysis, table: str = "rows") -> str:
    """One table as CSV text (NaN as an empty field).

    Args:
      a: the analysis.
      table: one of TABLES.

    Returns:
      The CSV, header first.
    """
    buf = io.StringIO()
    tables(a)[table].to_csv(buf, index=False)
    return buf.getvalue()


_fmt = cons.format_value


def _signed(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:+.2f}"


def _frame_table(frame: pd.DataFrame, title: str, share: tuple[str, ...] = ()) -> Table:
    t = Table(title=title, title_justify="left", header_style="bold")
    for c in frame.columns:
        t.add_column(
            c, justify="right" if pd.api.types.is_numeric_dtype(frame[c]) else "left", overflow="fold"
        )
    for r in frame.itertuples(index=False):
        t.add_row(
            *[
                f"{v:.1%}" if c in share and isinstance(v, float) else _fmt(v)
                for c, v in zip(frame.columns, r, strict=True)
            ]
        )
    return t


def _best_table(best: pd.DataFrame, title: str) -> Table:
    """One column per objective, one row per quantity (objectives side by side read better than wide rows)."""
    t = Table(title=title, title_justify="left", header_style="bold")
    t.add_column("")
    for r in best.itertuples(index=False):
        t.add_column(f"{r.sense} {r.objective}", justify="right", overflow="fold")
    for c in best.columns.drop(["objective", "sense"]):
        t.add_row(c, *[_fmt(v) for v in best[c]])
    return t


def _sensitivity_table(s: pd.DataFrame) -> Table:
    t = Table(
        title="Sensitivities: Spearman rho (standardised regression beta), over 'ok' rows (over all rows "
        "where marked)",
        title_justify="left",
        header_style="bold",
    )
    t.add_column("parameter", overflow="fold")
    targets = list(dict.fromkeys(s["target"]))
    over = s.groupby("target")["over"].first() if "over" in s else {}
    for target in targets:
        t.add_column(
            target + (" (all rows)" if over.get(target) == "all" else ""), justify="right", overflow="fold"
        )
    for p in dict.fromkeys(s["parameter"]):
        cells = []
        for target in targets:
            r = s[(s["parameter"] == p) & (s["target"] == target)].iloc[0]
            cells.append(f"{_signed(r.spearman_rho)} ({_signed(r.src_beta)})")
        t.add_row(p, *cells)
    return t


def print_tables(a: Analysis, console: Console, table: str = "all") -> None:
    """Print the analysis as rich tables.

    Args:
      a: the analysis.
      console: where to print.
      table: one of TABLES, or "all" (every table but the raw rows).
    """
    engine = a.run.manifest.get("engine", "?")
    console.print(
        f"[bold]{a.run.path}[/]  engine {engine}  {len(a.rows)} of {len(a.run.rows)} rows"
        + (f" where {a.where}" if a.where else "")
    )
    for note in a.notes:
        console.print(f"[yellow]note:[/] {note}")
    show = [t for t in TABLES if t != "rows"] if table == "all" else [table]
    titles = {
        "counts": "Rows by status and feasibility",
        "best": "Best design by each objective",
        "constraints": "Constraints (excluded: rows with status ok whose margin is negative or NaN; "
        "sole: rows excluded by this constraint alone; a row that is not ok is excluded by its status)",
        "rows": "Rows",
    }
    for name in show:
        frame = tables(a)[name]
        if name == "sensitivity":
            if frame.empty:
                console.print("No varied parameters: no sensitivities.")
            else:
                console.print(_sensitivity_table(frame))
        elif frame.empty:
            console.print(f"{titles[name]}: none.")
        elif name == "best":
            console.print(_best_table(frame, titles[name]))
        else:
            console.print(_frame_table(frame, titles[name], share=("share", "excluded_share")))


def scenarios_json(run, where: str | None, per: pd.DataFrame, notes: list[str]) -> str:
    """`analyse --scenarios --format json`: {run, where, notes, scenarios: [records]} (NaN as null)."""
    doc = {"run": str(run.path), "where": where, "notes": notes, "scenarios": _records(per)}
    return json.dumps(doc, indent=2)


def print_scenarios(run, where: str | None, per: pd.DataFrame, notes: list[str], console: Console) -> None:
    """`analyse --scenarios`: what breaks each design, then its rows under every scenario."""
    console.print(
        f"[bold]{run.path}[/]  {per['variant'].nunique() if len(per) else 0} designs under their scenarios"
        + (f" where {where}" if where else "")
    )
    for note in notes:
        console.print(note)
    if per.empty:
        console.print("Scenario rows: none.")
        return
    for variant, rows in per.groupby("variant", sort=True):
        for start in range(0, len(rows), SCENARIOS_PER_TABLE):
            console.print(_design_scenarios_table(variant, rows.iloc[start : start + SCENARIOS_PER_TABLE]))


SCENARIOS_PER_TABLE = 4
"""Scenario columns per table: the longest label (a margin's name, about 30 characters) and 4 values of
up to 10 characters (-0.0004123) fit an 80-column terminal."""


def _design_scenarios_table(variant: int, rows: pd.DataFrame) -> Table:
    """One design under its scenarios, transposed (a column per scenario, a row per quantity) so that long
    column names stay readable; the critical scenario (the one the robust row reads) is starred."""
    t = Table(
        title=f"variant {variant} (scenario 0: nominal; *: the scenario its robust row reads)",
        title_justify="left",
        header_style="bold",
    )
    t.add_column("", no_wrap=True)
    for r in rows.itertuples(index=False):
        mark = "*" if r.critical else ""
        t.add_column(f"{r.scenario}{mark}", justify="right", no_wrap=True)
    for c in rows.columns:
        if c in ("variant", "scenario", "critical"):
            continue
        t.add_row(c, *[_fmt(v) for v in rows[c]])
    return t


WIDE_INTERVAL = 0.1
"""A half-width above which indices no longer tell 0 from a small effect: the summary says so."""


def sensitivity_json(s: Sensitivity) -> str:
    """Global indices as JSON: {method, samples, outputs: {COLUMN: {PARAMETER: {index: x}}}, kept, ...}."""
    doc = s.as_dict()
    doc["outputs"] = {
        o: {p: {k: _json_value(v) for k, v in ix.items()} for p, ix in per.items()}
        for o, per in doc["outputs"].items()
    }
    doc["kept"] = {k: _json_value(v) for k, v in doc["kept"].items()}
    doc["success_share"] = _json_value(doc["success_share"])
    return json.dumps(doc, indent=2)


def sensitivity_csv(s: Sensitivity) -> str:
    """One row per (output, parameter), the indices as columns, with each output's kept share."""
    frame = s.table()
    if not frame.empty:
        frame["kept"] = frame["output"].map(s.kept)
    return frame.to_csv(index=False)


def print_sensitivity(s: Sensitivity, console: Console) -> None:
    """One table per output, failure's first: each parameter's indices, largest total effect first."""
    main = ("S1", "ST") if s.method == "sobol" else ("mu_star", "sigma")
    console.print(
        f"[bold]{s.method} sensitivity[/] over {s.samples} "
        f"{'base samples' if s.method == 'sobol' else 'trajectories'}; {s.success_share:.1%} of rows ok; "
        f"intervals at {CONF_LEVEL:.0%} (bootstrap). Metrics are conditional on success: computed from the "
        "blocks whose every row hopped (kept share given per output)."
    )
    for name, per in s.outputs.items():
        order = sorted(per, key=lambda p: -per[p][main[1] if s.method == "sobol" else main[0]])
        t = Table(
            title=f"{name}  (kept {s.kept[name]:.0%} of blocks)", title_justify="left", header_style="bold"
        )
        t.add_column("parameter")
        for k in main:
            t.add_column(k, justify="right")
        for p in order:
            ix = per[p]
            t.add_row(
                p,
                *[
                    f"{ix[k]:.3f} ± {ix[k + '_conf']:.3f}" if k + "_conf" in ix else f"{ix[k]:.3g}"
                    for k in main
                ],
            )
        console.print(t)
    for name, why in s.notes.items():
        console.print(f"[yellow]note:[/] {name}: no indices ({why})")
    widest = max(
        (ix.get(k + "_conf", 0.0) for per in s.outputs.values() for ix in per.values() for k in main),
        default=0,
    )
    if widest > WIDE_INTERVAL:
        console.print(f"[yellow]note:[/] intervals up to ±{widest:.2f}: four times the samples halve them")
