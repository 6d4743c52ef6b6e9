"""Speed-ups that must change no number (issue 15): hop records flushed per block, batches in sub-batches.

Both are exact rearrangements of the same per-variant arithmetic, so the comparisons are bit for bit.
The thesis engine serves (seconds to compile); the MJX engine's block flush is checked against the
native engine, which flushes every step, by tests/test_native.py's cross-check.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_model import Controller, Design, hopstate, sharded
from mjx_model.contract import EngineOptions
from mjx_model.thesis import engine as thesis

DESIGNS = Design.from_columns(
    {"spring_k_n_per_m": np.linspace(2500.0, 5000.0, 6), "body_mass_kg": np.linspace(2.0, 4.0, 6)}
)
OPTIONS = EngineOptions(mode="vertical", duration_s=2.0, timestep_s=0.0005, actuator_model="dc_motor")


def _run() -> tuple[dict, dict]:
    thesis._sharded.cache_clear()
    res = thesis.simulate(DESIGNS, Controller(kind="ramp"), OPTIONS)
    return {k: np.asarray(v) for k, v in res.metrics.items()}, {k: np.asarray(v) for k, v in res.hops.items()}


def _same(a: dict, b: dict) -> list[str]:
    return [k for k in a if not np.array_equal(a[k], b[k], equal_nan=True)]


@pytest.fixture(scope="module")
def default_run():
    return _run()


def test_in_sub_batches_is_the_function_itself():
    # 10 variants in sub-batches of 4: three of 4, the last padded with two copies of variant 9.
    fn = jax.vmap(lambda a, shared: (a * shared["k"] + 1.0, jnp.stack([a, -a])), in_axes=(0, None))
    a, shared = jnp.arange(10.0), {"k": jnp.asarray(3.0)}
    whole = fn(a, shared)
    parts = sharded.in_sub_batches(fn, (0, None), 4)(a, shared)
    for x, y in zip(whole, parts, strict=True):
        assert x.shape == y.shape and np.array_equal(x, y)


def test_records_flushed_per_block_equal_records_written_every_step(default_run, monkeypatch):
    metrics, hops = default_run
    assert hopstate.block_steps(OPTIONS.timestep_s, OPTIONS.n_steps) > 1  # the default does flush per block
    assert np.nanmin(metrics["n_hops"]) >= 4  # enough touchdowns, lift-offs and apexes to compare
    monkeypatch.setattr(hopstate, "MAX_BLOCK_STEPS", 1)
    every_metrics, every_hops = _run()
    assert _same(metrics, every_metrics) == [] and _same(hops, every_hops) == []


def test_thesis_engine_in_sub_batches_gives_the_same_numbers(default_run, monkeypatch):
    monkeypatch.setattr(thesis, "SUB_BATCH", 2)  # 6 variants, 3 a device: two sub-batches each, one padded
    metrics, hops = _run()
    assert _same(default_run[0], metrics) == [] and _same(default_run[1], hops) == []
