"""Analysis of a sweep's run folder (pandas): counts, best designs, binding constraints, sensitivities.

Reads only the run folder (its manifest and `data/chunk-*.parquet`, see results.dataset), so it works
on any finished or partly finished run, and refuses a folder it cannot trust with `RunFolderError`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mjx_model.params import Design
from results import dataset
from results.dataset import RunFolderError

SENSITIVITY_TARGETS: tuple[str, ...] = ("stance_time_s", "energy_margin_j", "apex_last_m")
"""Metrics whose dependence on each varied parameter `sensitivities` reports (plus the objectives)."""
MIN_SENSITIVITY_ROWS = 5
"""Fewer rows with a finite target give NaN: a rank correlation of 3 or 4 points takes only a handful
of values (3 points: 0, +-0.5, +-1) and says nothing about the design space."""
REQUIRED_COLUMNS: tuple[str, ...] = ("status", "feasible")
"""Columns every run's rows carry, whatever its config."""


class FilterError(ValueError):
    """A `--where` expression that pandas cannot evaluate to a condition on the rows."""


@dataclass
class Run:
    """A run folder read into memory: its manifest and all of its rows."""

    path: Path
    manifest: dict[str, Any]
    rows: pd.DataFrame

    @property
    def config(self) -> dict[str, Any]:
        """The config as run (a plain dict)."""
        return self.manifest.get("config") or {}

    @property
    def constraints(self) -> dict[str, dict[str, Any]]:
        """Constraint key -> {min/max: limit}, as in the config."""
        return self.config.get("constraints") or {}

    @property
    def objectives(self) -> list[tuple[str, str]]:
        """(column, "minimise" | "maximise") for each objective of the config."""
        return parse_objectives(self.config.get("objectives") or [])

    @property
    def chunks_expected(self) -> int:
        """Chunks the run's design space has (finished or not)."""
        return int(self.manifest.get("n_chunks") or 0)

    @property
    def chunks_done(self) -> int:
        """Chunks whose rows were read."""
        return int(self.rows["chunk"].nunique()) if "chunk" in self.rows.columns else 0


def parse_objectives(objectives: list[dict[str, str]]) -> list[tuple[str, str]]:
    """[{minimise: col} | {maximise: col}] -> [(col, sense)]; raises RunFolderError on another shape."""
    out = []
    for item in objectives:
        if not (isinstance(item, dict) and len(item) == 1 and next(iter(item)) in ("minimise", "maximise")):
            raise RunFolderError(
                f"objective {item!r} is not allowed: one of {{minimise: COLUMN}}, {{maximise: COLUMN}}"
            )
        sense, column = next(iter(item.items()))
        out.append((str(column), sense))
    return out


def load_run(path: str | Path) -> Run:
    """Read a run folder, checking it is whole enough to analyse.

    Args:
      path: the run folder (holds the manifest and data/chunk-*.parquet).

    Returns:
      The Run, with every row of every finished chunk.

    Raises:
      RunFolderError: with a message that says what is wrong and what to do.
    """
    path = Path(path)
    if not path.exists():
        raise RunFolderError(f"run folder {path} does not exist")
    if not path.is_dir():
        raise RunFolderError(
            f"{path} is not a folder: give the run folder (it holds "
            f"{dataset.MANIFEST_NAME} and {dataset.DATA_DIR}/)"
        )
    manifest_path = path / dataset.MANIFEST_NAME
    files = sorted((path / dataset.DATA_DIR).glob("chunk-*.parquet"))
    if not manifest_path.exists():
        what = (
            f"has data but no {dataset.MANIFEST_NAME} (half-written, or not a hopsweep run)"
            if files
            else f"is not a run folder: it holds neither {dataset.MANIFEST_NAME} nor "
            f"{dataset.DATA_DIR}/chunk-*.parquet"
        )
        raise RunFolderError(f"{path} {what}")
    manifest = dataset.read_manifest(path)
    if not files:
        raise RunFolderError(
            f"{path} has a manifest but no data (no finished chunk in {path / dataset.DATA_DIR}): "
            "finish it with `hopsweep run --resume CONFIG`"
        )
    rows = dataset.read_rows(path, manifest)  # every chunk checked against the manifest (never counted)
    missing = [c for c in REQUIRED_COLUMNS if c not in rows.columns]
    if missing:
        raise RunFolderError(f"{path} has no column {', '.join(missing)}: not a hopsweep results dataset")
    if rows.empty:
        raise RunFolderError(f"{path} holds no rows")
    return Run(path=path, manifest=manifest, rows=rows)


