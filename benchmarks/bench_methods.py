"""Every `optimise.method` against a grid on one 2-parameter problem: simulations, wall time, objective.

The problem (lightest hopper whose stance lasts 0.16 s, over body mass and spring stiffness, vertical,
ramp control, 1.5 s) is tests/test_optimise.py's. The grid (`--grid` x `--grid`, log-spaced, through
`hopsweep run`'s runner) gives the reference: its lightest feasible total mass. Each method then runs
through `hopsweep optimise`'s runner on `--engine` (the search and the re-check both), and its answer is
the lightest re-checked feasible design. Compilations happen once in a warm-up before anything is timed.

    python benchmarks/bench_methods.py [--engine thesis|mjx] [--grid 41]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import pandas as pd

from mjx_model import runtime
from sweep import config, runner

CONFIG = """
name: bench-methods
engine: {engine}
duration_s: 1.5
design:
  actuator: CARE33H
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  drop_height_m: 0.05
  body_mass_kg: {{logspace: [1.0, 10.0, {grid}]}}
  spring_k_n_per_m: {{logspace: [1000, 8000, {grid}]}}
chunk_size: 2048
controller: {{kind: ramp}}
constraints:
  stance_time_s: {{min: 0.16}}
objectives:
  - minimise: total_mass_kg
optimise:
  parameters: [body_mass_kg, spring_k_n_per_m]
  bounds: {{body_mass_kg: [1.0, 10.0], spring_k_n_per_m: [1000, 8000]}}
  engine: {engine}
  method: {method}
  starts: {starts}
  steps: {steps}
"""
BUDGETS = {"adam": (4, 20), "cmaes": (8, 12), "tpe": (8, 12), "nsga2": (8, 12)}
"""starts x steps per method: adam's starts each cost 1 + 2 x 4 pairs designs per step."""


def _cfg(engine: str, grid: int, method: str, scale: float = 1.0):
    starts, steps = BUDGETS[method]
    return config.parse(
        CONFIG.format(
            engine=engine, grid=grid, method=method, starts=starts, steps=max(1, int(steps * scale))
        )
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", default="thesis", choices=["thesis", "mjx", "native"])
    ap.add_argument("--grid", type=int, default=41)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cfg = _cfg(args.engine, args.grid, "adam")
        t0 = time.perf_counter()
        grid = runner.run(cfg, output=f"{tmp}/grid")
        t_grid = time.perf_counter() - t0
        rows = pd.read_parquet(grid.output)
        best = rows.loc[rows["feasible"], "total_mass_kg"].min()
        n_grid = len(rows)
        print(
            f"grid {args.grid} x {args.grid} on {args.engine}: {n_grid} variants, {t_grid:.1f} s; "
            f"lightest feasible total_mass_kg = {best:.4f}"
        )
        print("| method | simulations | share of the grid's | wall s | lightest feasible kg | vs grid |")
        print("| --- | --- | --- | --- | --- | --- |")
        for method in BUDGETS:
            runner.optimise(_cfg(args.engine, args.grid, method, scale=0.1), output=f"{tmp}/warm-{method}")
            t0 = time.perf_counter()
            out = runner.optimise(_cfg(args.engine, args.grid, method), output=f"{tmp}/{method}")
            wall = time.perf_counter() - t0
            d = out.designs
            answer = d.loc[d["feasible"], "total_mass_kg"].min()
            n = out.n_search_variants + out.n_check_variants
            print(
                f"| {method} | {n} | {n / n_grid:.3f} | {wall:.1f} | {answer:.4f} | "
                f"{(answer - best) / best:+.2%} |"
            )


if __name__ == "__main__":
    runtime.configure()
    main()
