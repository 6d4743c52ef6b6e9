"""Every `optimise.method` against a grid on one 2-parameter problem: simulations, wall time, objective.

The problem (lightest hopper whose stance lasts 0.16 s, over body mass and spring stiffness, vertical,
ramp control, 1.5 s) is tests/test_optimise.py's. The grid (`--grid` x `--grid`, log-spaced, through
`hopsweep run`'s runner) gives the reference: its lightest feasible total mass. Each method then runs
through `hopsweep optimise`'s runner on `--engine` (the search and the re-check both), and its answer is
the lightest re-checked feasible design. Compilations happen once in a warm-up before anything is timed.

    python benchmarks/bench_methods.py [--engine thesis|mjx] [--grid 41] [--methods adam tpe ...]
        [--budget tpe=8x18 ...] [--grid-dir DIR] [--seeds 0 1 2 ...]

With several `--seeds` (the config's `seed`), each method runs once per seed and a last row per method
gives the median and the worst of its answers, so a setting is not judged on one lucky seed.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import pandas as pd

from mjx_model import runtime
from sweep import config, runner

CONFIG = """
name: bench-methods
seed: {seed}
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
    "tpe": (2, 81, {}),
    "nsga2": (6, 25, {}),
}
"""starts x steps per method, and its other optimise settings, sized to a tenth of the 41 x 41 grid's 1,681
simulations with the re-check (adam's starts each cost 1 + 2 x pairs designs per step). Chosen on the
thesis engine, then run unchanged on MJX. There: adam 2 x 24 (1 pair, rate 0.1) reached +0.06%; cmaes
8 x 18 / 12 x 12 / 6 x 24 +0.7 / +5.2 / -0.6%; tpe 8 x 12 / 8 x 18 / 16 x 9 +1.2 / -1.0 / -0.5%.

tpe over seeds (`--seeds`), chosen on seeds 10-29 (median, worst, count within 2%): Optuna's defaults
(multivariate, constant liar, 24 candidates) at 16 x 9 +2.69%, +7.2%, 8 of 20 (seeds 0-9: +3.58%, +6.1%,
4 of 10); 12 x 12 / 10 x 15 / 8 x 19 / 4 x 40 / 3 x 53 / 2 x 81 +2.49 / +1.66 / +0.92 / +1.09 / +0.45 /
+0.74%, worst +6.7 / +3.8 / +4.2 / +2.9 / +2.7 / +2.3%, within 2% 7 / 13 / 17 / 14 / 19 / 19 of 20 (1 x 163,
stopped after 11 seeds for its wall time: +0.55%, worst +1.3%, 11 of 11): smaller batches let the model update
between more asks. At 16 x 9: without the constant liar +2.78%, worst +11.6%, 6 of 20; independent
(not multivariate) +2.90%, worst +12.6%, 4 of 20; consider_endpoints +2.43%, worst +8.9%, 8 of 20;
200 / 1000 candidates +1.02 / +2.05%, worst +3.9 / +5.1%, 15 / 10 of 20. 100 candidates at 4 x 40 +0.32%,
worst +2.10%, 19 of 20; at 2 x 81 +0.23%, worst +1.53%, 20 of 20 (the chosen setting; 200 candidates
there, run after the choice: -0.10%, worst +1.44%, 20 of 20);
at 2 x 81 with 10 random startup trials replaced by 4 / 20 (24 candidates) +0.53 / +0.51%, worst +1.9 /
+3.7%, 20 / 19 of 20. The chosen 2 x 81 with 100 candidates (design/search/optuna_search.TPE_N_EI_CANDIDATES)
then on seeds 30-49: -0.12%, worst +2.04%, 19 of 20; on seeds 0-9: -0.11%, worst +1.55%, 10 of 10 (seed 0
-0.03%); on MJX, seeds 0-14: +1.20%, worst +2.72%, 11 of 15 (seed 0 +2.72%), against Optuna's defaults
at 16 x 9 on MJX, seeds 0-7: +4.13%, worst +6.44%, 1 of 8. Load average 2-5 from other jobs while measured.

nsga2 with Optuna's default mutation (each coordinate with probability 1 / parameters, a uniform redraw):
8 x 18 / 12 x 12 / 16 x 9 / 6 x 24 / 24 x 6 +12 / +8.3 / +4.8 / +14 / +60% at seed 0, but at 16 x 9 over
seeds 0-7 median +22%, worst +84%; SBX, BLX-alpha, UNDX and VSBX crossovers, with or without
polynomial(20) mutation at that probability (SBX(20) + polynomial(20) is Deb's NSGA-II), median +10 to
+32%, worst +40 to +127%; a first generation by Latin hypercube or scrambled Sobol, or dropping children
that repeat a trial, median +14 to +23%, worst +34 to +84%. Every coordinate mutated by polynomial
mutation (design/search/optuna_search.NSGA2_MUTATION_*), seeds 0-39 (`--seeds`): index 10 at 6 x 25 median
-0.01%, worst +8.3%, 33 of 40 within 2% (seed 0 +4.4%); at 5 x 30 / 4 x 37 / 8 x 19 median -0.05 / -0.24
/ +0.85%, worst +32 / +32 / +11% (a population of 4 or 5 can collapse onto one point), at 7 x 21 +1.1%,
worst +13%; with SBX(10) or VSBX crossover instead of uniform, 6 x 25, +0.35 / +0.47%, worst +7.0 /
+9.4%; index 5 at 6 x 25 / 8 x 19 +0.73 / +1.1%, worst +7.8 / +15%; index 20 at 6 x 25 +1.0%, worst +42%.
Index 5 at 8 x 19 with Optuna's probability 1 / 2 instead of 1: median +1.1%, worst +46% (seeds 0-11).
With this mutation the first generation (random, Latin hypercube, Sobol) moved no answer of seeds 0-11 by
more than 0.1 points (index 5, 8 x 19). The chosen 6 x 25, index 10, on MJX over seeds 0-19: median
+1.67%, worst +5.5%, 13 of 20 within 2%, seed 0 +3.15%. Load average 3-5 from other jobs while measured.

Then, to meet the bar on MJX too, where the grid point is the engine's optimum (a line of 201 masses at
1,000 N/m: MJX 1.978 kg, the thesis engine 1.953 kg, 1.3% under its grid point), settings were chosen on
the thesis engine over seeds 100-119 against that engine's own optimum (within 2% of 1.953 kg, as strict
as MJX's bar), then run unchanged on MJX seeds 0-19 (README). tpe at 2 x 81 (median, worst, within 2%):
100 candidates +1.36%, +2.60%, 18 of 20; 300 / 1000 +1.08 / +0.70%, worst +2.87 / +2.97%, 17 / 16 of 20;
20 random startup trials +1.60%, +2.99%, 14; candidates rising 24 -> 1000 over the batches 4 misses in 15
seeds, stopped; Optuna's magic clip off (deprecated argument) collapsed (+415% at seed 106); 1 x 163 a miss
in 3 seeds, stopped. The misses end at the softest spring but 2-3% above the ridge in mass, the kernels'
floor being a twentieth of the box: the last quarter of batches in a box of 0.1 around the best trial
(`optimise.refine`, design/search/optuna_search.TPE_REFINE) +0.68%, worst +1.35%, 20 of 20 (box 0.05: +0.38%,
+0.72%, 20 of 20). nsga2 at 6 x 25: index 10 (Optuna's crossover share 0.9) +1.38%, +17%, 15 of 20, 6 x 26
the same; crossover share 0 / 0.5 13 / 14 of 20 (worst +12 / +3.8%); BLX-alpha, SBX(10), UNDX, SPX 10 /
10 / 8 / 9 of 20; index rising geometrically 10 -> 40, 10 -> 60, 5 -> 40, 3 -> 60: 16 / 17 / 15 / 17 of 20
(worst +26% or more); with crossover share 0.5, 10 -> 40 / 5 -> 40 / 5 -> 80 / 3 -> 40 / 2 -> 80: 16 / 17 /
17 / 14 / 18 of 20, medians +0.63 / +0.98 / +0.37 / +1.08 / +0.84%; share 0.3 with 5 -> 40: 12; 8 x 19 and
10 x 15 (rising index) 12 to 14 of 20; tpe's refining box on nsga2 10 of 20 (index 10) and 17 of 20 (0.5,
5 -> 40). The misses left are searches that start at the far end of the ridge and run out of generations
walking it. Chosen: share 0.5, index 2 -> 80 (design/search/optuna_search.NSGA2_*), as committed +0.58%, worst
+11.7%, 18 of 20. Load average 4-7 from other jobs while tuned (wall times not compared)."""


