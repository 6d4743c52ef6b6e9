"""The run folder: one parquet file per chunk under data/, and a manifest, each written atomically.

Layout of a run folder (plain `pandas.read_parquet(folder)` reads every row, because pyarrow's dataset
discovery skips names starting with '_' or '.', which is where the manifest and temporary files live):

    <folder>/_manifest.json            provenance and per-chunk status (MANIFEST_NAME)
    <folder>/data/chunk-00000.parquet  rows of chunk 0, ...
    <folder>/data/.chunk-00001.parquet.<random>.tmp   a chunk being written (renamed when complete)
    <folder>/_lock.json                the lock of the process writing the folder (results.lock)

Every chunk file carries its provenance in the parquet footer's key-value metadata (CHUNK_META_KEY): the
config hash of the run it belongs to, its chunk index and its row range. Resume, analysis and reports
check it against the manifest, so a chunk of another config, a renamed or copied chunk, or any other
parquet file under data/ is refused (naming the file), never counted.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from results import layout
from results.layout import DATA_DIR, MANIFEST_NAME

SCHEMA_VERSION = 2
"""Version of this folder layout and manifest; bumped when either changes incompatibly (2: every chunk
carries its provenance, CHUNK_META_KEY)."""
CHUNK_META_KEY = b"hopsweep.chunk"
"""Key of a chunk's provenance in its parquet footer: JSON {config_hash, chunk, start, stop}."""


class RunStatus(StrEnum):
    """A run's status in its manifest (`status`), and each session's: running until it ends finished,
    interrupted (SIGINT, SIGTERM) or failed (an error, named in the session's `error`)."""

    RUNNING = "running"
    FINISHED = "finished"
    INTERRUPTED = "interrupted"
    FAILED = "failed"


class ChunkStatus(StrEnum):
    """A chunk's status in the manifest's `chunks`: only a written chunk is entered."""

    DONE = "done"


class RunFolderError(ValueError):
    """A run folder that cannot be used as asked (missing, another config's, a newer layout)."""


