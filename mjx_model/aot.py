"""A jitted function saved once as a serialized `jax.export` artefact, so that later processes skip tracing.

JAX's persistent compilation cache holds XLA's output, but every process still traces the MJX engine
(7-14 s on 2 cores) to find the cache key. Here the first process exports the traced function's
StableHLO next to that cache (`runtime.cache_dir() / "export"`); a later one deserializes it and
calls it, which lowers in milliseconds and then loads the compiled code from the persistent cache.
The key covers everything the traced function depends on: the argument structure, shapes, dtypes and
shardings, the caller's key (engine settings), the JAX, jaxlib and MuJoCo versions and the source of
every mjx_model module. A missing, stale or unreadable artefact means tracing as before.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pickle
import re
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jaxlib
import mujoco
import numpy as np

from mjx_model.runtime import (
    ATIME_SUFFIX,
    ENTRY_SUFFIX,
    XLA_SHARE,
    cache_dir,
    cache_max_bytes,
    stamp_unused_entries,
)

FORMAT = 1
"""Bumped when the artefact's layout changes."""


@functools.cache
def _source_hash() -> str:
    """Hash of every mjx_model source file (the traced function is built from them)."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.rglob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _stable(aux: Any) -> Any:
    """A pytree node's static data in a form whose repr is the same in every process: MJX wraps static
    numpy arrays in objects whose repr is their address, so those become their bytes' hash."""
    if isinstance(aux, (tuple, list)):
        return type(aux).__name__, [_stable(a) for a in aux]
    if isinstance(aux, dict):
        return sorted((str(k), _stable(v)) for k, v in aux.items())
    array = getattr(aux, "array", aux)
    if isinstance(array, np.ndarray):
        return (
            str(array.dtype),
            array.shape,
            hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest(),
        )
    return re.sub(r" at 0x[0-9a-f]+", "", repr(aux))


def _describe(tree: Any) -> Any:
    """The tree structure, node types and static data, stable across processes."""
    node = tree.node_data()
    if node is None:
        return "*"
    kind, aux = node
    return f"{kind.__module__}.{kind.__qualname__}", _stable(aux), [_describe(c) for c in tree.children()]


def _key(key: str, in_tree: Any, flat: list) -> str:
    """The artefact's name: a hash of everything the traced function depends on."""
    parts = [FORMAT, jax.__version__, jaxlib.__version__, mujoco.__version__, _source_hash(), key]
    parts += [_describe(in_tree)] + [(x.shape, str(x.dtype), str(getattr(x, "sharding", None))) for x in flat]
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:32]


def _load(path: Path, compiler_options: dict[str, Any] | None) -> tuple[Callable, Any] | None:
    """The deserialized function (jitted with `compiler_options`) and its output tree, or None when absent
    or unreadable (then said once in a warning: the function is traced again and the artefact replaced).
    A load marks the artefact used (its mtime), which is what eviction goes by."""
    try:
        blob, out_tree = pickle.loads(path.read_bytes())
        loaded = jax.jit(jax.export.deserialize(blob).call, compiler_options=compiler_options), out_tree
    except Exception as e:  # noqa: BLE001  (any unreadable artefact: trace instead)
        warnings.warn(
            f"hopsweep: the compile cache entry {path} could not be read ({type(e).__name__}); traced and "
            "compiled again, and the entry replaced",
            CacheEntryWarning,
            stacklevel=2,
        )
        return None
    with contextlib.suppress(OSError):
        os.utime(path)
    return loaded


class CacheEntryWarning(UserWarning):
    """A compile cache entry that could not be read (it is compiled again and replaced)."""


_XLA_READ_ERROR = "Error reading persistent compilation cache entry"
"""How JAX's warning for an XLA cache entry it cannot read begins (jax._src.compiler._cache_read)."""
_XLA_WRITE_ERROR = "Error writing persistent compilation cache entry"
"""... and for one it could not write (its eviction found an entry without a last-use stamp, written by a
process without the cap at the same time): the entries are stamped, and the next compile writes it."""


