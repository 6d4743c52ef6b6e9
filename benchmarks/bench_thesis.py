"""Thesis engine vs its old form and MJX: variant-steps per second at the same batch and timestep, and
the FLOP floor.

The baseline is the engine as issue 15 found it (`--baseline-rev`, default ff9bee9: hop records written
at every step, one XLA device), its hopstate and thesis engine loaded from git into this process.
Rates are per second of wall time and per second of the process's CPU time (all threads), which another
job on the cores distorts less. Also counts the
thesis model's FLOPs per variant-step from XLA's cost analysis of one jitted scan step, measures this
CPU's FLOP rate with a large matmul, and reports what share of it the engine reaches.
Issue 15's setting: `python benchmarks/bench_thesis.py --batch 1024 --duration-s 1.0 --timestep-s 0.0005`.
"""

from __future__ import annotations

import argparse
import functools
import pathlib
import subprocess
import sys
import time
import types
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np

import mjx_model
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


def steps_per_s(simulate, designs: Design, options: EngineOptions, repeats: int) -> tuple[float, float]:
    """(wall, CPU) variant-steps per second of a warm engine, best of `repeats` (its compile excluded)."""
    c = Controller(kind="ramp")
    simulate(designs, c, options)  # compile
    wall = cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        simulate(designs, c, options)
        wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    n = len(designs) * options.n_steps
    return n / wall, n / cpu


def _module_at(rev: str, path: str, name: str) -> types.ModuleType:
    """The module at `path` as it was at git revision `rev`, executed as a new module `name`."""
    root = pathlib.Path(__file__).resolve().parents[1]
    show = ["git", "show", f"{rev}:{path}"]
    src = subprocess.run(show, cwd=root, capture_output=True, text=True, check=True)
    mod = types.ModuleType(name)
    sys.modules[name] = mod  # dataclasses and NamedTuples look their module up while it executes
    exec(compile(src.stdout, f"{rev}:{path}", "exec"), mod.__dict__)
    return mod


def baseline_simulate(rev: str):
    """The thesis engine's `simulate` at git revision `rev`, with that revision's hopstate."""
    old_hopstate = _module_at(rev, "mjx_model/hopstate.py", "baseline_hopstate")
    with mock.patch.object(mjx_model, "hopstate", old_hopstate):  # what `from mjx_model import` binds
        return _module_at(rev, "mjx_model/thesis/engine.py", "baseline_thesis_engine").simulate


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
    ap.add_argument("--baseline-rev", default="ff9bee9", help="git revision of the baseline thesis engine")
    ap.add_argument("--skip-mjx", action="store_true", help="leave MJX out (its compile is the long part)")
    args = ap.parse_args()

    rng = np.random.default_rng(0)  # issue 15's draw: body mass and spring at random around the thesis robot
    designs = Design.from_columns(
        {
            "spring_k_n_per_m": rng.uniform(2500.0, 5000.0, args.batch),
            "body_mass_kg": rng.uniform(2.0, 4.0, args.batch),
        }
    )
    options = EngineOptions(mode="vertical", duration_s=args.duration_s, timestep_s=args.timestep_s)
    print(
        f"batch {args.batch}, {options.n_steps} steps of {args.timestep_s * 1e3:.3g} ms, "
        f"{jax.device_count()} XLA host devices, precision {options.precision}"
    )
    base, base_cpu = steps_per_s(baseline_simulate(args.baseline_rev), designs, options, args.repeats)
    rate_th, th_cpu = steps_per_s(th.simulate, designs, options, args.repeats)
    rate_mjx, mjx_cpu = (
        steps_per_s(mjx_simulate, designs, options, args.repeats) if not args.skip_mjx else (np.nan, np.nan)
    )
    print(f"{'':28s} {'wall':>10s} {'per CPU s':>10s}  (variant-steps per second)")
    print(f"{'thesis at ' + args.baseline_rev:28s} {base:10.4g} {base_cpu:10.4g}")
    print(f"{'thesis engine':28s} {rate_th:10.4g} {th_cpu:10.4g}")
    print(f"{'MJX engine':28s} {rate_mjx:10.4g} {mjx_cpu:10.4g}")
    print(f"thesis / baseline: {rate_th / base:.2f} wall, {th_cpu / base_cpu:.2f} per CPU s")
    print(f"thesis / MJX:      {rate_th / rate_mjx:.1f} wall, {th_cpu / mjx_cpu:.1f} per CPU s")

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
