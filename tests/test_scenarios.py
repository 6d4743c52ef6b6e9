"""Scenarios (issue 14, section 1): robust rows over design x scenario, per-scenario rows, drill-down.

The physics runs once per module on the thesis engine (two small compiles, batches of 27 and of 4):
three springs, a passive drop, a 10% spring tolerance in 8 Latin-hypercube draws (9 scenarios with the
nominal), the stance-time bound set so that the 3500 N/m design meets it nominally (by 2.9%) and not
under the stiffest springs of its band. (The native engine needs no compile but took 45 s for the
one-design-per-chunk run, nine calls of 4 variants, on this shared 2-core machine.)
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from fake_engine import FakeEngine
from typer.testing import CliRunner

from design.search import optimise as opt
from mjx_model import params
from mjx_model.params import Design
from results import constraints as cons
from results import dataset, robust, scenario_files
from results.robust import Robust
from sweep import config, runner
from sweep.cli import app

CONFIG = """\
name: scen
engine: thesis
duration_s: 1.5
chunk_size: {chunk_size}
design:
  actuator: CARE33H
  spring_k_n_per_m: {{values: [2500, 3500, 5000]}}
  drop_height_m: 0.05
controller: {{kind: none}}
scenarios:
  tolerance: {{spring_k_n_per_m: 0.10}}
  count: 8
constraints:
  stance_time_s: {{min: 0.23}}
objectives:
  - minimise: total_mass_kg
"""
S = 9
"""Scenarios per design: the nominal and 8 draws."""
STANCE_SCALING_RTOL = 0.01
"""The worst scenario's stance over the nominal's against the same ratio of the spring-mass-with-gravity
formula: it breaks the design because its spring is stiffer, by the amount physics says. The ratio is
0.955 (a 4.5% shorter stance), so 1% tells the physical cause from any other; the model's own offset above
the formula (0.3 kg foot, ground compliance) is +3.0% at 3500 and +3.4% at 3804 N/m (0.4% apart), and
the stance is resolved to the 0.5 ms step (0.1% of 0.23 s)."""


def _run(tmp, chunk_size: int, engine=None):
    cfg = config.parse(CONFIG.format(chunk_size=chunk_size))
    out = runner.run(cfg, output=tmp / f"run-{chunk_size}", engine=engine).output
    return out, dataset.read_run(out), scenario_files.read(out, dataset.read_manifest(out))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same config in one chunk (27 variants in one batch) and in one chunk per design, each
    design's 9 scenarios in 3 engine batches of 4."""
    tmp = tmp_path_factory.mktemp("scenarios")
    return {n: _run(tmp, n) for n in (64, 4)}


def test_rows_are_the_same_in_one_chunk_or_many(runs):
    (_, one, per_one), (many_dir, many, per_many) = runs[64], runs[4]
    assert len(one) == 3 and len(per_one) == 3 * S
    assert dataset.read_manifest(many_dir)["n_chunks"] == 3
    pd.testing.assert_frame_equal(one.drop(columns="chunk"), many.drop(columns="chunk"))
    pd.testing.assert_frame_equal(per_one.drop(columns="chunk"), per_many.drop(columns="chunk"))
    assert (one["scenario_count"] == S).all()


def test_robust_margin_is_never_above_the_nominal(runs):
    _, rows, per = runs[64]
    assert (rows["margin_stance_time_s"] <= rows["nominal_margin_stance_time_s"]).all()
    assert (rows["total_mass_kg"] >= rows["nominal_total_mass_kg"]).all()  # minimised: worst is heaviest
    # The worst case is the least margin over the design's scenarios, read back from the scenario rows.
    worst = per.groupby("variant")["margin_stance_time_s"].min()
    np.testing.assert_array_equal(rows["margin_stance_time_s"], worst.to_numpy())
    for q in (0.1, 0.25, 0.45):  # a quantile lies between the worst case and the nominal
        r = Robust(q, (cons.Constraint.parse("stance_time_s", min=0.23),)).aggregate(per, S)
        assert (r["margin_stance_time_s"] <= rows["nominal_margin_stance_time_s"]).all()
        assert (r["margin_stance_time_s"] >= rows["margin_stance_time_s"]).all()


