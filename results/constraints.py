"""Constraints and objectives over a results table: per-row margins, feasibility, and a run summary."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Literal

import numpy as np
import pandas as pd

from mjx_model import params
from mjx_model.hopstate import STATUS_NAMES, HopStatus
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design

RATED: dict[str, str] = {
    "peak_actuator_force_n": "actuator_force_n",
    "peak_actuator_speed_m_per_s": "actuator_speed_m_per_s",
    "stroke_used_m": "actuator_stroke_m",
    "duty_cycle_used": "motor_duty_cycle_share",
    "winding_temperature_c": "motor_winding_limit_c",
    "winding_temperature_10min_c": "motor_winding_limit_c",
}
"""`rated` in a constraint on a measured peak means this column: the design's own actuator limit (for the
heat columns the catalogue's duty cycle and the winding's insulation limit)."""

Bound = float | Literal["rated"] | None


class ConstraintError(ValueError):
    """A constraint that names an unknown column or uses `rated` where there is no rated limit."""


@functools.cache
def column_names() -> tuple[str, ...]:
    """Every numeric column a constraint or objective may name: metrics, design fields, derived."""
    derived = tuple(params.derived(Design()))
    metrics = tuple(m for m in METRIC_NAMES if m != "status")
    return metrics + Design.field_names() + derived


def margin_name(key: str) -> str:
    """Column holding the margin of the constraint on `key`."""
    return f"margin_{key}"


@dataclass(frozen=True)
class Constraint:
    """min <= column <= max, either side optional; `rated` resolves to RATED[key] per row."""

    key: str
    min: Bound = None
    max: Bound = None

    @classmethod
    def parse(cls, key: str, min: Bound = None, max: Bound = None) -> Constraint:
        """A checked constraint.

        Args:
          key: a metric, design or derived column name.
          min: lower bound, `rated`, or None.
          max: upper bound, `rated`, or None.

        Raises:
          ConstraintError: unknown key, no bound, or `rated` on a key without a rated limit.
        """
        if key not in column_names():
            raise ConstraintError(
                f"unknown constraint key {key!r}; allowed: a metric, design or derived "
                f"column ({', '.join(column_names())})"
            )
        if min is None and max is None:
            raise ConstraintError("give min, max or both")
        if "rated" in (min, max) and key not in RATED:
            raise ConstraintError(f"`rated` is allowed only for {', '.join(RATED)}")
        return cls(key, min, max)

    def margin(self, columns: Mapping[str, Any]) -> Any:
        """Per-row margin in the key's units: positive (or zero) = met, NaN where the value is NaN.

        Args:
          columns: a DataFrame, or a mapping of column name -> numpy or jax array (traced inside jit by
            the optimiser: this is the one definition of a margin).
        """
        v = columns[self.key]
        if isinstance(v, pd.Series):
            v = v.to_numpy(dtype=np.float64)
        xp = _namespace(v)

        def bound(b: Bound):
            if b == "rated":
                r = columns[RATED[self.key]]
                return r.to_numpy(dtype=np.float64) if isinstance(r, pd.Series) else r
            return float(b)

        m = xp.full(xp.shape(v), xp.inf)
        if self.min is not None:
            m = xp.minimum(m, v - bound(self.min))
        if self.max is not None:
            m = xp.minimum(m, bound(self.max) - v)
        return m

    def describe(self) -> str:
        """e.g. `0.95 <= apex_ratio <= 1.05` or `peak_actuator_force_n <= rated (actuator_force_n)`."""

        def show(b: Bound) -> str:
            return f"rated ({RATED[self.key]})" if b == "rated" else f"{b:g}"

        lo = f"{show(self.min)} <= " if self.min is not None else ""
        hi = f" <= {show(self.max)}" if self.max is not None else ""
        return f"{lo}{self.key}{hi}"


@dataclass(frozen=True)
class Objective:
    """Minimise or maximise one column; NaN ranks worst."""

    sense: Literal["minimise", "maximise"]
    column: str


def _namespace(x: Any):
    """numpy for host arrays, jax.numpy for jax arrays (imported only then: analysis never loads JAX)."""
    if type(x).__module__.startswith("jax"):
        import jax.numpy as jnp

        return jnp
    return np


def margins(df: pd.DataFrame, constraints: list[Constraint]) -> pd.DataFrame:
    """margin_<key> for every constraint, and `feasible` (all met, none NaN, status ok).

    Args:
      df: rows with every constrained column, the rated columns and `status` ("ok", ...).
      constraints: the run's constraints.

    Returns:
      A DataFrame on df's index: one margin column per constraint, then `feasible` (bool).
    """
    out = pd.DataFrame(index=df.index)
    ok = (df["status"] == RowStatus.OK).to_numpy()
    for c in constraints:
        m = c.margin(df)
        out[margin_name(c.key)] = m
        ok = ok & (m >= 0.0)  # NaN compares False: not met
    out["feasible"] = ok
    return out


class RowStatus(StrEnum):
    """A row's `status`: the engine's (mjx_model.hopstate.HopStatus, by name), with `ok` split by hops."""

    OK = STATUS_NAMES[HopStatus.OK]
    """Ran to the end and hopped enough for its metrics (see MIN_HOPS)."""
    DIVERGED = STATUS_NAMES[HopStatus.DIVERGED]
    FELL = STATUS_NAMES[HopStatus.FELL]
    TOO_FEW_HOPS = "too_few_hops"
    """Ran to the end (the engine said `ok`) with fewer than MIN_HOPS hops."""


STOPPED = (RowStatus.DIVERGED, RowStatus.FELL)
"""The statuses of a design the engine stopped early (its end_time_s says when)."""
MIN_HOPS = 3
"""Hops (lift-offs) a design needs for its metrics to describe steady hopping. The steady means (stance
and flight time, actuator work, losses and so the energy margin) skip the first hop, the drop's
transient, and a hop's energy runs from one touchdown to the next: the third lift-off is the first that
guarantees a complete second hop (touchdowns 2 and 3) and two distinct apexes (so apex_first_m and
apex_last_m are different flights). With fewer, the margin would rest on the first hop alone."""
STATUS_TEXT: dict[str, str] = {
    RowStatus.DIVERGED: "diverged",
    RowStatus.FELL: "fell",
    RowStatus.TOO_FEW_HOPS: f"made fewer than {MIN_HOPS} hops",
}
"""How the summary words each status other than ok."""


def hop_status(status: np.ndarray, n_hops: np.ndarray) -> np.ndarray:
    """The engine's status names with `ok` turned into `too_few_hops` where n_hops < MIN_HOPS.

    Args:
      status: per row, the engine's status name (ok, diverged, fell).
      n_hops: per row, the number of hops (lift-offs); NaN counts as none.

    Returns:
      The statuses (object array); diverged and fell are kept as the engine gave them.
    """
    status = np.asarray(status, dtype=object)
    hops = np.nan_to_num(np.asarray(n_hops, dtype=np.float64), nan=0.0)
    too_few = (status == RowStatus.OK) & (hops < MIN_HOPS)
    return np.where(too_few, RowStatus.TOO_FEW_HOPS.value, status).astype(object)


def format_value(v: Any) -> str:
    """A table cell or a value in a message: floats to 4 significant digits, NaN as '-', booleans as
    yes/no, anything else as str (the one cell format of `analyse`, `run` and `report`)."""
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, float | np.floating):
        return "-" if not np.isfinite(v) else f"{float(v):.4g}"
    return str(v)


def _tie_key(v: np.ndarray) -> np.ndarray:
    """Values rounded to 40 bits of mantissa (about 12 digits), so round-off does not break a tie."""
    m, e = np.frexp(v)
    return np.ldexp(np.round(m * 2.0**40) / 2.0**40, e)


def ranking(df: pd.DataFrame, objectives: list[Objective], first: int = 0) -> np.ndarray:
    """Positions of df's rows, best first: by objective `first`, ties broken by the other objectives in
    config order, then by variant (the row's place in the design space). NaN ranks worst.

    This is the one order of `run`'s "best by", `analyse`'s best designs and the report's ranks.

    Args:
      df: the rows (every objective's column; `variant` if present).
      objectives: the run's objectives.
      first: the index of the objective that decides first.

    Returns:
      Integer positions (for df.iloc), a permutation of range(len(df)).
    """
    order = [objectives[first], *(o for i, o in enumerate(objectives) if i != first)] if objectives else []
    keys = []
    for obj in order:
        v = df[obj.column].to_numpy(dtype=np.float64) * (1.0 if obj.sense == "minimise" else -1.0)
        keys.append(np.where(np.isfinite(v), _tie_key(np.where(np.isfinite(v), v, 0.0)), np.inf))
    last = df["variant"].to_numpy(dtype=np.float64) if "variant" in df else np.arange(len(df), dtype=float)
    return np.lexsort([last, *keys[::-1]])  # lexsort: the last key is the primary one


def best(df: pd.DataFrame, objectives: list[Objective]) -> list[tuple[Objective, pd.Series | None]]:
    """The best feasible design by each objective (see `ranking` for ties).

    Args:
      df: rows with `feasible` and the objectives' columns.
      objectives: the run's objectives.

    Returns:
      (objective, row) per objective; row None when no feasible design has a finite value for it.
    """
    feasible = df["feasible"].to_numpy(dtype=bool)
    out: list[tuple[Objective, pd.Series | None]] = []
    for i, obj in enumerate(objectives):
        cand = df[feasible & np.isfinite(df[obj.column].to_numpy(dtype=np.float64))]
        out.append((obj, cand.iloc[ranking(cand, objectives, i)[0]] if len(cand) else None))
    return out


@dataclass(frozen=True)
class ConstraintReport:
    """How many designs a constraint excludes and how close the nearest excluded design comes.

    Only designs whose status is ok count: a design that diverged, fell or made too few hops is excluded
    by its status, whatever its margins say.
    """

    constraint: Constraint
    n_excluded: int  # ok designs whose margin is not >= 0 (negative, or NaN: never computed)
    nearest_margin: float  # the largest (least negative) margin among excluded rows; NaN if none finite
    nearest_variant: int | None
    n_sole: int = 0  # ok designs this constraint alone excludes
    n_unevaluated: int = 0  # ok designs with a NaN margin


def constraint_reports(df: pd.DataFrame, constraints: list[Constraint]) -> list[ConstraintReport]:
    """One ConstraintReport per constraint, in config order (the one rule `run`, `analyse` and `report`
    count exclusions by).

    Args:
      df: rows with `status` and margin_<key> per constraint.
      constraints: the run's constraints.

    Returns:
      The reports, in the order of `constraints`.
    """
    if not constraints:
        return []
    ok = (df["status"] == RowStatus.OK).to_numpy()
    m = np.column_stack([df[margin_name(c.key)].to_numpy(dtype=np.float64) for c in constraints])
    excluded = ok[:, None] & ~(m >= 0.0)
    n_failed = excluded.sum(axis=1)
    reports = []
    for j, c in enumerate(constraints):
        finite = np.flatnonzero(excluded[:, j] & np.isfinite(m[:, j]))
        near = finite[np.argmax(m[finite, j])] if finite.size else None
        reports.append(
            ConstraintReport(
                c,
                int(excluded[:, j].sum()),
                float(m[near, j]) if near is not None else float("nan"),
                int(df["variant"].iloc[near]) if near is not None and "variant" in df else near,
                int((excluded[:, j] & (n_failed == 1)).sum()),
                int((ok & np.isnan(m[:, j])).sum()),
            )
        )
    return reports


def binding_order(reports: list[ConstraintReport]) -> list[ConstraintReport]:
    """The reports, most binding first: most designs excluded, then most excluded by it alone, then
    config order. The first is the binding constraint when it excludes any design."""
    return sorted(reports, key=lambda r: (-r.n_excluded, -r.n_sole))  # sorted is stable: config order


@dataclass(frozen=True)
class Summary:
    """A run in brief: counts, the best feasible design per objective, and the binding constraint."""

    n_designs: int
    n_feasible: int
    n_not_ok: int
    best: list[tuple[Objective, pd.Series | None]]
    per_constraint: list[ConstraintReport]
    shown_columns: list[str] = field(default_factory=list)
    statuses: dict[str, int] = field(default_factory=dict)
    """Designs per status other than ok (diverged, fell, too_few_hops), most first."""

    @property
    def binding(self) -> ConstraintReport | None:
        """The constraint that excludes the most ok designs (see binding_order), if any does."""
        worst = next(iter(binding_order(self.per_constraint)), None)
        return worst if worst is not None and worst.n_excluded > 0 else None

    @property
    def n_too_few_hops(self) -> int:
        """Designs that ran to the end but made fewer than MIN_HOPS hops."""
        return self.statuses.get(RowStatus.TOO_FEW_HOPS, 0)


def summarise(df: pd.DataFrame, constraints: list[Constraint], objectives: list[Objective]) -> Summary:
    """Summarise a results table (with margin_* and feasible columns, as the runner writes them).

    Args:
      df: the run's rows.
      constraints: the run's constraints.
      objectives: the run's objectives.

    Returns:
      Summary; `best` holds None for an objective when no feasible design has a finite value.
    """
    feasible = df["feasible"].to_numpy(dtype=bool)
    statuses = df.loc[df["status"] != RowStatus.OK, "status"].value_counts()
    shown = [c for c in ("actuator", *Design.field_names()) if c in df and df[c].nunique(dropna=False) > 1]
    return Summary(
        len(df),
        int(feasible.sum()),
        int((df["status"] != RowStatus.OK).sum()),
        best(df, objectives),
        constraint_reports(df, constraints),
        shown,
        {str(k): int(v) for k, v in statuses.items()},
    )


def status_text(statuses: Mapping[str, int]) -> str:
    """e.g. `12 fell, 4 made fewer than 3 hops`."""
    return ", ".join(f"{n} {STATUS_TEXT.get(s, s)}" for s, n in statuses.items())


def format_summary(s: Summary, marks: Mapping[int, str] | None = None) -> str:
    """The summary as a few lines of text for the terminal; a best design whose variant `marks` names gets
    that note on its line (e.g. that its verdict flips at half its step, sweep.step_check)."""
    marks = marks or {}
    n_ok = s.n_designs - s.n_not_ok
    lines = [
        f"{s.n_feasible} of {s.n_designs} designs feasible"
        + (f" ({status_text(s.statuses)}: excluded by their status)" if s.n_not_ok else "")
    ]
    if s.n_too_few_hops:
        lines.append(
            f"warning: {s.n_too_few_hops} of {s.n_designs} designs made fewer than {MIN_HOPS} hops in the "
            f"simulated time (status {RowStatus.TOO_FEW_HOPS}): the steady-state metrics skip the first hop "
            f"and need {MIN_HOPS}, so these designs are not evaluated (a longer duration_s evaluates those "
            "still hopping)"
        )
    for obj, row in s.best:
        if row is None:
            lines.append(f"best by {obj.sense} {obj.column}: none (no feasible design with a value)")
            continue
        design = ", ".join(
            f"{c}={format_value(row[c])}" for c in s.shown_columns if c in row and not pd.isna(row[c])
        )
        variant = f"variant {int(row['variant'])}, " if "variant" in row else ""
        mark = marks.get(int(row["variant"])) if "variant" in row else None
        lines.append(
            f"best by {obj.sense} {obj.column}: {variant}{obj.column} = {format_value(row[obj.column])}"
            + (f" ({design})" if design else "")
            + (f": {mark}" if mark else "")
        )
    b = s.binding
    if b is not None:
        miss = (
            f"the nearest design misses it by {-b.nearest_margin:.4g} (variant {b.nearest_variant})"
            if b.nearest_variant is not None
            else "no excluded design has a value for it"
        )
        lines.append(
            f"binding constraint: {b.constraint.describe()} excludes {b.n_excluded} of "
            f"{s.n_designs} designs; {miss}"
        )
    elif s.per_constraint and n_ok == 0:
        lines.append(
            "binding constraint: none: no design ran with status ok, so every one is excluded by its "
            f"status ({status_text(s.statuses)}) before any constraint applies"
        )
    elif s.per_constraint and s.n_not_ok:
        lines.append(
            f"binding constraint: none among the {n_ok} designs with status ok (each meets every "
            f"constraint); the other {s.n_not_ok} are excluded by their status"
        )
    elif s.per_constraint:
        lines.append("binding constraint: none (every constraint is met by every design)")
    return "\n".join(lines)
