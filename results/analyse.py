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
from results import constraints as cons
from results import dataset, layout
from results.dataset import RunFolderError

SENSITIVITY_TARGETS: tuple[str, ...] = ("stance_time_s", "energy_margin_j", "apex_last_m")
"""Metrics whose dependence on each varied parameter `sensitivities` reports over the ok rows (plus the
objectives)."""
FAILURE_TARGETS: tuple[str, ...] = ("end_time_s", "max_tilt_deg")
"""Metrics `sensitivities` reports over every row when some designs diverged or fell: how long a design
lasted (end_time_s, taken as the simulated duration for a design that ran to the end) and how far it
tilted. With every design fallen they are the only signal there is."""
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

    def constraint_list(self) -> list[cons.Constraint]:
        """The config's constraints as results.constraints takes them.

        Raises:
          RunFolderError: a constraint this hopsweep does not know.
        """
        try:
            return [cons.Constraint.parse(k, v.get("min"), v.get("max")) for k, v in self.constraints.items()]
        except cons.ConstraintError as e:
            raise RunFolderError(f"the run's config has a constraint this hopsweep cannot use: {e}") from None

    def objective_list(self) -> list[cons.Objective]:
        """The config's objectives as results.constraints takes them."""
        return [cons.Objective(sense, column) for column, sense in self.objectives]  # type: ignore[arg-type]

    @property
    def duration_s(self) -> float:
        """The simulated time per design (NaN if the manifest does not say)."""
        options = self.manifest.get("engine_options") or {}
        return float(options.get("duration_s", self.config.get("duration_s", float("nan"))))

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
    files = sorted((path / dataset.DATA_DIR).glob(layout.CHUNK_GLOB))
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
    """The best feasible row by each objective (results.constraints.best: ties broken by the other
    objectives, then by variant); an objective no feasible row has a value for is left out.

    Args:
      run: the run (its objectives).
      rows: the rows to choose from.

    Returns:
      One row per objective: objective, sense, value, feasible, variant (the row number of the design
      space, for `hopsweep simulate --row`), and the varied parameters' values.
    """
    for column, _ in run.objectives:
        if column not in rows.columns:
            raise RunFolderError(f"objective column {column!r} is not in the run's data")
    params = varied_parameters(rows)
    out = []
    for obj, best in cons.best(rows, run.objective_list()):
        if best is None:
            continue
        variant = {"variant": int(best["variant"])} if "variant" in rows.columns else {}
        out.append(
            {
                "objective": obj.column,
                "sense": obj.sense,
                "value": float(best[obj.column]),
                "feasible": bool(best["feasible"]),
                **variant,
                **{p: float(best[p]) for p in params},
            }
        )
    head = ["objective", "sense", "value", "feasible"] + (["variant"] if "variant" in rows.columns else [])
    return pd.DataFrame(out, columns=[*head, *params])


def pareto_layers(rows: pd.DataFrame, objectives: list[tuple[str, str]], n: int) -> list[int]:
    """Rows in Pareto order: the front, then the front of the rest, and so on; within a layer by
    results.constraints.ranking (the first objective, ties by the others, then variant).

    Args:
      rows: candidate rows.
      objectives: (column, sense) pairs, at least one.
      n: stop once this many rows are ordered.

    Returns:
      Index labels of at least n rows (all of them if fewer).
    """
    out: list[int] = []
    rest = rows
    objs = [cons.Objective(sense, column) for column, sense in objectives]  # type: ignore[arg-type]
    while len(out) < n and not rest.empty:
        mask = pareto_mask(rest, objectives)
        if not mask.any():  # only rows with a NaN objective are left: worst, in their order
            out += list(rest.index)
            break
        layer = rest[mask]
        layer = layer.iloc[cons.ranking(layer, objs)]
        out += list(layer.index)
        rest = rest[~mask]
    return out


