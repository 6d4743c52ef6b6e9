"""The results table: one chunk's rows of design parameters, metrics, analytic references and margins.

The column vocabulary users' scripts read (units in every name; each column defined in results.columns,
which every chunk is checked against); `results.constraints` adds the margins and feasibility.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa

from mjx_model import mjcf, params, timestep
from mjx_model.contract import SimResult
from mjx_model.hopstate import STATUS_NAMES
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design
from results import constraints as cons
from results.columns import unknown as unknown_columns


def status_names(codes: np.ndarray) -> np.ndarray:
    """Status codes (hopstate.STATUS_*) as their names; an unknown code becomes `unknown(<code>)`."""
    return np.array(
        [STATUS_NAMES[c] if 0 <= c < len(STATUS_NAMES) else f"unknown({c})" for c in codes], dtype=object
    )


def chunk_table(
    start: int,
    chunk: int,
    designs: Design,
    actuator: np.ndarray,
    result: SimResult,
    constraints: list[cons.Constraint],
    timestep_s: float,
) -> pa.Table:
    """The rows of one chunk, padding dropped.

    Columns, in order: variant (global row number), chunk, actuator (catalogue name or null), every
    Design field, every metric (status as a name: the engine's ok, diverged or fell, and
    too_few_hops for an ok design with fewer than constraints.MIN_HOPS hops), every params.derived column,
    timestep_s (the step the row ran at), stiffest_mode_dt_ratio (mjcf.timestep_ratio at that step),
    timestep_too_coarse (that ratio above mjx_model.timestep.MAX_RATE_DT: the step did not resolve the
    design), margin_<key> per constraint, feasible.

    Args:
      start: the global row number of the chunk's first row.
      chunk: the chunk's number.
      designs: the designs simulated (padded: only the first len(actuator) are rows).
      actuator: (n,) catalogue name per real row, None where none.
      result: the engine's output for `designs`.
      constraints: the run's constraints.
      timestep_s: the engine's timestep (for every row, unless the result says each row's own).

    Returns:
      A pyarrow table with len(actuator) rows.

    Raises:
      ValueError: the engine returned a metric missing or of the wrong length.
    """
    n = len(actuator)
    padded = len(designs)
    for name in METRIC_NAMES:
        got = np.shape(result.metrics.get(name))
        if got != (padded,):
            raise ValueError(f"engine returned metric {name!r} with shape {got}, expected ({padded},)")
    design = Design(**{k: v[:n] for k, v in designs.columns().items()})
    columns: dict[str, np.ndarray] = {
        "variant": np.arange(start, start + n, dtype=np.int64),
        "chunk": np.full(n, chunk, dtype=np.int64),
    }
    parts = [
        design.columns(),
        {k: np.asarray(v)[:n] for k, v in result.metrics.items() if k in METRIC_NAMES},
        {k: np.asarray(v, dtype=np.float64) for k, v in params.derived(design).items()},
        _step_columns(design, timestep_s if result.timestep_s is None else np.asarray(result.timestep_s)[:n]),
    ]
    for part in parts:
        clash = set(part) & set(columns)
        if clash:
            raise ValueError(f"column {sorted(clash)[0]!r} would appear twice in the results table")
        columns.update(part)
    # The engine's ok/diverged/fell; an ok design with too few hops for steady metrics is not ok.
    columns["status"] = cons.hop_status(
        status_names(np.asarray(columns["status"], dtype=np.int64)), columns["n_hops"]
    )
    frame = pd.DataFrame(columns)
    columns.update({k: v.to_numpy() for k, v in cons.margins(frame, constraints).items()})
    arrays = {
        "variant": pa.array(columns.pop("variant")),
        "chunk": pa.array(columns.pop("chunk")),
        "actuator": pa.array(list(actuator), type=pa.string()),
    }
    arrays.update({k: pa.array(v, type=pa.string() if k == "status" else None) for k, v in columns.items()})
    unnamed = unknown_columns(list(arrays))
    if unnamed:
        raise ValueError(f"column {unnamed[0]!r} has no entry in the results schema (results.columns)")
    return pa.table(arrays)


def _step_columns(design: Design, timestep_s) -> dict[str, np.ndarray]:
    """timestep_s, stiffest_mode_dt_ratio and timestep_too_coarse of each row."""
    steps = np.broadcast_to(np.asarray(timestep_s, dtype=np.float64), (len(design),)).copy()
    ratio = np.asarray(mjcf.timestep_ratio(design, steps), dtype=np.float64)
    return {
        "timestep_s": steps,
        "stiffest_mode_dt_ratio": ratio,
        "timestep_too_coarse": ratio > timestep.MAX_RATE_DT,
    }
