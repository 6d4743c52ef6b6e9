"""The structure of `hopsweep check`'s run-time estimate (sweep.estimate): per engine, per batch, per cache.

No timing is asserted: the constants are measured by benchmarks/estimate_constants.py and checked against
real runs by benchmarks/bench_estimate.py. These tests check that the estimate uses the run's engine and
batch the way its docstring says, whatever the measured numbers are.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from mjx_model import params, timestep
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design
from sweep import config, estimate
from sweep.cli import app

GRID = (
    "name: e\nengine: {engine}\nmode: {mode}\nduration_s: 1.0\nchunk_size: {chunk}\nactuator_model: ideal\n"
    "step_check: off\ndesign:\n  spring_k_n_per_m: {{linspace: [2000, 5000, {n}]}}\n"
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
    compile_s = c.compile_s["vertical:ideal"]
    warm_s = c.compile_warm_s["vertical:ideal"] if compile_s else 0.0
    assert est.run_s == pytest.approx(c.overhead_s + compile_s + sim, rel=1e-12)
    assert est.run_cached_s == pytest.approx(c.overhead_s + warm_s + sim, rel=1e-12)
    assert f"the {engine} engine" in est.basis


def test_engines_differ_and_native_has_no_compile():
    runs = {e: _estimate(e) for e in estimate.ENGINES}
    assert len({r.run_s for r in runs.values()}) == len(runs)  # not one engine's constants for all
    assert set(estimate.ENGINES["native"].compile_s.values()) == {0.0}
    assert runs["native"].run_s == runs["native"].run_cached_s and "no compile" in runs["native"].basis
    for e in ("mjx", "thesis"):  # these compile, and a full cache saves some of it, in every case
        c = estimate.ENGINES[e]
        assert all(0 < c.compile_warm_s[k] < c.compile_s[k] for k in c.compile_s)
        assert runs[e].run_cached_s < runs[e].run_s


@pytest.mark.parametrize("engine", list(estimate.ENGINES))
def test_every_case_has_each_of_its_constants(engine):
    c = estimate.ENGINES[engine]
    assert set(c.compile_s) == set(c.compile_warm_s) == set(c.s_per_variant_step)


@pytest.mark.parametrize("engine", list(estimate.ENGINES))
def test_time_per_variant_step_joins_the_measured_points(engine):
    c = estimate.ENGINES[engine]
    for key, points in c.s_per_variant_step.items():
        mode, actuator = key.split(":")
        batches = [b for b, _ in points]
        assert len(points) >= 2 and batches == sorted(set(batches)) and min(y for _, y in points) > 0
        for b, y in points:  # each measured batch at its own rate, to round-off
            assert c.s_per_step(b, mode, actuator) == pytest.approx(y, rel=1e-12)
        (b0, y0), (b1, y1) = points[:2]
        slope = (y0 - y1) / (1 / b0 - 1 / b1)  # between two batches: a + b / batch through both
        mid = round(2 / (1 / b0 + 1 / b1))
        assert c.s_per_step(mid, mode, actuator) == pytest.approx(y1 + slope * (1 / mid - 1 / b1), rel=1e-12)
        assert min(y0, y1) <= c.s_per_step(mid, mode, actuator) <= max(y0, y1)
        if b0 > 1:  # fewer variants than measured share the per-step fixed cost less: dearer, on that line
            assert c.s_per_step(1, mode, actuator) == pytest.approx(y0 + slope * (1 - 1 / b0), rel=1e-12)
            assert c.s_per_step(1, mode, actuator) > y0
        big, rate = points[-1]
        assert c.s_per_step(8 * big, mode, actuator) == rate  # beyond the largest: its rate, no cheaper
    # the same 1024 variants in bigger chunks: no more simulation, one compiled shape either way
    small, big = (_estimate(engine, chunk=ch, n=1024) for ch in (16, 1024))
    assert big.run_cached_s <= small.run_cached_s


def test_mjx_per_variant_step_cost_falls_with_the_batch():
    c = estimate.ENGINES["mjx"]  # a call's per-step fixed cost is shared by its batch (docs/performance.md)
    assert c.s_per_step(16) > c.s_per_step(1024)


@pytest.mark.parametrize("mode", ["vertical", "3d"])
@pytest.mark.parametrize("actuator", ["ideal", "dc_motor"])
def test_each_mode_and_actuator_takes_its_own_constants(mode, actuator):
    c = estimate.ENGINES["mjx"]
    text = GRID.format(engine="mjx", mode=mode, chunk=64, n=256).replace("ideal", actuator)
    kind = estimate.CONSTANTS_KIND[mode]  # the controller the constants were measured with
    est = estimate.for_config(config.parse(text + f"controller:\n  kind: {kind}\n"))[1]
    n_columns = 3 + len(Design.field_names()) + len(METRIC_NAMES) + len(params.derived(Design())) + 1
    build = 4 * (c.build_s[0] + 64 * c.build_s[1])
    # timestep_s: auto takes 0.5 ms for these designs in vertical mode, and at most MAX_STEP_3D_S in 3D
    steps = round(1.0 / (timestep.MAX_STEP_3D_S if mode == "3d" else 0.0005))
    sim = 4 * 64 * steps * c.s_per_step(64, mode, actuator)
    key = estimate.case(mode, actuator)
    assert est.run_s == pytest.approx(c.overhead_s + c.compile_s[key] + sim + build, rel=1e-12)
    assert est.run_cached_s == pytest.approx(c.overhead_s + c.compile_warm_s[key] + sim + build, rel=1e-12)
    engine_b = 64 * estimate.RSS_PER_VARIANT_B[key]
    summary_b = 256 * n_columns * estimate.END_READ_B_PER_VALUE * (1 + estimate.FEASIBLE_COPY_SHARE)
    assert est.memory_bytes == pytest.approx(estimate.BASE_RSS_B[mode] + max(engine_b, summary_b), rel=1e-12)
    assert f"{mode} mode ({actuator}, {kind} control)" in est.basis


def test_the_step_check_is_counted_at_half_the_step():
    on = config.parse(
        GRID.format(engine="mjx", mode="vertical", chunk=64, n=1024).replace("step_check: off\n", "")
    )
    sp, est = estimate.for_config(on)
    spec = on.step_check_spec()
    rows = spec.max_reported + max(spec.min_rows, int(np.ceil(spec.share * 1024)))  # 64 + 52 of 1024
    calls = estimate.step_check_calls(sp, on.engine_options(), spec)
    assert calls == [(0.00025, 128, 1)] and rows == 116  # one call padded to 128 rows, at 0.25 ms
    off = estimate.for_config(config.parse(GRID.format(engine="mjx", mode="vertical", chunk=64, n=1024)))[1]
    c = estimate.ENGINES["mjx"]
    extra = 128 * 4000 * c.s_per_step(128) + c.build_s[0] + 128 * c.build_s[1] + c.compile_s["vertical:ideal"]
    assert est.run_s - off.run_s == pytest.approx(extra, rel=1e-12)  # its steps and its own compiled shape
    assert "the step check's 128 rows at half the step included" in est.basis
    small = estimate.step_check_calls(sp, on.engine_options(), spec.model_copy(update={"whole_up_to": 2000}))
    assert small == [(0.00025, 256, 4)]  # a run of at most whole_up_to rows is re-checked whole
    assert estimate.step_check_calls(sp, on.engine_options(), None) == []
    # with 3 scenarios each chosen design is re-checked under all three: 348 rows in calls of 256
    assert estimate.step_check_calls(sp, on.engine_options(), spec, scenarios=3) == [(0.00025, 256, 2)]


CONTROLLED = [(e, key) for e, c in estimate.ENGINES.items() for key in c.controllers]


@pytest.mark.parametrize(("engine", "key"), CONTROLLED)
def test_a_controller_kind_is_priced_by_its_cost(engine, key):
    mode, kind = key.split(":")
    c = estimate.ENGINES[engine]
    base, other = (
        estimate.for_config(
            config.parse(
                GRID.format(engine=engine, mode=mode, chunk=64, n=256) + f"controller:\n  kind: {k}\n"
            )
        )[1]
        for k in (estimate.CONSTANTS_KIND[mode], kind)
    )
    cost = c.controllers[key]
    dt = timestep.MAX_STEP_3D_S if mode == "3d" else 0.0005  # auto's step for these designs
    sim = 4 * 64 * round(1.0 / dt) * c.s_per_step(64, mode, "ideal")  # 4 chunks of 64, 1 s
    build = 4 * (c.build_s[0] + 64 * c.build_s[1])
    case = estimate.case(mode, "ideal")
    assert base.run_s == pytest.approx(c.overhead_s + c.compile_s[case] + sim + build, rel=1e-12)
    compiled = c.compile_s[case] * cost.compile_x + cost.first_call_s  # one compiled shape
    loaded = c.compile_warm_s[case] * cost.load_x + cost.first_call_s
    assert other.run_s == pytest.approx(c.overhead_s + compiled + cost.step_x * sim + build, rel=1e-12)
    assert other.run_cached_s == pytest.approx(c.overhead_s + loaded + cost.step_x * sim + build, rel=1e-12)
    assert f"{kind} control" in other.basis
    assert cost != estimate.ControllerCost()  # an entry that costs the same as the base kind is noise


def test_a_first_calls_cost_counts_each_batch_size_once(monkeypatch):
    c = estimate.ENGINES[
        "native"
    ]  # the step check re-runs all 8 rows unpadded: the run's batch, half its step
    text = GRID.format(engine="native", mode="vertical", chunk=8, n=8).replace("step_check: off\n", "")
    cfg = config.parse(text + "controller:\n  kind: min_energy\n")
    runs = {}
    for first in (0.0, 100.0):
        monkeypatch.setitem(c.controllers, "vertical:min_energy", estimate.ControllerCost(first_call_s=first))
        runs[first] = estimate.for_config(cfg)[1]
    assert "for 2 compiled shapes" not in runs[100.0].basis  # the native engine compiles nothing
    assert runs[100.0].run_s - runs[0.0].run_s == pytest.approx(100.0, rel=1e-12)  # two steps, one batch


def test_a_kind_without_a_cost_costs_what_the_measured_kind_does():
    assert estimate.ENGINES["mjx"].controller("3d", "ramp") == estimate.ControllerCost()
    assert estimate.ENGINES["thesis"].controller("vertical", "ramp") == estimate.ControllerCost()


@pytest.mark.parametrize(("n", "k"), [(60, 2), (60, 3)])
def test_reported_designs_is_the_expected_front_of_independent_objectives(n, k):
    from results.analyse import pareto_mask

    rng = np.random.default_rng(0)  # the mean front of 2000 draws of n designs with k independent objectives
    sizes = [
        pareto_mask(
            pd.DataFrame(rng.random((n, k)), columns=[f"o{i}" for i in range(k)]),
            [(f"o{i}", "minimise") for i in range(k)],
        ).sum()
        for _ in range(2000)
    ]
    se = np.std(sizes) / np.sqrt(len(sizes))  # 0.04 for two objectives, 0.06 for three
    assert abs(np.mean(sizes) - estimate.expected_front(n, k)) < 4 * se  # 4 standard errors
    assert estimate.reported_designs(n, k, cap=10**6) == np.ceil(estimate.expected_front(n, k))
    assert estimate.reported_designs(n, 1, cap=64) == 1 and estimate.reported_designs(n, 0, cap=64) == 60
    assert estimate.reported_designs(n, k, cap=3) == 3


def test_the_step_check_counts_the_reported_designs_of_the_objectives():
    text = GRID.format(engine="mjx", mode="vertical", chunk=64, n=1024).replace("step_check: off\n", "")
    sp, _ = estimate.for_config(config.parse(text))
    spec = config.parse(text).step_check_spec()
    opts = config.parse(text).engine_options()
    # one objective: its best design and a sample of 52: 53 rows, one call padded to 64
    assert estimate.step_check_calls(sp, opts, spec, n_objectives=1) == [(0.00025, 64, 1)]
    # two: H_1024 = 7.5, 8 reported; none: every feasible design may be reported, the cap of 64 counted
    assert estimate.reported_designs(1024, 2, spec.max_reported) == 8
    assert estimate.step_check_calls(sp, opts, spec, n_objectives=0) == [(0.00025, 128, 1)]
    one = estimate.for_config(config.parse(text + "objectives:\n  - minimise: total_mass_kg\n"))[1]
    assert "the step check's 64 rows at half the step included" in one.basis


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
    # the step check re-checks the 4 rows whole, each step's group at half of it, padded to one size
    checked = estimate.step_check_calls(sp, light.engine_options(), light.step_check_spec())
    assert sorted(checked) == sorted((0.5 * dt, 4, 1) for dt, _, _ in calls)
    assert "4 compiled shapes" in est.basis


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
