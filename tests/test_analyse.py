"""`hopsweep analyse`: counts, best designs, constraints and sensitivities against the raw rows."""

from __future__ import annotations

import io
import json
import shutil

import numpy as np
import pandas as pd
import pytest
import tiny_run

from results import analyse, dataset


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory):
    return tiny_run.build(tmp_path_factory.getbasetemp())


@pytest.fixture(scope="session")
def raw(run_dir):
    """The run's rows as plain pandas reads them (independent of results.analyse)."""
    return pd.read_parquet(run_dir / "data")


def _feasible_by_hand(raw: pd.DataFrame) -> pd.Series:
    """The tiny config's constraints applied to the raw metric columns."""
    return (
        (raw["status"] == "ok")
        & (raw["stance_time_s"] >= 0.15)
        & (raw["energy_margin_j"] >= 0.0)
        & (raw["peak_actuator_force_n"] <= raw["actuator_force_n"])
    )


def _json(*args):
    result = tiny_run.invoke("analyse", *args, "--format", "json")
    assert result.exit_code == 0, result.stderr
    return json.loads(result.stdout)  # stdout holds the JSON document and nothing else


def test_the_run_has_feasible_and_infeasible_designs(raw):
    # Guards the other tests: with all rows feasible (or none) they would check little.
    feasible = _feasible_by_hand(raw)
    assert len(raw) == 8 and 0 < feasible.sum() < len(raw)


def test_counts_sum_to_the_rows_and_match_the_constraints(run_dir, raw):
    doc = _json(run_dir)
    counts = pd.DataFrame(doc["counts"])
    assert counts["n"].sum() == len(raw) == doc["n_rows"]
    assert counts.loc[counts["feasible"], "n"].sum() == _feasible_by_hand(raw).sum()
    by_status = counts.groupby("status")["n"].sum()
    assert by_status.to_dict() == raw["status"].value_counts().to_dict()


def test_best_by_each_objective_is_the_extreme_feasible_row(run_dir, raw):
    best = {b["objective"]: b for b in _json(run_dir, "--table", "best")["best"]}
    feasible = raw[_feasible_by_hand(raw)]
    assert best["total_mass_kg"]["value"] == pytest.approx(feasible["total_mass_kg"].min(), rel=1e-12)
    assert best["energy_margin_j"]["value"] == pytest.approx(feasible["energy_margin_j"].max(), rel=1e-12)
    top = feasible.loc[feasible["energy_margin_j"].idxmax()]
    assert best["energy_margin_j"]["spring_k_n_per_m"] == top["spring_k_n_per_m"]
    assert best["energy_margin_j"]["variant"] == top["variant"]


def test_constraint_table_counts_the_designs_each_constraint_excludes(run_dir, raw):
    table = {c["constraint"]: c for c in _json(run_dir, "--table", "constraints")["constraints"]}
    stance = ~(raw["stance_time_s"] >= 0.15)
    margin = ~(raw["energy_margin_j"] >= 0.0)
    force = ~(raw["peak_actuator_force_n"] <= raw["actuator_force_n"])
    assert table["stance_time_s"]["excluded"] == stance.sum()
    assert table["energy_margin_j"]["excluded"] == margin.sum()
    assert table["peak_actuator_force_n"]["excluded"] == force.sum()
    n_failed = stance.astype(int) + margin.astype(int) + force.astype(int)
    assert table["stance_time_s"]["sole"] == (stance & (n_failed == 1)).sum()
    misses = raw.loc[stance, "stance_time_s"] - 0.15
    if len(misses.dropna()):
        assert table["stance_time_s"]["nearest_miss"] == pytest.approx(misses.max(), rel=1e-12)


def test_binding_label_is_a_constraint_the_design_fails(run_dir, raw):
    run = analyse.load_run(run_dir)
    labels = analyse.binding_labels(run, run.rows)
    table = analyse.constraint_table(run, run.rows).set_index("constraint")
    for i, row in run.rows.iterrows():
        if row["feasible"]:
            assert labels[i] == "feasible"
            continue
        failed = [k for k in run.constraints if not row[f"margin_{k}"] >= 0.0]
        assert labels[i] in failed
        assert table.loc[labels[i], "excluded"] == max(table.loc[k, "excluded"] for k in failed)


