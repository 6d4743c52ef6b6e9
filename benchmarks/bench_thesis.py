"""Thesis engine vs MJX: variant-steps per second at the same batch and timestep, and the FLOP floor.

Counts the thesis model's FLOPs per variant-step from XLA's cost analysis of one jitted scan step,
measures this CPU's FLOP rate with a large matmul, and reports what share of it the engine reaches.
Run small: `python benchmarks/bench_thesis.py --batch 8 --duration-s 0.5`.
"""

from __future__ import annotations

import argparse
import functools
import time

import jax
import jax.numpy as jnp

from mjx_model import Controller, Design, hopstate, params, runtime
from mjx_model import controller as ctl
from mjx_model.contract import EngineOptions
from mjx_model.engine import simulate as mjx_simulate
from mjx_model.thesis import engine as th


def _best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def steps_per_s(simulate, designs: Design, options: EngineOptions, repeats: int) -> float:
    """Variant-steps per second of a warm engine (its compile excluded)."""
    c = Controller(kind="ramp")
    simulate(designs, c, options)  # compile
    return len(designs) * options.n_steps / _best_of(lambda: simulate(designs, c, options), repeats)


def flops_per_variant_step(designs: Design, dt: float, precision: str) -> float:
    """XLA's FLOP count of one batched scan step of the thesis engine (model, hop logic, controller) / n."""
    c = Controller(kind="ramp")
    dz = th.designs_jax(designs, precision)

    def one(d, q, v, cs, hs, t):
        q1, v1, obs = th.step(q, v, cs.extension_m, d, dt, False)
        hs, td, on = hopstate.update(hs, hopstate.Obs(t=t, **obs), dt, False, jnp)
        cs = ctl.command(
            c, cs, on, td, hs.last_apex_m, params.actuator_speed_m_per_s(d), d.actuator_stroke_m, dt, jnp
        )
        return q1, v1, cs, hs

    def init(d):
        q, v = th.initial_state(d)
        return q, v, ctl.init(c, d.actuator_stroke_m, jnp), hopstate.init(jnp, (), d.drop_height_m)

    q, v, cs, hs = jax.vmap(init)(dz)
    t = jnp.zeros(len(designs), q.dtype)
    compiled = jax.jit(jax.vmap(one)).lower(dz, q, v, cs, hs, t).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"]) / len(designs)


def model_flops_per_variant_step(designs: Design, dt: float, precision: str) -> float:
    """XLA's FLOP count of the physics alone (thesis.engine.step: forces, servo, integration, Obs) / n."""
    dz = th.designs_jax(designs, precision)
    q, v = jax.vmap(th.initial_state)(dz)
    ext = jnp.zeros(len(designs), q.dtype)
    fn = jax.vmap(lambda q_, v_, e_, d_: th.step(q_, v_, e_, d_, dt, False))
    cost = jax.jit(fn).lower(q, v, ext, dz).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"]) / len(designs)


def matmul_flops_per_s(n: int, dtype, repeats: int) -> float:
    """This CPU's dense FLOP rate: 2 n^3 / t of an n x n matmul, best of `repeats`."""
    a = jax.random.normal(jax.random.key(0), (n, n), dtype)
    mm = jax.jit(functools.partial(jnp.matmul, a))
    mm(a).block_until_ready()
    return 2.0 * n**3 / _best_of(lambda: mm(a).block_until_ready(), repeats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--duration-s", type=float, default=0.5)
    ap.add_argument("--timestep-s", type=float, default=0.00025)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--matmul-n", type=int, default=1024)
    args = ap.parse_args()

    designs = Design.from_columns({"spring_k_n_per_m": jnp.linspace(2500.0, 5000.0, args.batch)})
    options = EngineOptions(mode="vertical", duration_s=args.duration_s, timestep_s=args.timestep_s)
    print(
        f"batch {args.batch}, {options.n_steps} steps of {args.timestep_s * 1e3:.3g} ms, "
        f"{jax.device_count()} XLA host devices, precision {options.precision}"
    )
    rate_mjx = steps_per_s(mjx_simulate, designs, options, args.repeats)
    rate_th = steps_per_s(th.simulate, designs, options, args.repeats)
    print(f"MJX engine     {rate_mjx:12.4g} variant-steps/s")
    print(f"thesis engine  {rate_th:12.4g} variant-steps/s   ratio thesis / MJX = {rate_th / rate_mjx:.1f}")

    flops = flops_per_variant_step(designs, args.timestep_s, options.precision)
    dtype = jnp.float32 if options.precision == "float32" else jnp.float64
    peak = matmul_flops_per_s(args.matmul_n, dtype, args.repeats)
    achieved = flops * rate_th
    physics = model_flops_per_variant_step(designs, args.timestep_s, options.precision)
    print(f"thesis step    {flops:12.4g} FLOP per variant-step (XLA cost analysis of one scan step)")
    print(f"  of which     {physics:12.4g} FLOP the physics (the rest: hop records, controller)")
    print(f"CPU matmul     {peak:12.4g} FLOP/s ({args.matmul_n}^2 {jnp.dtype(dtype).name})")
    print(f"floor          {peak / flops:12.4g} variant-steps/s if every FLOP ran at matmul speed")
    print(f"engine reaches {achieved:12.4g} FLOP/s = {achieved / peak:.2%} of the matmul rate")


if __name__ == "__main__":
    runtime.configure()  # float64 and one XLA host device per core, before any JAX use
    main()
