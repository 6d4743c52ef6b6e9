"""The step check at the end of `hopsweep run`: which rows it re-simulates at half their step, and that a
verdict that depends on the step is flagged (summary line, manifest, step_check.parquet, best.parquet)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from fake_engine import FakeEngine

from design.settings import StepCheckSpec
from results import layout
from results import step_check as rsc
from sweep import config, runner, step_check, summary
from sweep import plan as plan_mod

CONFIG = """\
name: stepfake
duration_s: 0.3
chunk_size: 40
design:
  actuator: CARE33H
  body_mass_kg: {{values: [4.0, 5.5, 6.0, 7.0]}}
  spring_k_n_per_m: {{values: [2000, 2500, 3000, 3500, 4000]}}
  base_radius_m: {{values: [0.1, 0.12, 0.14, 0.18]}}
constraints:
  stance_time_s: {{min: 0.1}}
  energy_margin_j: {{min: 0.0}}
objectives:
  - minimise: total_mass_kg
  - maximise: energy_margin_j
{extra}"""
N_ROWS = 80


class StepDependent(FakeEngine):
    """The fake engine, except that at a step finer than the run's the 5.5 kg designs lose their energy
    margin (the lightest feasible design's verdict then depends on the step)."""

    def __call__(self, designs, controller, options):
        res = super().__call__(designs, controller, options)
        if options.timestep_s < 0.0005:
            margin = res.metrics["energy_margin_j"]
            light = np.isclose(np.asarray(designs.body_mass_kg), 5.5) & np.isfinite(margin)
            res.metrics["energy_margin_j"] = np.where(light, -0.3, margin)
        return res


def _run(tmp_path, engine, extra: str = "", resume: bool = False):
    p = tmp_path / "stepfake.yaml"
    p.write_text(CONFIG.format(extra=extra))
    the_plan = plan_mod.build(config.load(p))
    out = tmp_path / "run"
    result = runner.run(the_plan, output=out, engine=FakeEngine(), resume=resume)
    return summary.summarise(result, the_plan, engine=engine), out


def _table(out, name: str) -> pd.DataFrame:
    return pd.read_parquet(out / layout.SEARCH_DIR / layout.table_name(name))


def _manifest(out) -> dict:
    return json.loads((out / layout.MANIFEST_NAME).read_text())


def test_sample_is_seeded_and_holds_the_reported_rows():
    rows = pd.DataFrame({"variant": np.arange(1000)})
    reported = [7, 500, 999]
    a = rsc.select(rows, reported, share=0.05, min_rows=32, max_reported=64, seed=3)
    assert np.array_equal(a, rsc.select(rows, reported, share=0.05, min_rows=32, max_reported=64, seed=3))
    b = rsc.select(rows, reported, share=0.05, min_rows=32, max_reported=64, seed=4)
    assert not np.array_equal(a, b)
    assert set(reported) <= set(a) and set(reported) <= set(b)
    assert len(a) == 3 + 50  # 5 % of 1000 besides the reported ones
    assert len(rsc.select(rows, reported, 0.0, 32, 64, 0)) == 3 + 32  # at least min_rows
    assert len(rsc.select(rows, list(range(100)), 0.0, 0, 10, 0)) == 10  # reported ones capped
    small = pd.DataFrame({"variant": np.arange(40)})
    assert len(rsc.select(small, [3], 0.05, 32, 64, 0)) == 1 + 32
    assert np.array_equal(rsc.select(small, [3], 0.05, 32, 64, 0, whole_up_to=48), np.arange(40))  # whole


def test_a_step_dependent_verdict_is_flagged(tmp_path):
    done, out = _run(tmp_path, StepDependent())
    checked = _table(out, "step_check")
    reported = set(_table(out, "best")["variant"]) | set(_table(out, "pareto")["variant"])
    assert reported <= set(checked["variant"]) and len(checked) == len(reported) + 32  # 5 % of 80 < 32
    flipped = checked[~checked["step_converged"]]
    rows = pd.read_parquet(out / "data").set_index("variant")
    # exactly the re-checked 5.5 kg designs that were feasible at the run's step flip
    want = [v for v in checked["variant"] if rows.loc[v, "body_mass_kg"] == 5.5 and rows.loc[v, "feasible"]]
    assert sorted(flipped["variant"]) == sorted(want) and want
    assert (checked["recheck_timestep_s"] == 0.5 * checked["timestep_s"]).all()
    assert not flipped["feasible"].any()
    best = _table(out, "best").set_index("objective")
    assert best.loc["total_mass_kg", "body_mass_kg"] == 5.5  # the lightest feasible design...
    assert best.loc["total_mass_kg", "step_converged"] == False  # noqa: E712  (...is flagged)
    assert best.loc["energy_margin_j", "step_converged"] == True  # noqa: E712
    m = _manifest(out)["step_check"]
    assert m["rows"] == len(checked) and m["flipped"] == len(want)
    assert m["variants_flipped"] == sorted(want) and m["seed"] == 0 and m["share"] == 0.05
    assert f"{len(want)} verdicts flipped" in done.step_note and "depends on the step" in done.step_note
    assert flipped["verdict_flipped"].all() and checked["verdict_flipped"].sum() == len(want)
    assert "timestep_s 0.00025 or finer" in done.step_note
    text = done.format()
    line = next(x for x in text.splitlines() if x.startswith("best by minimise total_mass_kg"))
    assert "NOT SETTLED" in line
    other = next(x for x in text.splitlines() if x.startswith("best by maximise energy_margin_j"))
    assert "NOT SETTLED" not in other
    pareto = _table(out, "pareto")
    assert pareto["step_converged"].notna().all()  # the Pareto set is always re-checked


def test_a_step_independent_run_reports_none_flipped(tmp_path):
    done, out = _run(tmp_path, FakeEngine())
    checked = _table(out, "step_check")
    assert checked["step_converged"].all() and len(checked) >= 32
    want = f"step check: {len(checked)} designs re-simulated at half their step: 0 verdicts flipped"
    want += " (_search/step_check.parquet)"
    assert done.step_note == want
    assert _manifest(out)["step_check"]["flipped"] == 0
    best = _table(out, "best")
    assert best["step_converged"].all()
    feasible_rows = pd.read_parquet(out / "data")
    not_checked = set(feasible_rows["variant"]) - set(checked["variant"])
    assert not_checked  # 80 rows: a sample, not all


def test_the_sample_pads_to_one_batch_size(tmp_path):
    engine = FakeEngine()
    done, _ = _run(tmp_path, engine)
    n = len(done.step_check.table)
    assert engine.calls == [done.step_check.batch_rows] and done.step_check.batch_rows >= n


@pytest.mark.parametrize("off", ["false", "off"])
def test_step_check_off_skips_it(tmp_path, off):
    engine = FakeEngine()
    done, out = _run(tmp_path, engine, extra=f"step_check: {off}\n")
    assert engine.calls == [] and done.step_check is None and done.step_note is None
    assert not (out / layout.SEARCH_DIR / "step_check.parquet").exists()
    assert "step_converged" not in _table(out, "best")
    assert _manifest(out)["step_check"] == {"skipped": "step_check: off"}


def test_step_check_settings_are_read(tmp_path):
    done, out = _run(tmp_path, FakeEngine(), extra="step_check: {share: 0.0, min_rows: 5, max_reported: 2}\n")
    assert len(done.step_check.table) == 2 + 5
    assert _manifest(out)["step_check"]["min_rows"] == 5


def test_resume_of_a_finished_run_rechecks_the_same_rows(tmp_path):
    _, out = _run(tmp_path, StepDependent())
    first = _table(out, "step_check")
    done, _ = _run(tmp_path, StepDependent(), resume=True)
    again = _table(out, "step_check")
    pd.testing.assert_frame_equal(first, again)
    assert done.step_check is not None


def test_a_run_with_scenarios_is_rechecked_under_each_of_its_scenarios(tmp_path):
    extra = "scenarios:\n  tolerance: {spring_k_n_per_m: 0.10}\n  count: 2\n"
    done, out = _run(tmp_path, StepDependent(), extra=extra)
    checked = _table(out, "step_check")
    scen = pd.read_parquet(out / layout.SCENARIO_DIR)
    n_scenarios = scen["scenario"].nunique()
    assert n_scenarios > 1 and (checked.groupby("variant")["scenario"].nunique() == n_scenarios).all()
    reported = set(_table(out, "best")["variant"]) | set(_table(out, "pareto")["variant"])
    assert reported <= set(checked["variant"]) and checked["variant"].nunique() == len(reported) + 32
    # a design flips where one of its scenarios was feasible at the run's step and is not at half of it:
    # the fake engine takes the 5.5 kg designs' margin away at the finer step, in every scenario
    coarse = scen[scen["variant"].isin(checked["variant"])]
    want = sorted(coarse.loc[(coarse["body_mass_kg"] == 5.5) & coarse["feasible"], "variant"].unique())
    assert want and sorted(checked.loc[checked["verdict_flipped"], "variant"].unique()) == want
    m = _manifest(out)["step_check"]
    assert m["by_scenario"] and m["rows"] == len(checked) == checked["variant"].nunique() * n_scenarios
    assert m["designs"] == checked["variant"].nunique() and m["variants_flipped"] == [int(v) for v in want]
    assert f"under each of their scenarios ({len(checked)} rows)" in done.step_note
    assert f"{len(want)} verdicts flipped" in done.step_note
    best = _table(out, "best").set_index("variant")
    for v in best.index:  # a design is settled only if every one of its scenarios is
        assert best.loc[v, "step_converged"] == checked.loc[checked["variant"] == v, "step_converged"].all()


class Steps(FakeEngine):
    """The fake engine, recording the step of each call."""

    def __init__(self):
        super().__init__()
        self.steps: list[float] = []

    def __call__(self, designs, controller, options):
        assert not options.auto_timestep
        self.steps.append(options.timestep_s)
        return super().__call__(designs, controller, options)


def test_rows_of_each_step_run_at_half_their_own_step(tmp_path):
    """Under `timestep_s: auto` rows carry their own step: each group runs at half of it, auto off, in
    calls of one padded size (one compile per step)."""
    p = tmp_path / "stepfake.yaml"
    p.write_text(CONFIG.format(extra=""))
    the_plan = plan_mod.build(config.load(p))
    runner.run(the_plan, output=tmp_path / "run", engine=FakeEngine())
    rows = pd.read_parquet(tmp_path / "run" / "data")
    rows.loc[rows["variant"] % 3 == 0, "timestep_s"] = 0.000125  # a finer rung for a third of them
    engine = Steps()
    got = step_check.run(
        rows, [1, 2], StepCheckSpec(), 0, engine, the_plan.controller, the_plan.options, [], []
    )
    assert engine.steps == [0.00025, 0.0000625]  # coarsest group first
    assert len(set(engine.calls)) == 1  # one batch size
    t = got.table.set_index("variant")
    assert (t["recheck_timestep_s"] == 0.5 * rows.set_index("variant").loc[t.index, "timestep_s"]).all()
    assert {1, 2} <= set(t.index)


def test_marks_name_the_unsettled_designs_once_each():
    table = pd.DataFrame(
        {
            "variant": [1, 1, 2, 3],
            "recheck_timestep_s": [0.00025] * 4,
            "verdict_flipped": [False, True, False, False],
            "step_converged": [False, False, False, True],
        }
    )
    got = rsc.marks(table)
    assert set(got) == {1, 2}  # 3 is settled; 1 flips in one of its scenarios, 2 only moved
    assert got[1].startswith("NOT SETTLED") and "timestep_s 0.00025" in got[1]
    assert got[2].startswith("its metrics move past tolerance")
