"""The process-wide JAX set-up hopsweep wants, made by one explicit call (importing hopsweep changes nothing).

`configure()` is called by the CLI, the test suite's conftest and the benchmarks; a library user calls it
once before any other JAX work to get the same speed. It turns on float64 and splits the CPU into one XLA
host device per core so a batch is sharded over every core (XLA's CPU backend otherwise runs one batch on
about one core). The split is only possible before JAX's CPU backend starts: when it has, `configure`
says so with a warning and the engines run on the devices there are, with the same numbers.

The engines do not depend on the global float64 switch: they run under `float64()` (jax.enable_x64 as a
context), so a user's own float32 JAX code is left as it is and results are the same either way.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import ParamSpec, TypeVar

import jax

HOST_DEVICES_ENV = "HOPSWEEP_HOST_DEVICES"
"""Environment variable overriding the number of XLA host devices (default: the usable cores)."""
CACHE_DIR_ENV = "HOPSWEEP_CACHE_DIR"
"""Environment variable overriding where compiled engines are cached ("off": no cache)."""
CACHE_MAX_ENV = "HOPSWEEP_CACHE_MAX_BYTES"
"""Environment variable overriding the compile cache's size cap, in bytes."""
DEFAULT_CACHE_MAX_BYTES = 2**30
"""The compile cache's default cap, 1 GiB: XLA's code of about 1000-1500 MJX engines (0.5-0.8 MB each) and
the traced exports of as many (0.2-0.35 MB each) or the exports and saved executables (0.6-1.0 MB each) of
about 200-250. Past it the least recently used entries are deleted, executables before exports."""
XLA_SHARE = 0.75
"""The cap's share for XLA's compiled code (JAX's own LRU eviction, `jax_compilation_cache_max_size`);
the rest is for the traced exports in `export/` and the compiled executables in `executable/`
(mjx_model.aot, least recently used first)."""
ATIME_SUFFIX, ENTRY_SUFFIX = "-atime", "-cache"
"""JAX's names for an XLA entry (`<key>-cache`) and its last use (`<key>-atime`, nanoseconds)."""

P = ParamSpec("P")
R = TypeVar("R")


@dataclass(frozen=True)
class Runtime:
    """What `configure` achieved: float64 on, the host devices JAX has, the compilation cache."""

    float64: bool
    host_devices: int
    requested_devices: int
    note: str | None = None
    cache_dir: str | None = None


def cache_dir() -> Path | None:
    """Where JAX's persistent compilation cache lives: HOPSWEEP_CACHE_DIR, else the user's cache folder
    ($XDG_CACHE_HOME or ~/.cache)/hopsweep/jax; None when HOPSWEEP_CACHE_DIR is "off"."""
    override = os.environ.get(CACHE_DIR_ENV)
    if override:
        return None if override.lower() == "off" else Path(override)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "hopsweep" / "jax"


class CacheSettingError(ValueError):
    """HOPSWEEP_CACHE_MAX_BYTES set to what is not a size (the CLI exits 2 with the message)."""


def cache_max_bytes() -> int:
    """The compile cache's size cap: HOPSWEEP_CACHE_MAX_BYTES, else DEFAULT_CACHE_MAX_BYTES.

    Raises:
      CacheSettingError: HOPSWEEP_CACHE_MAX_BYTES is not a whole number of bytes >= 1 MiB.
    """
    text = os.environ.get(CACHE_MAX_ENV, "").strip()
    if not text:
        return DEFAULT_CACHE_MAX_BYTES
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 2**20:
        raise CacheSettingError(
            f"{CACHE_MAX_ENV}={text!r}: allowed: a whole number of bytes >= 1048576 (1 MiB), e.g. "
            f"{DEFAULT_CACHE_MAX_BYTES} (the default); {CACHE_DIR_ENV}=off turns the cache off"
        )
    return value


