"""The step check: which rows of a finished run are re-simulated at half their step, how a row's verdict
at the finer step is compared with its verdict at the run's step, and `_search/step_check.parquet`.

A row's verdict flips when, at half its step, its status or its feasibility changes, or its hop count by
more than 1. It is `step_converged` when its verdict holds and, if it hops (status ok) at both steps, each
compared column (every constrained or objective column the engine measures) stays within the tolerance of
that column's kind (column_tolerance); a row that does not hop is judged by its status alone, its metrics
being no part of any verdict. The simulation itself is sweep.step_check's.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from mjx_model.metrics import METRIC_NAMES
from results import dataset, layout
from results.constraints import RowStatus

OK = str(RowStatus.OK)
TABLE = "step_check"
"""The table's name under `_search/` (step_check.parquet)."""
G_M_PER_S2 = 9.81
HOP_COUNT_SLACK = 1
"""Hops the two steps may differ by: a lift-off right at the end of the run falls either side of it."""
TIME_STEPS = 2.0
"""Time columns (`_s`) agree within this many fine steps, plus TIME_RTOL: touchdown and lift-off are
detected at step boundaries, so each of the two events of a phase moves by up to one step."""
TIME_RTOL = 0.02
"""...plus 2 % of the value: semi-implicit Euler's own drift of a phase time between two steps (a
resolved design's stance moves by well under 1 % between 0.5 and 0.25 ms)."""
ENERGY_SHARE = 0.05
"""Energy columns (`_j`) agree within 5 % of the hop energy scale (total_mass_kg g drop_height_m): an
energy near 0 (a margin) has no relative scale of its own, and the books' own residual is a share of it."""
LENGTH_ABS_M = 0.001
"""Length columns (`_m`) agree within 1 mm plus OTHER_RTOL: a foot clearance read at a step boundary."""
ANGLE_ABS_DEG = 0.5
"""Angle columns (`_deg`) agree within 0.5 deg plus OTHER_RTOL (3D verdicts near a tilt limit)."""
OTHER_RTOL = 0.05
"""Every other compared column (forces, speeds, ratios, shares) agrees within 5 % of its value."""


def column_tolerance(
    column: str, values: pd.Series, rows: pd.DataFrame, fine_step_s: np.ndarray
) -> np.ndarray:
    """The largest |coarse - fine| that still agrees, per row, for `column` (`values`: at the run's step)."""
    scale = np.abs(values.to_numpy(dtype=np.float64))
    if column.endswith("_s"):
        return TIME_STEPS * fine_step_s + TIME_RTOL * scale
    if column.endswith("_j"):
        mass, drop = rows["total_mass_kg"].to_numpy(np.float64), rows["drop_height_m"].to_numpy(np.float64)
        return ENERGY_SHARE * mass * G_M_PER_S2 * drop
    if column.endswith("_deg"):
        return ANGLE_ABS_DEG + OTHER_RTOL * scale
    if column.endswith("_m"):
        return LENGTH_ABS_M + OTHER_RTOL * scale
    return OTHER_RTOL * scale


def compared_columns(columns: Iterable[str]) -> list[str]:
    """The columns the check compares: those among `columns` (the constrained and objective ones) that the
    engine measures; a design field or derived column cannot change with the step."""
    skip = {"status", "n_hops"}
    return list(dict.fromkeys(c for c in columns if c in METRIC_NAMES and c not in skip))


def select(
    rows: pd.DataFrame,
    reported: Iterable[int],
    share: float,
    min_rows: int,
    max_reported: int,
    seed: int,
    whole_up_to: int = 0,
) -> np.ndarray:
    """The variants to re-check, sorted: the reported ones (best first, in the order given, at most
    `max_reported`), and a seeded sample of the others, `share` of the run but at least `min_rows`; every
    row of a run of at most `whole_up_to` rows (or of at most `min_rows` besides the reported ones)."""
    variants = rows["variant"].to_numpy(np.int64)
    if len(variants) <= whole_up_to:
        return np.sort(variants)
    chosen = list(dict.fromkeys(int(v) for v in reported))[:max_reported]
    others = np.setdiff1d(variants, chosen)
    n_sample = min(len(others), max(min_rows, int(np.ceil(share * len(variants)))))
    sample = np.random.default_rng(seed).choice(others, size=n_sample, replace=False) if n_sample else []
    return np.sort(np.concatenate([np.asarray(chosen, dtype=np.int64), np.asarray(sample, dtype=np.int64)]))