def test_a_spring_tolerance_breaks_a_nominally_feasible_design(runs, tmp_path):
    out, rows, per = runs[64]
    by_k = rows.set_index("spring_k_n_per_m")
    assert by_k.loc[2500.0, "feasible"]  # robust: every spring in the band keeps the stance long enough
    assert not by_k.loc[5000.0, "nominal_feasible"]
    d = by_k.loc[3500.0]
    assert d["nominal_feasible"] and d["nominal_margin_stance_time_s"] > 0
    assert not d["feasible"] and d["margin_stance_time_s"] < 0 and d["scenarios_feasible"] < S
    mine = per[per["variant"] == d["variant"]].set_index("scenario")
    worst = mine.loc[d["robust_scenario"]]
    assert worst["spring_k_n_per_m"] == mine["spring_k_n_per_m"].max()  # the stiffest spring breaks it
    assert worst["spring_k_n_per_m"] > 1.075 * 3500.0  # Latin hypercube: a draw in the band's top 1/8
    ratio = worst["stance_time_s"] / mine.loc[0, "stance_time_s"]
    k_ratio = params.stance_time_gravity_s(
        Design.from_catalogue("CARE33H", spring_k_n_per_m=worst["spring_k_n_per_m"])
    ) / params.stance_time_gravity_s(Design.from_catalogue("CARE33H", spring_k_n_per_m=3500.0))
    assert ratio == pytest.approx(k_ratio, rel=STANCE_SCALING_RTOL)
    # The drill-down names the scenarios that break it, and lists the critical one's row.
    cli = CliRunner().invoke(
        app, ["analyse", str(out), "--scenarios", "--where", "spring_k_n_per_m == 3500", "--format", "json"]
    )
    assert cli.exit_code == 0, cli.output
    doc = json.loads(cli.stdout)
    broken = sorted(int(s) for s in mine.index[~mine["feasible"]])
    assert f"broken by scenario {', '.join(map(str, broken))}" in doc["notes"][0]
    assert "nominal feasible" in doc["notes"][0]
    critical = [r for r in doc["scenarios"] if r["critical"]]
    assert len(critical) == 1 and critical[0]["scenario"] == d["robust_scenario"]
    assert critical[0]["feasible"] is False
    table = CliRunner().invoke(
        app, ["analyse", str(out), "--scenarios", "--where", "spring_k_n_per_m == 3500"]
    )
    assert table.exit_code == 0 and "broken by scenario" in table.stdout


def test_analyse_scenarios_of_a_run_without_them_exits_2(tmp_path):
    text = (
        CONFIG.format(chunk_size=8).split("scenarios:")[0] + "constraints:" + CONFIG.split("constraints:")[1]
    )
    cfg = config.parse(text.replace("{{", "{").replace("}}", "}"))
    out = runner.run(cfg, output=tmp_path / "plain", engine=FakeEngine()).output
    cli = CliRunner().invoke(app, ["analyse", str(out), "--scenarios"])
    assert cli.exit_code == 2 and "without scenarios" in cli.stderr and "Traceback" not in cli.output


def test_resume_rewrites_scenario_rows_of_an_unfinished_chunk(tmp_path):
    """A kill between a chunk's scenario rows and its own file: resume ends with the uninterrupted rows."""
    cfg = config.parse(CONFIG.format(chunk_size=9))
    ref = runner.run(cfg, output=tmp_path / "ref", engine=FakeEngine()).output
    out = runner.run(cfg, output=tmp_path / "cut", engine=FakeEngine()).output
    dataset.chunk_path(out, 2).unlink()  # chunk 2's scenario rows stay, as a kill would leave them
    engine = FakeEngine()
    runner.run(cfg, output=out, resume=True, engine=engine)
    assert engine.calls == [S]  # only chunk 2 again: its one design's 9 scenarios
    pd.testing.assert_frame_equal(dataset.read_run(out), dataset.read_run(ref))
    m = dataset.read_manifest
    pd.testing.assert_frame_equal(scenario_files.read(out, m(out)), scenario_files.read(ref, m(ref)))
    # --overwrite with fewer chunks leaves no scenario rows of the old run behind.
    two = config.parse(CONFIG.format(chunk_size=9).replace("2500, 3500, 5000", "2500, 3500"))
    runner.run(two, output=out, overwrite=True, engine=FakeEngine())
    assert sorted(p.name for p in (out / scenario_files.SCENARIO_DIR).glob("*.parquet")) == [
        "chunk-00000.parquet",
        "chunk-00001.parquet",
    ]


# ---- the robust aggregation on hand-made rows ------------------------------------------------------


