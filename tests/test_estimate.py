"""The structure of `hopsweep check`'s run-time estimate (sweep.estimate): per engine, per batch, per cache.

No timing is asserted: the constants are measured by benchmarks/estimate_constants.py and checked against
real runs by benchmarks/bench_estimate.py. These tests check that the estimate uses the run's engine and
batch the way its docstring says, whatever the measured numbers are.
"""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from mjx_model import timestep
from sweep import config, estimate
from sweep.cli import app

GRID = (
    "name: e\nengine: {engine}\nmode: {mode}\nduration_s: 1.0\nchunk_size: {chunk}\nactuator_model: ideal\n"
    "design:\n  spring_k_n_per_m: {{linspace: [2000, 5000, {n}]}}\n"
)


def _estimate(engine="mjx", mode="vertical", chunk=64, n=256) -> estimate.Estimate:
    cfg = config.parse(GRID.format(engine=engine, mode=mode, chunk=chunk, n=n))
    return estimate.for_config(cfg)[1]


@pytest.mark.parametrize("engine", list(estimate.ENGINES))
def test_estimate_is_the_engines_own_constants(engine):
    c = estimate.ENGINES[engine]
    est = _estimate(engine, chunk=64, n=256)
    sim = 4 * (
        64 * 2000 * c.s_per_step(64) + c.build_s[0] + 64 * c.build_s[1]
    )  # 4 chunks of 64, 1 s at 0.5 ms
    assert est.run_s == pytest.approx(c.overhead_s + c.compile_s + sim, rel=1e-12)
    assert est.run_cached_s == pytest.approx(c.overhead_s + c.compile_warm_s + sim, rel=1e-12)
    assert f"the {engine} engine" in est.basis


def test_engines_differ_and_native_has_no_compile():
    runs = {e: _estimate(e) for e in estimate.ENGINES}
    assert len({r.run_s for r in runs.values()}) == len(runs)  # not one engine's constants for all
    assert estimate.ENGINES["native"].compile_s == 0.0
    assert runs["native"].run_s == runs["native"].run_cached_s and "no compile" in runs["native"].basis
    for e in ("mjx", "thesis"):  # these compile, and a full cache saves some of it
        assert 0 < estimate.ENGINES[e].compile_warm_s < estimate.ENGINES[e].compile_s
        assert runs[e].run_cached_s < runs[e].run_s


@pytest.mark.parametrize("engine", list(estimate.ENGINES))
def test_time_per_variant_step_falls_with_the_batch(engine):
    c = estimate.ENGINES[engine]
    rates = [c.s_per_step(b) for b in (1, 16, 128, 1024, 8192)]
    assert all(x >= y for x, y in zip(rates, rates[1:], strict=False))  # never dearer in a bigger batch
    assert rates[-1] > 0 and min(c.s_per_variant_step) >= 0
    # the same 1024 variants in bigger chunks: no more simulation, one compiled shape either way
    small, big = (_estimate(engine, chunk=ch, n=1024) for ch in (16, 1024))
    assert big.run_cached_s <= small.run_cached_s


def test_mjx_per_variant_step_cost_falls_with_the_batch():
    c = estimate.ENGINES["mjx"]  # a call's per-step fixed cost is shared by its batch (docs/performance.md)
    assert c.s_per_step(16) > c.s_per_step(1024)