def apply_where(rows: pd.DataFrame, where: str | None) -> pd.DataFrame:
    """The rows for which `where` (a DataFrame.query expression) holds; all rows for None.

    Args:
      rows: the run's rows.
      where: a pandas expression over the columns that is true or false per row, or None.

    Returns:
      The matching rows (original index kept).

    Raises:
      FilterError: naming the expression, pandas' complaint and the columns that exist.
    """
    if not where:
        return rows
    try:
        mask = rows.eval(where)
    except Exception as e:  # pandas raises many kinds (SyntaxError, NameError, TypeError, ...)
        raise FilterError(
            f"--where {where!r} is not a valid filter ({type(e).__name__}: {e}); it is a pandas query over "
            f"the columns, e.g. \"spring_k_n_per_m > 3000 and status == 'ok'\". Columns: "
            f"{', '.join(rows.columns)}"
        ) from e
    if not (isinstance(mask, pd.Series) and mask.dtype == bool):
        raise FilterError(
            f"--where {where!r} is not a condition: it must be true or false for each row (e.g. a comparison)"
        )
    return rows[mask]


def varied_parameters(rows: pd.DataFrame) -> list[str]:
    """Design fields that take more than one value in `rows`, in Design order."""
    return [f for f in Design.field_names() if f in rows.columns and rows[f].nunique(dropna=True) > 1]


def fixed_parameters(rows: pd.DataFrame) -> dict[str, float]:
    """Design fields that take a single value in `rows`, with that value."""
    return {
        f: float(rows[f].iloc[0])
        for f in Design.field_names()
        if f in rows.columns and rows[f].nunique(dropna=True) == 1
    }


def counts(rows: pd.DataFrame) -> pd.DataFrame:
    """Number and share of rows by (status, feasible), feasible first.

    Args:
      rows: the rows to count.

    Returns:
      Columns status, feasible, n, share (of all rows).
    """
    table = rows.groupby(["status", "feasible"]).size().rename("n").reset_index()
    table["share"] = table["n"] / max(len(rows), 1)
    return table.sort_values(["feasible", "n"], ascending=[False, False], ignore_index=True)


def _oriented(rows: pd.DataFrame, objectives: list[tuple[str, str]]) -> np.ndarray:
    """Objective values to minimise (maximised ones negated); NaN as +inf (worst)."""
    cols = [rows[c].to_numpy(dtype=float) * (1.0 if s == "minimise" else -1.0) for c, s in objectives]
    x = np.column_stack(cols) if cols else np.zeros((len(rows), 0))
    return np.where(np.isfinite(x), x, np.inf)


def pareto_mask(rows: pd.DataFrame, objectives: list[tuple[str, str]]) -> np.ndarray:
    """The rows no other row dominates (at least as good in every objective, better in one).

    Args:
      rows: candidate rows.
      objectives: (column, "minimise" | "maximise") pairs; a NaN value ranks worst.

    Returns:
      Boolean mask over rows (one row of a set of duplicates is kept).
    """
    x = _oriented(rows, objectives)
    order = np.lexsort(x.T[::-1]) if x.shape[1] else np.arange(len(x))
    front: list[int] = []
    for i in order:  # in lexicographic order no later point dominates an earlier one
        if not np.isfinite(x[i]).all():
            continue
        if front:
            f = x[front]
            if np.any(np.all(f <= x[i], axis=1) & np.any(f < x[i], axis=1)):
                continue
            if np.any(np.all(f == x[i], axis=1)):
                continue  # a duplicate of a front point: keep the first only
        front.append(int(i))
    mask = np.zeros(len(rows), dtype=bool)
    mask[front] = True
    return mask


def best_designs(run: Run, rows: pd.DataFrame) -> pd.DataFrame:
    """The best row by each objective among the feasible rows (or among all "ok" rows if none is).

    Args:
      run: the run (its objectives).
      rows: the rows to choose from.

    Returns:
      One row per objective: objective, sense, value, feasible, variant (the row number of the design
      space, for `hopsweep simulate --row`), and the varied parameters' values.
    """
    pool = rows[rows["feasible"]] if rows["feasible"].any() else rows[rows["status"] == "ok"]
    params = varied_parameters(rows)
    out = []
    for column, sense in run.objectives:
        if column not in rows.columns:
            raise RunFolderError(f"objective column {column!r} is not in the run's data")
        values = pool[column].dropna()
        if values.empty:
            continue
        idx = values.idxmin() if sense == "minimise" else values.idxmax()
        best = pool.loc[idx]
        variant = {"variant": int(best["variant"])} if "variant" in pool.columns else {}
        out.append(
            {
                "objective": column,
                "sense": sense,
                "value": float(best[column]),
                "feasible": bool(best["feasible"]),
                **variant,
                **{p: float(best[p]) for p in params},
            }
        )
    head = ["objective", "sense", "value", "feasible"] + (["variant"] if "variant" in rows.columns else [])
    return pd.DataFrame(out, columns=[*head, *params])


