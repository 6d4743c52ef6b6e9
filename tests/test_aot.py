"""The saved export and executable (mjx_model/aot.py): a later process calls them without tracing, with the
same numbers; a corrupt export is traced again, a corrupt executable loaded from the export. A tiny
function stands in for the engine (the round trip is the same; tests/test_same_numbers.py runs the
engine itself through it, tests/test_cache.py runs it in new processes)."""

from __future__ import annotations

import pickle
import warnings
import zlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_model import Controller, Design, aot, engine
from mjx_model.contract import EngineOptions


def _fresh(traces: list):
    """A new jitted function (as in a new process) that records each time it is traced."""

    def f(x, pair):
        traces.append(1)
        return {"sum": jnp.sin(x) + pair[0], "prod": x * pair[1]}

    return aot.call_cached(jax.jit(f), key="test")


def test_second_process_loads_without_tracing_and_corrupt_artefact_is_retraced(tmp_path, monkeypatch):
    monkeypatch.setenv("HOPSWEEP_CACHE_DIR", str(tmp_path))
    x, pair = jnp.linspace(0.0, 1.0, 5), (jnp.ones(5), jnp.full(5, 3.0))
    want = {"sum": np.sin(np.linspace(0.0, 1.0, 5)) + 1.0, "prod": np.linspace(0.0, 3.0, 5)}
    traces: list = []
    first = _fresh(traces)(x, pair)
    (artefact,) = (tmp_path / "export").iterdir()
    (executable,) = (tmp_path / "executable").iterdir()
    assert len(traces) == 1
    second = _fresh(traces)(x, pair)
    assert len(traces) == 1  # loaded, not traced
    for k in want:
        np.testing.assert_array_equal(np.asarray(second[k]), np.asarray(first[k]))
        np.testing.assert_allclose(np.asarray(second[k]), want[k], rtol=1e-15)
    executable.unlink()  # the export's path: deserialized and lowered, not traced
    from_export = _fresh(traces)(x, pair)
    assert len(traces) == 1
    np.testing.assert_array_equal(np.asarray(from_export["sum"]), np.asarray(first["sum"]))
    executable.unlink()  # written again: the tiny function is below XLA's cache's minimum compile time
    artefact.write_bytes(b"not an export")
    with pytest.warns(aot.CacheEntryWarning, match="could not be read"):
        third = _fresh(traces)(x, pair)
    assert len(traces) == 2  # traced again
    np.testing.assert_array_equal(np.asarray(third["prod"]), np.asarray(first["prod"]))


def test_a_corrupt_executable_is_said_once_and_the_export_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("HOPSWEEP_CACHE_DIR", str(tmp_path))
    x, pair = jnp.linspace(0.0, 1.0, 5), (jnp.ones(5), jnp.full(5, 3.0))
    traces: list = []
    first = _fresh(traces)(x, pair)
    (executable,) = (tmp_path / "executable").iterdir()
    executable.write_bytes(b"not an executable")
    with pytest.warns(aot.CacheEntryWarning, match="could not be read.*loaded from its export") as caught:
        second = _fresh(traces)(x, pair)
    assert len(caught) == 1
    assert len(traces) == 1  # the export's path: not traced
    for k in first:
        np.testing.assert_array_equal(np.asarray(second[k]), np.asarray(first[k]))
    # The tiny function is below XLA's cache's minimum compile time, so it compiled afresh and its
    # executable was written anew: a third process loads it, without a warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        third = _fresh(traces)(x, pair)
    assert len(traces) == 1
    np.testing.assert_array_equal(np.asarray(third["prod"]), np.asarray(first["prod"]))


