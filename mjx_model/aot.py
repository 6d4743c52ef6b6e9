"""A jitted function saved once as a serialized `jax.export` artefact and as its compiled executable, so
that later processes skip tracing, and lowering as well.

JAX's persistent compilation cache holds XLA's output, but every process still traces the MJX engine
(7-14 s on 2 cores) to find the cache key. Here the first process exports the traced function's
StableHLO next to that cache (`runtime.cache_dir() / "export"`) and, when XLA compiled it afresh, saves
the compiled executable too (`/ "executable"`, `jax.experimental.serialize_executable`). A later process
loads that executable and calls it; without one, it deserializes the export, lowers it (a few tenths of a
second: the lowering and the persistent cache's key) and loads XLA's code from the persistent cache.
The key covers everything the traced function depends on: the argument structure, shapes, dtypes and
shardings, the caller's key (engine settings), the JAX, jaxlib and MuJoCo versions and the source of
every mjx_model module; an executable's adds the compiler options, XLA_FLAGS and the devices. A missing,
stale or unreadable artefact means the slower path as before.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pickle
import re
import tempfile
import time
import warnings
import zlib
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
    EXECUTABLE_LOAD_EVENT,
    XLA_SHARE,
    cache_dir,
    cache_max_bytes,
    stamp_unused_entries,
)

FORMAT = 1
"""Bumped when the artefact's layout changes."""
EXPORTS, EXECUTABLES = "export", "executable"
"""The cache folder's subfolders for the traced exports and the compiled executables."""
_CACHE_HIT_EVENT = "/jax/compilation_cache/cache_hits"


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