def pareto_layers(rows: pd.DataFrame, objectives: list[tuple[str, str]], n: int) -> list[int]:
    """Rows in Pareto order: the front, then the front of the rest, and so on; within a layer by the
    first objective.

    Args:
      rows: candidate rows.
      objectives: (column, sense) pairs, at least one.
      n: stop once this many rows are ordered.

    Returns:
      Index labels of at least n rows (all of them if fewer).
    """
    out: list[int] = []
    rest = rows
    column, sense = objectives[0]
    while len(out) < n and not rest.empty:
        mask = pareto_mask(rest, objectives)
        if not mask.any():  # only rows with a NaN objective are left: worst, in their order
            out += list(rest.index)
            break
        layer = rest[mask].sort_values(column, ascending=sense == "minimise", kind="stable")
        out += list(layer.index)
        rest = rest[~mask]
    return out


def top_designs(run: Run, rows: pd.DataFrame, n: int = 5) -> pd.DataFrame:
    """Up to n designs to show: feasible rows in Pareto order (see pareto_layers) over the objectives.

    With no objectives, the feasible rows by largest energy margin; with no feasible rows, the "ok"
    rows that miss the constraints by least (sum of negative margins).

    Args:
      run: the run (its objectives).
      rows: the rows to choose from.
      n: how many.

    Returns:
      The chosen rows, best first.
    """
    feasible = rows[rows["feasible"]]
    if feasible.empty:
        ok = rows[rows["status"] == "ok"]
        margins = ok[[c for c in ok.columns if c.startswith("margin_")]]
        shortfall = margins.clip(upper=0.0).fillna(-np.inf).sum(axis=1)
        return ok.loc[shortfall.sort_values(ascending=False, kind="stable").index[:n]]
    if not run.objectives:
        return feasible.sort_values("energy_margin_j", ascending=False, kind="stable").head(n)
    return feasible.loc[pareto_layers(feasible, run.objectives, n)[:n]]


def constraint_table(run: Run, rows: pd.DataFrame) -> pd.DataFrame:
    """How each constraint binds: rows it excludes, rows it alone excludes, and the nearest miss.

    A row is excluded by a constraint when its margin is not >= 0: negative, or NaN because the
    metric was never reached (no hop completed, or the variant diverged), as in design.constraints.

    Args:
      run: the run (its constraints).
      rows: the rows to count.

    Returns:
      One row per constraint key, most excluding first: constraint, limit, excluded, excluded_share,
      sole (rows infeasible through this constraint only), unevaluated (excluded with a NaN margin),
      nearest_miss (the excluded finite margin closest to zero, in the constraint's own units).
    """
    keys = list(run.constraints)
    missing = [k for k in keys if f"margin_{k}" not in rows.columns]
    if missing:
        raise RunFolderError(f"constraint {missing[0]!r} has no margin_{missing[0]} column in the run's data")
    margins = pd.DataFrame({k: rows[f"margin_{k}"] for k in keys}, index=rows.index)
    excluded = ~(margins >= 0.0)
    n_excluded = excluded.sum(axis=1)
    out = []
    for k in keys:
        limit = ", ".join(f"{bound} {value}" for bound, value in run.constraints[k].items())
        e = excluded[k]
        misses = margins.loc[e, k].dropna()
        out.append(
            {
                "constraint": k,
                "limit": limit,
                "excluded": int(e.sum()),
                "excluded_share": float(e.mean()) if len(e) else float("nan"),
                "sole": int((e & (n_excluded == 1)).sum()),
                "unevaluated": int(margins[k].isna().sum()),
                "nearest_miss": float(misses.max()) if len(misses) else float("nan"),
            }
        )
    table = pd.DataFrame(
        out,
        columns=["constraint", "limit", "excluded", "excluded_share", "sole", "unevaluated", "nearest_miss"],
    )
    return table.sort_values(["excluded", "sole"], ascending=False, ignore_index=True, kind="stable")