def chunk_path(folder: str | Path, index: int) -> Path:
    """Where chunk `index` of a run lives."""
    return Path(folder) / DATA_DIR / layout.chunk_name(index)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic_write(path: Path, write) -> None:
    """Write via a dot-named temporary file in the same folder, fsync it, then os.replace it into place."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:
        raise OSError(e.errno, e.strerror, str(path)) from None  # name the file, not its temporary
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; a run folder is ordinary data
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        raise OSError(e.errno, e.strerror or str(e), str(path)) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_chunk(folder: str | Path, index: int, table: pa.Table, config_hash: str, start: int) -> Path:
    """Write one chunk's rows atomically (the file is either complete or absent), with its provenance.

    Args:
      folder: the run folder.
      index: chunk number.
      table: its rows.
      config_hash: the hash of the config the run belongs to (the manifest's `config_hash`).
      start: the run's row number of the chunk's first row (its rows are start .. start + rows - 1).

    Returns:
      The chunk's path.
    """
    path = chunk_path(folder, index)
    meta = {"config_hash": config_hash, "chunk": index, "start": start, "stop": start + table.num_rows}
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), CHUNK_META_KEY: json.dumps(meta)})
    _atomic_write(path, lambda f: pq.write_table(table, f))
    return path


def read_chunk(folder: str | Path, index: int) -> pd.DataFrame:
    """The rows of one finished chunk."""
    return pd.read_parquet(chunk_path(folder, index))


def write_table(path: str | Path, table: pa.Table) -> Path:
    """Write a parquet file atomically (for files beside a run's rows, e.g. under `_search/`).

    Args:
      path: where; a name or folder starting with '_' keeps it out of `pandas.read_parquet(folder)`.
      table: the rows.

    Returns:
      The path.
    """
    path = Path(path)
    _atomic_write(path, lambda f: pq.write_table(table, f))
    return path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write a file atomically (a report's page or figure): the whole file or, after an error, none."""
    path = Path(path)
    _atomic_write(path, lambda f: f.write(data))
    return path


def write_json(path: str | Path, body: dict[str, Any]) -> None:
    """Write a JSON document atomically."""
    text = json.dumps(body, indent=2, default=str)
    _atomic_write(Path(path), lambda f: f.write(text.encode() + b"\n"))


def write_manifest(folder: str | Path, manifest: dict[str, Any]) -> None:
    """Write the manifest atomically (with `schema_version` set)."""
    body = json.dumps({**manifest, "schema_version": SCHEMA_VERSION}, indent=2, sort_keys=False, default=str)
    _atomic_write(Path(folder) / MANIFEST_NAME, lambda f: f.write(body.encode() + b"\n"))


def read_manifest(folder: str | Path) -> dict[str, Any]:
    """The manifest of a run folder: the one reader `run --resume`, `analyse` and `report` share.

    Raises:
      RunFolderError: no manifest, one that is not a JSON object, or one of another layout version
        (there is one layout: a folder of another version is rebuilt by running its config again).
    """
    path = Path(folder) / MANIFEST_NAME
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunFolderError(f"{folder}: not a run folder (no {MANIFEST_NAME})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RunFolderError(f"{path} is not valid JSON ({e}): the run folder is corrupt") from None
    except OSError as e:
        raise RunFolderError(f"{path} cannot be read: {e.strerror or e}") from None
    if not isinstance(manifest, dict):
        raise RunFolderError(f"{path} is not a manifest (a JSON object)")
    version = manifest.get("schema_version")
    if version != SCHEMA_VERSION:
        raise RunFolderError(
            f"{folder} was written with schema_version {version!r}; this hopsweep reads schema_version "
            f"{SCHEMA_VERSION}: run its config again to rebuild it"
        )
    return manifest


def _chunk_files(folder: str | Path) -> dict[int, Path]:
    data = Path(folder) / DATA_DIR
    files = sorted(data.glob(layout.CHUNK_GLOB)) if data.is_dir() else []
    return {int(m.group(1)): p for p in files if (m := layout.CHUNK_RE.match(p.name))}


@dataclass(frozen=True)
class ChunkFile:
    """A finished chunk file as its footer describes it: index (from its name), rows, provenance."""

    index: int
    path: Path
    rows: int
    meta: dict[str, Any] | None
    """CHUNK_META_KEY's record, or None when the file has none (not written by this hopsweep)."""

    def problem(self, config_hash: str | None, n_chunks: int | None = None) -> str | None:
        """Why this file is not a chunk of the run with `config_hash` (and `n_chunks` chunks), or None."""
        m = self.meta
        where = f"{self.path} is not a chunk of this run"
        if m is None:
            return f"{where}: it carries no hopsweep chunk record (another program's parquet file?)"
        if m.get("config_hash") != config_hash:
            theirs, ours = str(m.get("config_hash"))[:12], str(config_hash)[:12]
            return f"{where}: it was written for another config (hash {theirs}..., this run's {ours}...)"
        if m.get("chunk") != self.index:
            return f"{where}: it was written as chunk {m.get('chunk')} (a renamed or copied file)"
        if not (isinstance(m.get("start"), int) and m.get("stop") == m["start"] + self.rows):
            return f"{where}: its record says rows {m.get('start')} to {m.get('stop')}, it holds {self.rows}"
        if n_chunks is not None and self.index >= n_chunks:
            return f"{where}: the run has {n_chunks} chunks (0 to {n_chunks - 1})"
        return None


def _unreadable(path: Path, e: Exception) -> RunFolderError:
    return RunFolderError(
        f"{path} cannot be read as parquet ({e}): the run folder is corrupt; delete that chunk and resume "
        f"the run (or --overwrite)"
    )


def chunk_files(folder: str | Path) -> dict[int, ChunkFile]:
    """The finished chunk files of a run folder, by index, each described by its parquet footer.

    Raises:
      RunFolderError: a chunk file that is not readable parquet.
    """
    out = {}
    for i, p in _chunk_files(folder).items():
        try:
            md = pq.read_metadata(p)
        except (OSError, pa.ArrowException) as e:
            raise _unreadable(p, e) from None
        raw = (md.metadata or {}).get(CHUNK_META_KEY)
        try:
            meta = json.loads(raw) if raw is not None else None
        except ValueError:
            meta = None
        out[i] = ChunkFile(i, p, md.num_rows, meta if isinstance(meta, dict) else None)
    return out


def finished_chunks(folder: str | Path) -> dict[int, int]:
    """Chunks whose files are complete: chunk index -> number of rows (from the parquet footer).

    Raises:
      RunFolderError: a chunk file that is not readable parquet (not written by hopsweep).
    """
    return {i: c.rows for i, c in chunk_files(folder).items()}


def check_chunks(folder: str | Path, manifest: dict[str, Any]) -> dict[int, ChunkFile]:
    """The chunk files of a run folder, each checked against its manifest (config hash, index, count).

    Raises:
      RunFolderError: naming the first chunk file that does not belong to the run (another config's, a
        renamed or copied one, one beyond the run's chunks, or another program's parquet file), or a
        manifest that records no config hash.
    """
    config_hash = manifest.get("config_hash")
    if not isinstance(config_hash, str):
        raise RunFolderError(
            f"{Path(folder) / MANIFEST_NAME} records no config_hash: the run folder is corrupt"
        )
    n_chunks = manifest.get("n_chunks")
    files = chunk_files(folder)
    for c in files.values():
        problem = c.problem(config_hash, n_chunks if isinstance(n_chunks, int) else None)
        if problem:
            raise RunFolderError(f"{problem}; delete it, or --overwrite to run again")
    return files


def remove_temporary(folder: str | Path) -> None:
    """Delete temporary files left by an interrupted write (a SIGKILL between write and rename)."""
    for d in (Path(folder), Path(folder) / DATA_DIR):
        for p in d.glob(".*.tmp") if d.is_dir() else ():
            p.unlink(missing_ok=True)


def clear(folder: str | Path) -> None:
    """Delete a run's chunks and manifest (for --overwrite); other files in the folder are left."""
    for p in _chunk_files(folder).values():
        p.unlink()
    (Path(folder) / MANIFEST_NAME).unlink(missing_ok=True)
    remove_temporary(folder)


def read_rows(folder: str | Path, manifest: dict[str, Any], columns: list[str] | None = None) -> pd.DataFrame:
    """Every row of a run's chunks (each checked against `manifest`, see check_chunks), ordered by
    `variant`, with a fresh 0..n-1 index; an empty frame when no chunk is finished.

    Args:
      folder: the run folder.
      manifest: its manifest (read_manifest).
      columns: read only these columns (None: all).

    Raises:
      RunFolderError: a chunk that does not belong to the run, or cannot be read.
    """
    frames = []
    for c in sorted(check_chunks(folder, manifest).values(), key=lambda c: c.index):
        try:
            frames.append(pd.read_parquet(c.path, columns=columns))
        except (OSError, ValueError, pa.ArrowException) as e:
            raise _unreadable(c.path, e) from None
    if not frames:
        return pd.DataFrame(columns=columns or [])
    df = pd.concat(frames, ignore_index=True)
    del frames
    if "variant" in df.columns and not df["variant"].is_monotonic_increasing:
        df = df.sort_values("variant", kind="stable", ignore_index=True)  # a copy: only when needed
    return df


def read_run(folder: str | Path, columns: list[str] | None = None) -> pd.DataFrame:
    """Every row of a run, ordered by `variant`, with a fresh 0..n-1 index (see read_rows).

    Raises:
      RunFolderError: no manifest or no finished chunk, or a chunk that does not belong to the run.
    """
    df = read_rows(folder, read_manifest(folder), columns)
    if df.empty:
        raise RunFolderError(f"{folder}: no finished chunks under {DATA_DIR}/")
    return df