def top_designs(run: Run, rows: pd.DataFrame, n: int = 5) -> pd.DataFrame:
    """Up to n designs to show: feasible rows in Pareto order (see pareto_layers) over the objectives,
    so the first is the best by the first objective (results.constraints.best).

    With no objectives, the feasible rows by largest energy margin; with no feasible rows, the "ok"
    rows that miss the constraints by least (sum of negative margins); with no "ok" row, the rows that
    lasted longest (those that ran to the end first, then by end_time_s).

    Args:
      run: the run (its objectives).
      rows: the rows to choose from.
      n: how many.

    Returns:
      The chosen rows, best first.
    """
    feasible = rows[rows["feasible"]]
    variant = rows["variant"] if "variant" in rows.columns else pd.Series(np.arange(len(rows)), rows.index)
    if feasible.empty:
        ok = rows[rows["status"] == cons.RowStatus.OK]
        if ok.empty:
            lasted = rows["end_time_s"].fillna(np.inf) if "end_time_s" in rows.columns else variant * 0.0
            order = np.lexsort([variant.to_numpy(), -lasted.to_numpy(dtype=float)])
            return rows.iloc[order[:n]]
        margins = ok[[c for c in ok.columns if c.startswith("margin_")]]
        shortfall = margins.clip(upper=0.0).fillna(-np.inf).sum(axis=1)
        order = np.lexsort([variant[ok.index].to_numpy(), -shortfall.to_numpy(dtype=float)])
        return ok.iloc[order[:n]]
    if not run.objectives:
        return feasible.sort_values("energy_margin_j", ascending=False, kind="stable").head(n)
    return feasible.loc[pareto_layers(feasible, run.objectives, n)[:n]]


CONSTRAINT_COLUMNS = [
    "constraint",
    "limit",
    "excluded",
    "excluded_share",
    "sole",
    "unevaluated",
    "nearest_miss",
]


def constraint_table(run: Run, rows: pd.DataFrame) -> pd.DataFrame:
    """How each constraint binds (results.constraints.constraint_reports, the rule `run` uses): rows it
    excludes, rows it alone excludes, and the nearest miss.

    Only rows whose status is ok count: a design that diverged, fell or made too few hops is excluded by
    its status. An ok row is excluded by a constraint when its margin is not >= 0: negative, or NaN
    because the metric was never reached.

    Args:
      run: the run (its constraints).
      rows: the rows to count.

    Returns:
      One row per constraint key, most binding first (results.constraints.binding_order): constraint,
      limit, excluded, excluded_share (of all rows), sole (rows infeasible through this constraint
      only), unevaluated (excluded with a NaN margin), nearest_miss (the excluded finite margin closest
      to zero, in the constraint's own units).
    """
    keys = list(run.constraints)
    missing = [k for k in keys if cons.margin_name(k) not in rows.columns]
    if missing:
        raise RunFolderError(f"constraint {missing[0]!r} has no margin_{missing[0]} column in the run's data")
    reports = cons.binding_order(cons.constraint_reports(rows, run.constraint_list()))
    out = [
        {
            "constraint": r.constraint.key,
            "limit": ", ".join(
                f"{bound} {value}" for bound, value in run.constraints[r.constraint.key].items()
            ),
            "excluded": r.n_excluded,
            "excluded_share": r.n_excluded / len(rows) if len(rows) else float("nan"),
            "sole": r.n_sole,
            "unevaluated": r.n_unevaluated,
            "nearest_miss": r.nearest_margin,
        }
        for r in reports
    ]
    return pd.DataFrame(out, columns=CONSTRAINT_COLUMNS)


def binding_labels(run: Run, rows: pd.DataFrame) -> pd.Series:
    """Why each row is infeasible, as one label.

    Args:
      run: the run (its constraints).
      rows: the rows to label.

    Returns:
      Per row: "feasible"; its status if not "ok"; else the constraint excluding it that comes first in
      results.constraints.binding_order over `rows` (so a map coloured by it shows which constraint to
      relax first).
    """
    table = constraint_table(run, rows)
    labels = pd.Series("feasible", index=rows.index, dtype=object)
    for k in table["constraint"][::-1]:  # most binding last, so it wins
        labels[~rows["feasible"] & ~(rows[cons.margin_name(k)] >= 0.0)] = k
    not_ok = rows["status"] != cons.RowStatus.OK
    labels[not_ok] = rows.loc[not_ok, "status"]
    return labels


