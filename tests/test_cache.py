"""The compile cache: a corrupted entry (XLA's code or hopsweep's traced export) is compiled again with the
same numbers and said once, in one line; the size cap evicts the least recently used entries; and
`hopsweep cache [--clear]` shows the folder, size and entries, and empties it.

Each process below is a new one (JAX sets its persistent cache up once per process), with its own cache
folder; a tiny function stands in for the engine (the cache round trip is the same: tests/test_aot.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from mjx_model import aot, runtime
from results import dataset
from sweep import cache
from sweep.cli import app

SCRIPT = """
import json, sys, warnings
import numpy as np
from mjx_model import aot, runtime
from results import dataset
runtime.configure(quiet=True)
import jax, jax.numpy as jnp
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # cache even a tiny function
out = {}
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    n, size = int(sys.argv[1]), int(sys.argv[2])  # functions; values of the constant each one holds
    for k in range(n):
        c = np.random.default_rng(k).random(size)  # incompressible: the entry holds it whole
        g = jax.jit(lambda x, c=c: jnp.sin(x) * 2.0 + jnp.sum(jnp.sin(x[:, None] * c), 1))
        f = aot.call_cached(g, key=f"cache-{k}")
        out[k] = np.asarray(f(np.linspace(0.0, 1.0, 7))).tolist()