def compare(coarse: pd.DataFrame, fine: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    """The step check's table: per re-checked row its variant, timestep_s, recheck_timestep_s, the finer
    step's status, n_hops, feasible and compared columns, verdict_flipped and step_converged.

    Args:
      coarse: the run's rows of the re-checked variants.
      fine: the same variants' rows at half their step (same order), as results.table builds them.
      columns: the compared columns (compared_columns).
    """
    coarse = coarse.reset_index(drop=True)
    fine = fine.reset_index(drop=True)
    fine_step = fine["timestep_s"].to_numpy(np.float64)
    same = (coarse["status"].to_numpy() == fine["status"].to_numpy()) & (
        coarse["feasible"].to_numpy(bool) == fine["feasible"].to_numpy(bool)
    )
    same &= np.abs(coarse["n_hops"].to_numpy(np.int64) - fine["n_hops"].to_numpy(np.int64)) <= HOP_COUNT_SLACK
    hopping = (coarse["status"].to_numpy() == OK) & (fine["status"].to_numpy() == OK)
    ok = same.copy()
    for c in columns:
        a, b = coarse[c].to_numpy(np.float64), fine[c].to_numpy(np.float64)
        both_nan = np.isnan(a) & np.isnan(b)
        with np.errstate(invalid="ignore"):
            close = np.abs(a - b) <= column_tolerance(c, coarse[c], coarse, fine_step)
        ok &= ~hopping | both_nan | close
    out = pd.DataFrame(
        {
            "variant": coarse["variant"].to_numpy(np.int64),
            "timestep_s": coarse["timestep_s"].to_numpy(np.float64),
            "recheck_timestep_s": fine_step,
            "status": fine["status"].astype(str).to_numpy(),
            "n_hops": fine["n_hops"].to_numpy(np.int64),
            "feasible": fine["feasible"].to_numpy(bool),
        }
    )
    for c in columns:
        out[c] = fine[c].to_numpy(np.float64)
    out["verdict_flipped"] = ~same
    out["step_converged"] = ok
    return out


def converged_column(table: pd.DataFrame, variants: pd.Series) -> pd.Series:
    """step_converged for each of `variants` (nullable: <NA> where the variant was not re-checked); a design
    re-checked under several scenarios is converged when every one of its rows is."""
    by_variant = table.groupby("variant")["step_converged"].all().to_dict()
    return pd.array([by_variant.get(int(v), pd.NA) for v in variants], dtype="boolean")


def marks(table: pd.DataFrame) -> dict[int, str]:
    """Variant -> the note on a best design's line, for each one the check did not settle: its verdict flips
    at half the step (in any of its scenarios), or it keeps its verdict but moves a metric past tolerance."""
    flipped = table[table["verdict_flipped"]]
    moved = table[~table["step_converged"] & ~table["verdict_flipped"]]
    out = {int(v): "its metrics move past tolerance at half the step (step check)" for v in moved["variant"]}
    out |= {
        int(v): f"NOT SETTLED: its verdict flips at half the step (rerun at timestep_s {dt:g} or finer)"
        for v, dt in zip(flipped["variant"], flipped["recheck_timestep_s"], strict=True)
    }
    return out


def read(folder: str | Path) -> pd.DataFrame | None:
    """A run's step-check table (None: the run has none)."""
    path = Path(folder) / layout.SEARCH_DIR / layout.table_name(TABLE)
    return pd.read_parquet(path) if path.exists() else None


def write(folder: str | Path, table: pd.DataFrame) -> Path:
    """Write the step check's table as `<folder>/_search/step_check.parquet` (atomically)."""
    out = Path(folder) / layout.SEARCH_DIR / layout.table_name(TABLE)
    return dataset.write_table(out, pa.Table.from_pandas(table, preserve_index=False))
