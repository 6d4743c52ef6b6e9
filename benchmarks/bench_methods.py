"""Every `optimise.method` against a grid on one 2-parameter problem: simulations, wall time, objective.

The problem (lightest hopper whose stance lasts 0.16 s, over body mass and spring stiffness, vertical,
ramp control, 1.5 s) is tests/test_optimise.py's. The grid (`--grid` x `--grid`, log-spaced, through
`hopsweep run`'s runner) gives the reference: its lightest feasible total mass. Each method then runs
through `hopsweep optimise`'s runner on `--engine` (the search and the re-check both), and its answer is
the lightest re-checked feasible design. Compilations happen once in a warm-up before anything is timed.

    python benchmarks/bench_methods.py [--engine thesis|mjx] [--grid 41] [--methods adam tpe ...]
        [--budget tpe=8x18 ...] [--grid-dir DIR]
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
{extra}"""
BUDGETS = {
    "adam": (2, 24, {"pairs": 1, "learning_rate": 0.1}),
    "cmaes": (6, 24, {}),
    "tpe": (16, 9, {}),
    "nsga2": (16, 9, {}),
}
"""starts x steps per method, and its other optimise settings, sized to a tenth of the 41 x 41 grid's 1,681
simulations with the re-check (adam's starts each cost 1 + 2 x pairs designs per step). Chosen on the
thesis engine, then run unchanged on MJX. There: adam 2 x 24 (1 pair, rate 0.1) reached +0.06%; cmaes
8 x 18 / 12 x 12 / 6 x 24 +0.7 / +5.2 / -0.6%; tpe 8 x 12 / 8 x 18 / 16 x 9 +1.2 / -1.0 / -0.5%; nsga2
8 x 18 / 12 x 12 / 16 x 9 / 6 x 24 / 24 x 6 +12 / +8.3 / +4.8 / +14 / +60%."""


def _cfg(engine: str, grid: int, method: str, scale: float = 1.0):
    starts, steps, extra = BUDGETS[method]
    return config.parse(
        CONFIG.format(
            engine=engine,
            grid=grid,
            method=method,
            starts=starts,
            steps=max(1, int(steps * scale)),
            extra="".join(f"  {k}: {v}\n" for k, v in extra.items()),
        )
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", default="thesis", choices=["thesis", "mjx", "native"])
    ap.add_argument("--grid", type=int, default=41)
    ap.add_argument("--methods", nargs="+", default=list(BUDGETS), choices=list(BUDGETS))
    ap.add_argument(
        "--budget", nargs="*", default=[], metavar="METHOD=STARTSxSTEPS", help="e.g. tpe=8x18 (overrides)"
    )
    ap.add_argument("--grid-dir", help="keep the grid's run folder here and reuse it when it is finished")
    args = ap.parse_args()
    for item in args.budget:
        method, size = item.split("=")
        starts, steps = map(int, size.split("x"))
        BUDGETS[method] = (starts, steps, BUDGETS[method][2])
    with tempfile.TemporaryDirectory() as tmp:
        cfg = _cfg(args.engine, args.grid, "adam")
        t0 = time.perf_counter()
        grid = runner.run(cfg, output=args.grid_dir or f"{tmp}/grid", resume=bool(args.grid_dir))
        t_grid = time.perf_counter() - t0
        rows = pd.read_parquet(grid.output)
        best = rows.loc[rows["feasible"], "total_mass_kg"].min()
        n_grid = len(rows)
        ran = "" if grid.chunks_run else " (read back: timed when it ran)"
        print(
            f"grid {args.grid} x {args.grid} on {args.engine}: {n_grid} variants, {t_grid:.1f} s{ran}; "
            f"lightest feasible total_mass_kg = {best:.4f}"
        )
        print("| method | simulations | share of the grid's | wall s | lightest feasible kg | vs grid |")
        print("| --- | --- | --- | --- | --- | --- |")
        for method in args.methods:
            runner.optimise(_cfg(args.engine, args.grid, method, scale=0.1), output=f"{tmp}/warm-{method}")
            t0 = time.perf_counter()
            out = runner.optimise(_cfg(args.engine, args.grid, method), output=f"{tmp}/{method}")
            wall = time.perf_counter() - t0
            d = out.designs
            answer = d.loc[d["feasible"], "total_mass_kg"].min()
            n = out.n_search_variants + out.n_check_variants
            starts, steps, _ = BUDGETS[method]
            print(
                f"| {method} ({starts} x {steps}) | {n} | {n / n_grid:.3f} | {wall:.1f} | {answer:.4f} | "
                f"{(answer - best) / best:+.2%} |",
                flush=True,
            )


if __name__ == "__main__":
    runtime.configure()
    main()
