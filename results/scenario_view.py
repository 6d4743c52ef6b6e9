"""`hopsweep analyse RUN --scenarios`: every selected design under each of its scenarios, for drill-down.

Reads the per-scenario rows (results.scenario_files) of the designs that pass `--where` (a condition on
the robust rows), marks each design's critical scenario (results.robust.ROBUST_SCENARIO), and says per
design which scenarios break it (are infeasible).
"""

from __future__ import annotations

import pandas as pd

from mjx_model.params import Design
from results import constraints as cons
from results import robust, scenario_files
from results.analyse import Run, RunFolderError, apply_where

CRITICAL = "critical"
"""Column of the drill-down: whether the scenario is its design's robust_scenario."""


def has_scenarios(run: Run) -> bool:
    """Whether the run was made with a `scenarios:` section."""
    return robust.COUNT in run.rows.columns


def scenario_rows(run: Run, where: str | None = None) -> pd.DataFrame:
    """The per-scenario rows of the designs whose robust rows pass `where`, by variant and scenario.

    Returns:
      The results table's columns per (variant, scenario), with `critical` after `scenario`.

    Raises:
      RunFolderError: the run has no scenarios, or its scenario rows are missing or not its own.
      FilterError: a bad `where`.
    """
    if not has_scenarios(run):
        raise RunFolderError(
            f"{run.path} was run without scenarios (no `scenarios:` section in its config): there are no "
            "per-scenario rows; drop --scenarios"
        )
    designs = apply_where(run.rows, where)
    per = scenario_files.read(run.path, run.manifest, set(designs["variant"].tolist()))
    if per.empty:
        return per
    per = per.sort_values(["variant", robust.SCENARIO], kind="stable", ignore_index=True)
    critical = designs.set_index("variant")[robust.ROBUST_SCENARIO]
    per.insert(2, CRITICAL, per[robust.SCENARIO].to_numpy() == critical.loc[per["variant"]].to_numpy())
    return per


def compact(run: Run, per: pd.DataFrame) -> pd.DataFrame:
    """The drill-down's columns for a terminal: keys, the fields the scenarios vary, status, feasible,
    the objectives' columns and the margins."""
    varies = [
        f
        for f in Design.field_names()
        if f in per and per.groupby("variant")[f].nunique(dropna=False).max() > 1
    ]
    objectives = [c for c, _ in run.objectives if c in per and c not in varies]
    margins = [cons.margin_name(k) for k in run.constraints if cons.margin_name(k) in per]
    keep = ["variant", robust.SCENARIO, CRITICAL, *varies, "status", "feasible", *objectives, *margins]
    return per[list(dict.fromkeys(keep))]


def breaking_notes(per: pd.DataFrame) -> list[str]:
    """Per design: how many scenarios it meets, and which break it (nominal first)."""
    notes = []
    for variant, g in per.groupby("variant", sort=True):
        bad = g.loc[~g["feasible"].astype(bool), robust.SCENARIO].tolist()
        nominal = bool(g.loc[g[robust.SCENARIO] == robust.NOMINAL, "feasible"].iloc[0])
        what = f"feasible in {len(g) - len(bad)} of {len(g)} scenarios"
        if bad:
            shown = ", ".join(str(s) for s in bad[:12]) + (", ..." if len(bad) > 12 else "")
            what += f"; broken by scenario {shown}"
        notes.append(f"variant {variant}: nominal {'feasible' if nominal else 'infeasible'}, {what}")
    return notes