SENSITIVITY_COLUMNS = ["target", "parameter", "spearman_rho", "src_beta", "n", "over"]


def sensitivities(run: Run, rows: pd.DataFrame) -> pd.DataFrame:
    """How each target metric moves with each varied parameter.

    Two measures, because hop metrics are rugged (event timing jumps) and parameters may be sampled
    rather than gridded: Spearman's rank correlation (robust to monotone nonlinearity and outliers,
    one parameter at a time) and the standardised regression coefficient (a linear fit on all varied
    parameters at once, in standard deviations of the target per standard deviation of the parameter,
    so effects of parameters with different units compare and correlated samples are separated).

    SENSITIVITY_TARGETS and the objectives are measured over the "ok" rows; when some rows diverged or
    fell, FAILURE_TARGETS over every row as well (end_time_s of a design that ran to the end taken as
    the run's duration), so a run in which every design fell still shows what made them last.

    Args:
      run: the run (its objectives join SENSITIVITY_TARGETS).
      rows: the rows to measure over.

    Returns:
      Long table: target, parameter, spearman_rho, src_beta, n (rows used; NaN measures below
      MIN_SENSITIVITY_ROWS), over ("ok" or "all": the rows measured). A target with no row to measure
      over is left out.
    """
    params = varied_parameters(rows)
    targets = list(dict.fromkeys([*SENSITIVITY_TARGETS, *(c for c, _ in run.objectives)]))
    targets = [t for t in targets if t in rows.columns and t not in params]
    ok = rows[rows["status"] == cons.RowStatus.OK]
    jobs = [(t, ok[[*params, t]], "ok") for t in targets]
    if rows["status"].isin(cons.STOPPED).any():
        for t in FAILURE_TARGETS:
            if t not in rows.columns or t in params or t in targets:
                continue
            frame = rows[[*params, t]].copy()
            if t == "end_time_s":
                frame[t] = frame[t].fillna(run.duration_s)  # NaN: it ran to the end
            if frame[t].nunique(dropna=True) > 1:  # a constant (max tilt in vertical mode) says nothing
                jobs.append((t, frame, "all"))
    out = []
    for t, frame, over in jobs:
        sub = frame.replace([np.inf, -np.inf], np.nan).dropna()
        if sub.empty:  # no row to measure over (every design fell): leave the target out
            continue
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
                    "over": over,
                }
            )
    return pd.DataFrame(out, columns=SENSITIVITY_COLUMNS)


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
    else:
        notes += status_notes(run, rows)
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


def status_notes(run: Run, rows: pd.DataFrame) -> list[str]:
    """What a reader must know before the tables: designs not evaluated, and no feasible design."""
    notes = []
    summary = cons.summarise(rows, run.constraint_list(), run.objective_list())
    if summary.n_too_few_hops:
        notes.append(
            f"{summary.n_too_few_hops} of {len(rows)} designs made fewer than {cons.MIN_HOPS} hops in "
            f"{run.duration_s:g} s (status {cons.RowStatus.TOO_FEW_HOPS}): the steady-state metrics skip the "
            f"first hop and need {cons.MIN_HOPS}, so these designs are not evaluated (a longer duration_s "
            "evaluates those still hopping; a design that stopped hopping stays too_few_hops)"
        )
    if summary.n_designs and summary.n_designs == summary.n_not_ok:
        notes.append(
            f"no design ran with status ok ({cons.status_text(summary.statuses)}): every design is excluded "
            "by its status; the sensitivities of end_time_s and max_tilt_deg over all rows show what "
            "made designs last"
        )
    elif run.objectives and summary.n_feasible == 0:
        notes.append(
            "no design is feasible, so there is no best design; the constraints table shows how "
            "close designs came"
        )
    return notes