def _first_call(run: Callable, flat: list, folder: Path) -> Any:
    """The first call of a compiled function, which reads XLA's code from the cache. An entry JAX cannot
    read it warns about and compiles again, but never replaces (it skips a key that exists), so every
    later process would warn and compile again: the entry is deleted here and said once, in one line."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = run(*flat)
    for w in caught:
        if issubclass(w.category, UserWarning) and str(w.message).startswith(_XLA_READ_ERROR):
            entry = _drop_last_read(folder)
            reason = str(w.message).split(": ", 1)[-1]
            warnings.warn(
                f"hopsweep: the compile cache entry {entry or 'of this function'} could not be read "
                f"({reason}); compiled again"
                + (" and the entry deleted (the next compile writes it anew)" if entry else ""),
                CacheEntryWarning,
                stacklevel=3,
            )
        elif str(w.message).startswith(_XLA_WRITE_ERROR) and ATIME_SUFFIX in str(w.message):
            stamp_unused_entries(folder)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
    return out


def _drop_last_read(folder: Path) -> Path | None:
    """Delete the XLA entry read last (the newest last-use stamp: JAX stamps an entry as it reads it, before
    it decodes it); its path, or None when no entry is stamped (the cache was set up without a cap)."""
    stamps = []
    for stamp in folder.glob(f"*{ATIME_SUFFIX}"):
        with contextlib.suppress(OSError, ValueError):
            stamps.append((int.from_bytes(stamp.read_bytes(), "little"), stamp))
    if not stamps:
        return None
    _, stamp = max(stamps)
    entry = stamp.with_name(stamp.name.removesuffix(ATIME_SUFFIX) + ENTRY_SUFFIX)
    for p in (entry, stamp):
        with contextlib.suppress(OSError):
            p.unlink()
    return entry


def _evict(folder: Path, max_bytes: int) -> None:
    """Delete the least recently used artefacts (oldest mtime) until those left fit in max_bytes."""
    try:
        entries = sorted((p.stat().st_mtime_ns, p.stat().st_size, p) for p in folder.glob("*.bin"))
    except OSError:
        return  # another process evicting at the same time: it makes the room
    total = sum(size for _, size, _ in entries)
    for _, size, p in entries:
        if total <= max_bytes:
            break
        with contextlib.suppress(OSError):
            p.unlink()
        total -= size


def _save(path: Path, blob: bytes, out_tree: Any) -> None:
    """Write atomically (several workers may export the same function at once); errors are ignored."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(pickle.dumps((blob, out_tree)))
        os.replace(tmp, path)
    except OSError:
        return
    _evict(path.parent, cache_max_bytes() - int(cache_max_bytes() * XLA_SHARE))


def jit(fn: Callable, key: str | None, compiler_options: dict[str, Any] | None = None) -> Callable:
    """jax.jit(fn, compiler_options=...), called through `call_cached` under `key` unless it is None."""
    if key is None:
        return jax.jit(fn, compiler_options=compiler_options)
    return call_cached(jax.jit(fn), key, compiler_options)


def call_cached(fn: Callable, key: str, compiler_options: dict[str, Any] | None = None) -> Callable:
    """`fn` (jitted), called through a saved export when the cache directory is on.

    Args:
      fn: a jitted function of pytrees of arrays, without compiler options (the export traces it inside
        its own jit, where JAX refuses them).
      key: what else identifies fn (its static settings), in a stable text form.
      compiler_options: XLA options for every compile of fn: the export's, and fn's own when there is no
        export (no cache directory, traced arguments).

    Returns:
      A callable with fn's signature and results.
    """
    direct = jax.jit(fn, compiler_options=compiler_options) if compiler_options else fn
    loaded: dict[str, tuple[Callable, Any]] = {}
    called: set[str] = set()

    def call(*args):
        flat, in_tree = jax.tree.flatten(args)
        folder = cache_dir()
        if folder is None or any(isinstance(x, jax.core.Tracer) for x in flat):
            return direct(*args)
        # numpy leaves onto the default device (a transfer, no compile): the key and export need shardings
        flat = [x if isinstance(x, jax.Array) else jax.device_put(x) for x in flat]
        name = _key(key, in_tree, flat)
        if name not in loaded:
            path = folder / "export" / f"{name}.bin"
            got = _load(path, compiler_options) if path.exists() else None
            if got is None:
                out_tree = []

                def flat_fn(*xs):
                    leaves, tree = jax.tree.flatten(fn(*jax.tree.unflatten(in_tree, xs)))
                    out_tree.append(tree)
                    return leaves

                specs = [jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding) for x in flat]
                exported = jax.export.export(jax.jit(flat_fn))(*specs)
                _save(path, exported.serialize(), out_tree[0])
                got = jax.jit(exported.call, compiler_options=compiler_options), out_tree[0]
            loaded[name] = got
        run, out_tree = loaded[name]
        if name not in called:  # the call that compiles, or loads XLA's code from the cache
            called.add(name)
            return jax.tree.unflatten(out_tree, _first_call(run, flat, folder))
        return jax.tree.unflatten(out_tree, run(*flat))

    return call
