"""The per-scenario rows of a run with `scenarios:`: one parquet file per chunk under `_scenarios/`.

`<folder>/_scenarios/chunk-NNNNN.parquet` holds chunk N's designs under every scenario (results.robust:
`variant`, `scenario`, then the results table's columns), written atomically just before the chunk's
own file, so a finished chunk always has its scenario rows (a kill between the two leaves a scenario
file that the resumed run writes again). Its footer carries the chunk record of results.dataset with
`scenarios` (per design) added; `stop - start` counts designs. The leading `_` keeps these rows out of
`pandas.read_parquet(folder)`, which reads one robust row per design.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from results import dataset, layout
from results.dataset import CHUNK_META_KEY, RunFolderError
from results.layout import SCENARIO_DIR


def scenario_path(folder: str | Path, index: int) -> Path:
    """Where chunk `index`'s per-scenario rows live."""
    return Path(folder) / SCENARIO_DIR / layout.chunk_name(index)


def write(
    folder: str | Path, index: int, rows: pa.Table, config_hash: str, start: int, n_scenarios: int
) -> Path:
    """Write chunk `index`'s per-scenario rows atomically, with their provenance in the footer.

    Args:
      folder: the run folder.
      index: the chunk's number.
      rows: its rows, n_scenarios per design.
      config_hash: the run's config hash.
      start: the chunk's first design's row number.
      n_scenarios: scenarios per design.
    """
    stop = start + rows.num_rows // n_scenarios
    meta = {
        "config_hash": config_hash,
        "chunk": index,
        "start": start,
        "stop": stop,
        "scenarios": n_scenarios,
    }
    rows = rows.replace_schema_metadata({**(rows.schema.metadata or {}), CHUNK_META_KEY: json.dumps(meta)})
    return dataset.write_table(scenario_path(folder, index), rows)


def _problem(
    path: Path, meta: dict[str, Any] | None, rows: int, chunk: dataset.ChunkFile, config_hash: str
) -> str | None:
    where = f"{path} is not the scenario rows of {chunk.path}"
    if meta is None:
        return f"{where}: it carries no hopsweep chunk record"
    if meta.get("config_hash") != config_hash:
        return f"{where}: it was written for another config"
    if meta.get("chunk") != chunk.index or (meta.get("start"), meta.get("stop")) != (
        chunk.meta["start"],
        chunk.meta["stop"],
    ):
        return (
            f"{where}: its record says chunk {meta.get('chunk')}, designs {meta.get('start')} to "
            f"{meta.get('stop')}"
        )
    if rows != chunk.rows * int(meta.get("scenarios", 0)):
        return f"{where}: it holds {rows} rows, not {chunk.rows} designs x {meta.get('scenarios')} scenarios"
    return None


def read(folder: str | Path, manifest: dict[str, Any], variants: set[int] | None = None) -> pd.DataFrame:
    """The per-scenario rows of a run's finished chunks (each checked against its chunk), by variant and
    scenario.

    Args:
      folder: the run folder.
      manifest: its manifest.
      variants: only the chunks holding these designs (None: every chunk).

    Raises:
      RunFolderError: a finished chunk without its scenario rows, or scenario rows that are not its own.
    """
    frames = []
    for chunk in sorted(dataset.check_chunks(folder, manifest).values(), key=lambda c: c.index):
        if variants is not None and not any(chunk.meta["start"] <= v < chunk.meta["stop"] for v in variants):
            continue
        path = scenario_path(folder, chunk.index)
        if not path.exists():
            raise RunFolderError(
                f"{chunk.path} has no scenario rows ({path} is missing): delete the chunk and resume the run"
            )
        try:
            md = pq.read_metadata(path)
            raw = (md.metadata or {}).get(CHUNK_META_KEY)
            frame = pd.read_parquet(path)
        except (OSError, ValueError, pa.ArrowException) as e:
            raise RunFolderError(
                f"{path} cannot be read as parquet ({e}): delete it and its chunk, and resume"
            ) from None
        try:
            meta = json.loads(raw) if raw is not None else None
        except ValueError:
            meta = None
        problem = _problem(
            path, meta if isinstance(meta, dict) else None, md.num_rows, chunk, manifest["config_hash"]
        )
        if problem:
            raise RunFolderError(f"{problem}; delete both and resume the run")
        frames.append(frame if variants is None else frame[frame["variant"].isin(variants)])
    if not frames:
        return pd.DataFrame()
    return pd.concat(frames, ignore_index=True)


def clear(folder: str | Path) -> None:
    """Delete a run's scenario rows (for --overwrite) and any temporary file left in their folder."""
    d = Path(folder) / SCENARIO_DIR
    if d.is_dir():
        for p in [*d.glob(layout.CHUNK_GLOB), *d.glob(".*.tmp")]:
            p.unlink(missing_ok=True)
