"""The step check of a run with scenarios, for its reported designs: each reported design (best by each
objective, then the Pareto set, as `_search/` lists them) re-simulated under every one of its scenarios at
half the run's step, with the run's engine, controller and options, and compared scenario by scenario by
results.step_check's rules. `hopsweep run` skips its own step check when a config has scenarios; this is
that check for the designs a finding reports (docs/findings/3d-hopping.md, configs/3d-walk.yaml).

    python benchmarks/walk_step_check.py runs/3d-walk [--config configs/3d-walk.yaml]

Prints, per reported design, whether every scenario's verdict holds (step_converged), the largest moves and
the worst scenario's values at the finer step; writes the table to RUN/_search/walk_step_check.parquet.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mjx_model import runtime
from mjx_model.engines import get_engine
from results import step_check
from sweep import config, plan
from sweep import step_check as sweep_check

BATCH = 32
"""Rows per engine call, each call padded to it (one compile, which the compile cache keeps for the next
check): 6 designs x 5 scenarios of configs/3d-walk.yaml fit one call."""


def reported_variants(run: Path) -> list[int]:
    """best.parquet's variants (best by each objective), then pareto.parquet's."""
    out: list[int] = []
    for name in ("best", "pareto"):
        path = run / "_search" / f"{name}.parquet"
        if path.exists():
            out += [int(v) for v in pd.read_parquet(path)["variant"]]
    return list(dict.fromkeys(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--config", type=Path, default=Path("configs/3d-walk.yaml"))
    ap.add_argument("--variants", type=int, nargs="*", help="these variants instead of the reported ones")
    args = ap.parse_args()
    runtime.configure(quiet=True)
    p = plan.build(config.load(args.config))
    variants = args.variants or reported_variants(args.run)
    rows = pd.concat(
        [pd.read_parquet(f) for f in sorted((args.run / "_scenarios").glob("chunk-*.parquet"))],
        ignore_index=True,
    )
    rows = rows[rows["variant"].isin(variants)].reset_index(drop=True)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    fine = sweep_check.simulate_at(
        rows, get_engine(p.engine), p.controller, p.options, list(p.constraints), BATCH, timings
    )
    columns = step_check.compared_columns([c.key for c in p.constraints] + [o.column for o in p.objectives])
    table = step_check.compare(rows, fine, columns)
    table["scenario"] = rows["scenario"].to_numpy()
    print(
        f"{len(variants)} reported designs x their scenarios: {len(rows)} rows re-simulated at "
        f"{fine['timestep_s'].iloc[0]:g} s in {time.perf_counter() - t0:.0f} s"
    )
    for v in variants:
        t, c = table[table["variant"] == v], rows[rows["variant"] == v]
        moves = {k: float(np.nanmax(np.abs(t[k].to_numpy() - c[k].to_numpy()))) for k in columns}
        largest = ", ".join(f"{k} {m:.4g}" for k, m in moves.items())
        worst = ", ".join(f"{k} {np.nanmax(t[k].to_numpy()):.4g}" for k in columns)
        print(
            f"variant {v}: step_converged {bool(t['step_converged'].all())} "
            f"({int(t['step_converged'].sum())} of {len(t)} scenarios), verdict flipped in "
            f"{int(t['verdict_flipped'].sum())}, feasible at the finer step in {int(t['feasible'].sum())}; "
            f"largest moves {largest}; worst at the finer step {worst}"
        )
    table.to_parquet(args.run / "_search" / "walk_step_check.parquet")


if __name__ == "__main__":
    main()