def test_where_keeps_only_matching_rows_as_csv(run_dir, raw):
    result = tiny_run.invoke("analyse", run_dir, "--where", "spring_k_n_per_m > 3000", "--format", "csv")
    assert result.exit_code == 0, result.stderr
    rows = pd.read_csv(io.StringIO(result.stdout))
    expected = raw[raw["spring_k_n_per_m"] > 3000]
    assert len(expected) == 6 and sorted(rows["variant"]) == sorted(expected["variant"])
    assert {"spring_k_n_per_m", "status", "feasible", "margin_stance_time_s"} <= set(rows.columns)


def test_where_changes_the_summary(run_dir, raw):
    doc = _json(run_dir, "--where", "body_mass_kg == 4 and status == 'ok'")
    assert doc["n_rows"] == int(((raw["body_mass_kg"] == 4) & (raw["status"] == "ok")).sum())
    assert doc["where"] == "body_mass_kg == 4 and status == 'ok'"


@pytest.mark.parametrize(
    "expression, phrase",
    [
        ("spring_k_n_per_m >", "not a valid filter"),
        ("no_such_column > 1", "Columns:"),
        ("spring_k_n_per_m + 1", "not a condition"),
    ],
)
def test_a_bad_where_is_refused_with_exit_2(run_dir, expression, phrase):
    result = tiny_run.invoke("analyse", run_dir, "--where", expression)
    assert result.exit_code == 2
    assert phrase in result.stderr and "Traceback" not in result.stderr + result.stdout


def test_terminal_tables_name_each_section(run_dir):
    result = tiny_run.invoke("analyse", run_dir)
    assert result.exit_code == 0, result.stderr
    for title in (
        "Rows by status and feasibility",
        "Best design by each objective",
        "Constraints",
        "Sensitivities",
    ):
        assert title in result.stdout


def test_bad_format_and_table_are_refused(run_dir):
    assert tiny_run.invoke("analyse", run_dir, "--format", "xml").exit_code == 2
    assert tiny_run.invoke("analyse", run_dir, "--table", "everything").exit_code == 2


@pytest.mark.parametrize("case", sorted(tiny_run.BROKEN))
def test_a_broken_run_folder_is_refused_with_exit_2(run_dir, tmp_path, case):
    bad, phrase = tiny_run.broken(case, run_dir, tmp_path)
    result = tiny_run.invoke("analyse", bad)
    assert result.exit_code == 2
    assert result.stderr.startswith("error: ") and phrase in result.stderr
    assert "Traceback" not in result.stderr + result.stdout and result.stdout == ""


def test_an_unfinished_run_is_analysed_with_a_note(run_dir, tmp_path):
    part = tmp_path / "part"
    shutil.copytree(run_dir, part)
    dataset.chunk_path(part, 1).unlink()  # as if stopped after the first of two chunks
    doc = _json(part)
    assert doc["n_rows"] == 4
    assert any("unfinished: 1 of 2 chunks" in note for note in doc["notes"])


def _synthetic_run(rows: pd.DataFrame) -> analyse.Run:
    return analyse.Run(path=None, manifest={"config": {}}, rows=rows)


def test_sensitivities_recover_known_relations():
    # A 5 x 4 grid; stance time is linear in both parameters, energy margin a monotone, nonlinear
    # function of k alone. Expected: the regression coefficients of the linear target are exactly
    # slope x sd(parameter) / sd(target); Spearman's rho is 1 for the monotone target's parameter and
    # 0 for the other (the grid is orthogonal). 1e-9: only floating-point rounding separates them.
    k, m = np.meshgrid(np.linspace(2000, 6000, 5), np.linspace(3, 6, 4))
    k, m = k.ravel(), m.ravel()
    stance = 3e-5 * k + 0.02 * m
    rows = pd.DataFrame(
        {
            "spring_k_n_per_m": k,
            "body_mass_kg": m,
            "stance_time_s": stance,
            "energy_margin_j": np.exp(k / 1000.0),
            "apex_last_m": 0.1 + 0 * k,
            "status": "ok",
            "feasible": True,
        }
    )
    s = analyse.sensitivities(_synthetic_run(rows), rows).set_index(["target", "parameter"])
    assert s.loc[("stance_time_s", "spring_k_n_per_m"), "src_beta"] == pytest.approx(
        3e-5 * k.std() / stance.std(), rel=1e-9
    )
    assert s.loc[("stance_time_s", "body_mass_kg"), "src_beta"] == pytest.approx(
        0.02 * m.std() / stance.std(), rel=1e-9
    )
    assert s.loc[("energy_margin_j", "spring_k_n_per_m"), "spearman_rho"] == pytest.approx(1.0, abs=1e-9)
    assert s.loc[("energy_margin_j", "body_mass_kg"), "spearman_rho"] == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(s.loc[("apex_last_m", "body_mass_kg"), "spearman_rho"])  # a constant target


