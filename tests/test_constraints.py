"""Constraint margins, feasibility and the run summary on a hand-made table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from results import constraints as cons
from results.constraints import Constraint, Objective


@pytest.fixture
def table() -> pd.DataFrame:
    nan = float("nan")
    return pd.DataFrame(
        {
            "variant": [10, 11, 12, 13, 14],
            "status": ["ok", "ok", "ok", "fell", "ok"],
            "body_mass_kg": [3.0, 4.0, 5.0, 6.0, 7.0],
            "stance_time_s": [0.12, 0.09, 0.15, 0.20, nan],
            "apex_ratio": [1.00, 0.90, 1.10, 1.00, 1.00],
            "peak_actuator_force_n": [700.0, 900.0, 500.0, 100.0, 100.0],
            "actuator_force_n": [800.0, 800.0, 400.0, 800.0, 800.0],
            "total_mass_kg": [9.0, 10.0, 11.0, 12.0, 13.0],
            "energy_margin_j": [0.5, 0.1, 0.3, 0.9, 0.2],
        }
    )


CONSTRAINTS = [
    Constraint.parse("stance_time_s", min=0.10),
    Constraint.parse("apex_ratio", min=0.95, max=1.05),
    Constraint.parse("peak_actuator_force_n", max="rated"),
]


def test_margins_are_in_the_key_units_and_positive_when_met(table):
    m = cons.margins(table, CONSTRAINTS)
    np.testing.assert_allclose(m["margin_stance_time_s"][:4], [0.02, -0.01, 0.05, 0.10], atol=1e-12)
    assert np.isnan(m["margin_stance_time_s"][4])  # NaN metric: margin unknown
    # Both bounds: the nearer one counts.
    np.testing.assert_allclose(m["margin_apex_ratio"], [0.05, -0.05, -0.05, 0.05, 0.05], atol=1e-12)
    # rated = the row's own actuator_force_n.
    np.testing.assert_allclose(m["margin_peak_actuator_force_n"], [100.0, -100.0, -100.0, 700.0, 700.0])


def test_feasible_needs_every_constraint_met_a_value_and_status_ok(table):
    feasible = cons.margins(table, CONSTRAINTS)["feasible"].tolist()
    # 10: all met. 11, 12: fail. 13: all met but fell. 14: NaN stance time counts as not met.
    assert feasible == [True, False, False, False, False]


def test_unknown_key_and_misplaced_rated_are_refused():
    with pytest.raises(cons.ConstraintError, match="unknown constraint key 'stance_tim_s'"):
        Constraint.parse("stance_tim_s", min=0.1)
    with pytest.raises(cons.ConstraintError, match="`rated` is allowed only for"):
        Constraint.parse("total_mass_kg", max="rated")


def test_summary_best_and_binding(table):
    df = pd.concat([table, cons.margins(table, CONSTRAINTS)], axis=1)
    s = cons.summarise(
        df, CONSTRAINTS, [Objective("minimise", "total_mass_kg"), Objective("maximise", "energy_margin_j")]
    )
    assert (s.n_designs, s.n_feasible, s.n_not_ok) == (5, 1, 1)
    assert [int(row["variant"]) for _, row in s.best] == [10, 10]
    by_key = {r.constraint.key: r for r in s.per_constraint}
    assert by_key["stance_time_s"].n_excluded == 2  # 0.09, and the NaN
    assert by_key["apex_ratio"].n_excluded == 2
    assert by_key["peak_actuator_force_n"].n_excluded == 2
    # Tied on 2 excluded, stance time excludes one alone (14, NaN), the others none: it binds. The
    # nearest excluded design misses by 0.01 s (variant 11).
    assert s.binding.constraint.key == "stance_time_s"
    assert s.binding.nearest_margin == pytest.approx(-0.01) and s.binding.nearest_variant == 11
    text = cons.format_summary(s)
    assert "1 of 5 designs feasible (1 fell: excluded by their status)" in text
    assert "binding constraint: 0.1 <= stance_time_s excludes 2 of 5 designs" in text
    assert "misses it by 0.01 (variant 11)" in text


def test_summary_when_nothing_is_feasible_names_how_close_the_best_came(table):
    # Variant 13 fell: it is excluded by its status, not by the constraint, though its margin (-0.1)
    # is the nearest; among the four that ran, 10 comes nearest (0.5 against 1.0).
    tight = [Constraint.parse("energy_margin_j", min=1.0)]
    df = pd.concat([table, cons.margins(table, tight)], axis=1)
    s = cons.summarise(df, tight, [Objective("minimise", "total_mass_kg")])
    assert s.n_feasible == 0 and s.best[0][1] is None
    assert s.binding.n_excluded == 4 and s.binding.nearest_margin == pytest.approx(-0.5)
    assert s.binding.nearest_variant == 10
    assert "none (no feasible design with a value)" in cons.format_summary(s)


def test_too_few_hops_is_not_ok_and_the_engine_statuses_stay():
    status = np.array(["ok", "ok", "ok", "fell", "diverged", "ok"], dtype=object)
    hops = np.array([0, 2, cons.MIN_HOPS, 0, 1, np.nan])
    assert list(cons.hop_status(status, hops)) == [
        "too_few_hops",
        "too_few_hops",
        "ok",
        "fell",
        "diverged",
        "too_few_hops",
    ]


def test_summary_of_a_run_where_nothing_ran_ok_does_not_claim_every_constraint_is_met(table):
    # Every design fell (with finite margins, as a fallen design's design columns and peaks can be): no
    # constraint excludes anything, and the summary says why rather than "met by every design".
    fell = table.assign(status="fell")
    df = pd.concat([fell, cons.margins(fell, CONSTRAINTS)], axis=1)
    s = cons.summarise(df, CONSTRAINTS, [Objective("minimise", "total_mass_kg")])
    assert s.n_feasible == 0 and s.binding is None and s.statuses == {"fell": 5}
    text = cons.format_summary(s)
    assert "0 of 5 designs feasible (5 fell: excluded by their status)" in text
    assert "every constraint is met" not in text
    assert "no design ran with status ok, so every one is excluded by its status (5 fell)" in text


def test_summary_warns_about_too_few_hops_naming_duration(table):
    short = table.assign(status=["ok", "too_few_hops", "ok", "ok", "too_few_hops"])
    df = pd.concat([short, cons.margins(short, CONSTRAINTS[:1])], axis=1)
    s = cons.summarise(df, CONSTRAINTS[:1], [])
    assert s.n_too_few_hops == 2
    text = cons.format_summary(s)
    assert "warning: 2 of 5 designs made fewer than 3 hops" in text and "duration_s" in text
    # 13 met the constraint; only the ok rows count, none excluded: the others are excluded by status.
    assert "none among the 3 designs with status ok" in text


def test_ties_are_broken_by_the_other_objectives_then_by_variant():
    # Five designs at 3.3 kg (one a round-off away); best by mass is the one of them with the largest
    # margin, and among equal margins the lowest variant; best by margin, among equal margins, the
    # lightest. The same order ranks them (the report's #1 is run's best by the first objective).
    rows = pd.DataFrame(
        {
            "variant": [12, 44, 7, 3, 50, 60],
            "total_mass_kg": [3.3, 3.3, 3.3 + 1e-15, 3.3, 5.0, 3.3],
            "energy_margin_j": [0.17, 1.22, 1.22, 0.5, 1.22, np.nan],
            "feasible": True,
        }
    )
    objectives = [Objective("minimise", "total_mass_kg"), Objective("maximise", "energy_margin_j")]
    best = cons.best(rows, objectives)
    assert [int(r["variant"]) for _, r in best] == [7, 7]
    assert list(rows["variant"].iloc[cons.ranking(rows, objectives)]) == [7, 44, 3, 12, 60, 50]
    assert list(rows["variant"].iloc[cons.ranking(rows, objectives, 1)]) == [7, 44, 50, 3, 12, 60]


def test_one_cell_format():
    from design.report import document
    from results import render

    assert document.fmt is cons.format_value and render._fmt is cons.format_value
    assert [cons.format_value(v) for v in (0.123456, np.nan, True, np.float64(2.0), 3, "x")] == [
        "0.1235",
        "-",
        "yes",
        "2",
        "3",
        "x",
    ]
