"""Optimiser against grid search: simulated variants and time to the same answer, in one process.

The problem is tests/test_optimise.py's two-parameter one (lightest hopper whose stance lasts 0.16 s,
over body mass and spring stiffness, thesis model, 1.5 s). The optimiser runs from `--starts` starts
for `--steps` steps; its answer is the lightest design that meets the constraint on the search engine.
Grid searches of n x n log-spaced points, n doubling, run until the grid's lightest feasible design is
within `--tolerance` of that answer. Both evaluate through the same jitted function in batches of a
fixed size (compiled before timing), so the times compare search strategies, not compilations.

    python benchmarks/bench_optimise.py [--starts 4] [--steps 40] [--tolerance 0.01]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from design.search import optimise as opt
from mjx_model import runtime
from sweep import assemble, config, runner

CONFIG = """
name: bench-two
engine: thesis
duration_s: 1.5
design: {actuator: CARE33H, actuator_mass_kg: 0.0, leg_mass_kg: 0.0, drop_height_m: 0.05}
controller: {kind: ramp}
constraints:
  stance_time_s: {min: 0.16}
objectives:
  - minimise: total_mass_kg
optimise:
  parameters: [body_mass_kg, spring_k_n_per_m]
  bounds: {body_mass_kg: [1.0, 10.0], spring_k_n_per_m: [1000, 8000]}
  starts: {starts}
  steps: {steps}
"""
BATCH = 1024
"""Grid points per call of the compiled function (the last batch padded)."""


def grid_best(ev: opt.Evaluator, n: int) -> tuple[float, int, float]:
    """Lightest feasible total mass on an n x n grid; (mass, variants simulated, seconds)."""
    g = np.linspace(0.0, 1.0, n)
    t = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    t0 = time.perf_counter()
    best = np.inf
    for start in range(0, len(t), BATCH):
        part = t[start : start + BATCH]
        padded = np.concatenate([part, np.repeat(part[-1:], BATCH - len(part), axis=0)])
        cols = ev.columns(padded)
        ok = (cols["stance_time_s"] >= 0.16)[: len(part)]
        mass = cols["total_mass_kg"][: len(part)]
        best = min(best, float(np.min(np.where(ok, mass, np.inf))))
    return best, len(t), time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--tolerance", type=float, default=0.01, help="relative, on the total mass")
    ap.add_argument("--max-grid", type=int, default=161, help="largest n of the n x n grids")
    args = ap.parse_args()
    cfg = config.parse(CONFIG.replace("{starts}", str(args.starts)).replace("{steps}", str(args.steps)))
    problem = assemble.optimise_problem(cfg)
    ev = opt.Evaluator(problem)
    with tempfile.TemporaryDirectory() as tmp:
        warm = cfg.model_copy(update={"optimise": cfg.optimise.model_copy(update={"steps": 1})})
        runner.optimise(warm, output=tmp)  # compile the search's batch shapes
        t0 = time.perf_counter()
        outcome = runner.optimise(cfg, output=tmp)
        t_opt = time.perf_counter() - t0
    ev.columns(np.full((BATCH, 2), 0.5))  # compile the grid's batch shape
    n_opt = outcome.n_search_variants
    best = opt.best_iterates(problem, outcome.history)
    met = best["margin_stance_time_s"] >= 0
    answer = float(best.loc[met, "total_mass_kg"].min())
    print(
        f"optimiser: {args.starts} starts x {args.steps} steps: {n_opt} variants, {t_opt:.2f} s; "
        f"lightest feasible total_mass_kg = {answer:.4f}"
    )
    n = 11
    while n <= args.max_grid:
        mass, count, t_grid = grid_best(ev, n)
        reached = mass <= answer * (1.0 + args.tolerance)
        print(
            f"grid {n} x {n}: {count} variants, {t_grid:.2f} s; lightest feasible = {mass:.4f}"
            f"{'  (reaches the optimiser answer within tolerance)' if reached else ''}"
        )
        if reached:
            print(f"ratio grid / optimiser: variants {count / n_opt:.2f}, time {t_grid / t_opt:.2f}")
            return
        n = 2 * n - 1
    print(f"no grid up to {args.max_grid} x {args.max_grid} reaches the optimiser's answer")


if __name__ == "__main__":
    runtime.configure()  # float64 and one XLA host device per core, before any JAX use
    main()