def test_pareto_mask_keeps_exactly_the_non_dominated_rows():
    # minimise a, maximise b: (1, 1) and (2, 3) and (4, 4) are the front; (3, 2) is dominated by (2, 3),
    # (5, 4) by (4, 4); a duplicate of a front point is kept once; a NaN objective is never on it.
    rows = pd.DataFrame({"a": [1, 2, 3, 4, 5, 2, np.nan], "b": [1, 3, 2, 4, 4, 3, 9]})
    mask = analyse.pareto_mask(rows, [("a", "minimise"), ("b", "maximise")])
    assert list(np.flatnonzero(mask)) == [0, 1, 3]


def test_run_analyse_and_the_search_files_name_the_same_best_designs(run_dir):
    # One rule (results.constraints.best): `run`'s summary, `analyse`'s best table and the report's
    # first-ranked design agree, ties included.
    from results import constraints as cons

    run = analyse.load_run(run_dir)
    summary = cons.summarise(run.rows, run.constraint_list(), run.objective_list())
    best = analyse.best_designs(run, run.rows)
    assert list(best["variant"]) == [int(row["variant"]) for _, row in summary.best]
    top = analyse.top_designs(run, run.rows, n=3)
    assert int(top["variant"].iloc[0]) == int(summary.best[0][1]["variant"])
    table = analyse.constraint_table(run, run.rows)
    assert table["constraint"].iloc[0] == summary.binding.constraint.key
    assert table["excluded"].iloc[0] == summary.binding.n_excluded


def test_with_no_feasible_design_analyse_names_no_best_design(run_dir, tmp_path):
    run = analyse.load_run(run_dir)
    rows = run.rows.assign(feasible=False)
    result = analyse.analyse(analyse.Run(run.path, run.manifest, rows))
    assert result.best.empty
    assert any("no design is feasible" in n for n in result.notes)


def test_sensitivities_of_time_to_fall_over_every_row_when_designs_fell():
    # Every design fell, sooner the narrower its base: the ok-row targets have nothing to measure, the
    # time to fall (end_time_s) over all rows shows the relation; a design that ran to the end counts
    # as lasting the whole duration (the largest rank).
    r = np.linspace(0.05, 0.20, 8)
    rows = pd.DataFrame(
        {
            "base_radius_m": r,
            "spring_k_n_per_m": np.tile([2500.0, 5000.0], 4),
            "end_time_s": np.r_[0.2 + r[:-1], np.nan],
            "max_tilt_deg": 45.0 - r,
            "stance_time_s": np.nan,
            "status": ["fell"] * 7 + ["too_few_hops"],
            "feasible": False,
        }
    )
    run = analyse.Run(path=None, manifest={"config": {}, "engine_options": {"duration_s": 0.5}}, rows=rows)
    s = analyse.sensitivities(run, rows).set_index(["target", "parameter"])
    assert set(s.index.get_level_values("target")) == {"end_time_s", "max_tilt_deg"}
    assert (s["over"] == "all").all() and (s["n"] == 8).all()
    assert s.loc[("end_time_s", "base_radius_m"), "spearman_rho"] == pytest.approx(1.0, abs=1e-12)
    assert s.loc[("max_tilt_deg", "base_radius_m"), "spearman_rho"] == pytest.approx(-1.0, abs=1e-12)