print(json.dumps({"y": out, "warnings": [f"{w.category.__name__}: {w.message}" for w in caught]}))
"""


def _run(folder, n: int = 1, max_bytes: int | None = None, size: int = 1) -> dict:
    env = {**os.environ, runtime.CACHE_DIR_ENV: str(folder)}
    env.pop(runtime.CACHE_MAX_ENV, None)
    if max_bytes is not None:
        env[runtime.CACHE_MAX_ENV] = str(max_bytes)
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(n), str(size)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("part", ["xla", "export", "executable"])
def test_a_corrupted_entry_is_compiled_again_said_once_with_the_same_numbers(tmp_path, part):
    first = _run(tmp_path)
    assert first["warnings"] == []
    (executable,) = (tmp_path / aot.EXECUTABLES).glob("*.bin")
    if part == "executable":
        entry = executable
    else:  # without the saved executable, which a later process loads first, the entry is read
        executable.unlink()
        (entry,) = tmp_path.glob("*-cache") if part == "xla" else (tmp_path / aot.EXPORTS).glob("*.bin")
    entry.write_bytes(b"\x00 not a cache entry \xff" * 8)
    second = _run(tmp_path)
    assert second["y"] == first["y"]
    assert len(second["warnings"]) == 1, second["warnings"]  # one line, hopsweep's, no raw JAX warning
    assert second["warnings"][0].startswith(f"CacheEntryWarning: hopsweep: the compile cache entry {entry}")
    assert "could not be read" in second["warnings"][0]
    third = _run(tmp_path)
    assert third == first  # no warning again
    # The corrupted export is replaced; the corrupted XLA entry deleted, and the second run's compile, XLA's
    # own, saved as an executable that the third loads; the corrupted executable deleted, and none saved
    # again from code loaded from XLA's cache (it cannot be serialized again).
    assert entry.exists() == (part == "export")
    assert executable.exists() == (part == "xla")


LAPACK_SCRIPT = """
import json
import numpy as np
from mjx_model import aot, runtime
runtime.configure(quiet=True)
import jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
a = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
solve = jax.jit(lambda m, b: jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(m), b))
f = aot.call_cached(solve, "lapack")
print(json.dumps(np.asarray(f(a, np.ones(3))).tolist()))
"""


def test_a_saved_executable_that_calls_lapack_loads_in_a_new_process(tmp_path):
    """A loaded executable skips the lowering that registers JAX's LAPACK kernels (the MJX step's 10x10
    factorisations in 3D call them): without aot._lapack_initializer the second process crashes."""
    env = {**os.environ, runtime.CACHE_DIR_ENV: str(tmp_path)}
    outs = []
    for _ in range(2):
        proc = subprocess.run(
            [sys.executable, "-c", LAPACK_SCRIPT], capture_output=True, text=True, timeout=300, env=env
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        outs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        assert len(list((tmp_path / aot.EXECUTABLES).glob("*.bin"))) == 1
    a = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
    np.testing.assert_allclose(outs[0], np.linalg.solve(a, np.ones(3)), rtol=1e-14)  # a 3x3 at round-off
    assert outs[1] == outs[0]  # the same executable


@pytest.mark.slow
def test_the_cap_evicts_the_least_recently_used_compiled_functions(tmp_path):
    """A 1 MiB cap (768 KiB for XLA's code, 256 KiB for the exports and executables): 12 functions, each
    holding a 10000-value constant (80 kB in its compiled code, in its export and in its executable),
    overflow both; the least recently used are deleted, and what stays fits the cap."""
    cap = 2**20
    first = _run(tmp_path, n=12, max_bytes=cap, size=10_000)
    assert first["warnings"] == []
    c = cache.info()  # this process's view with the same settings
    assert c.folder is not None
    sizes = [p.stat().st_size for p in tmp_path.glob("*-cache")]
    assert len(sizes) < 12, "nothing was evicted: the test no longer overflows the cap"
    assert sum(sizes) <= cap * runtime.XLA_SHARE
    exports = sum(
        p.stat().st_size for d in (aot.EXPORTS, aot.EXECUTABLES) for p in (tmp_path / d).glob("*.bin")
    )
    assert exports <= cap - int(cap * runtime.XLA_SHARE)
    again = _run(tmp_path, n=12, max_bytes=cap, size=10_000)
    assert again["y"] == first["y"]  # evicted functions are compiled again, to the same numbers


def test_old_entries_without_a_use_stamp_are_stamped(tmp_path):
    """Entries written with no cap have no last-use stamp; JAX's eviction reads every entry's stamp."""
    entry = tmp_path / "jit_f-0123-cache"
    entry.write_bytes(b"x" * 10)
    runtime.stamp_unused_entries(tmp_path)
    stamp = tmp_path / "jit_f-0123-atime"
    assert int.from_bytes(stamp.read_bytes(), "little") == entry.stat().st_mtime_ns


def test_executables_then_exports_are_evicted_least_recently_used_first(tmp_path):
    """Past the cap, executables go first (an evicted one costs a later process a few tenths of a second,
    an evicted export its tracing), each folder least recently used first."""
    exports, executables = tmp_path / aot.EXPORTS, tmp_path / aot.EXECUTABLES
    ages = {exports: (300, 100), executables: (50, 200, 20)}  # seconds since last use
    for folder, folder_ages in ages.items():
        folder.mkdir()
        for i, age_s in enumerate(folder_ages):
            p = folder / f"{i}.bin"
            p.write_bytes(b"x" * 1000)
            t = 1_000_000 - age_s
            os.utime(p, (t, t))
    aot._evict([executables, exports], 3000)
    assert sorted(p.name for p in executables.glob("*.bin")) == ["2.bin"]  # the most recently used
    assert sorted(p.name for p in exports.glob("*.bin")) == ["0.bin", "1.bin"]  # all kept
    aot._evict([executables, exports], 1000)
    assert list(executables.glob("*.bin")) == []
    assert sorted(p.name for p in exports.glob("*.bin")) == ["1.bin"]  # 0.bin was used longest ago


def test_hopsweep_cache_shows_and_clears_only_its_own_files(tmp_path, monkeypatch):
    monkeypatch.setenv(runtime.CACHE_DIR_ENV, str(tmp_path))
    monkeypatch.delenv(runtime.CACHE_MAX_ENV, raising=False)
    (tmp_path / "export").mkdir()
    for name, size in (("jit_a-1-cache", 3 * 2**20), ("jit_a-1-atime", 8), ("jit_b-2-cache", 2**20)):
        (tmp_path / name).write_bytes(b"x" * size)
    (tmp_path / "export" / "e.bin").write_bytes(b"x" * 2**19)
    (tmp_path / "executable").mkdir()
    (tmp_path / "executable" / "x.bin").write_bytes(b"x" * 2**20)
    (tmp_path / "notes.txt").write_text("the user's own file")
    r = CliRunner().invoke(app, ["cache"])
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines() == [
        f"compile cache: {tmp_path} (HOPSWEEP_CACHE_DIR sets it)",
        "  4 entries: 2 compiled functions (XLA, 4.0 MiB), 1 traced exports (0.5 MiB) and 1 saved "
        "executables (1.0 MiB)",
        "  5.5 MiB of its cap 1.00 GiB (HOPSWEEP_CACHE_MAX_BYTES sets it, in bytes; 75% for compiled "
        "functions): past it the least recently used entries are deleted",
    ]
    r = CliRunner().invoke(app, ["cache", "--clear"])
    assert r.exit_code == 0, r.output
    assert r.stdout.startswith(f"cleared 4 entries (5.5 MiB) from {tmp_path}\n")
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["notes.txt"]
    monkeypatch.setenv(runtime.CACHE_MAX_ENV, "lots")
    r = CliRunner().invoke(app, ["cache"])
    assert (
        r.exit_code == 2 and "HOPSWEEP_CACHE_MAX_BYTES='lots': allowed: a whole number of bytes" in r.stderr
    )


@pytest.mark.slow
def test_a_corrupted_engine_entry_gives_the_same_rows_and_one_warning_line(tmp_path):
    """`hopsweep run` of a tiny MJX config, its XLA cache entry overwritten, run again: one `warning:` line
    naming the entry, the same rows bit for bit (the same compiled function, compiled again); the run
    after that warns no more."""
    config_path = tmp_path / "tiny.yaml"
    config_path.write_text(
        "name: tiny\nduration_s: 0.05\nchunk_size: 2\nstep_check: false\n"  # one compiled function
        "design:\n  body_mass_kg: {values: [4.0, 5.0]}\n"
    )
    root = str(Path(__file__).resolve().parent.parent)
    env = {**os.environ, runtime.CACHE_DIR_ENV: str(tmp_path / "cache")}
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")])
    env.pop(runtime.CACHE_MAX_ENV, None)

    def run(name: str) -> str:
        args = [sys.executable, "-c", "from sweep.cli import main; main()", "run", str(config_path)]
        args += ["--output", str(tmp_path / name)]
        proc = subprocess.run(args, capture_output=True, text=True, timeout=600, env=env)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return proc.stderr

    assert "warning: the compile cache" not in run("first")
    entries = list((tmp_path / "cache").glob("*-cache"))
    assert entries
    for executable in (tmp_path / "cache" / aot.EXECUTABLES).glob("*.bin"):
        executable.unlink()  # loaded first where there is one: without it, XLA's entry is read
    for entry in entries:
        entry.write_bytes(b"garbage")
    warned = [line for line in run("second").splitlines() if "compile cache entry" in line]
    assert len(warned) == 1 and warned[0].startswith("warning: the compile cache entry "), warned
    assert "could not be read" in warned[0] and "CacheEntryWarning" not in warned[0]
    assert "compile cache entry" not in run("third")
    first = dataset.read_run(tmp_path / "first")
    for name in ("second", "third"):
        pd.testing.assert_frame_equal(dataset.read_run(tmp_path / name), first, check_exact=True)
