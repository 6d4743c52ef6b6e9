"""Constraints and objectives over a results table: per-row margins, feasibility, and a run summary."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pandas as pd

from mjx_model import params
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design

RATED: dict[str, str] = {
    "peak_actuator_force_n": "actuator_force_n",
    "peak_actuator_speed_m_per_s": "actuator_speed_m_per_s",
    "stroke_used_m": "actuator_stroke_m",
}
"""`rated` in a constraint on a measured peak means this column: the design's own actuator limit."""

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
    ok = (df["status"] == "ok").to_numpy()
    for c in constraints:
        m = c.margin(df)
        out[margin_name(c.key)] = m
        ok = ok & (m >= 0.0)  # NaN compares False: not met
    out["feasible"] = ok
    return out


@dataclass(frozen=True)
class ConstraintReport:
    """How many designs a constraint excludes and how close the nearest excluded design comes."""

    constraint: Constraint
    n_excluded: int
    nearest_margin: float  # the largest (least negative) margin among excluded rows; NaN if none finite
    nearest_variant: int | None


@dataclass(frozen=True)
class Summary:
    """A run in brief: counts, the best feasible design per objective, and the binding constraint."""

    n_designs: int
    n_feasible: int
    n_not_ok: int
    best: list[tuple[Objective, pd.Series | None]]
    per_constraint: list[ConstraintReport]
    shown_columns: list[str] = field(default_factory=list)

    @property
    def binding(self) -> ConstraintReport | None:
        """The constraint that excludes the most designs (the first such, in config order), if any does."""
        worst = max(self.per_constraint, key=lambda r: r.n_excluded, default=None)
        return worst if worst is not None and worst.n_excluded > 0 else None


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
    best = []
    for obj in objectives:
        v = df[obj.column].to_numpy(dtype=np.float64)
        cand = np.flatnonzero(feasible & np.isfinite(v))
        if cand.size == 0:
            best.append((obj, None))
            continue
        pick = cand[np.argmin(v[cand]) if obj.sense == "minimise" else np.argmax(v[cand])]
        best.append((obj, df.iloc[pick]))
    reports = []
    for c in constraints:
        m = df[margin_name(c.key)].to_numpy(dtype=np.float64)
        excluded = ~(m >= 0.0)
        finite = np.flatnonzero(excluded & np.isfinite(m))
        near = finite[np.argmax(m[finite])] if finite.size else None
        reports.append(
            ConstraintReport(
                c,
                int(excluded.sum()),
                float(m[near]) if near is not None else float("nan"),
                int(df["variant"].iloc[near]) if near is not None and "variant" in df else near,
            )
        )
    shown = [c for c in ("actuator", *Design.field_names()) if c in df and df[c].nunique(dropna=False) > 1]
    return Summary(len(df), int(feasible.sum()), int((df["status"] != "ok").sum()), best, reports, shown)


def format_summary(s: Summary) -> str:
    """The summary as a few lines of text for the terminal."""
    lines = [
        f"{s.n_feasible} of {s.n_designs} designs feasible"
        + (f" ({s.n_not_ok} diverged or fell)" if s.n_not_ok else "")
    ]
    for obj, row in s.best:
        if row is None:
            lines.append(f"best by {obj.sense} {obj.column}: none (no feasible design with a value)")
            continue
        design = ", ".join(f"{c}={_fmt(row[c])}" for c in s.shown_columns if not pd.isna(row[c]))
        variant = f"variant {int(row['variant'])}, " if "variant" in row else ""
        lines.append(
            f"best by {obj.sense} {obj.column}: {variant}{obj.column} = {_fmt(row[obj.column])}"
            + (f" ({design})" if design else "")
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
    elif s.per_constraint:
        lines.append("binding constraint: none (every constraint is met by every design)")
    return "\n".join(lines)


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float | np.floating) else str(v)
