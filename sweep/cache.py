"""The compile cache as a user sees it (`hopsweep cache`): its folder, its size against the cap, its entries,
and clearing it. What the cache holds and how it is capped is mjx_model.runtime's and mjx_model.aot's."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mjx_model import aot, runtime


@dataclass(frozen=True)
class CacheInfo:
    """What the compile cache holds: XLA's compiled functions, hopsweep's traced exports and their saved
    executables."""

    folder: Path | None
    """None: the cache is off (HOPSWEEP_CACHE_DIR=off)."""
    compiled: int
    compiled_bytes: int
    exports: int
    exports_bytes: int
    max_bytes: int
    executables: int = 0
    executables_bytes: int = 0

    @property
    def entries(self) -> int:
        return self.compiled + self.exports + self.executables

    @property
    def size_bytes(self) -> int:
        return self.compiled_bytes + self.exports_bytes + self.executables_bytes


def _artefacts(folder: Path) -> list[Path]:
    """An artefact folder's entries and any half-written ones (mjx_model.aot's names)."""
    return sorted(folder.glob("*.bin")) + sorted(folder.glob("*.bin*.tmp"))


def _files(folder: Path) -> tuple[list[Path], list[Path], list[Path], list[Path]]:
    """(XLA entries, their last-use stamps and JAX's lock file, exports, executables): only the names the
    cache writes, so a cache folder set to one that holds other files loses none of them."""
    compiled = sorted(folder.glob(f"*{runtime.ENTRY_SUFFIX}"))
    stamps = sorted(folder.glob(f"*{runtime.ATIME_SUFFIX}")) + [
        p for p in [folder / ".lockfile"] if p.exists()
    ]
    return compiled, stamps, _artefacts(folder / aot.EXPORTS), _artefacts(folder / aot.EXECUTABLES)


def _size(paths: list[Path]) -> int:
    total = 0
    for p in paths:
        try:
            total += p.stat().st_size
        except OSError:
            pass  # evicted by another process meanwhile
    return total


def info() -> CacheInfo:
    """The cache's folder, entries and size now.

    Raises:
      mjx_model.runtime.CacheSettingError: HOPSWEEP_CACHE_MAX_BYTES is not a size.
    """
    folder = runtime.cache_dir()
    cap = runtime.cache_max_bytes()
    if folder is None or not folder.is_dir():
        return CacheInfo(folder, 0, 0, 0, 0, cap)
    compiled, _, exports, executables = _files(folder)
    return CacheInfo(
        folder,
        len(compiled),
        _size(compiled),
        len(exports),
        _size(exports),
        cap,
        len(executables),
        _size(executables),
    )


def clear() -> CacheInfo:
    """Delete every entry of the cache (the folder stays); returns what was there."""
    before = info()
    if before.folder is not None and before.folder.is_dir():
        for group in _files(before.folder):
            for p in group:
                p.unlink(missing_ok=True)
    return before


def _mib(n: int) -> str:
    return f"{n / 2**30:.2f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"


def describe(c: CacheInfo) -> str:
    """The lines `hopsweep cache` prints."""
    if c.folder is None:
        return f"compile cache: off ({runtime.CACHE_DIR_ENV}=off): every run compiles"
    share = runtime.XLA_SHARE
    return "\n".join(
        [
            f"compile cache: {c.folder} ({runtime.CACHE_DIR_ENV} sets it)",
            f"  {c.entries} entries: {c.compiled} compiled functions (XLA, {_mib(c.compiled_bytes)}), "
            f"{c.exports} traced exports ({_mib(c.exports_bytes)}) and {c.executables} saved executables "
            f"({_mib(c.executables_bytes)})",
            f"  {_mib(c.size_bytes)} of its cap {_mib(c.max_bytes)} ({runtime.CACHE_MAX_ENV} sets it, in "
            f"bytes; {share:.0%} for compiled functions): past it the least recently used entries are "
            "deleted",
        ]
    )
