"""One chunk of a run: what every chunk shares (Job), what a chunk loop is handed (ChunkRun), and the three
steps a loop takes per chunk: simulate and write it (simulate_chunk), enter it in the manifest
(record_chunk), or check and read a finished one instead (replay).

Both chunk loops use this module, the serial one (sweep.runner) and the Dask one (sweep.distributed), so
neither imports the other's module for it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa

from design.search import scenarios as scen
from design.search.searchers import Ask, Searcher
from mjx_model.contract import Engine, EngineOptions, in_calls
from mjx_model.controller import Controller
from mjx_model.engines import get_engine
from results import constraints as cons
from results import dataset, scenario_files, table
from results.dataset import ChunkStatus, RunFolderError
from sweep import signals
from sweep.progress import RunProgress


def now_utc() -> str:
    """The time now, as the manifest records it (ISO 8601, UTC, milliseconds)."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class Job:
    """What every chunk of a run shares: the engine for asks that name none, the controller and options,
    the constraints that give each row its margins."""

    engine: Engine
    controller: Controller
    options: EngineOptions
    constraints: list[cons.Constraint]
    compiles: bool = False
    """Whether the first call compiles (the progress display then says so)."""
    scenarios: scen.Scenarios | None = None
    """Every design under every scenario: a chunk's rows are then robust rows (design.scenarios)."""
    max_batch: int | None = None
    """With scenarios: the most variants (design x scenario) per engine call (the config's chunk_size)."""
    call_designs: int | None = None
    """Asks on the job's own engine run in engine calls of exactly this many designs (the last padded):
    a search's batch, when the search ran on this engine, so its re-check reuses the compiled program."""

    def engine_for(self, ask: Ask) -> Engine:
        """The engine of one ask (the ask's own, when it names one)."""
        return self.engine if ask.engine is None else get_engine(ask.engine)

    def call_designs_of(self, ask: Ask) -> int | None:
        """Designs per engine call of one ask (None: the whole ask, or the scenarios' batches)."""
        return self.call_designs if ask.engine is None else None

    def simulate(self, ask: Ask):
        """The engine's result for one ask."""
        size = self.call_designs_of(ask)
        if size is None:
            return self.engine_for(ask)(ask.designs, self.controller, self.options)
        return in_calls(self.engine_for(ask), ask.designs, self.controller, self.options, size)

    def rows(self, ask: Ask, index: int, start: int) -> tuple[pa.Table, pa.Table | None, dict]:
        """Simulate one ask: (its rows, its per-scenario rows or None, the engine's timings)."""
        if self.scenarios is None:
            result = self.simulate(ask)
            rows = table.chunk_table(
                start, index, ask.designs, ask.actuator, result, self.constraints, self.options.timestep_s
            )
            return rows, None, result.timings_s
        size = self.call_designs_of(ask)
        expanded, result = self.scenarios.simulate(
            self.engine_for(ask),
            ask.designs,
            self.controller,
            self.options,
            self.max_batch,
            None if size is None else size * self.scenarios.n,
        )
        rows, per = self.scenarios.chunk_tables(
            start, index, expanded, ask.actuator, result, self.constraints, self.options.timestep_s
        )
        return rows, per, result.timings_s


@dataclass(frozen=True)
class ChunkRun:
    """What a chunk loop is handed: the searcher to drive, the job of its chunks, the run folder (locked by
    the caller), its manifest and this session's record in it (both updated in place as chunks finish), the
    chunks already on disk (replayed, not simulated) and where to report progress (None: silent)."""

    searcher: Searcher
    job: Job
    out: Path
    manifest: dict[str, Any]
    finished: dict[int, dataset.ChunkFile]
    session: dict[str, Any]
    progress: RunProgress | None = None

    @property
    def config_hash(self) -> str:
        """The hash every chunk of this run carries."""
        return self.manifest["config_hash"]


@dataclass(frozen=True)
class LoopEnd:
    """Where a chunk loop stopped: the searcher's final state, the chunks and rows it asked for (finished
    ones included) and the chunks it simulated."""

    state: Any
    n_chunks: int
    n_rows: int
    chunks_run: int


