"""Sobol and Morris indices against cases whose indices are known in closed form (results.sensitivity).

Each case samples the unit cube the way `sampling: saltelli` / `morris` lays out a run, evaluates a
function with known indices, and checks every estimate lies within its own 95% bootstrap interval of the
exact value (seeded, so the check is the same on every run), with intervals narrow enough to tell the
parameters apart.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from design.search import sampling
from results import sensitivity as sens

N_BASE = 2048
"""Saltelli base samples: intervals of +-0.02 to +-0.06 on these functions (the wider where half the
blocks are dropped for a failure)."""
CONF_MAX = 0.1
"""An interval this narrow tells the cases' indices (0, 0.33, 0.5, 0.67, 1) apart: the check has power."""


def _rows(unit: np.ndarray, parameters, y: np.ndarray, failed: np.ndarray | None = None) -> pd.DataFrame:
    failed = np.zeros(len(y), bool) if failed is None else failed
    cols = {}
    for j, p in enumerate(parameters):
        lo, hi = (np.log(p.low), np.log(p.high)) if p.log else (p.low, p.high)
        v = lo + (hi - lo) * unit[:, j]
        cols[p.name] = np.exp(v) if p.log else v
    return pd.DataFrame(
        {
            **cols,
            "status": np.where(failed, "fell", "ok"),
            "feasible": ~failed,
            "y": np.where(failed, np.nan, y),
        }
    )


def _within(got: dict, want: float, key: str) -> None:
    assert abs(got[key] - want) <= got[f"{key}_conf"], (key, got, want)
    assert got[f"{key}_conf"] < CONF_MAX, got


def _uniform_log_moments(c: float, width: float) -> tuple[float, float]:
    """E[e^(c u)] and E[e^(2 c u)] for u uniform on [0, width]."""
    mean = (np.exp(c * width) - 1) / (c * width)
    square = (np.exp(2 * c * width) - 1) / (2 * c * width)
    return mean, square


def test_stance_time_of_a_mass_spring_ratio():
    # pi sqrt(M / k) with M and k log-uniform over the same factor 4 and a third parameter that does nothing:
    # a product g1(ln M) g2(ln k) of independent factors, whose variance splits exactly as
    # V1 = Var g1 (E g2)^2, V2 = Var g2 (E g1)^2, V12 = Var g1 Var g2.
    params = [
        sens.Parameter("body_mass_kg", 2.0, 8.0, log=True),
        sens.Parameter("spring_k_n_per_m", 1000.0, 4000.0, log=True),
        sens.Parameter("base_radius_m", 0.05, 0.15),
    ]
    unit = sampling.unit_sample("saltelli", N_BASE, 3, seed=1)
    rows = _rows(unit, params, np.zeros(len(unit)))
    rows["y"] = np.pi * np.sqrt(rows["body_mass_kg"] / rows["spring_k_n_per_m"])
    got = sens.analyse(rows, params, ["y"], "sobol", seed=0)

    w = np.log(4.0)
    m1, q1 = _uniform_log_moments(0.5, w)
    m2, q2 = _uniform_log_moments(-0.5, w)
    v1, v2 = (q1 - m1**2) * m2**2, (q2 - m2**2) * m1**2
    v12 = (q1 - m1**2) * (q2 - m2**2)
    total = q1 * q2 - (m1 * m2) ** 2
    assert total == pytest.approx(v1 + v2 + v12, rel=1e-12)
    y = got.outputs["y"]
    _within(y["body_mass_kg"], v1 / total, "S1")
    _within(y["spring_k_n_per_m"], v2 / total, "S1")
    _within(y["body_mass_kg"], (v1 + v12) / total, "ST")
    _within(y["spring_k_n_per_m"], (v2 + v12) / total, "ST")
    _within(y["base_radius_m"], 0.0, "S1")
    _within(y["base_radius_m"], 0.0, "ST")
    assert got.samples == N_BASE and got.kept["y"] == 1.0
    assert "failed" in got.notes  # nothing failed: the indicator is constant and has no indices


def test_failure_has_indices_and_metrics_are_conditional_on_success():
    # Designs fail where u1 > 0.7: the failure indicator is a function of x1 alone (S1 = ST = 1 for it,
    # 0 for the rest). The metric u1 + u2 is then analysed on the blocks whose rows all succeeded, that is
    # on the box u1 in [0, 0.7]: S1 = 0.49 / 1.49 for x1 and 1 / 1.49 for x2, exactly.
    params = [sens.Parameter(f"x{j}", 0.0, 1.0) for j in range(3)]
    unit = sampling.unit_sample("saltelli", N_BASE, 3, seed=2)
    failed = unit[:, 0] > 0.7
    rows = _rows(unit, params, unit[:, 0] + unit[:, 1], failed)
    got = sens.analyse(rows, params, ["y"], "sobol", seed=0)

    f = got.outputs["failed"]
    _within(f["x0"], 1.0, "ST")
    _within(f["x1"], 0.0, "ST")
    _within(f["x2"], 0.0, "ST")
    assert f["x0"]["S1"] > 0.9
    assert got.outputs["feasible"]["x0"]["ST"] == pytest.approx(f["x0"]["ST"])
    y = got.outputs["y"]
    _within(y["x0"], 0.49 / 1.49, "S1")
    _within(y["x1"], 1.0 / 1.49, "S1")
    _within(y["x2"], 0.0, "ST")
    assert got.success_share == pytest.approx(1 - failed.mean())
    assert got.kept["y"] == pytest.approx(0.7**2, abs=0.03)  # both A's and B's x0 in the box
    assert got.kept["failed"] == 1.0


def test_morris_elementary_effects_of_a_linear_function():
    # For y = 2 u0 + u1 every elementary effect is the coefficient: mu_star = 2, 1, 0 and sigma = 0 exactly.
    params = [sens.Parameter(f"x{j}", 0.0, 1.0) for j in range(3)]
    unit = sampling.unit_sample("morris", 64, 3, seed=3)
    assert len(unit) == sampling.n_rows("morris", 64, 3)
    rows = _rows(unit, params, 2 * unit[:, 0] + unit[:, 1])
    got = sens.analyse(rows, params, ["y"], "morris", seed=0).outputs["y"]
    for name, want in (("x0", 2.0), ("x1", 1.0), ("x2", 0.0)):
        assert got[name]["mu_star"] == pytest.approx(want, abs=1e-12)
        assert got[name]["sigma"] == pytest.approx(0.0, abs=1e-12)


def test_rows_that_are_not_whole_blocks_are_refused():
    params = [sens.Parameter("x0", 0.0, 1.0), sens.Parameter("x1", 0.0, 1.0)]
    rows = _rows(np.random.default_rng(0).uniform(size=(10, 2)), params, np.zeros(10))
    with pytest.raises(ValueError, match="sampling: saltelli"):
        sens.analyse(rows.iloc[:7], params, ["y"], "sobol")


def test_json_shape():
    params = [sens.Parameter("x0", 0.0, 1.0), sens.Parameter("x1", 0.0, 1.0)]
    unit = sampling.unit_sample("saltelli", 64, 2, seed=0)
    d = sens.analyse(_rows(unit, params, unit[:, 0]), params, ["y"], "sobol").as_dict()
    assert d["method"] == "sobol" and d["samples"] == 64
    assert set(d["outputs"]["y"]["x0"]) == {"S1", "S1_conf", "ST", "ST_conf"}
