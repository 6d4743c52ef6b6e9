"""Run a config: every chunk not yet written goes through the engine into its own parquet file.

A chunk is either fully written or absent (atomic rename), and the chunk files, not the manifest, say
what is done; so a run stopped by SIGINT or SIGKILL and then resumed ends with exactly the rows of an
uninterrupted run. The manifest is rewritten (atomically) after every chunk.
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

from mjx_model.engines import Engine, get_engine
from results import dataset
from results.dataset import RunFolderError
from sweep import rows, space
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
    cfg: SweepConfig, out: Path, sp: space.DesignSpace, resume: bool, overwrite: bool
) -> tuple[dict[str, Any] | None, dict[int, int]]:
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
    if manifest.get("config_hash") != cfg.config_hash():
        raise RunFolderError(
            f"{out} holds a run of a different config (hash {manifest.get('config_hash')!r}, "
            f"this config {cfg.config_hash()!r}): use another --output, or --overwrite"
        )
    for i, n in finished.items():
        expected = min(sp.chunk_size, sp.n_variants - i * sp.chunk_size) if i < sp.n_chunks else 0
        if n != expected:
            raise RunFolderError(
                f"{dataset.chunk_path(out, i)} has {n} rows, expected {expected}: "
                f"not this run's chunk; --overwrite to start again"
            )
    return manifest, finished


def run(
    cfg: SweepConfig,
    *,
    output: str | Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    engine: Engine | None = None,
    progress: RunProgress | None = None,
) -> RunResult:
    """Simulate every variant of `cfg` not yet written and write it, chunk by chunk.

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
    sp = space.build(cfg)
    manifest, finished = _prepare(cfg, out, sp, resume, overwrite)
    options, controller = cfg.engine_options(), cfg.controller.build()
    constraints = cfg.constraint_list()
    simulate = engine if engine is not None else get_engine(cfg.engine)
    if manifest is None:
        manifest = {
            "name": cfg.name,
            "config": cfg.as_dict(),
            "config_hash": cfg.config_hash(),
            "config_source": cfg.source,
            "config_yaml": cfg.text,
            "engine": cfg.engine,
            "engine_options": dataclasses.asdict(options),
            "controller": dataclasses.asdict(controller),
            "n_variants": sp.n_variants,
            "chunk_size": sp.chunk_size,
            "n_chunks": sp.n_chunks,
            "versions": versions(),
            "platform": platform_info(),
            "started_utc": _now(),
            "finished_utc": None,
            "status": "running",
            "sessions": [],
            "chunks": {},
        }
    # On resume the hash matched, so the rows are the same; the sections outside the hash (optimise,
    # report) are recorded as this session ran them.
    manifest.update(config=cfg.as_dict(), config_yaml=cfg.text, config_source=cfg.source)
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

    todo = [i for i in range(sp.n_chunks) if i not in finished]
    done_rows = sum(finished.values())
    if progress is not None:
        progress.start(sp.n_variants, done_rows)
    try:
        for i in todo:
            manifest["chunks"][str(i)] = _run_chunk(sp, i, simulate, controller, options, constraints, out)
            session["chunks_run"] += 1
            dataset.write_manifest(out, manifest)
            if progress is not None:
                progress.advance(manifest["chunks"][str(i)]["rows"])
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
    session["status"] = manifest["status"] = "finished"
    session["finished_utc"] = manifest["finished_utc"] = _now()
    dataset.write_manifest(out, manifest)
    return RunResult(out, len(todo), len(finished), manifest)


def _run_chunk(
    sp: space.DesignSpace, i: int, simulate: Engine, controller, options, constraints, out: Path
) -> dict[str, Any]:
    """Simulate and write chunk i; return its manifest entry."""
    started, t0 = _now(), time.perf_counter()
    chunk = sp.chunk(i)
    t_space = time.perf_counter()
    result = simulate(chunk.designs, controller, options)
    t1 = time.perf_counter()
    table = rows.chunk_table(chunk, result, constraints, options.timestep_s)
    path = dataset.write_chunk(out, i, table)
    t2 = time.perf_counter()
    return {
        "status": "done",
        "rows": chunk.n_rows,
        "padded_to": len(chunk.designs),
        "start": chunk.start,
        "stop": chunk.stop,
        "file": str(path.relative_to(out)),
        "started_utc": started,
        "space_s": t_space - t0,
        "engine_s": t1 - t_space,
        "table_and_write_s": t2 - t1,
        "wall_s": t2 - t0,
        "engine_timings_s": dict(result.timings_s),
    }