RowsOf = Callable[[Job, Ask, int, int], tuple[pa.Table, pa.Table | None, dict]]
"""(job, ask, chunk index, first row) -> Job.rows' answer: Job.rows itself, or sweep.distributed.DaskRows
(the ask's parts on Dask workers)."""
ChunkLoop = Callable[[ChunkRun], LoopEnd]
"""Runs a searcher's chunks: sweep.runner.serial_chunks in this process, sweep.distributed's on Dask
workers."""


def replay(chunk: dataset.ChunkFile, ask: Ask, config_hash: str, start: int) -> pd.DataFrame | None:
    """A finished chunk in place of its simulation: its provenance checked, read only if needed."""
    problem = chunk.problem(config_hash)
    if problem is None and (chunk.meta["start"], chunk.rows) != (start, ask.n_rows):
        problem = (
            f"{chunk.path} is not this run's chunk: it holds rows {chunk.meta['start']} to "
            f"{chunk.meta['stop'] - 1}, this run's chunk {chunk.index} is rows {start} to "
            f"{start + ask.n_rows - 1}"
        )
    if problem:
        raise RunFolderError(f"{problem}; delete it, or --overwrite to start again")
    if not ask.needs_rows:
        return None
    try:
        return pd.read_parquet(chunk.path)
    except (OSError, ValueError, pa.ArrowException) as e:
        raise RunFolderError(f"{chunk.path} cannot be read as parquet ({e}): delete it and resume") from None


def simulate_chunk(
    job: Job,
    ask: Ask,
    index: int,
    start: int,
    out: Path,
    config_hash: str,
    record: Callable[[dict[str, Any]], None] | None = None,
    rows_of: RowsOf | None = None,
) -> tuple[dict[str, Any], pa.Table]:
    """Simulate one chunk and write its file atomically (here or on a Dask worker); return its manifest
    entry and its rows. `record(entry)` runs in the same signal-shielded block as the write; `rows_of`
    computes the rows (default job.rows, in this process)."""
    started, t0 = now_utc(), time.perf_counter()
    rows, per_scenario, engine_timings = (rows_of or Job.rows)(job, ask, index, start)
    t1 = time.perf_counter()
    for name, values in ask.tags.items():
        rows = rows.append_column(name, pa.array(values))
    with signals.shielded():  # the chunk and the manifest entry that records it, unbroken by a ^C
        if per_scenario is not None:  # first: a finished chunk always has its scenario rows
            scenario_files.write(out, index, per_scenario, config_hash, start, job.scenarios.n)
        path = dataset.write_chunk(out, index, rows, config_hash, start)
        t2 = time.perf_counter()
        entry = {
            "status": ChunkStatus.DONE,
            "rows": ask.n_rows,
            "padded_to": len(ask.designs),
            "start": start,
            "stop": start + ask.n_rows,
            "file": str(path.relative_to(out)),
            "started_utc": started,
            "engine_s": t1 - t0,
            "table_and_write_s": t2 - t1,
            "wall_s": t2 - t0,
            "engine_timings_s": dict(engine_timings),
            "timesteps_s": _step_counts(rows),
        }
        if record is not None:
            record(entry)
    return entry, rows


def record_chunk(run: ChunkRun, index: int, entry: dict[str, Any]) -> None:
    """Enter a written chunk in the manifest and rewrite it."""
    run.manifest["chunks"][str(index)] = entry
    run.session["chunks_run"] += 1
    dataset.write_manifest(run.out, run.manifest)


def _step_counts(rows: pa.Table) -> dict[str, int]:
    """The chunk's rows per timestep (its timestep_s column), as {"<step in s>": rows}: one entry unless
    timestep_s is auto."""
    counts: dict[str, int] = {}
    for dt in rows.column("timestep_s").to_pylist():
        counts[f"{dt:.6g}"] = counts.get(f"{dt:.6g}", 0) + 1
    return counts
