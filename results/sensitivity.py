"""Global sensitivity of a run's outputs to its design parameters, failures counted (SALib).

Sobol indices (first order S1, total ST, on Saltelli's sampling) say what share of an output's variance a
parameter explains alone and with every interaction; Morris elementary effects (mu_star, sigma) rank
parameters from fewer runs. Both need the rows in the order their sampler wrote them (`variant` order):
Saltelli's as blocks of D + 2 rows (A, the D columns of A with one of B's, B), Morris's as trajectories
of D + 1 rows.

Failures are data here, not holes. A failure has indices of its own: `failed` (status != ok) and
`feasible` are 0/1 outputs defined on every row, so "what makes it fall" is one more output. A metric is
undefined where the design failed; its indices are conditional on success: computed from the blocks
(trajectories) whose every row succeeded, which keeps each estimator's A/B pairing intact, so the
estimate is the metric's sensitivity over the part of the space where designs work, with the share of
blocks kept stated beside it. Imputing a number for a fallen design would invent physics; dropping single
rows would break the pairing and bias every index.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pandas as pd

Method = Literal["sobol", "morris"]
METHODS: tuple[str, ...] = ("sobol", "morris")
FAILED = "failed"
"""The output that is 1 where status != ok (the design fell, diverged or hopped too few times)."""
FEASIBLE = "feasible"
CONF_LEVEL = 0.95
"""Confidence level of the bootstrap intervals (S1_conf, ST_conf, mu_star_conf are half-widths)."""
NUM_RESAMPLES = 200
"""Bootstrap resamples per index: the half-widths settle to a few per cent of themselves by 200."""
MORRIS_LEVELS = 4
"""Grid levels of a Morris trajectory (SALib's default, p = 4, steps of p / (2 (p - 1)) = 2/3 of a range)."""


@dataclass(frozen=True)
class Parameter:
    """One varied design parameter: its bounds and whether it is sampled on a log scale."""

    name: str
    low: float
    high: float
    log: bool = False

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        """Physical values -> [0, 1] (log-mapped for a log parameter)."""
        lo, hi, v = (np.log(self.low), np.log(self.high), np.log(x)) if self.log else (self.low, self.high, x)
        return (v - lo) / (hi - lo)


def block_size(method: Method, n_parameters: int) -> int:
    """Rows per Saltelli block (D + 2, first and total order) or per Morris trajectory (D + 1)."""
    return n_parameters + (2 if method == "sobol" else 1)


def unit_problem(names: list[str]) -> dict[str, Any]:
    """SALib's problem on the unit cube: each parameter mapped to [0, 1] (log ones in log space)."""
    return {"num_vars": len(names), "names": list(names), "bounds": [[0.0, 1.0]] * len(names)}


@dataclass
class Sensitivity:
    """Indices per output and parameter, with what each was computed from."""

    method: Method
    samples: int
    """Base samples (Saltelli) or trajectories (Morris) in the run."""
    outputs: dict[str, dict[str, dict[str, float]]]
    """Output column -> parameter -> index name (S1, S1_conf, ST, ST_conf; or mu_star, mu_star_conf,
    sigma) -> value."""
    kept: dict[str, float] = field(default_factory=dict)
    """Output -> share of blocks all of whose rows gave a finite value (1 for the failure indicators)."""
    success_share: float = float("nan")
    """Share of rows with status ok."""
    notes: dict[str, str] = field(default_factory=dict)
    """Output -> why it has no indices (constant over the kept rows, too few blocks kept)."""

    def as_dict(self) -> dict[str, Any]:
        """The JSON shape: method, samples, outputs, and beside them kept, success_share, notes."""
        return {
            "method": self.method,
            "samples": self.samples,
            "outputs": self.outputs,
            "kept": self.kept,
            "success_share": self.success_share,
            "notes": self.notes,
        }

    def table(self) -> pd.DataFrame:
        """One row per (output, parameter), the indices as columns."""
        rows = [{"output": o, "parameter": p, **v} for o, per in self.outputs.items() for p, v in per.items()]
        return pd.DataFrame(rows)


MIN_BLOCKS = 16
"""Fewest complete blocks an index is estimated from; fewer give intervals wider than the indices."""


def analyse(
    rows: pd.DataFrame,
    parameters: list[Parameter],
    outputs: list[str],
    method: Method = "sobol",
    seed: int = 0,
) -> Sensitivity:
    """Sobol or Morris indices of every output, and of failure, from a run sampled for them.

    Args:
      rows: the run's rows in sampler order (sorted by `variant`), with the parameter columns, `status`,
        `feasible` and every output column.
      parameters: the varied parameters, in the sampler's column order.
      outputs: metric, margin or objective columns (the failure indicators are added).
      method: sobol (needs `sampling: saltelli`) or morris (`sampling: morris`).
      seed: the bootstrap's seed.

    Returns:
      The indices; an output with no estimate is named in `notes`.

    Raises:
      ValueError: the rows are not a whole number of blocks of the method's sampling, or a column is missing.
    """
    from SALib.analyze import morris, sobol

    if method not in METHODS:
        raise ValueError(f"sensitivity method {method!r} is not allowed: one of {', '.join(METHODS)}")
    d = len(parameters)
    size = block_size(method, d)
    if d == 0 or len(rows) == 0 or len(rows) % size:
        raise ValueError(
            f"{len(rows)} rows are not whole {method} blocks of {size} rows for {d} parameters: "
            f"run the config with `sampling: {'saltelli' if method == 'sobol' else 'morris'}`"
        )
    missing = [c for c in [p.name for p in parameters] + ["status", *outputs] if c not in rows]
    if missing:
        raise ValueError(f"the run has no column {', '.join(missing)}")
    problem = unit_problem([p.name for p in parameters])
    x = np.column_stack([p.to_unit(rows[p.name].to_numpy(np.float64)) for p in parameters])
    ok = rows["status"].to_numpy() == "ok"
    columns = {FAILED: (~ok).astype(np.float64)}
    if FEASIBLE in rows:
        columns[FEASIBLE] = rows[FEASIBLE].to_numpy(np.float64)
    for name in outputs:
        if name not in columns:
            columns[name] = rows[name].to_numpy(np.float64)
    out = Sensitivity(method, len(rows) // size, {}, success_share=float(ok.mean()))
    for name, y in columns.items():
        whole = np.isfinite(y).reshape(-1, size).all(axis=1)
        out.kept[name] = float(whole.mean())
        keep = np.repeat(whole, size)
        yk = y[keep]
        if whole.sum() < MIN_BLOCKS:
            out.notes[name] = f"{int(whole.sum())} complete blocks; at least {MIN_BLOCKS} needed"
            continue
        if np.ptp(yk) == 0:
            out.notes[name] = f"constant ({yk[0]:g}) over the kept rows: no variance to share out"
            continue
        if method == "sobol":
            r = sobol.analyze(
                problem,
                yk,
                calc_second_order=False,
                num_resamples=NUM_RESAMPLES,
                conf_level=CONF_LEVEL,
                seed=seed,
            )
            keys = ("S1", "S1_conf", "ST", "ST_conf")
        else:
            r = morris.analyze(
                problem,
                x[keep],
                yk,
                num_resamples=NUM_RESAMPLES,
                conf_level=CONF_LEVEL,
                num_levels=MORRIS_LEVELS,
                seed=seed,
            )
            keys = ("mu_star", "mu_star_conf", "sigma")
        out.outputs[name] = {
            p.name: {k: float(np.asarray(r[k])[j]) for k in keys} for j, p in enumerate(parameters)
        }
    return out