def test_other_shapes_get_their_own_artefact_and_off_disables(tmp_path, monkeypatch):
    monkeypatch.setenv("HOPSWEEP_CACHE_DIR", str(tmp_path))
    traces: list = []
    fn = _fresh(traces)
    fn(jnp.ones(3), (jnp.ones(3), jnp.ones(3)))
    fn(jnp.ones(4), (jnp.ones(4), jnp.ones(4)))
    assert len(list((tmp_path / "export").iterdir())) == 2
    monkeypatch.setenv("HOPSWEEP_CACHE_DIR", "off")
    fn2 = _fresh(traces)
    fn2(jnp.ones(3), (jnp.ones(3), jnp.ones(3)))
    fn2(jnp.ones(3), (jnp.ones(3), jnp.ones(3)))
    assert len(traces) == 3  # plain jit: traced once, cached in-process


def _with_options(options: dict, key: str | None):
    return aot.jit(lambda x: jnp.exp(x) * 2.0, key, options)


def test_compiler_options_reach_xla_on_every_path(tmp_path, monkeypatch):
    """The engine's XLA options (engine.XLA_OPTIONS) must reach the compile whether the function is
    exported, loaded from its export or jitted plainly: an option XLA does not know is refused on each."""
    x = jnp.linspace(0.0, 1.0, 4)
    for cache in (str(tmp_path), "off"):
        monkeypatch.setenv("HOPSWEEP_CACHE_DIR", cache)
        for key in ("options", None):
            with pytest.raises(jax.errors.JaxRuntimeError, match="xla_no_such_option"):
                _with_options({"xla_no_such_option": True}, key)(x)
    monkeypatch.setenv("HOPSWEEP_CACHE_DIR", str(tmp_path))
    legacy = {"xla_cpu_use_fusion_emitters": False}
    exported = _with_options(legacy, "legacy")(x)  # traced and saved
    loaded = _with_options(legacy, "legacy")(x)  # from the saved export
    with pytest.raises(jax.errors.JaxRuntimeError, match="xla_no_such_option"):
        _with_options({"xla_no_such_option": True}, "legacy")(x)  # the loaded export is compiled with them
    np.testing.assert_array_equal(np.asarray(loaded), np.asarray(exported))
    np.testing.assert_allclose(np.asarray(exported), 2.0 * np.exp(np.linspace(0.0, 1.0, 4)), rtol=1e-15)


def test_the_mjx_engine_compiles_with_its_xla_options(tmp_path, monkeypatch):
    """engine.XLA_OPTIONS reaches the engine's compile (an unknown option is refused there)."""
    monkeypatch.setenv("HOPSWEEP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(engine, "XLA_OPTIONS", {"xla_no_such_option": True})
    designs, options = Design.stack([Design()] * 2), EngineOptions("vertical", 0.01, 0.0005)
    with pytest.raises(jax.errors.JaxRuntimeError, match="xla_no_such_option"):
        engine.simulate(designs, Controller("ramp"), options)


def test_an_executable_whose_first_run_fails_is_said_once_and_the_export_runs(tmp_path, monkeypatch):
    """An executable that loads but cannot run (here: recorded for both host devices, where it was compiled
    for one) is deleted at its first call with one warning, and the same numbers come from the export."""
    monkeypatch.setenv("HOPSWEEP_CACHE_DIR", str(tmp_path))
    if jax.local_device_count() < 2:
        pytest.skip("needs two host devices")
    x, pair = jnp.linspace(0.0, 1.0, 5), (jnp.ones(5), jnp.full(5, 3.0))
    traces: list = []
    first = _fresh(traces)(x, pair)
    (executable,) = (tmp_path / "executable").iterdir()
    *rest, device_ids = pickle.loads(zlib.decompress(executable.read_bytes()))
    assert device_ids == [0]
    executable.write_bytes(zlib.compress(pickle.dumps((*rest, [0, 1]))))
    with pytest.warns(aot.CacheEntryWarning, match="could not be read \\(JaxRuntimeError\\)") as caught:
        second = _fresh(traces)(x, pair)
    assert len(caught) == 1
    assert len(traces) == 1  # from the export: not traced
    for k in first:
        np.testing.assert_array_equal(np.asarray(second[k]), np.asarray(first[k]))
