"""Where the MJX engine's time goes: the engine against a bare vmapped scan of mjx.step, in one process.

Each variant is timed on the same batched model and sharding (compile apart, median of --repeats):
  bare      lax.scan of mjx.step alone, controls fixed at the actuators' home lengths
  ramp      bare + the lean peer's ramp by foot height (no observation, no hop bookkeeping)
  observe   ramp + engine.observe every step (its outputs summed into the carry so XLA keeps them)
  engine    engine.simulate: observe + hopstate.update + controller + parking, with metrics

    python benchmarks/profile_engine.py --variants 1024 --duration 0.5 [--unroll 1 2 4] [--devices 1 2]
XLA CPU flags are process-wide: compare them by running this script under different XLA_FLAGS.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time

from mjx_model import runtime
from mjx_model.draws import PEER, random_designs


def _variants(st, n_steps: int, unroll: int, jnp, jax, mjx, engine, params):
    """The jittable per-variant functions: name -> fn(m, dz) returning a scalar or small pytree."""

    def run(m, dz, per_step):
        d = mjx.make_data(m)
        speed = params.actuator_speed_m_per_s(dz)
        stroke = dz.actuator_stroke_m

        def body(carry, _):
            d, ext, acc = carry
            d = d.replace(ctrl=m.tendon_length0 + ext)
            d1 = mjx.step(m, d)
            d1 = jax.tree.map(lambda a, b: b.astype(a.dtype), d, d1)  # MJX returns some int64 under x64
            ext, acc = per_step(m, d, d1, ext, acc, speed, stroke, dz)
            return (d1, ext, acc), None

        carry = (d, jnp.zeros(()), jnp.zeros(()))
        (d, ext, acc), _ = jax.lax.scan(body, carry, None, length=n_steps, unroll=unroll)
        return d.qpos, acc

    def bare(m, d, d1, ext, acc, speed, stroke, dz):
        return ext, acc

    def ramp(m, d, d1, ext, acc, speed, stroke, dz):
        down = d1.geom_xpos[st.foot_geom, 2] - engine.FOOT_RADIUS_M < 0.0
        dt = m.opt.timestep
        ext = jnp.clip(ext + jnp.where(down, speed * dt, -speed * dt), 0.0, stroke)
        return ext, acc

    def observe(m, d, d1, ext, acc, speed, stroke, dz):
        ext, _ = ramp(m, d, d1, ext, acc, speed, stroke, dz)
        o = engine.observe(st, m, d, d1, dz.base_radius_m, dz.leg_damping_n_s_per_m)
        return ext, acc + sum(jnp.asarray(x, float) for x in o)

    per_step = {"bare": bare, "ramp": ramp, "observe": observe}
    return {name: functools.partial(run, per_step=f) for name, f in per_step.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variants", type=int, default=1024)
    p.add_argument("--duration", type=float, default=0.5)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--unroll", type=int, nargs="+", default=[1])
    p.add_argument("--devices", type=int, nargs="+", default=[0], help="XLA devices to shard over (0: all)")
    p.add_argument("--only", nargs="+", default=["bare", "ramp", "observe", "engine"])
    args = p.parse_args()

    import jax
    import jax.numpy as jnp

    from mjx_model import engine, params, sharded
    from mjx_model.contract import EngineOptions
    from mjx_model.controller import Controller
    from mjx_model.variants import batch_model

    with jax.enable_x64(True):
        from mujoco import mjx

        opts = EngineOptions("vertical", args.duration, 0.0005)
        designs = random_designs(args.variants, 0, PEER).validated()  # bench_peer's batch
        reduce = engine.reduced(opts.mode)  # the engine's own model (the reduced vertical one)
        st = engine.model_indices(opts.mode, opts.timestep_s, reduce=reduce)
        mx, in_axes = batch_model(
            designs, opts.mode, opts.timestep_s, opts.iterations, opts.ls_iterations, reduced=reduce
        )
        dz = jax.tree.map(jnp.asarray, designs)
        steps = args.variants * opts.n_steps
        n_all = jax.local_device_count()
        print(f"# profile_engine: {args.variants} variants x {opts.n_steps} steps, {n_all} devices")
        print("| variant | unroll | devices | variant-steps/s | vs bare | compile s |")
        print("| --- | --- | --- | --- | --- | --- |")
        for n_dev in args.devices:
            n_dev = n_dev or jax.local_device_count()
            bare_rate = None
            for unroll in args.unroll:
                fns = _variants(st, opts.n_steps, unroll, jnp, jax, mjx, engine, params)
                for name in args.only:
                    if name == "engine":
                        if unroll != 1 or n_dev != jax.local_device_count():
                            continue
                        call = lambda: engine.simulate(designs, Controller("ramp"), opts)  # noqa: E731
                    else:
                        f = sharded.batch_jit(jax.vmap(fns[name], in_axes=(in_axes, 0)), (in_axes, 0), n_dev)
                        call = lambda f=f: jax.block_until_ready(f(mx, dz))  # noqa: E731
                    t0 = time.perf_counter()
                    call()
                    first = time.perf_counter() - t0
                    times = []
                    for _ in range(args.repeats):
                        t0 = time.perf_counter()
                        call()
                        times.append(time.perf_counter() - t0)
                    med = statistics.median(times)
                    rate = steps / med
                    bare_rate = rate if name == "bare" else bare_rate
                    ratio = f"{rate / bare_rate:.2f}" if bare_rate else "-"
                    row = f"| {name} | {unroll} | {n_dev} | {rate:.3g} | {ratio} | {first - med:.1f} |"
                    print(row, flush=True)


if __name__ == "__main__":
    runtime.configure()
    main()
