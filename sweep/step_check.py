"""The step check of a finished run: its reported designs and a seeded sample of the others simulated
again at half their step, with the run's engine, controller and options, and compared
(results.step_check) so that a verdict that depends on the step is flagged, not reported as settled.

Rows are grouped by their step (under `timestep_s: auto` each row has its own); each group runs at a fixed
half step (auto off), in batches padded to one size, so each step compiles once.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from design.settings import StepCheckSpec
from mjx_model import timestep
from mjx_model.contract import Engine, EngineOptions
from mjx_model.controller import Controller
from mjx_model.params import Design
from results import constraints as cons
from results import step_check, table

MAX_BATCH = 256
"""The most rows per engine call: a bigger check runs as several calls of this size."""


@dataclass(frozen=True)
class StepCheck:
    """A run's step check: the table (results.step_check.compare), what it took, and how it was drawn."""

    table: pd.DataFrame
    spec: StepCheckSpec
    seed: int
    wall_s: float
    batch_rows: int | None
    """The size every engine call was padded to (None: not padded)."""

    engine_timings_s: dict[str, float]
    """The engine's build, compile and run seconds, summed over its calls."""

    @property
    def flipped(self) -> pd.DataFrame:
        """The re-checked rows whose verdict (status, feasibility, hop count) flipped at half the step."""
        return self.table[self.table["verdict_flipped"]]

    @property
    def moved(self) -> pd.DataFrame:
        """The re-checked rows whose verdict held but a compared column moved past its tolerance."""
        return self.table[~self.table["step_converged"] & ~self.table["verdict_flipped"]]

    def marks(self) -> dict[int, str]:
        """Variant -> the note on a best design's summary line, for each one the check did not settle."""
        return step_check.marks(self.table)

    def manifest_entry(self, n_rows: int) -> dict:
        """What the manifest records under `step_check`."""
        flipped = sorted({int(v) for v in self.flipped["variant"]})
        moved = sorted({int(v) for v in self.moved["variant"]} - set(flipped))
        return {
            "rows": len(self.table),
            "designs": int(self.table["variant"].nunique()),
            "by_scenario": self.by_scenario,
            "flipped": len(flipped),
            "variants_flipped": flipped,
            "not_converged": int(self.table.loc[~self.table["step_converged"], "variant"].nunique()),
            "variants_moved": moved,
            "share": self.spec.share,
            "min_rows": self.spec.min_rows,
            "max_reported": self.spec.max_reported,
            "whole_up_to": self.spec.whole_up_to,
            "seed": self.seed,
            "of_rows": n_rows,
            "batch_rows": self.batch_rows,
            "wall_s": self.wall_s,
            "engine_timings_s": self.engine_timings_s,
        }

    @property
    def by_scenario(self) -> bool:
        """Whether the designs were re-checked under each of their scenarios (a run with scenarios)."""
        return "scenario" in self.table.columns

    def line(self) -> str:
        """The summary's line: how many designs were re-simulated, which flipped (with the step to rerun
        them at) and how many more moved a metric past its tolerance (designs, not scenario rows)."""
        flipped = self.flipped.drop_duplicates("variant")
        moved = self.moved[~self.moved["variant"].isin(flipped["variant"])].drop_duplicates("variant")
        n = self.table["variant"].nunique()
        under = f" under each of their scenarios ({len(self.table)} rows)" if self.by_scenario else ""
        head = f"step check: {n} designs re-simulated at half their step{under}: "
        if flipped.empty:
            text = head + "0 verdicts flipped"
        else:
            finest = float(flipped["recheck_timestep_s"].min())
            shown = ", ".join(str(int(v)) for v in flipped["variant"][:10])
            more = f" and {len(flipped) - 10} more" if len(flipped) > 10 else ""
            text = (
                head + f"{len(flipped)} verdict{'s' if len(flipped) > 1 else ''} flipped (variant"
                f"{'s' if len(flipped) > 1 else ''} {shown}{more}): their verdict depends on the step; rerun "
                f"them at timestep_s {finest:g} or finer"
            )
        if not moved.empty:
            text += (
                f"; {len(moved)} more kept their verdict but moved a metric past its tolerance "
                "(step_converged false)"
            )
        return text + " (_search/step_check.parquet)"


