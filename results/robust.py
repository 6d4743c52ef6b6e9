"""Robust rows: one row per design from its rows under every scenario, the worst case or a low quantile.

A design runs under S scenarios (design.search.scenarios), scenario 0 being the nominal one (the design as the
config writes it). Its robust row holds, for every quantity with a direction, the k-th worst of its S
values, k = floor(quantile (S - 1)) (numpy's `lower` quantile; k = 0, the worst case, by default), and
never a better value than the nominal's (so a robust margin is never above the nominal margin, whatever
the quantile). A value never computed (NaN: the design fell, or never hopped) counts as the worst.

- `margin_<key>`: each constraint's margin, by itself (higher is better).
- An objective's column: in the objective's sense (a minimised column's worst is its largest value).
- A constrained column that is no objective: its value in the scenario that gave the robust margin, so
  that the constraint evaluated on the robust row gives the robust margin (numeric bounds).
- Design fields: the nominal design (what is built; the scenarios' perturbed values are in the
  per-scenario rows).
- Everything else (status, the other metrics and derived columns): the value in the design's critical
  scenario, `robust_scenario`: the k-th worst by (status not ok first, then the smallest margin relative
  to its bound), or by the first objective when there are no constraints.

`feasible` is then: status ok and every robust margin >= 0 (under the worst case: every scenario
feasible). Beside them: `scenario_count`, `scenarios_feasible` and `nominal_<column>` (scenario 0's value)
for every column that is not a design field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from mjx_model.params import Design
from results import constraints as cons

NOMINAL = 0
"""The scenario index of the nominal scenario: the design as written, no tolerance."""
SCENARIO = "scenario"
"""The per-scenario rows' column numbering the scenarios of a design (0 = nominal)."""
KEYS = ("variant", "chunk", "actuator")
"""Columns that identify a design: taken from its nominal row."""
NOMINAL_PREFIX = "nominal_"
ROBUST_SCENARIO = "robust_scenario"
COUNT = "scenario_count"
FEASIBLE_COUNT = "scenarios_feasible"


def nominal_name(column: str) -> str:
    """The column holding the nominal scenario's value of `column`."""
    return f"{NOMINAL_PREFIX}{column}"


def order_rank(quantile: float, n_scenarios: int) -> int:
    """Which worst value the robust row takes: 0 = the worst, floor(quantile (S - 1)) in general."""
    return int(math.floor(quantile * (n_scenarios - 1) + 1e-12))


def _pick(badness: np.ndarray, k: int) -> np.ndarray:
    """Per design (row), the scenario of the k-th smallest badness (ties: the lower scenario), or the
    nominal where it is strictly worse than that."""
    order = np.argsort(badness, axis=1, kind="stable")[:, k]
    kth = np.take_along_axis(badness, order[:, None], axis=1)[:, 0]
    return np.where(badness[:, NOMINAL] < kth, NOMINAL, order)


def _worst_first(v: np.ndarray) -> np.ndarray:
    """NaN as -inf: never computed ranks worst."""
    return np.where(np.isnan(v), -np.inf, v)