def _per(margins: list[list[float]], status: list[list[str]] | None = None, mass=None) -> pd.DataFrame:
    """Per-scenario rows of len(margins) designs with the given stance margins (bound 0.1)."""
    m = np.asarray(margins, dtype=float)
    n, s = m.shape
    st = np.asarray(status, dtype=object) if status is not None else np.full((n, s), "ok", dtype=object)
    frame = pd.DataFrame(
        {
            "variant": np.repeat(np.arange(n), s),
            "scenario": np.tile(np.arange(s), n),
            "chunk": 0,
            "actuator": None,
            "body_mass_kg": np.repeat(np.arange(n) + 4.0, s) * (1 + 0.01 * np.tile(np.arange(s), n)),
            "stance_time_s": m.ravel() + 0.1,
            "total_mass_kg": (np.asarray(mass, dtype=float) if mass is not None else m * 0 + 10.0).ravel(),
            "status": st.ravel(),
            "margin_stance_time_s": m.ravel(),
        }
    )
    frame["feasible"] = (frame["status"] == "ok") & (frame["margin_stance_time_s"] >= 0)
    return frame


STANCE = (cons.Constraint.parse("stance_time_s", min=0.1),)
LIGHTEST = (cons.Objective("minimise", "total_mass_kg"),)


def test_worst_case_nan_and_status():
    per = _per(
        [[0.02, 0.01, 0.03], [0.02, np.nan, 0.03], [0.02, 0.01, 0.03]],
        [["ok"] * 3, ["ok"] * 3, ["ok", "ok", "fell"]],
    )
    r = Robust(0.0, STANCE, LIGHTEST).aggregate(per, 3)
    assert r["margin_stance_time_s"].tolist()[0] == 0.01
    assert np.isnan(r["margin_stance_time_s"][1])  # never computed ranks worst
    assert r["status"].tolist() == ["ok", "ok", "fell"] and r["robust_scenario"].tolist() == [1, 1, 2]
    assert r["feasible"].tolist() == [True, False, False]
    assert r["scenarios_feasible"].tolist() == [3, 2, 2]
    assert (r["body_mass_kg"] == [4.0, 5.0, 6.0]).all()  # design fields: the nominal design
    assert r["stance_time_s"].tolist()[0] == pytest.approx(0.11)  # the constrained column follows its margin


def test_quantile_is_an_order_statistic_capped_at_the_nominal():
    # 11 scenarios, q = 0.1: the 1st worst (k = floor(0.1 x 10) = 1), i.e. the second smallest.
    margins = [
        [0.05, -0.2, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9],
        [0.0, -0.2, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9],
    ]
    r = Robust(0.1, STANCE).aggregate(_per(margins), 11)
    assert r["margin_stance_time_s"].tolist() == [0.05, 0.0]  # nominal (0.05) is the 2nd worst; cap: 0.0
    assert (
        robust.order_rank(0.1, 11) == 1
        and robust.order_rank(0.0, 17) == 0
        and robust.order_rank(0.45, 17) == 7
    )
    worst = Robust(0.0, STANCE).aggregate(_per(margins), 11)
    assert worst["margin_stance_time_s"].tolist() == [-0.2, -0.2]


def test_objectives_are_judged_in_their_sense():
    mass = [[10.0, 10.5, 9.5]]
    r = Robust(0.0, (), LIGHTEST).aggregate(_per([[0.0, 0.0, 0.0]], mass=mass), 3)
    assert r["total_mass_kg"].tolist() == [10.5] and r["nominal_total_mass_kg"].tolist() == [10.0]
    heaviest = Robust(0.0, (), (cons.Objective("maximise", "total_mass_kg"),)).aggregate(
        _per([[0.0] * 3], mass=mass), 3
    )
    assert heaviest["total_mass_kg"].tolist() == [9.5]


# ---- config ------------------------------------------------------------------------------------------

