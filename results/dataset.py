"""The run folder: one parquet file per chunk under data/, and a manifest, each written atomically.

Layout of a run folder (plain `pandas.read_parquet(folder)` reads every row, because pyarrow's dataset
discovery skips names starting with '_' or '.', which is where the manifest and temporary files live):

    <folder>/_manifest.json            provenance and per-chunk status (MANIFEST_NAME)
    <folder>/data/chunk-00000.parquet  rows of chunk 0, ...
    <folder>/data/.chunk-00001.parquet.<random>.tmp   a chunk being written (renamed when complete)
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

SCHEMA_VERSION = 1
"""Version of this folder layout and manifest; bumped when either changes incompatibly."""
MANIFEST_NAME = "_manifest.json"
DATA_DIR = "data"
_CHUNK_RE = re.compile(r"^chunk-(\d{5,})\.parquet$")


class RunFolderError(ValueError):
    """A run folder that cannot be used as asked (missing, another config's, a newer layout)."""


def chunk_path(folder: str | Path, index: int) -> Path:
    """Where chunk `index` of a run lives."""
    return Path(folder) / DATA_DIR / f"chunk-{index:05d}.parquet"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic_write(path: Path, write) -> None:
    """Write via a dot-named temporary file in the same folder, fsync it, then os.replace it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; a run folder is ordinary data
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_chunk(folder: str | Path, index: int, table: pa.Table) -> Path:
    """Write one chunk's rows atomically: the file is either complete or absent.

    Args:
      folder: the run folder.
      index: chunk number.
      table: its rows.

    Returns:
      The chunk's path.
    """
    path = chunk_path(folder, index)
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
    files = sorted(data.glob("chunk-*.parquet")) if data.is_dir() else []
    return {int(m.group(1)): p for p in files if (m := _CHUNK_RE.match(p.name))}


def finished_chunks(folder: str | Path) -> dict[int, int]:
    """Chunks whose files are complete: chunk index -> number of rows (from the parquet footer).

    Raises:
      RunFolderError: a chunk file that is not readable parquet (not written by hopsweep).
    """
    out = {}
    for i, p in _chunk_files(folder).items():
        try:
            out[i] = pq.read_metadata(p).num_rows
        except (OSError, pa.ArrowException) as e:
            raise RunFolderError(f"{p}: not a readable chunk ({e}); delete it or use --overwrite") from None
    return out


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


def read_run(folder: str | Path) -> pd.DataFrame:
    """Every row of a run, ordered by `variant`, with a fresh 0..n-1 index.

    Raises:
      RunFolderError: the folder holds no chunk files.
    """
    if not finished_chunks(folder):
        raise RunFolderError(f"{folder}: no finished chunks under {DATA_DIR}/")
    df = pd.read_parquet(Path(folder) / DATA_DIR)
    return df.sort_values("variant", kind="stable").reset_index(drop=True)