def _cfg(engine: str, grid: int, method: str, scale: float = 1.0, seed: int = 0):
    starts, steps, extra = BUDGETS[method]
    return config.parse(
        CONFIG.format(
            seed=seed,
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
    ap.add_argument("--seeds", nargs="+", type=int, default=[0], help="the config's seed, one run each")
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
            starts, steps, _ = BUDGETS[method]
            gaps = []
            for seed in args.seeds:
                t0 = time.perf_counter()
                cfg = _cfg(args.engine, args.grid, method, seed=seed)
                out = runner.optimise(cfg, output=f"{tmp}/{method}-{seed}")
                wall = time.perf_counter() - t0
                d = out.designs
                answer = d.loc[d["feasible"], "total_mass_kg"].min()
                n = out.n_search_variants + out.n_check_variants
                gaps.append((answer - best) / best)
                label = f"{method} ({starts} x {steps})" + (f", seed {seed}" if len(args.seeds) > 1 else "")
                print(
                    f"| {label} | {n} | {n / n_grid:.3f} | {wall:.1f} | {answer:.4f} | {gaps[-1]:+.2%} |",
                    flush=True,
                )
            if len(args.seeds) > 1:
                within = sum(g <= 0.02 for g in gaps)
                print(
                    f"| {method}: {len(gaps)} seeds | | | | within 2%: {within} | median "
                    f"{statistics.median(gaps):+.2%}, worst {max(gaps):+.2%} |",
                    flush=True,
                )


if __name__ == "__main__":
    runtime.configure()
    main()