BAD = {
    "a tolerance without count": (
        "scenarios:\n  tolerance: {spring_k_n_per_m: 0.05}\n",
        "scenarios: a tolerance needs `count",
    ),
    "count without draws": (
        "scenarios:\n  ground_k_n_per_m: {values: [2e4, 1e5]}\n  count: 4\n",
        "scenarios.count",
    ),
    "unknown tolerance field": (
        "scenarios:\n  tolerance: {spring_k: 0.05}\n  count: 4\n",
        "scenarios.tolerance.spring_k",
    ),
    "tolerance of 1": (
        "scenarios:\n  tolerance: {spring_k_n_per_m: 1.0}\n  count: 4\n",
        "scenarios.tolerance.spring_k_n_per_m",
    ),
    "unknown condition": ("scenarios:\n  body_mass: {values: [1, 2]}\n", "scenarios.body_mass: unknown key"),
    "condition the design varies": (
        "design:\n  drop_height_m: {values: [0.05, 0.1]}\n"
        "scenarios:\n  drop_height_m: {uniform: [0.05, 0.15]}\n  count: 4\n",
        "scenarios.drop_height_m",
    ),
    "empty section": ("scenarios: {count: 3}\n", "scenarios: sets no condition"),
    "quantile of a half": (
        "scenarios:\n  tolerance: {body_mass_kg: 0.03}\n  count: 4\n  robust: {quantile: 0.5}\n",
        "scenarios.robust.quantile",
    ),
    "a tolerance that breaks a design": (  # 0.9 x 1.2 > 1: no screw returns more than it takes
        "design:\n  screw_efficiency: 0.9\nscenarios:\n  tolerance: {screw_efficiency: 0.2}\n  count: 4\n",
        "scenarios.tolerance.screw_efficiency",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_exit_2_naming_the_key(case, tmp_path):
    text, key = BAD[case]
    p = tmp_path / "bad.yaml"
    p.write_text("name: bad\nduration_s: 1.0\n" + text)
    result = CliRunner().invoke(app, ["check", str(p)])
    assert result.exit_code == 2, (case, result.output)
    assert key in result.stderr, (case, result.stderr)
    assert "Traceback" not in result.output


def test_scenario_draws_are_seeded_and_cover_the_band():
    spec = config.parse(
        "name: s\nscenarios:\n  drop_height_m: {uniform: [0.05, 0.15]}\n"
        "  ground_k_n_per_m: {values: [2e4, 1e5]}\n"
        "  tolerance: {spring_k_n_per_m: 0.05, body_mass_kg: 0.03}\n  count: 16\n"
    ).scenarios
    from design.search.scenarios import Scenarios

    a, b = Scenarios.build(spec, 0), Scenarios.build(spec, 0)
    assert a.n == 1 + 2 * 16
    np.testing.assert_array_equal(a.factors["spring_k_n_per_m"], b.factors["spring_k_n_per_m"])
    assert np.isnan(a.values["drop_height_m"][0]) and a.factors["body_mass_kg"][0] == 1.0
    k = a.factors["spring_k_n_per_m"][1:17]
    assert k.max() > 1 + 0.05 * (1 - 2 / 16) and k.min() < 1 - 0.05 * (1 - 2 / 16)  # one draw per stratum
    assert (a.values["ground_k_n_per_m"][1:17] == 2e4).all() and (
        a.values["ground_k_n_per_m"][17:] == 1e5
    ).all()
    np.testing.assert_array_equal(a.values["drop_height_m"][1:17], a.values["drop_height_m"][17:])
    other = Scenarios.build(spec, 1)
    assert not np.array_equal(other.factors["spring_k_n_per_m"], a.factors["spring_k_n_per_m"])


def test_optimise_searches_and_rechecks_robust_rows(tmp_path):
    """The searchers are told robust rows: the re-checked answers carry them, and meet the constraint
    under every scenario."""
    from test_optimise import TWO_PARAMETERS

    text = TWO_PARAMETERS.replace("starts: 4", "starts: 6\n  method: tpe").replace("steps: 40", "steps: 3")
    text += "scenarios:\n  tolerance: {spring_k_n_per_m: 0.05}\n  count: 4\n"
    out = runner.optimise(config.parse(text), output=tmp_path)
    d = out.designs
    assert (d["scenario_count"] == 5).all()
    assert (d["feasible"] == (d["scenarios_feasible"] == 5)).all()
    assert (d["margin_stance_time_s"] <= d["nominal_margin_stance_time_s"]).all()
    assert d["feasible"].any()
    folder = tmp_path / opt.FOLDER
    per = scenario_files.read(folder, dataset.read_manifest(folder))
    assert len(per) == 5 * (6 * 3 + len(d))


def test_report_spread_of_margins_for_the_top_designs(runs):
    from design.report import report_scenarios
    from design.report.document import Document
    from results import analyse

    out, rows, per = runs[64]
    run = analyse.load_run(out)
    top = rows.sort_values("spring_k_n_per_m").head(2)  # the robust-feasible and the broken design
    table = report_scenarios.spread_table(run, top, per)
    assert table["rank"].tolist() == ["#1", "#2"]
    np.testing.assert_array_equal(table["robust"], table["worst"])  # worst case by default
    assert (table["worst"] <= table["nominal"]).all() and (table["nominal"] <= table["best"]).all()
    assert table["scenarios_missed"].tolist() == [0, S - int(top["scenarios_feasible"].iloc[1])]
    doc = Document("t")
    report_scenarios.section(doc, run, top)
    assert "Margins across scenarios" in doc.markdown() and len(doc.images) == 1
