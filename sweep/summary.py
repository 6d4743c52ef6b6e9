"""The end of a sweep: its rows summarised (feasible designs, best per objective) and its feasible set,
Pareto front and best designs written under `<run>/_search/` (what `hopsweep run` prints and leaves).

It reads every row (sweep.estimate counts that memory: END_READ_B_PER_ROW).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from results import constraints as cons
from results import dataset, search_files
from sweep.plan import RunPlan
from sweep.runner import RunResult


@dataclass(frozen=True)
class RunSummary:
    """A finished run's rows counted and summarised, and where its search results went."""

    n_rows: int
    summary: cons.Summary
    search_dir: Path
    """The folder of feasible.parquet, pareto.parquet and best.parquet."""


def summarise(result: RunResult, plan: RunPlan) -> RunSummary:
    """Summarise the rows of a finished run by its plan's constraints and objectives; write `_search/`."""
    rows = dataset.read_run(result.output)
    objectives = list(plan.objectives)
    summary = cons.summarise(rows, list(plan.constraints), objectives)
    written = search_files.write(result.output, rows, objectives, summary)
    return RunSummary(len(rows), summary, written["best"].parent)