def binding_labels(run: Run, rows: pd.DataFrame) -> pd.Series:
    """Why each row is infeasible, as one label.

    Args:
      run: the run (its constraints).
      rows: the rows to label.

    Returns:
      Per row: "feasible"; its status if not "ok"; else the constraint excluding it that excludes the
      most designs in `rows` (so a map coloured by it shows which constraint to relax first).
    """
    table = constraint_table(run, rows)
    labels = pd.Series("feasible", index=rows.index, dtype=object)
    for k in table["constraint"][::-1]:  # most excluding last, so it wins
        labels[~rows["feasible"] & ~(rows[f"margin_{k}"] >= 0.0)] = k
    not_ok = rows["status"] != "ok"
    labels[not_ok] = rows.loc[not_ok, "status"]
    return labels


def sensitivities(run: Run, rows: pd.DataFrame) -> pd.DataFrame:
    """How each target metric moves with each varied parameter, over the "ok" rows.

    Two measures, because hop metrics are rugged (event timing jumps) and parameters may be sampled
    rather than gridded: Spearman's rank correlation (robust to monotone nonlinearity and outliers,
    one parameter at a time) and the standardised regression coefficient (a linear fit on all varied
    parameters at once, in standard deviations of the target per standard deviation of the parameter,
    so effects of parameters with different units compare and correlated samples are separated).

    Args:
      run: the run (its objectives join SENSITIVITY_TARGETS).
      rows: the rows to measure over.

    Returns:
      Long table: target, parameter, spearman_rho, src_beta, n (rows used; NaN measures below
      MIN_SENSITIVITY_ROWS).
    """
    params = varied_parameters(rows)
    targets = list(dict.fromkeys([*SENSITIVITY_TARGETS, *(c for c, _ in run.objectives)]))
    targets = [t for t in targets if t in rows.columns and t not in params]
    ok = rows[rows["status"] == "ok"]
    out = []
    for t in targets:
        sub = ok[[*params, t]].replace([np.inf, -np.inf], np.nan).dropna()
        enough = len(sub) >= MIN_SENSITIVITY_ROWS
        rho = sub.rank().corr()[t] if enough else pd.Series(dtype=float)
        fit = enough and len(sub) > len(params) + 1  # more rows than coefficients and intercept
        beta = _src(sub[params].to_numpy(float), sub[t].to_numpy(float)) if fit else {}
        for j, p in enumerate(params):
            out.append(
                {
                    "target": t,
                    "parameter": p,
                    "spearman_rho": float(rho.get(p, np.nan)),
                    "src_beta": float(beta[j]) if len(beta) else float("nan"),
                    "n": len(sub),
                }
            )
    return pd.DataFrame(out, columns=["target", "parameter", "spearman_rho", "src_beta", "n"])


def _src(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Standardised regression coefficients of y on the columns of x (NaN for a constant target)."""
    sx, sy = x.std(axis=0), y.std()
    if sy == 0 or np.any(sx == 0):
        return np.full(x.shape[1], np.nan)
    z = (x - x.mean(axis=0)) / sx
    beta, *_ = np.linalg.lstsq(z, (y - y.mean()) / sy, rcond=None)
    return beta


@dataclass
class Analysis:
    """Everything `hopsweep analyse` shows, as tables."""

    run: Run
    where: str | None
    rows: pd.DataFrame
    counts: pd.DataFrame
    best: pd.DataFrame
    constraints: pd.DataFrame
    sensitivity: pd.DataFrame
    notes: list[str] = field(default_factory=list)


def analyse(run: Run, where: str | None = None) -> Analysis:
    """All of the analysis over the rows that pass `where`.

    Args:
      run: a loaded run folder.
      where: a pandas query over the columns, or None for every row.

    Returns:
      The Analysis; `notes` says when the run is unfinished or the filter leaves nothing.
    """
    rows = apply_where(run.rows, where)
    notes = []
    if run.chunks_expected and run.chunks_done < run.chunks_expected:
        notes.append(
            f"the run is unfinished: {run.chunks_done} of {run.chunks_expected} chunks written "
            f"(manifest status {run.manifest.get('status')!r})"
        )
    if rows.empty:
        notes.append(f"no rows match --where {where!r}")
    return Analysis(
        run=run,
        where=where,
        rows=rows,
        counts=counts(rows),
        best=best_designs(run, rows),
        constraints=constraint_table(run, rows),
        sensitivity=sensitivities(run, rows),
        notes=notes,
    )
