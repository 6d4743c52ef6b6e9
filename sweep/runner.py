"""Drive a searcher through the engine into a run folder, chunk by chunk: `hopsweep run` and `optimise`.

Every batch a searcher asks for is one chunk: simulated, written atomically as its own parquet file, then
told back to the searcher. A chunk is either fully written or absent (atomic rename), and the chunk files,
not the manifest, say what is done; so a run stopped by SIGINT or SIGKILL and then resumed replays the
searcher over the finished chunks (reading them instead of simulating) and ends with exactly the rows and
the answer of an uninterrupted run. The manifest is rewritten (atomically) after every chunk.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import os
import platform
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import jax
import pandas as pd
import pyarrow as pa

from design import methods
from design import optimise as opt
from design.searchers import Ask, GridSearcher, Searcher
from mjx_model.contract import Engine, EngineOptions
from mjx_model.controller import Controller
from mjx_model.engines import get_engine
from results import constraints as cons
from results import dataset, table
from results.dataset import RunFolderError
from sweep import assemble
from sweep.config import SweepConfig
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


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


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


def _prepare(
    out: Path, config_hash: str, resume: bool, overwrite: bool
) -> tuple[dict | None, dict[int, int]]:
    """Check the folder against the run asked for; return its manifest (when resuming) and finished chunks."""
    manifest_path = out / dataset.MANIFEST_NAME
    if overwrite:
        dataset.clear(out)
    dataset.remove_temporary(out)
    finished = dataset.finished_chunks(out)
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
    if manifest.get("config_hash") != config_hash:
        raise RunFolderError(
            f"{out} holds a run of a different config (hash {manifest.get('config_hash')!r}, "
            f"this config {config_hash!r}): use another --output, or --overwrite"
        )
    return manifest, finished


@dataclass(frozen=True)
class Job:
    """What every chunk of a run shares: the engine for asks that name none, the controller and options,
    the constraints that give each row its margins."""

    engine: Engine
    controller: Controller
    options: EngineOptions
    constraints: list[cons.Constraint]

    def simulate(self, ask: Ask):
        """The engine's result for one ask (on the ask's own engine, when it names one)."""
        engine = self.engine if ask.engine is None else get_engine(ask.engine)
        return engine(ask.designs, self.controller, self.options)


def new_manifest(cfg: SweepConfig, config_hash: str, options: EngineOptions, controller: Controller) -> dict:
    """The manifest a new run folder starts with (the chunks are added as they finish)."""
    return {
        "name": cfg.name,
        "config": cfg.as_dict(),
        "config_hash": config_hash,
        "config_source": cfg.source,
        "config_yaml": cfg.text,
        "engine": cfg.engine,
        "engine_options": dataclasses.asdict(options),
        "controller": dataclasses.asdict(controller),
        "versions": versions(),
        "platform": platform_info(),
        "started_utc": _now(),
        "finished_utc": None,
        "status": "running",
        "sessions": [],
        "chunks": {},
    }


def drive(
    searcher: Searcher,
    job: Job,
    out: Path,
    manifest: dict[str, Any],
    finished: dict[int, int],
    progress: RunProgress | None = None,
) -> tuple[Any, RunResult]:
    """Ask, simulate (or read a finished chunk), write and tell until the searcher is done.

    Args:
      searcher: what to simulate.
      job: the engine, controller, options and constraints of every chunk.
      out: the run folder.
      manifest: its manifest (new, or the one resumed); updated and rewritten after every chunk.
      finished: chunk index -> rows of the chunks already on disk (replayed, not simulated).
      progress: where to report progress (None: silent).

    Returns:
      (the searcher's final state, RunResult).

    Raises:
      RunFolderError: a finished chunk whose rows are not the ones this searcher asks for.
      KeyboardInterrupt: re-raised after the manifest is marked interrupted; no partial chunk is left.
    """
    for i in finished:  # written before a kill, after which the manifest could not record it
        manifest["chunks"].setdefault(
            str(i), {"status": "done", "rows": finished[i], "note": "found on resume"}
        )
    session = {
        "started_utc": _now(),
        "finished_utc": None,
        "resumed": bool(finished),
        "status": "running",
        "chunks_run": 0,
        "versions": versions(),
        "platform": platform_info(),
    }
    manifest["sessions"].append(session)
    manifest["status"] = "running"
    dataset.write_manifest(out, manifest)
    if progress is not None:
        progress.start(searcher.total_rows() or 0, sum(finished.values()))
    state, index, start, ran = searcher.init(), 0, 0, 0
    try:
        while (ask := searcher.ask(state)) is not None:
            if index in finished:
                rows = _replay(out, index, ask, finished[index])
            else:
                entry, rows = _run_chunk(job, ask, index, start, out)
                manifest["chunks"][str(index)] = entry
                session["chunks_run"] = ran = ran + 1
                dataset.write_manifest(out, manifest)
                if progress is not None:
                    progress.advance(ask.n_rows)
            state = searcher.tell(state, ask, rows)
            index, start = index + 1, start + ask.n_rows
    except BaseException as e:
        interrupted = isinstance(e, KeyboardInterrupt)
        session["status"] = manifest["status"] = "interrupted" if interrupted else "failed"
        if not interrupted:
            session["error"] = f"{type(e).__name__}: {e}"
        session["finished_utc"] = _now()
        dataset.write_manifest(out, manifest)
        raise
    finally:
        if progress is not None:
            progress.stop()
    manifest.update(n_chunks=index, n_variants=start)
    session["status"] = manifest["status"] = "finished"
    session["finished_utc"] = manifest["finished_utc"] = _now()
    dataset.write_manifest(out, manifest)
    return state, RunResult(out, ran, len(finished), manifest)


def _replay(out: Path, index: int, ask: Ask, n_rows: int) -> pd.DataFrame | None:
    """A finished chunk in place of its simulation: checked against the ask, read only if needed."""
    if n_rows != ask.n_rows:
        raise RunFolderError(
            f"{dataset.chunk_path(out, index)} has {n_rows} rows, expected {ask.n_rows}: "
            f"not this run's chunk; --overwrite to start again"
        )
    return dataset.read_chunk(out, index) if ask.needs_rows else None


def _run_chunk(job: Job, ask: Ask, index: int, start: int, out: Path) -> tuple[dict[str, Any], pd.DataFrame]:
    """Simulate and write one chunk; return its manifest entry and its rows."""
    started, t0 = _now(), time.perf_counter()
    result = job.simulate(ask)
    t1 = time.perf_counter()
    rows = table.chunk_table(
        start, index, ask.designs, ask.actuator, result, job.constraints, job.options.timestep_s
    )
    for name, values in ask.tags.items():
        rows = rows.append_column(name, pa.array(values))
    path = dataset.write_chunk(out, index, rows)
    t2 = time.perf_counter()
    entry = {
        "status": "done",
        "rows": ask.n_rows,
        "padded_to": len(ask.designs),
        "start": start,
        "stop": start + ask.n_rows,
        "file": str(path.relative_to(out)),
        "started_utc": started,
        "engine_s": t1 - t0,
        "table_and_write_s": t2 - t1,
        "wall_s": t2 - t0,
        "engine_timings_s": dict(result.timings_s),
    }
    return entry, rows.to_pandas()


def run(
    cfg: SweepConfig,
    *,
    output: str | Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    engine: Engine | None = None,
    progress: RunProgress | None = None,
) -> RunResult:
    """Simulate every variant of `cfg` not yet written and write it, chunk by chunk (the grid searcher).

    Args:
      cfg: a validated config.
      output: the run folder (default cfg.output_dir()).
      resume: skip chunks already written (the folder must hold a run of the same config).
      overwrite: delete the folder's run first.
      engine: the engine to call (default get_engine(cfg.engine)); tests pass a fake one here.
      progress: where to report progress (None: silent).

    Returns:
      RunResult.

    Raises:
      ConfigError: a design of the space is not physical (naming its key and line).
      RunFolderError: the folder holds another run (or this one, without --resume).
      KeyboardInterrupt: re-raised after the manifest is marked interrupted; no partial chunk is left.
    """
    out = Path(output) if output is not None else cfg.output_dir()
    sp = assemble.design_space(cfg)
    manifest, finished = _prepare(out, cfg.config_hash(), resume, overwrite)
    extra = sorted(i for i in finished if i >= sp.n_chunks)
    if extra:
        raise RunFolderError(
            f"{dataset.chunk_path(out, extra[0])} is not a chunk of this run (it has {sp.n_chunks}); "
            f"--overwrite to start again"
        )
    job = Job(
        engine=engine if engine is not None else get_engine(cfg.engine),
        controller=cfg.controller.build(),
        options=cfg.engine_options(),
        constraints=cfg.constraint_list(),
    )
    if manifest is None:
        manifest = new_manifest(cfg, cfg.config_hash(), job.options, job.controller)
    # On resume the hash matched, so the rows are the same; the sections outside the hash (optimise,
    # report) are recorded as this session ran them.
    manifest.update(config=cfg.as_dict(), config_yaml=cfg.text, config_source=cfg.source)
    manifest.update(n_variants=sp.n_variants, chunk_size=sp.chunk_size, n_chunks=sp.n_chunks)
    _, result = drive(GridSearcher(sp), job, out, manifest, finished, progress)
    return result


def optimise(
    cfg: SweepConfig,
    *,
    output: str | Path | None = None,
    resume: bool = False,
    engine: Engine | None = None,
    progress: RunProgress | None = None,
    evaluator: opt.Evaluator | None = None,
) -> opt.Outcome:
    """Search the config's `optimise:` parameters, re-check the answers, and write `<output>/_optimise/`.

    The search's own run folder is `<output>/_optimise/` (manifest and one chunk per batch); without
    `resume` a search already there is replaced (as an optimise always did), with it the search continues
    from its finished chunks to the answer an uninterrupted search gives.

    Args:
      cfg: a validated config with an `optimise:` section.
      output: the output folder (default cfg.output_dir()).
      resume: continue the search already in the folder (it must be of the same config).
      engine: the forward engine for the re-check (default the config's); tests pass a fake one.
      progress: where to report progress (None: silent).
      evaluator: a direct evaluator for `gradient: jvp` (tests share one), or None.

    Returns:
      Outcome.

    Raises:
      ConfigError: no `optimise:` section, or one the search engine cannot serve.
      RunFolderError: `--resume` on a search of another config.
    """
    problem = assemble.optimise_problem(cfg)
    out = Path(output) if output is not None else cfg.output_dir()
    folder = out / opt.FOLDER
    config_hash = cfg.config_hash(include_optimise=True)
    manifest, finished = _prepare(folder, config_hash, resume, overwrite=not resume)
    job = Job(
        engine=engine if engine is not None else get_engine(cfg.engine),
        controller=problem.controller,
        options=problem.options,
        constraints=list(problem.constraints),
    )
    if manifest is None:
        manifest = new_manifest(cfg, config_hash, job.options, job.controller)
        manifest.update(search_engine=problem.engine, method=cfg.optimise.method)
    searcher = methods.searcher(problem, cfg.optimise, cfg.seed, evaluator)
    state, _ = drive(searcher, job, folder, manifest, finished, progress)
    chunks = [manifest["chunks"][str(i)] for i in range(manifest["n_chunks"])]
    checked = state.designs
    n_search = sum(c["rows"] for c in chunks) - len(checked)
    timings = {
        "search_s": sum(c.get("wall_s", 0.0) for c in chunks[:-1]),
        "recheck_s": chunks[-1].get("wall_s", 0.0),
    }
    objectives = cfg.objective_list() or [problem.objective]
    outcome = opt.Outcome(
        history=pd.concat(state.records, ignore_index=True),
        designs=checked,
        summary=cons.summarise(checked, list(problem.constraints), objectives),
        n_search_variants=n_search,
        n_check_variants=len(checked),
        timings_s=timings,
        output=out,
        search_engine=problem.engine,
        method=cfg.optimise.method,
    )
    _write_outcome(outcome, folder, cfg)
    return outcome


def _write_outcome(outcome: opt.Outcome, folder: Path, cfg: SweepConfig) -> None:
    """history.parquet, designs.parquet and optimise.json in the search's folder, each atomically."""
    for name, df in (("history", outcome.history), ("designs", outcome.designs)):
        dataset.write_table(folder / f"{name}.parquet", pa.Table.from_pandas(df, preserve_index=False))
    dataset.write_json(
        folder / "optimise.json",
        {
            "name": cfg.name,
            "config": cfg.as_dict(),
            "config_hash": cfg.config_hash(include_optimise=True),
            "search_engine": outcome.search_engine,
            "method": outcome.method,
            "check_engine": cfg.engine,
            "n_search_variants": outcome.n_search_variants,
            "n_check_variants": outcome.n_check_variants,
            "timings_s": outcome.timings_s,
        },
    )