def _compile(run: Callable, flat: list, folder: Path) -> tuple[Any, bool]:
    """`run` lowered and compiled for `flat`, XLA's code read from the persistent cache where it is there,
    and whether XLA compiled it afresh (an executable loaded from the cache cannot be serialized again).

    An entry JAX cannot read it warns about and compiles again, but never replaces (it skips a key that
    exists), so every later process would warn and compile again: the entry is deleted here and said
    once, in one line."""
    hits = _cache_hits()
    before = hits[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        compiled = run.lower(*flat).compile()
    for w in caught:
        if issubclass(w.category, UserWarning) and str(w.message).startswith(_XLA_READ_ERROR):
            entry = _drop_last_read(folder)
            reason = str(w.message).split(": ", 1)[-1]
            warnings.warn(
                f"hopsweep: the compile cache entry {entry or 'of this function'} could not be read "
                f"({reason}); compiled again"
                + (" and the entry deleted (the next compile writes it anew)" if entry else ""),
                CacheEntryWarning,
                stacklevel=4,
            )
        elif str(w.message).startswith(_XLA_WRITE_ERROR) and ATIME_SUFFIX in str(w.message):
            stamp_unused_entries(folder)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
    return compiled, hits[0] == before


@functools.cache
def _cache_hits() -> list[int]:
    """The process's count of persistent-cache hits (a jax.monitoring listener, registered on first use)."""
    hits = [0]

    def on_event(name: str, **_: object) -> None:
        hits[0] += name == _CACHE_HIT_EVENT

    jax.monitoring.register_event_listener(on_event)
    return hits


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


def _evict(folders: list[Path], max_bytes: int) -> None:
    """Delete artefacts until those of `folders` fit in max_bytes: the first folder's least recently used
    (oldest mtime) first, then the next's. The executables go before the exports: an evicted executable
    costs a later process a few tenths of a second, an evicted export its tracing (7-14 s)."""
    try:
        entries = [
            e
            for f in folders
            for e in sorted((p.stat().st_mtime_ns, p.stat().st_size, p) for p in f.glob("*.bin"))
        ]
    except OSError:
        return  # another process evicting at the same time: it makes the room
    total = sum(size for _, size, _ in entries)
    for _, size, p in entries:
        if total <= max_bytes:
            break
        with contextlib.suppress(OSError):
            p.unlink()
        total -= size


def _save(path: Path, data: bytes) -> None:
    """Write `data` to path atomically (several workers may save the same function at once), then evict
    past the cap's share for the artefacts; errors are ignored."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        return
    root = path.parent.parent
    _evict([root / EXECUTABLES, root / EXPORTS], cache_max_bytes() - int(cache_max_bytes() * XLA_SHARE))


@functools.cache
def _lapack_initializer() -> Callable[[], None] | None:
    """JAX's registration of its CPU LAPACK kernels (the mass matrix's and the solver's factorisations), or
    None where this JAX has none. Lowering an export calls it (jax.export's _ensure_backends_initialized);
    a loaded executable skips the lowering, and one that called a kernel not yet registered would crash
    the process, so a load calls it first."""
    try:
        from jax._src.lax import linalg

        return linalg.initialize_lapack
    except (ImportError, AttributeError):
        return None


def _executables_supported() -> bool:
    """Whether compiled executables are saved and loaded: on the CPU, where the LAPACK kernels can be
    registered before a load."""
    return jax.default_backend() == "cpu" and _lapack_initializer() is not None


def _executable_path(folder: Path, name: str, compiler_options: dict[str, Any] | None) -> Path:
    """Where the compiled executable of export `name` is saved: its key adds what the compile depends on
    beyond the traced function (the compiler options, XLA_FLAGS, the devices)."""
    devices = [(d.platform, d.device_kind, d.id) for d in jax.devices()]
    parts = [name, sorted((compiler_options or {}).items()), os.environ.get("XLA_FLAGS", ""), devices]
    return folder / EXECUTABLES / f"{hashlib.sha256(repr(parts).encode()).hexdigest()[:32]}.bin"


def _load_executable(path: Path) -> tuple[Callable, Any] | None:
    """The saved executable (called with the flat arguments) and the function's output tree, or None when
    unreadable (said in a warning; the entry is deleted). A load marks it used, and is reported as
    EXECUTABLE_LOAD_EVENT."""
    from jax.experimental import serialize_executable

    t0 = time.perf_counter()
    try:
        saved = pickle.loads(zlib.decompress(path.read_bytes()))
        payload, in_tree, flat_out_tree, out_tree, device_ids = saved
        _lapack_initializer()()
        by_id = {d.id: d for d in jax.devices()}
        devices = [by_id[i] for i in device_ids]
        compiled = serialize_executable.deserialize_and_load(
            payload, in_tree, flat_out_tree, execution_devices=devices
        )
    except Exception as e:  # noqa: BLE001  (any unreadable entry: the export's path instead)
        _drop_executable(path, e)
        return None
    jax.monitoring.record_event_duration_secs(EXECUTABLE_LOAD_EVENT, time.perf_counter() - t0)
    with contextlib.suppress(OSError):
        os.utime(path)
    return compiled, out_tree


def _save_executable(path: Path, compiled: Any, out_tree: Any) -> None:
    """Save a freshly compiled executable beside its export (errors are ignored: the export remains)."""
    from jax.experimental import serialize_executable

    try:
        payload, in_tree, flat_out_tree = serialize_executable.serialize(compiled)
    except Exception:  # noqa: BLE001  (an executable XLA cannot serialize: the export's path stays)
        return
    # The devices it runs on, in id order as the engine's mesh takes them (jax.devices()[:n]).
    device_ids = sorted({d.id for s in jax.tree.leaves(compiled.input_shardings) for d in s.device_set})
    # zlib's fastest level: a fifth of the size (the code's symbol tables and constants) for 20-40 ms
    _save(path, zlib.compress(pickle.dumps((payload, in_tree, flat_out_tree, out_tree, device_ids)), 1))


def _drop_executable(path: Path, error: Exception) -> None:
    """Delete a saved executable that could not be loaded or run, said once in a warning."""
    with contextlib.suppress(OSError):
        path.unlink()
    warnings.warn(
        f"hopsweep: the compile cache entry {path} could not be read ({type(error).__name__}); loaded "
        "from its export instead, and the entry deleted (the next compile writes it anew)",
        CacheEntryWarning,
        stacklevel=4,
    )


def jit(fn: Callable, key: str | None, compiler_options: dict[str, Any] | None = None) -> Callable:
    """jax.jit(fn, compiler_options=...), called through `call_cached` under `key` unless it is None."""
    if key is None:
        return jax.jit(fn, compiler_options=compiler_options)
    return call_cached(jax.jit(fn), key, compiler_options)


def call_cached(fn: Callable, key: str, compiler_options: dict[str, Any] | None = None) -> Callable:
    """`fn` (jitted), called through its saved executable or export when the cache directory is on.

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
    programs: dict[str, tuple[Callable, Any]] = {}
    unproven: dict[str, Path] = {}  # loaded executables not yet run: a failed first run falls back

    def program(name: str, in_tree: Any, flat: list, folder: Path, saved: bool) -> tuple[Callable, Any]:
        """The compiled function of `flat`'s structure: from its saved executable where `saved`, else its
        export (traced now if there is none), compiled or loaded from XLA's cache."""
        exe = _executable_path(folder, name, compiler_options) if _executables_supported() else None
        if saved and exe is not None and exe.exists():
            got = _load_executable(exe)
            if got is not None:
                unproven[name] = exe
                return got
        path = folder / EXPORTS / f"{name}.bin"
        got = _load(path, compiler_options) if path.exists() else None
        if got is None:
            out_tree = []

            def flat_fn(*xs):
                leaves, tree = jax.tree.flatten(fn(*jax.tree.unflatten(in_tree, xs)))
                out_tree.append(tree)
                return leaves

            specs = [jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding) for x in flat]
            exported = jax.export.export(jax.jit(flat_fn))(*specs)
            _save(path, pickle.dumps((exported.serialize(), out_tree[0])))
            got = jax.jit(exported.call, compiler_options=compiler_options), out_tree[0]
        run, tree = got
        compiled, fresh = _compile(run, flat, folder)
        if fresh and exe is not None:
            _save_executable(exe, compiled, tree)
        return compiled, tree

    def call(*args):
        flat, in_tree = jax.tree.flatten(args)
        folder = cache_dir()
        if folder is None or any(isinstance(x, jax.core.Tracer) for x in flat):
            return direct(*args)
        # numpy leaves onto the default device (a transfer, no compile): the key and export need shardings
        flat = [x if isinstance(x, jax.Array) else jax.device_put(x) for x in flat]
        name = _key(key, in_tree, flat)
        if name not in programs:
            programs[name] = program(name, in_tree, flat, folder, saved=True)
        run, out_tree = programs[name]
        if name in unproven:
            try:
                out = run(*flat)
            except jax.errors.JaxRuntimeError as e:
                _drop_executable(unproven.pop(name), e)
                programs[name] = program(name, in_tree, flat, folder, saved=False)
                run, out_tree = programs[name]
                out = run(*flat)
            unproven.pop(name, None)
            return jax.tree.unflatten(out_tree, out)
        return jax.tree.unflatten(out_tree, run(*flat))

    return call
