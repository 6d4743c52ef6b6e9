"""Issue 12's costs: the auto-step ladder on a foot-mass sweep, and the thesis engine's dry-friction step.

1. A foot-mass sweep (passive drop, default ground and stops) through the MJX engine at `timestep_s: auto`
   against the same designs at the fixed 0.5 ms step: wall time, compiles, and how many rows diverge.
2. The thesis engine on one batch with and without the friction step (every design frictionless, so the
   numbers are identical; only the cost differs), variant-steps per second after compile.

Run: `python benchmarks/bench_timestep.py --duration-s 3.0 --batch 256`.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import numpy as np

from mjx_model import runtime

FOOT_KG = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


def ladder(duration_s: float) -> None:
    """Part 1: the foot-mass sweep, fixed 0.5 ms against auto."""
    from mjx_model.contract import EngineOptions
    from mjx_model.controller import Controller
    from mjx_model.engine import simulate
    from mjx_model.params import Design
    from mjx_model.runtime import compile_counter

    designs = Design.from_columns({"foot_mass_kg": FOOT_KG})
    auto = EngineOptions(duration_s=duration_s, auto_timestep=True)
    for name, options in (("fixed 0.5 ms", dataclasses.replace(auto, auto_timestep=False)), ("auto", auto)):
        counter = compile_counter()
        t0 = time.perf_counter()
        res = simulate(designs, Controller("none"), options)
        wall = time.perf_counter() - t0
        steps = res.timestep_s if res.timestep_s is not None else np.full(len(designs), options.timestep_s)
        diverged = int(np.sum(res.metrics["status"] == 1))
        print(
            f"{name:13s} wall {wall:6.1f} s (compile {counter.seconds:5.1f} s, "
            f"{len(np.unique(steps))} steps), "
            f"diverged {diverged} of {len(designs)}, hops {res.metrics['n_hops'].tolist()}"
        )
    print("auto steps (us):", (steps * 1e6).round(3).tolist())


def thesis_friction(batch: int, duration_s: float) -> None:
    """Part 2: the thesis engine's batch function with and without its friction step."""
    from mjx_model.controller import Controller
    from mjx_model.params import Design
    from mjx_model.thesis import engine as th

    rng = np.random.default_rng(0)
    designs = Design.from_columns({"spring_k_n_per_m": rng.uniform(2000, 6000, batch)})
    dz = th.designs_jax(designs)
    dt = 0.00025
    n_steps = int(round(duration_s / dt))
    rates, apexes = {}, {}
    for friction in (False, True):
        fn = th.compiled(Controller("ramp"), n_steps, dt, friction)
        jax.block_until_ready(fn(dz))  # compile
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(dz))
        rates[friction] = batch * n_steps / (time.perf_counter() - t0)
        apexes[friction] = np.asarray(out.hops["apex_m"])
        print(f"thesis, friction step {'on ' if friction else 'off'}: {rates[friction]:.3g} variant-steps/s")
    assert np.array_equal(apexes[False], apexes[True], equal_nan=True), "frictionless numbers changed"
    print(f"the friction step costs {rates[False] / rates[True]:.2f}x (frictionless numbers identical)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration-s", type=float, default=3.0)
    p.add_argument("--batch", type=int, default=256)
    args = p.parse_args()
    runtime.configure()
    ladder(args.duration_s)
    thesis_friction(args.batch, 0.5)


if __name__ == "__main__":
    main()
