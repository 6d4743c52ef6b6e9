"""Where a step's time goes, stage by stage: MJX's step against MuJoCo's C step, one core each, one state.

The process pins itself to one core (without it XLA's thread pool spreads a one-device program over 1.36
cores here), so that both sides' times are one core's.

Both sides step the same design (the thesis robot, CARE33H) from the same state, taken from a native drop
once the foot has been in contact for a while, at a step where MuJoCo's Newton solver takes its full 2
iterations. The stages are MuJoCo's own: position (kinematics, inertia, tendons, the mass matrix and its
factorisation, collision, the constraint rows), velocity (the velocity products, passive and bias forces),
actuation with the unconstrained acceleration, the constraint solver, and the integrator (Euler for the
ideal servo, implicitfast for the DC motor).

MJX: cumulative prefixes of the engine's step (`fwd_position`; then `fwd_velocity`; then `fwd_actuation`
and `fwd_acceleration`; then the constraint solve, `mjx_model.newton`'s in 3D, MJX's own in vertical
mode; then the integrator) on the engine's batched models (the varied fields per variant), vmapped over
`--batch` variants and scanned over `--steps` steps on one XLA device (one core), the small
factorisations and products written out and compiled with the engine's XLA options, as the engine's
step is. Every variant holds the same state, so the solver's loop runs the state's own
iterations (in a mixed batch it runs the most any variant needs). A stage's cost is the difference of
neighbouring prefixes, per variant-step.

Native: the same prefixes of MuJoCo's C functions (`mj_fwdPosition`; `mj_fwdVelocity`; `mj_fwdActuation`
and `mj_fwdAcceleration`; `mj_fwdConstraint`; `mj_Euler` or `mj_implicit`) on one MjData, each prefix
called `--calls` times in a Python loop with the state put back after each call, less the binding's own
cost per call (measured on `mj_sensorPos`, which does nothing for a model without sensors) and the
state's restore (measured alone).

The prefixes are timed in turn, `--repeats` rounds; each prefix's fastest round is kept (a stage is a
difference of two prefixes, and on a shared machine one slow round in either would swamp it), printed with
the load average.

Then, unless `--iterations-of 0`, MuJoCo's Newton iterations are counted over a sweep (bench_peer's designs
under its ramp, 2000 steps): per variant, which is what MuJoCo runs, and as the most of each sub-batch of
`--sub-batches` variants, which is what MJX's vmapped loop runs.

    python benchmarks/bench_step_stages.py --mode 3d --batch 512
    python benchmarks/bench_step_stages.py --mode 3d --actuator-model dc_motor --iterations-of 0
"""

from __future__ import annotations

import argparse
import copy
import os
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_model import engine, newton, runtime, small_linalg, variants
from mjx_model.draws import THESIS_ROBOT
from mjx_model.mjx_import import mjx
from mjx_model.params import Design

STAGES = ("position", "velocity", "actuation + acceleration", "constraint solver", "integrator")
"""Stage names, in the step's order."""


def _mjx_prefix(k: int, implicit: bool):
    """MJX's step up to and including stage k (0-based), as MuJoCo's mj_step orders them; `implicit`: the
    implicitfast integrator (the DC motor's), else semi-implicit Euler (the ideal servo's)."""

    def fn(m, d):
        d = mjx.fwd_position(m, d)
        if k >= 1:
            d = mjx.fwd_velocity(m, d)
        if k >= 2:
            d = mjx.fwd_actuation(m, d)
            d = mjx.fwd_acceleration(m, d)
        if k >= 3:  # the engine's solve: mjx_model.newton's where it applies (3D), else MJX's
            d = newton.solve(m, d) if engine.LOWRANK_NEWTON and newton.applies(m, d) else mjx.solve(m, d)
        if k >= 4:
            d = mjx.implicit(m, d) if implicit else mjx.euler(m, d)
        return d

    return fn


def _stance_state(m: mujoco.MjModel, home: np.ndarray, after_contact_steps: int) -> mujoco.MjData:
    """A native drop under the `home` command: the first state, once the foot has been in contact this many
    steps, where the solver takes all its iterations (else the last of 2000 such steps)."""
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    in_contact = 0
    d.ctrl[:] = home
    for _ in range(20000):
        before = copy.copy(d)
        mujoco.mj_step(m, d)  # its forward pass (contacts, solver) is of the state before it
        in_contact += d.ncon > 0
        if (
            d.ncon
            and in_contact >= after_contact_steps
            and (int(d.solver_niter[0]) >= m.opt.iterations or in_contact >= after_contact_steps + 2000)
        ):
            return before
    raise RuntimeError("the foot never touched the ground")


