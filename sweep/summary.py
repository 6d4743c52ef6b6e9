"""The end of a sweep: its rows summarised (feasible designs, best per objective), its reported designs and
a sample of the others re-checked at half their step (sweep.step_check; under each of their scenarios in a
run with scenarios), and its feasible set, Pareto
front, best designs and step check written under `<run>/_search/` (what `hopsweep run` prints and leaves).

It reads every row (sweep.estimate counts that memory: END_READ_B_PER_VALUE).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from mjx_model.contract import Engine
from mjx_model.engines import get_engine
from results import constraints as cons
from results import dataset, scenario_files, search_files
from sweep import signals, step_check
from sweep.plan import RunPlan
from sweep.runner import RunResult


@dataclass(frozen=True)
class RunSummary:
    """A finished run's rows counted and summarised, and where its search results went."""

    n_rows: int
    summary: cons.Summary
    search_dir: Path
    """The folder of feasible.parquet, pareto.parquet and best.parquet."""
    step_check: step_check.StepCheck | None = None
    """The step check (None: off, a run with scenarios, or no rows)."""
    step_note: str | None = None
    """The summary's step-check line."""

    def format(self) -> str:
        """The summary's lines (a best design the step check did not settle marked) and the step check's."""
        marks = self.step_check.marks() if self.step_check is not None else {}
        text = cons.format_summary(self.summary, marks)
        return text + (f"\n{self.step_note}" if self.step_note else "")


def _scenario_rows(folder) -> Callable[[set[int]], pd.DataFrame]:
    """The per-scenario rows of the given designs of a run with scenarios (read when the check asks)."""
    manifest = dataset.read_manifest(folder)
    return lambda variants: scenario_files.read(folder, manifest, variants)


def summarise(result: RunResult, plan: RunPlan, engine: Engine | None = None) -> RunSummary:
    """Summarise the rows of a finished run by its plan's constraints and objectives, re-check its reported
    designs and a sample at half their step (unless the plan turns it off), write `_search/` and record the
    check in the manifest.

    Args:
      result: the finished run.
      plan: its plan.
      engine: the engine to re-check with (default get_engine(plan.engine); tests pass a fake one).
    """
    rows = dataset.read_run(result.output)
    objectives, constraints = list(plan.objectives), list(plan.constraints)
    summary = cons.summarise(rows, constraints, objectives)
    check, note = None, None
    if plan.step_check is None:
        entry: dict = {"skipped": "step_check: off"}
    elif rows.empty:
        entry = {"skipped": "no rows"}
    else:
        check = step_check.run(
            rows,
            search_files.reported_variants(rows, objectives, summary),
            plan.step_check,
            plan.seed,
            engine if engine is not None else get_engine(plan.engine),
            plan.controller,
            plan.options,
            constraints,
            objectives,
            pad=plan.engine != "native",
            scenario_rows=None if plan.scenarios is None else _scenario_rows(result.output),
        )
        entry, note = check.manifest_entry(len(rows)), check.line()
    written = search_files.write(
        result.output, rows, objectives, summary, None if check is None else check.table
    )
    manifest = dataset.read_manifest(result.output)
    manifest["step_check"] = result.manifest["step_check"] = entry
    with signals.shielded():
        dataset.write_manifest(result.output, manifest)
    return RunSummary(len(rows), summary, written["best"].parent, check, note)