def _designs(rows: pd.DataFrame, size: int) -> Design:
    """The rows' designs as a batch padded to `size` by repeating the last."""
    take = np.concatenate([np.arange(len(rows)), np.full(size - len(rows), len(rows) - 1)])
    return Design(**{f: rows[f].to_numpy(np.float64)[take] for f in Design.field_names()})


def simulate_at(
    rows: pd.DataFrame,
    engine: Engine,
    controller: Controller,
    options: EngineOptions,
    constraints: list[cons.Constraint],
    size: int,
    timings: dict[str, float],
) -> pd.DataFrame:
    """The rows (all of one step) simulated at half that step, auto off, in calls of at most `size` rows,
    each padded to `size` (the engine's timings added to `timings`)."""
    fine = dataclasses.replace(
        options, timestep_s=0.5 * float(rows["timestep_s"].iloc[0]), auto_timestep=False
    )
    parts = []
    for lo in range(0, len(rows), size):
        part = rows.iloc[lo : lo + size]
        designs = _designs(part, size)
        result = engine(designs, controller, fine)
        for k, v in result.timings_s.items():
            timings[k] = timings.get(k, 0.0) + float(v)
        # a row with no catalogue actuator reads back as NaN or None: chunk_table takes None
        actuator = np.array([a if isinstance(a, str) else None for a in part["actuator"]], dtype=object)
        t = table.chunk_table(0, 0, designs, actuator, result, constraints, fine.timestep_s)
        parts.append(t.to_pandas())
    return pd.concat(parts, ignore_index=True)


def run(
    rows: pd.DataFrame,
    reported: list[int],
    spec: StepCheckSpec,
    seed: int,
    engine: Engine,
    controller: Controller,
    options: EngineOptions,
    constraints: list[cons.Constraint],
    objectives: list[cons.Objective],
    pad: bool = True,
    scenario_rows: Callable[[set[int]], pd.DataFrame] | None = None,
) -> StepCheck:
    """Re-check the reported variants (best first, then the Pareto set) and a seeded sample of the rest.

    Args:
      rows: every row of the run.
      reported: the variants the run reports, in order (best by each objective, then the Pareto set).
      spec: how many to re-check.
      seed: the run's seed (the sample's).
      engine, controller, options: the run's.
      constraints, objectives: the run's (their columns are compared).
      pad: pad every call to one size (for a compiled engine; native MuJoCo compiles nothing, so a
        padded row would only cost time).
      scenario_rows: for a run with scenarios, the per-scenario rows of the given variants: the designs are
        chosen from the robust `rows` and each is re-checked under every one of its scenarios (the table
        then has a `scenario` column, a row per design and scenario).
    """
    t0 = time.perf_counter()
    chosen = step_check.select(
        rows, reported, spec.share, spec.min_rows, spec.max_reported, seed, spec.whole_up_to
    )
    if scenario_rows is None:
        coarse = rows.set_index("variant", drop=False).loc[chosen].reset_index(drop=True)
    else:
        coarse = scenario_rows({int(v) for v in chosen}).sort_values(["variant", "scenario"], kind="stable")
        coarse = coarse.reset_index(drop=True)
    steps = coarse["timestep_s"].to_numpy(np.float64)
    groups = [np.flatnonzero(steps == dt) for dt in np.unique(steps)[::-1]]
    timings: dict[str, float] = {}
    size = min(MAX_BATCH, timestep.padded_size(max(len(g) for g in groups)))
    fine = pd.concat(
        [
            simulate_at(
                coarse.iloc[g],
                engine,
                controller,
                options,
                constraints,
                size if pad else min(MAX_BATCH, len(g)),
                timings,
            ).set_axis(g)
            for g in groups
        ]
    ).sort_index()
    columns = step_check.compared_columns([c.key for c in constraints] + [o.column for o in objectives])
    checked = step_check.compare(coarse, fine, columns)
    if scenario_rows is not None:
        checked.insert(1, "scenario", coarse["scenario"].to_numpy())
    return StepCheck(checked, spec, seed, time.perf_counter() - t0, size if pad else None, timings)