def mjx_times(mx, in_axes, d_native: mujoco.MjData, m_native: mujoco.MjModel, batch: int, steps: int):
    """Compiled callables, one per prefix, each returning seconds per variant-step when called."""
    dx = mjx.put_data(m_native, d_native)
    dxb = jax.tree.map(lambda x: jnp.broadcast_to(x, (batch, *x.shape)), dx)
    timers = []
    implicit = m_native.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for k in range(len(STAGES)):
        body_fn = small_linalg.unrolled(_mjx_prefix(k, implicit))
        step = jax.vmap(body_fn, in_axes=(in_axes, 0))

        def run(m, d0, step=step):
            def body(d, _):
                d1 = step(m, d)
                d1 = jax.tree.map(lambda a, b: b.astype(a.dtype) if hasattr(b, "astype") else b, d, d1)
                # the state and the solver's warm start held (a stance that lasts, as the native loop puts
                # them back), each step's result carried into the next so that none of it is dead code
                held = {f: getattr(d, f) + 1e-12 * getattr(d1, f) for f in ("qpos", "qvel")}
                return d1.replace(**held, qacc_warmstart=d.qacc_warmstart, time=d.time), None

            return jax.lax.scan(body, d0, None, length=steps)[0]

        compiled = jax.jit(run, compiler_options=engine.XLA_OPTIONS).lower(mx, dxb).compile()
        jax.block_until_ready(compiled(mx, dxb))

        def timed(compiled=compiled):
            t = time.perf_counter()
            jax.block_until_ready(compiled(mx, dxb))
            return (time.perf_counter() - t) / (batch * steps)

        timers.append(timed)
    return timers


def _native_integrator(m: mujoco.MjModel):
    """MuJoCo's integrator function of the model: implicitfast (the DC motor's) or Euler (the servo's)."""
    return (
        mujoco.mj_implicit if m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST else mujoco.mj_Euler
    )


def native_times(m: mujoco.MjModel, d: mujoco.MjData, calls: int):
    """Raw loop timers of MuJoCo's C functions (seconds per loop pass when called): one per prefix, the
    state's restore alone ("restore") and the binding's cost per call ("binding"); and each prefix's
    number of calls. The caller takes each timer's fastest round before subtracting."""
    fns = [
        (mujoco.mj_fwdPosition,),
        (mujoco.mj_fwdVelocity,),
        (mujoco.mj_fwdActuation, mujoco.mj_fwdAcceleration),
        (mujoco.mj_fwdConstraint,),
        (_native_integrator(m),),
    ]
    saved = {f: getattr(d, f).copy() for f in ("qpos", "qvel", "act", "qacc_warmstart")}
    t0 = d.time

    def restore():
        d.qpos[:], d.qvel[:], d.act[:] = saved["qpos"], saved["qvel"], saved["act"]
        d.qacc_warmstart[:] = saved["qacc_warmstart"]
        d.time = t0

    def loop(prefix):
        t = time.perf_counter()
        for _ in range(calls):
            for f in prefix:
                f(m, d)
            restore()
        return (time.perf_counter() - t) / calls

    def binding():  # a call that does nothing for this model: the binding's cost
        t = time.perf_counter()
        for _ in range(calls):
            mujoco.mj_sensorPos(m, d)
        return (time.perf_counter() - t) / calls

    prefixes = [[f for group in fns[: k + 1] for f in group] for k in range(len(STAGES))]
    timers = {k: (lambda prefix=prefix: loop(prefix)) for k, prefix in enumerate(prefixes)}
    timers |= {"restore": lambda: loop([]), "binding": binding}
    return timers, [len(prefix) for prefix in prefixes]