def test_modes_and_actuators_scale_the_simulation():
    base = estimate.ENGINES["mjx"]
    vertical = _estimate("mjx", "vertical")
    flat = config.parse(GRID.format(engine="mjx", mode="3d", chunk=64, n=256))
    three_d = estimate.for_config(flat)[1]
    step, comp = base.mode_factors["3d"]
    build = 4 * (base.build_s[0] + 64 * base.build_s[1])
    sim = 4 * 64 * 2000 * base.s_per_step(64)
    # timestep_s: auto takes 0.5 ms for these designs in vertical mode, and at most MAX_STEP_3D_S in 3D
    sim_3d = 4 * 64 * round(1.0 / timestep.MAX_STEP_3D_S) * base.s_per_step(64)
    assert three_d.run_s == pytest.approx(
        base.overhead_s + comp * base.compile_s + step * sim_3d + build, rel=1e-12
    )
    assert three_d.run_s != vertical.run_s
    motor = estimate.for_config(
        config.parse(
            GRID.format(engine="mjx", mode="vertical", chunk=64, n=256).replace(
                "actuator_model: ideal", "actuator_model: dc_motor"
            )
        )
    )[1]
    m_step, m_comp = base.actuator_factors["dc_motor"]
    assert motor.run_s == pytest.approx(
        base.overhead_s + m_comp * base.compile_s + m_step * sim + build, rel=1e-12
    )


def test_thesis_engine_in_3d_is_refused_naming_engine_and_mode(tmp_path):
    with pytest.raises(config.ConfigError, match="mode = '3d' is not allowed for engine 'thesis'"):
        _estimate("thesis", "3d")
    p = tmp_path / "t3d.yaml"
    p.write_text(GRID.format(engine="thesis", mode="3d", chunk=8, n=8).replace("actuator_model: ideal\n", ""))
    r = CliRunner().invoke(app, ["check", str(p)])
    assert r.exit_code == 2 and "engine: mode = '3d' is not allowed for engine 'thesis'" in r.stderr


def test_scenario_batches_and_the_timestep_ladder_count_calls_and_shapes():
    cfg = config.parse(
        GRID.format(engine="mjx", mode="vertical", chunk=40, n=4)
        + "scenarios:\n  drop_height_m: {uniform: [0.05, 0.15]}\n  count: 19\n"
    )
    sp, _ = estimate.for_config(cfg)  # 20 scenarios: 2 designs (40 variants) per chunk, 2 chunks
    assert estimate.engine_calls(sp, cfg.engine_options(), 20, 40) == [(0.0005, 40, 2)]
    assert estimate.engine_calls(sp, cfg.engine_options(), 20, 16) == [(0.0005, 16, 6)]  # 3 calls a chunk
    light = config.parse(
        "name: l\nduration_s: 0.2\ntimestep_s: auto\nchunk_size: 4\n"
        "design:\n  foot_mass_kg: {values: [0.005, 0.3, 0.3, 0.3]}\n"
    )
    sp, est = estimate.for_config(light)
    calls = estimate.engine_calls(sp, light.engine_options())
    assert len(calls) == 2 and {n for _, n, _ in calls} == {2, 4}  # the light foot alone, the rest padded
    assert "2 compiled shapes" in est.basis


def test_check_prints_both_caches_and_where_the_cache_is(tmp_path, monkeypatch):
    p = tmp_path / "c.yaml"
    p.write_text(GRID.format(engine="thesis", mode="vertical", chunk=8, n=8))
    monkeypatch.setenv("HOPSWEEP_CACHE_DIR", str(tmp_path / "cache"))
    r = CliRunner().invoke(app, ["check", str(p)])
    assert r.exit_code == 0, r.stderr
    assert "with an empty compile cache," in r.stdout and "when it holds this run's compiled" in r.stdout
    assert f"compile cache: {tmp_path / 'cache'} (0 compiled functions held" in r.stdout
    native = tmp_path / "n.yaml"
    native.write_text(GRID.format(engine="native", mode="vertical", chunk=8, n=8))
    r = CliRunner().invoke(app, ["check", str(native)])
    assert r.exit_code == 0 and "(the native engine compiles nothing)" in r.stdout
    assert "empty compile cache" not in r.stdout and "no compile" in r.stdout
    monkeypatch.setenv("HOPSWEEP_CACHE_DIR", "off")
    r = CliRunner().invoke(app, ["check", str(p)])
    assert "compile cache: off" in r.stdout