@dataclass(frozen=True)
class Robust:
    """How a design's scenario rows become its robust row (module docstring)."""

    quantile: float = 0.0
    constraints: tuple[cons.Constraint, ...] = ()
    objectives: tuple[cons.Objective, ...] = ()

    def aggregate(self, per: pd.DataFrame, n_scenarios: int) -> pd.DataFrame:
        """The robust rows of per-scenario rows.

        Args:
          per: one row per (design, scenario), design-major (design i's scenario s at row i S + s), with
            the results table's columns (results.table.chunk_table) and `scenario`.
          n_scenarios: S.

        Returns:
          One row per design, columns as `per` (without `scenario`), then robust_scenario,
          scenario_count, scenarios_feasible and nominal_<column> for every non-design column.
        """
        s = n_scenarios
        n, rem = divmod(len(per), s)
        if rem or (len(per) and not (per[SCENARIO].to_numpy().reshape(n, s) == np.arange(s)).all()):
            raise ValueError(f"per-scenario rows must come {s} per design, scenario 0 to {s - 1} in order")
        k = order_rank(self.quantile, s)
        rows = np.arange(n)

        def grid(c: str) -> np.ndarray:
            return per[c].to_numpy().reshape(n, s)

        def at(c: str, sel: np.ndarray) -> np.ndarray:
            return grid(c)[rows, sel]

        nominal = per.iloc[NOMINAL::s].reset_index(drop=True)
        margin_cols = {cons.margin_name(c.key): c for c in self.constraints}
        picked: dict[str, np.ndarray] = {}  # column -> each design's scenario for it
        margin_pick = {}
        for name in margin_cols:
            margin_pick[name] = _pick(_worst_first(grid(name).astype(np.float64)), k)
            picked[name] = margin_pick[name]
        for c in self.constraints:
            picked.setdefault(c.key, margin_pick[cons.margin_name(c.key)])
        for o in self.objectives:
            if o.column in margin_cols:
                continue
            v = grid(o.column).astype(np.float64) * (-1.0 if o.sense == "minimise" else 1.0)
            picked[o.column] = _pick(_worst_first(v), k)
        critical = self._critical(per, n, s, k)
        fields = set(Design.field_names())
        out: dict[str, np.ndarray] = {}
        for c in per.columns:
            if c == SCENARIO:
                continue
            if c in KEYS or c in fields:
                out[c] = nominal[c].to_numpy()
            elif c == "feasible":
                continue  # recomputed below, from the robust status and margins
            else:
                out[c] = at(c, picked.get(c, critical))
        ok = out["status"] == cons.RowStatus.OK
        for name in margin_cols:
            ok = ok & (out[name] >= 0.0)
        out["feasible"] = np.asarray(ok, dtype=bool)
        frame = pd.DataFrame({c: out[c] for c in per.columns if c != SCENARIO})
        frame[ROBUST_SCENARIO] = critical.astype(np.int64)
        frame[COUNT] = np.full(n, s, dtype=np.int64)
        frame[FEASIBLE_COUNT] = grid("feasible").astype(bool).sum(axis=1).astype(np.int64)
        for c in per.columns:
            if c not in KEYS and c not in fields and c != SCENARIO:
                frame[nominal_name(c)] = nominal[c].to_numpy()
        return frame

    def _critical(self, per: pd.DataFrame, n: int, s: int, k: int) -> np.ndarray:
        """Each design's critical scenario (module docstring)."""
        ok = (per["status"] == cons.RowStatus.OK).to_numpy().reshape(n, s)
        if self.constraints:
            rel = np.full((n, s), np.inf)
            for c in self.constraints:
                m = per[cons.margin_name(c.key)].to_numpy(dtype=np.float64).reshape(n, s)
                rel = np.minimum(rel, _worst_first(m / _scale(c, per, n, s)))
        elif self.objectives:
            o = self.objectives[0]
            v = per[o.column].to_numpy(dtype=np.float64).reshape(n, s)
            rel = _worst_first(v * (-1.0 if o.sense == "minimise" else 1.0))
        else:
            rel = np.zeros((n, s))
            rel[:, NOMINAL] = -1.0  # nothing to judge by but the status: the nominal, unless it fails
        return _pick(np.where(ok, rel, -np.inf), k)


def _scale(c: cons.Constraint, per: pd.DataFrame, n: int, s: int) -> np.ndarray:
    """What a margin is measured against when constraints are compared: the rated limit, the range of a
    two-sided bound, a nonzero bound, else the nominal value's magnitude (1 where that is 0 or NaN)."""
    bounds = [b for b in (c.min, c.max) if b is not None]
    if "rated" in bounds:
        return np.abs(per[cons.RATED[c.key]].to_numpy(dtype=np.float64).reshape(n, s))
    if len(bounds) == 2 and bounds[0] != bounds[1]:
        return np.full((n, s), abs(float(bounds[1]) - float(bounds[0])))
    if float(bounds[0]) != 0.0:
        return np.full((n, s), abs(float(bounds[0])))
    v = np.abs(per[c.key].to_numpy(dtype=np.float64).reshape(n, s)[:, NOMINAL])
    return np.broadcast_to(np.where(np.isfinite(v) & (v > 0), v, 1.0)[:, None], (n, s))