def iteration_counts(mode: str, n: int, sub_batches: list[int], n_steps: int) -> None:
    """How many Newton iterations a step takes in a sweep: per variant (what MuJoCo runs) and the most in
    each sub-batch (what MJX's vmapped loop runs), on bench_peer's designs under its ramp, stepped
    natively."""
    from bench_peer import Peer, peer_designs

    peer = Peer(peer_designs(n), mode)
    niter = peer.sims.bind("solver_niter")
    counts = {size: np.zeros(3) for size in [1, *sub_batches]}

    def count() -> None:
        its = np.minimum(np.asarray(niter)[:, 0].astype(int), 2)
        for size, c in counts.items():
            c += np.bincount(its.reshape(-1, size).max(axis=1), minlength=3)

    peer(n_steps, each_step=count)
    print(
        f"\n# Newton iterations per step, {mode}, {n} designs x {n_steps} steps under the ramp "
        "(MuJoCo's counts)\n"
    )
    print("| counted | 0 | 1 | 2 | mean |")
    print("| --- | --- | --- | --- | --- |")
    for size, c in counts.items():
        name = "per variant (MuJoCo)" if size == 1 else f"the most of {size} variants (MJX)"
        f = c / c.sum()
        print(f"| {name} | {f[0]:.1%} | {f[1]:.1%} | {f[2]:.1%} | {f @ np.arange(3):.2f} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mode", choices=["vertical", "3d"], default="3d")
    p.add_argument("--batch", type=int, default=512, help="MJX variants (the engine's sub-batch: 512)")
    p.add_argument("--steps", type=int, default=50, help="MJX steps per timed call")
    p.add_argument("--calls", type=int, default=3000, help="native calls per timed loop")
    p.add_argument("--repeats", type=int, default=15)
    p.add_argument("--timestep", type=float, default=0.0005)
    p.add_argument("--actuator-model", choices=["ideal", "dc_motor"], default="ideal")
    p.add_argument(
        "--iterations-of",
        type=int,
        default=1024,
        metavar="N",
        help="N designs for the iteration counts (0: none)",
    )
    p.add_argument("--sub-batches", type=int, nargs="+", default=[16, 128, 256, 512], metavar="K")
    args = p.parse_args()

    # one core for the whole process (XLA's thread pool too) and one XLA device on it, as MuJoCo's loop
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    runtime.configure(host_devices=1, quiet=True)
    robot = Design.from_catalogue("CARE33H", **THESIS_ROBOT)
    designs = Design.stack([robot] * args.batch)
    reduce = engine.reduced(args.mode)
    model = args.actuator_model
    mx, in_axes = variants.batch_model(
        designs, args.mode, args.timestep, actuator_model=model, reduced=reduce
    )
    (m,) = variants.native_models(Design.stack([robot]), args.mode, args.timestep, model, reduce)
    variants.put_options(m, 2, 1)
    home = m.tendon_length0[: m.nu].copy() if model == "ideal" else np.zeros(m.nu)  # at home, or no duty
    d = _stance_state(m, home, after_contact_steps=40)
    mujoco.mj_forward(m, d)  # the state's contacts, rows and solver iterations, for the line below
    print(
        f"{model}, state: t = {d.time:.4f} s, contacts {d.ncon}, constraint rows {d.nefc}, solver iterations "
        f"{int(d.solver_niter[0])}",
        flush=True,
    )

    t = time.perf_counter()
    mjx_timers = mjx_times(mx, in_axes, d, m, args.batch, args.steps)
    print(f"MJX prefixes compiled in {time.perf_counter() - t:.0f} s", flush=True)
    nat_timers, n_calls = native_times(m, d, args.calls)

    mjx_s = [[] for _ in STAGES]
    nat_s = {k: [] for k in nat_timers}
    loads = []
    for _ in range(args.repeats):
        for k in range(len(STAGES)):
            mjx_s[k].append(mjx_timers[k]())
        for k, timer in nat_timers.items():
            nat_s[k].append(timer())
        loads.append(os.getloadavg()[0])
    mjx_cum = [min(v) * 1e6 for v in mjx_s]
    fastest = {k: min(v) * 1e6 for k, v in nat_s.items()}
    nat_cum = [fastest[k] - fastest["restore"] - n * fastest["binding"] for k, n in enumerate(n_calls)]
    mjx_stage = np.diff([0.0, *mjx_cum])
    nat_stage = np.diff([0.0, *nat_cum])

    print(
        f"\n# bench_step_stages: {args.mode}, MJX {args.batch} variants on one core against MuJoCo's C "
        f"step on one core, us per variant-step, fastest of {args.repeats} (load {min(loads):.1f}-"
        f"{max(loads):.1f})\n"
    )
    print("| stage | MJX | MuJoCo | MJX / MuJoCo | MJX share | MuJoCo share |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, a, b in zip(STAGES, mjx_stage, nat_stage, strict=True):
        print(f"| {name} | {a:.2f} | {b:.2f} | {a / b:.1f} | {a / mjx_cum[-1]:.0%} | {b / nat_cum[-1]:.0%} |")
    step_mjx, step_native = mjx_cum[-1], nat_cum[-1]
    print(
        f"| **the step** | **{step_mjx:.2f}** | **{step_native:.2f}** | **{step_mjx / step_native:.2f}** "
        "| 100% | 100% |"
    )
    if args.iterations_of:
        iteration_counts(args.mode, args.iterations_of, args.sub_batches, 2000)


if __name__ == "__main__":
    main()
