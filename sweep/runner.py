"""Drive a searcher through the engine into a run folder, chunk by chunk: `hopsweep run` and `optimise`.

Every batch a searcher asks for is one chunk: simulated, written atomically as its own parquet file, then
told back to the searcher. A chunk is either fully written or absent (atomic rename), and the chunk files,
not the manifest, say what is done; so a run stopped by SIGINT or SIGKILL and then resumed replays the
searcher over the finished chunks (reading them instead of simulating) and ends with exactly the rows and
the answer of an uninterrupted run. The manifest is rewritten (atomically) after every chunk.

One process at a time writes a folder (results.lock: a second `run`, `--resume`, `--overwrite` or
`optimise` on it is refused, naming the holder), and every chunk carries its config hash, index and row
range (results.dataset.CHUNK_META_KEY), which a resume checks before it trusts the file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import importlib.metadata
import os
import platform
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import pandas as pd
import pyarrow as pa

from design.search import methods
from design.search import optimise as opt
from design.search.searchers import GridSearcher, Searcher
from mjx_model.contract import Engine, EngineOptions
from mjx_model.controller import Controller
from mjx_model.engines import get_engine
from results import constraints as cons
from results import dataset, layout, lock, scenario_files
from results.dataset import ChunkStatus, RunFolderError, RunStatus
from sweep import signals
from sweep.chunk import (
    ChunkLoop,
    ChunkRun,
    Job,
    LoopEnd,
    RowsOf,
    now_utc,
    record_chunk,
    replay,
    simulate_chunk,
)
from sweep.cluster import ClusterPlan
from sweep.config import SweepConfig
from sweep.plan import OptimisePlan, Provenance, RunPlan
from sweep.plan import build as build_plan
from sweep.plan import build_optimise as build_optimise_plan
from sweep.progress import RunProgress

PACKAGES = (
    "hopsweep",
    "jax",
    "jaxlib",
    "mujoco",
    "mujoco-mjx",
    "numpy",
    "pandas",
    "pyarrow",
    "pydantic",
    "pyyaml",
    "optax",
)
"""Packages whose versions go into the manifest."""


@dataclass(frozen=True)
class RunResult:
    """What a run did: where, how many chunks it ran and skipped, and the final manifest."""

    output: Path
    chunks_run: int
    chunks_skipped: int
    manifest: dict[str, Any]


def versions() -> dict[str, str | None]:
    """Installed versions of PACKAGES (None where one is missing)."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def platform_info() -> dict[str, Any]:
    """The machine and Python the run used."""
    return {
        "system": platform.system(),
        "release": platform.release(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "jax_backend": jax.default_backend(),
        "jax_local_devices": jax.local_device_count(),
    }


def _check_manifest_shape(out: Path, manifest: dict[str, Any]) -> None:
    """The manifest keys a resume updates must be there, with their types (else: a corrupt manifest)."""
    for key, kind in (("config_hash", str), ("chunks", dict), ("sessions", list), ("config", dict)):
        if not isinstance(manifest.get(key), kind):
            raise RunFolderError(
                f"{out / dataset.MANIFEST_NAME} has no {key} ({kind.__name__}): the run folder is corrupt; "
                f"--overwrite to run again"
            )


def _prepare(
    out: Path, provenance: Provenance, resume: bool, overwrite: bool
) -> tuple[dict | None, dict[int, dataset.ChunkFile]]:
    """Check the folder against the run asked for; return its manifest (when resuming) and finished chunks."""
    manifest_path = out / dataset.MANIFEST_NAME
    if overwrite:
        dataset.clear(out)
        scenario_files.clear(out)
    dataset.remove_temporary(out)
    finished = dataset.chunk_files(out)
    has_manifest = manifest_path.exists()
    if not resume:
        if has_manifest or finished:
            raise RunFolderError(
                f"{out} already holds a run: pass --resume to finish it, --overwrite to "
                f"replace it, or --output for another folder"
            )
        return None, {}
    if not has_manifest:
        if finished:
            raise RunFolderError(f"{out} has chunk files but no {dataset.MANIFEST_NAME}: not a run to resume")
        return None, {}
    manifest = dataset.read_manifest(out)
    _check_manifest_shape(out, manifest)
    config_hash = provenance.config_hash
    if manifest["config_hash"] != config_hash:
        keys = provenance.changed_keys(manifest["config"])
        what = (
            f"{', '.join(keys)} {'differs' if len(keys) == 1 else 'differ'}"
            if keys
            else "no top-level key differs (written by another hopsweep version?)"
        )
        raise RunFolderError(
            f"{out} holds a run of a different config: {what} (hash {manifest['config_hash'][:12]}..., "
            f"this config {config_hash[:12]}...): use another --output, or --overwrite"
        )
    return manifest, finished


def new_manifest(provenance: Provenance, engine: str, options: EngineOptions, controller: Controller) -> dict:
    """The manifest a new run folder starts with (the chunks are added as they finish)."""
    return {
        "name": provenance.name,
        "config": provenance.config,
        "config_hash": provenance.config_hash,
        "config_source": provenance.source,
        "config_yaml": provenance.text,
        "engine": engine,
        "engine_options": dataclasses.asdict(options),
        "controller": dataclasses.asdict(controller),
        "versions": versions(),
        "platform": platform_info(),
        "started_utc": now_utc(),
        "finished_utc": None,
        "status": RunStatus.RUNNING,
        "sessions": [],
        "chunks": {},
    }


def serial_chunks(run: ChunkRun, rows_of: RowsOf | None = None) -> LoopEnd:
    """Ask, simulate (or replay a finished chunk), write and tell, one chunk at a time in this process;
    `rows_of` simulates each ask (default Job.rows here; sweep.distributed's splits it over Dask workers)."""
    searcher, progress = run.searcher, run.progress
    state, index, start, ran = searcher.init(), 0, 0, 0
    while True:
        signals.checkpoint()  # a signal something swallowed (e.g. during a compile) stops here
        ask = searcher.ask(state)
        if ask is None:
            break
        if index in run.finished:
            rows = replay(run.finished[index], ask, run.config_hash, start)
        else:
            if progress is not None and ran == 0:
                progress.phase("compiling" if run.job.compiles else "simulating the first chunk")
            record = functools.partial(record_chunk, run, index)
            _, table_ = simulate_chunk(run.job, ask, index, start, run.out, run.config_hash, record, rows_of)
            rows = table_.to_pandas()
            ran += 1
            if progress is not None:
                progress.advance(ask.n_rows)
        state = searcher.tell(state, ask, rows)
        index, start = index + 1, start + ask.n_rows
    return LoopEnd(state, index, start, ran)


def drive(
    searcher: Searcher,
    job: Job,
    out: Path,
    manifest: dict[str, Any],
    finished: dict[int, dataset.ChunkFile],
    progress: RunProgress | None = None,
    session_info: dict[str, Any] | None = None,
    chunks: ChunkLoop = serial_chunks,
) -> tuple[Any, RunResult]:
    """Ask, simulate (or read a finished chunk), write and tell until the searcher is done.

    Args:
      searcher: what to simulate.
      job: the engine, controller, options and constraints of every chunk.
      out: the run folder (locked by the caller).
      manifest: its manifest (new, or the one resumed); updated and rewritten after every chunk.
      finished: chunk index -> the chunk files already on disk (checked, then replayed, not simulated).
      progress: where to report progress (None: silent).
      session_info: extra entries for this session's record in the manifest.
      chunks: what runs the chunks (serial_chunks: this process; sweep.distributed: Dask workers).

    Returns:
      (the searcher's final state, RunResult).

    Raises:
      RunFolderError: a finished chunk that is not this run's (another config's, a renamed or foreign
        file, rows other than this searcher asks for, or one beyond the search's end).
      KeyboardInterrupt: re-raised after the manifest is marked interrupted; no partial chunk is left.
      OSError (and anything else): re-raised after the manifest is marked failed; a note on the exception
        says so, or that the manifest could not be updated.
    """
    for i, c in finished.items():  # written before a kill, after which the manifest could not record it
        found = {"status": ChunkStatus.DONE, "rows": c.rows, "note": "found on resume"}
        manifest["chunks"].setdefault(str(i), found)
    session = {
        "started_utc": now_utc(),
        "finished_utc": None,
        "resumed": bool(finished),
        "status": RunStatus.RUNNING,
        "chunks_run": 0,
        "versions": versions(),
        "platform": platform_info(),
        **(session_info or {}),
    }
    manifest["sessions"].append(session)
    manifest["status"] = RunStatus.RUNNING
    try:
        with signals.shielded():
            dataset.write_manifest(out, manifest)
        if progress is not None:
            progress.start(searcher.total_rows() or 0, sum(c.rows for c in finished.values()))
        end = chunks(ChunkRun(searcher, job, out, manifest, finished, session, progress))
        index = end.n_chunks
        extra = sorted(i for i in finished if i >= index)
        if extra:
            raise RunFolderError(
                f"{finished[extra[0]].path} is not a chunk of this run (it ended after {index} chunks): "
                f"delete it, or --overwrite to run again"
            )
        signals.checkpoint()
    except BaseException as e:
        interrupted = isinstance(e, KeyboardInterrupt)
        if interrupted:
            signals.stopping()
        with signals.shielded():
            _record_failure(out, manifest, session, e, interrupted)
        raise
    finally:
        if progress is not None:
            progress.stop()
    manifest.update(n_chunks=index, n_variants=end.n_rows)
    session["status"] = manifest["status"] = RunStatus.FINISHED
    session["finished_utc"] = manifest["finished_utc"] = now_utc()
    with signals.shielded():
        dataset.write_manifest(out, manifest)
    return end.state, RunResult(out, end.chunks_run, len(finished), manifest)


def _record_failure(out: Path, manifest: dict, session: dict, e: BaseException, interrupted: bool) -> None:
    """Mark the manifest interrupted or failed; if it cannot be written, say so in a note on `e`."""
    session["status"] = manifest["status"] = RunStatus.INTERRUPTED if interrupted else RunStatus.FAILED
    if not interrupted:
        session["error"] = f"{type(e).__name__}: {e}"
    session["finished_utc"] = now_utc()
    try:
        dataset.write_manifest(out, manifest)
    except OSError as w:
        e.add_note(
            f"{out / dataset.MANIFEST_NAME} could not be updated ({w.strerror or w}): it still says "
            f"status '{RunStatus.RUNNING}' (the chunk files, not the manifest, say what is done)"
        )
    else:
        e.add_note(f"{out / dataset.MANIFEST_NAME} says status '{manifest['status']}'")


def _lock_notes(held: lock.FolderLock, progress: RunProgress | None) -> dict[str, Any]:
    """The session's record of a stale lock taken over (and a note on the progress display)."""
    if held.stale is None:
        return {}
    if progress is not None:
        progress.note(f"note: took over a stale lock of {lock.describe(held.stale)}: that process is gone")
    return {"stale_lock": held.stale}


def run(
    plan: RunPlan | SweepConfig,
    *,
    output: str | Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    engine: Engine | None = None,
    progress: RunProgress | None = None,
    command: str | None = None,
    cluster: ClusterPlan | None = None,
) -> RunResult:
    """Simulate every variant of a plan not yet written and write it, chunk by chunk (the grid searcher).

    Args:
      plan: the run's plan (sweep.plan.build), or a validated config to build it from.
      output: the run folder (default the plan's output).
      resume: skip chunks already written (the folder must hold a run of the same config).
      overwrite: delete the folder's run first.
      engine: the engine to call (default get_engine(plan.engine)); tests pass a fake one here.
      progress: where to report progress (None: silent).
      command: what to show a process refused the folder while this run holds it (default: argv).
      cluster: where the chunks run (None or a plan that is not distributed: this process; else Dask
        workers, sweep.distributed).

    Returns:
      RunResult.

    Raises:
      ConfigError: (given a config) a design of the space is not physical (naming its key and line).
      RunFolderError: the folder holds another run (or this one, without --resume), another process
        holds it (lock.FolderInUse), or a chunk in it is not this run's.
      ClusterError: the cluster cannot be reached or started, or lost a chunk's workers too often.
      KeyboardInterrupt: re-raised after the manifest is marked interrupted; no partial chunk is left.
      OSError: e.g. a full disk, after the manifest is marked failed (see drive).
    """
    plan = plan if isinstance(plan, RunPlan) else build_plan(plan)
    out = Path(output) if output is not None else plan.output
    sp, provenance = plan.space, plan.provenance
    job = Job(
        engine=engine if engine is not None else get_engine(plan.engine),
        controller=plan.controller,
        options=plan.options,
        constraints=list(plan.constraints),
        compiles=engine is None and plan.engine != "native",
        scenarios=plan.scenarios,
        max_batch=plan.chunk_size,
    )
    with lock.acquire(out, command) as held:
        manifest, finished = _prepare(out, provenance, resume, overwrite)
        for c in finished.values():  # every file checked before any is trusted (extra ones included)
            problem = c.problem(provenance.config_hash, sp.n_chunks)
            if problem:
                raise RunFolderError(f"{problem}; delete it, or --overwrite to start again")
        if manifest is None:
            manifest = new_manifest(provenance, plan.engine, job.options, job.controller)
        # On resume the hash matched, so the rows are the same; the sections outside the hash (optimise,
        # report) are recorded as this session ran them.
        p = provenance
        manifest.update(config=p.config, config_yaml=p.text, config_source=p.source)
        manifest.update(n_variants=sp.n_variants, chunk_size=sp.chunk_size, n_chunks=sp.n_chunks)
        info = _lock_notes(held, progress)
        with _chunk_loop(cluster) as chunks:
            _, result = drive(GridSearcher(sp), job, out, manifest, finished, progress, info, chunks)
    return result


@contextlib.contextmanager
def _chunk_loop(cluster: ClusterPlan | None) -> Iterator[ChunkLoop]:
    """This process's chunk loop, or one on the plan's Dask cluster (connected for the block)."""
    if cluster is None or not cluster.distributed:
        yield serial_chunks
        return
    from sweep import distributed

    with distributed.connect(cluster) as chunks:
        yield chunks


@contextlib.contextmanager
def _batch_loop(cluster: ClusterPlan | None) -> Iterator[tuple[ChunkLoop, dict[str, Any]]]:
    """The chunk loop of a search (each batch's rows told back before the next is asked) and what the
    session records of it: this process's, or the same loop with every batch simulated on the plan's
    Dask cluster (connected for the block)."""
    if cluster is None or not cluster.distributed:
        yield serial_chunks, {}
        return
    from sweep import distributed

    with distributed.connect_rows(cluster) as rows_of:
        yield functools.partial(serial_chunks, rows_of=rows_of), rows_of.session_info()


def _recheck_calls(plan: OptimisePlan, engine: Engine | None) -> int | None:
    """The re-check's engine calls in the search's batch size when the search ran on the re-check's
    engine and that engine compiles per batch shape: the padding costs less than another compile."""
    same = engine is None and plan.problem.engine == plan.check_engine != "native"
    return plan.spec.starts if same else None


def optimise(
    plan: OptimisePlan | SweepConfig,
    *,
    output: str | Path | None = None,
    resume: bool = False,
    engine: Engine | None = None,
    progress: RunProgress | None = None,
    evaluator: opt.Evaluator | None = None,
    command: str | None = None,
    cluster: ClusterPlan | None = None,
) -> opt.Outcome:
    """Search the plan's `optimise:` parameters, re-check the answers, and write `<output>/_optimise/`.

    The search's own run folder is `<output>/_optimise/` (manifest and one chunk per batch); without
    `resume` a search already there is replaced (as an optimise always did), with it the search continues
    from its finished chunks to the answer an uninterrupted search gives.

    Args:
      plan: the search's plan (sweep.plan.build_optimise), or a validated config with an `optimise:`
        section to build it from.
      output: the output folder (default the plan's output).
      resume: continue the search already in the folder (it must be of the same config).
      engine: the forward engine for the re-check (default the config's); tests pass a fake one.
      progress: where to report progress (None: silent).
      evaluator: a direct evaluator for `gradient: jvp` (tests share one), or None.
      command: what to show a process refused the folder while this search holds it (default: argv).
      cluster: where the batches run (None or a plan that is not distributed: this process; else each
        batch split over the Dask workers, sweep.distributed.DaskRows, with the rows of one process).

    Returns:
      Outcome.

    Raises:
      ConfigError: (given a config) no `optimise:` section, or one the search engine cannot serve.
      RunFolderError: `--resume` on a search of another config, or another process holds the folder.
      ClusterError: the cluster cannot be reached or started (ClusterLost: it failed mid-search).
    """
    plan = plan if isinstance(plan, OptimisePlan) else build_optimise_plan(plan)
    problem, provenance = plan.problem, plan.provenance
    out = Path(output) if output is not None else plan.output
    folder = out / opt.FOLDER
    job = Job(
        engine=engine if engine is not None else get_engine(plan.check_engine),
        controller=problem.controller,
        options=problem.options,
        constraints=list(problem.constraints),
        compiles=True,  # the search engine (the thesis model) is jitted
        scenarios=plan.scenarios,
        max_batch=plan.chunk_size,
        call_designs=_recheck_calls(plan, engine),
    )
    lock.make_folder(out)
    # The cluster first: one that cannot be reached stops the search before a search there is replaced.
    with lock.acquire(folder, command) as held, _batch_loop(cluster) as (loop, where):
        manifest, finished = _prepare(folder, provenance, resume, not resume)
        if manifest is None:
            manifest = new_manifest(provenance, plan.check_engine, job.options, job.controller)
            manifest.update(search_engine=problem.engine, method=plan.spec.method)
        searcher = methods.searcher(problem, plan.spec, plan.seed, evaluator)
        info = {**_lock_notes(held, progress), **where}
        state, _ = drive(searcher, job, folder, manifest, finished, progress, info, loop)
        chunks = [manifest["chunks"][str(i)] for i in range(manifest["n_chunks"])]
        checked = state.designs
        n_search = sum(c["rows"] for c in chunks) - len(checked)
        timings = {
            "search_s": sum(c.get("wall_s", 0.0) for c in chunks[:-1]),
            "recheck_s": chunks[-1].get("wall_s", 0.0),
        }
        outcome = opt.Outcome(
            history=pd.concat(state.records, ignore_index=True),
            designs=checked,
            summary=cons.summarise(checked, list(problem.constraints), list(problem.objectives)),
            n_search_variants=n_search,
            n_check_variants=len(checked),
            timings_s=timings,
            output=out,
            search_engine=problem.engine,
            method=plan.spec.method,
        )
        _write_outcome(outcome, folder, plan)
    return outcome


def _write_outcome(outcome: opt.Outcome, folder: Path, plan: OptimisePlan) -> None:
    """history.parquet, designs.parquet and optimise.json in the search's folder, each atomically."""
    for name, df in (("history", outcome.history), ("designs", outcome.designs)):
        dataset.write_table(folder / layout.table_name(name), pa.Table.from_pandas(df, preserve_index=False))
    dataset.write_json(
        folder / layout.OPTIMISE_JSON,
        {
            "name": plan.provenance.name,
            "config": plan.provenance.config,
            "config_hash": plan.provenance.config_hash,
            "search_engine": outcome.search_engine,
            "method": outcome.method,
            "check_engine": plan.check_engine,
            "n_search_variants": outcome.n_search_variants,
            "n_check_variants": outcome.n_check_variants,
            "timings_s": outcome.timings_s,
        },
    )