def stamp_unused_entries(folder: Path) -> None:
    """Give each XLA entry without a last-use stamp one (its file's time): entries written with eviction
    off have none, and JAX's eviction reads every entry's stamp."""
    for entry in folder.glob(f"*{ENTRY_SUFFIX}"):
        stamp = entry.with_name(entry.name.removesuffix(ENTRY_SUFFIX) + ATIME_SUFFIX)
        if not stamp.exists():
            try:
                stamp.write_bytes(entry.stat().st_mtime_ns.to_bytes(8, "little"))
            except OSError:
                pass  # a folder we cannot write: JAX cannot cache there either


def default_host_devices() -> int:
    """HOPSWEEP_HOST_DEVICES, else the cores this process may run on."""
    return int(os.environ.get(HOST_DEVICES_ENV, "0")) or len(os.sched_getaffinity(0))


def configure(host_devices: int | None = None, *, quiet: bool = False) -> Runtime:
    """Enable float64 and split the CPU into `host_devices` XLA devices (default: one per core).

    Args:
      host_devices: devices to create; None for default_host_devices().
      quiet: do not warn when the split is no longer possible.

    Returns:
      Runtime; `note` says why the split did not happen (JAX had already started, or XLA_FLAGS sets it).
    """
    wanted = host_devices or default_host_devices()
    note = None
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        note = "XLA_FLAGS sets xla_force_host_platform_device_count; left as it is"
    elif jax.config.jax_num_cpu_devices != wanted:
        try:
            jax.config.update("jax_num_cpu_devices", wanted)
        except RuntimeError:
            note = (
                f"JAX had already started, so the CPU could not be split into {wanted} devices; "
                f"call mjx_model.runtime.configure() before any other JAX use for multi-core batches"
            )
    jax.config.update("jax_enable_x64", True)
    cache = cache_dir()
    if cache is not None:
        # A compiled engine is reused by every later run, chunk and worker with the same shapes: a second
        # `hopsweep run` skips XLA's compile (measured: 21 s -> 7 s to the first variant; the rest is
        # tracing, which the cache does not hold).
        jax.config.update("jax_compilation_cache_dir", str(cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
        if importlib.util.find_spec("filelock") is not None:  # JAX's capped cache locks with it
            if cache.is_dir():
                stamp_unused_entries(cache)
            jax.config.update("jax_compilation_cache_max_size", int(cache_max_bytes() * XLA_SHARE))
        else:
            note = note or "the package filelock is missing: the compile cache is not capped (pip install it)"
    if note and not quiet:
        warnings.warn(f"hopsweep: {note}", RuntimeWarning, stacklevel=2)
    return Runtime(True, jax.local_device_count(), wanted, note, None if cache is None else str(cache))


def float64(fn: Callable[P, R]) -> Callable[P, R]:
    """Run `fn` with JAX's 64-bit types enabled, whatever the process-wide setting."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper


EXECUTABLE_LOAD_EVENT = "/hopsweep/aot/executable_load_duration"
"""The jax.monitoring event of a saved executable's load (mjx_model.aot), which stands in for a compile."""


class CompileCounter:
    """Counts XLA compilations (or their loads) and their seconds through jax.monitoring's events."""

    EVENTS = (
        "/jax/core/compile/jaxpr_trace_duration",
        "/jax/core/compile/jaxpr_to_mlir_module_duration",
        "/jax/core/compile/backend_compile_duration",
        EXECUTABLE_LOAD_EVENT,
    )
    """Tracing, lowering and XLA compilation, or a saved executable's load: together, the wait before a
    new function first runs."""
    COUNTED = EVENTS[2:]
    """One of these per compiled function: XLA's compile (or its cache load), or the executable's load."""

    def __init__(self) -> None:
        self.count = 0
        self.seconds = 0.0
        jax.monitoring.register_event_duration_secs_listener(self._on_event)

    def _on_event(self, name: str, seconds: float, **_: object) -> None:
        if name in self.EVENTS:
            self.count += name in self.COUNTED
            self.seconds += seconds


@functools.cache
def compile_counter() -> CompileCounter:
    """The process's one CompileCounter (registered on first use)."""
    return CompileCounter()
