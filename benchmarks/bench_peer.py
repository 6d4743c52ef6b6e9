"""hopsweep against what a MuJoCo user writes by hand, on the same cores, designs and MJCF.

Engines, each timed on the same designs in one process, interleaved, --repeats times (medians printed),
compile and model building apart:
  mjx      hopsweep's MJX engine (engine.simulate) with its full online metrics
  mjx_lapack  the same with MJX's Cholesky solves left to LAPACK, one call per variant
           (engine.UNROLL_LINALG = False): the baseline of mjx_model.small_linalg's gain
  mjx_solver  the same with MJX's own Newton solve (engine.LOWRANK_NEWTON = False): the baseline of
           mjx_model.newton's gain (3D; vertical mode's Hessian is written out and steps MJX's own)
  mjx_mlir the same compiled with XLA's default (MLIR) fusion emitters (engine.XLA_OPTIONS = {}): the
           baseline of the engine's choice of XLA's direct LLVM emitters
  mjx_dots the same with MJX's small products left to XLA's dot and its YNNPACK fusions
           (small_linalg.MAX_DOT_K = 0, YNNPACK on): the baseline of writing the products out
  peer     the lean native peer: mujoco.batch.Batch over hopsweep's own per-variant native models on every
           core, and per step only ctrl = length0 + extension, the extension ramped +/- rated speed x dt by
           the foot's height in numpy; no hop bookkeeping
  peer_x   the same loop on one model with only the varied fields per simulation (Batch.expand, then
           Batch.set_const for the constants they feed): MJX's ratio is taken against the faster of the two
  peer1    the same peer on the reduced vertical model that the MJX engine steps (three actuators as one,
           mjcf.build_xml(reduced=True)): how much of MJX's lead is that model's (vertical rows only)
  native   hopsweep's native engine (the same Batch, with the engine's observation and hop logic in numpy)
  rollout  open-loop mujoco.rollout of the same models (controls held at home: the physics alone)
  mjx_physics  MJX's step alone on the MJX engine's models, controls held at home, in one scan per device
           as the engine runs: what MJX itself costs (against rollout), and what the engine adds to it
           (its control, observation, hop records and travel)
All at the MJX engine's solver settings (2 iterations, 1 line-search step), vertical mode, ramp control,
1 s at 0.5 ms, body mass and spring drawn at random. --e2e N adds the end-to-end comparison: a second
`hopsweep run` of an N-variant 1 s config (child processes, everything counted) against the peer
driving the MJCF that `hopsweep mjcf` exports, its own script from start-up to a parquet file, in each
of --e2e-modes (3D: the tripod released upright, its three actuators ramped alike).

    python benchmarks/bench_peer.py --sizes 1024 8192 --repeats 3 --mode3d-sizes 1024 \\
        --e2e 2048 --e2e-modes vertical 3d
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from mjx_model.draws import PEER, random_designs
from mjx_model.params import Design

DURATION_S, TIMESTEP_S = 1.0, 0.0005
DOTS_XLA = {"xla_cpu_use_fusion_emitters": False}
"""mjx_dots' XLA options: the engine's emitters, XLA's default YNNPACK fusions."""


def peer_designs(n: int, seed: int = 0) -> Design:
    """n designs with body mass and spring drawn at random around the thesis robot (mjx_model.draws.PEER)."""
    return random_designs(n, seed, PEER)


def native_models(designs: Design, mode: str, reduced: bool = False) -> list[mujoco.MjModel]:
    """hopsweep's per-variant native models at the MJX engine's solver settings (`reduced`: the vertical
    model with the three actuators as one)."""
    from mjx_model import variants
    from mjx_model.contract import EngineOptions

    opts = EngineOptions(mode, DURATION_S, TIMESTEP_S)
    models = variants.native_models(designs, mode, TIMESTEP_S, reduced=reduced)
    for m in models:
        variants.put_options(m, opts.iterations, opts.ls_iterations)
    return models


class Peer:
    """The lean native peer, set up once (models, batch) and run by `__call__` (timed)."""

    def __init__(self, designs: Design, mode: str, reduced: bool = False) -> None:
        from mujoco import batch as mjbatch

        from mjx_model import params
        from mjx_model.mjcf import FOOT_RADIUS_M

        self.models = native_models(designs, mode, reduced)
        self.sims = mjbatch.Batch(self.models[0], nsim=len(designs), nthread=0)
        self.sims.set_models(self.models)
        self.length0 = np.stack([m.tendon_length0 for m in self.models])
        self.dv = np.asarray(params.actuator_speed_m_per_s(designs)) * TIMESTEP_S
        self.stroke = np.asarray(designs.actuator_stroke_m, dtype=float)
        self.foot = self.models[0].geom("foot").id
        self.radius = FOOT_RADIUS_M

    def __call__(self, n_steps: int, each_step: Callable[[], None] | None = None) -> np.ndarray:
        """Run n_steps from the release; `each_step` (untimed uses: counting) is called after every step."""
        sims = self.sims
        sims.reset()
        ctrl, geom_xpos = sims.bind("ctrl"), sims.bind("geom_xpos")
        ext = np.zeros(len(self.dv))
        for _ in range(n_steps):
            ctrl[:] = self.length0 + ext[:, None]
            sims.step()
            if each_step is not None:
                each_step()
            down = geom_xpos[:, self.foot, 2] < self.radius
            ext = np.clip(ext + np.where(down, self.dv, -self.dv), 0.0, self.stroke)
        return sims.bind("qpos").copy()


class ExpandedPeer(Peer):
    """The same loop on ONE model whose varied fields alone are per-simulation (`Batch.expand`), their
    derived constants recomputed by `Batch.set_const`: what a MuJoCo user who knows mujoco.batch writes."""

    def __init__(self, designs: Design, mode: str, reduced: bool = False) -> None:
        from mujoco import batch as mjbatch

        super().__init__(designs, mode, reduced)
        base = self.models[0]
        self.sims = mjbatch.Batch(base, nsim=len(designs), nthread=0)
        self.varied = varied_fields(self.models)
        for name in self.varied:
            self.sims.expand(name)[:] = np.stack([getattr(m, name) for m in self.models])
        self.sims.set_const()


def varied_fields(models: list[mujoco.MjModel]) -> list[str]:
    """The MjModel array fields whose values differ between the models, outside what mj_setConst derives
    (those follow from `set_const`)."""
    derived = set(getattr(mujoco.MjModel, "_setconst_outputs", ()))
    first, out = models[0], []
    for name in dir(first):
        value = getattr(first, name, None)
        if (
            name.startswith("_")
            or name in derived
            or not isinstance(value, np.ndarray)
            or value.dtype.kind != "f"
        ):
            continue
        stacked = np.stack([getattr(m, name) for m in models])
        if not np.all(stacked == stacked[:1]):
            out.append(name)
    return out


class OpenLoop:
    """mujoco.rollout of the same models with controls held at home, in step blocks (bounded memory)."""

    BLOCK = 250

    def __init__(self, designs: Design, mode: str) -> None:
        from mujoco import rollout

        self.models = native_models(designs, mode)
        self.nthread = len(os.sched_getaffinity(0))
        self.datas = [mujoco.MjData(self.models[0]) for _ in range(self.nthread)]
        self.pool = rollout.Rollout(nthread=self.nthread)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.spec = spec
        states = []
        for m in self.models:
            d = mujoco.MjData(m)
            mujoco.mj_forward(m, d)
            s = np.empty(mujoco.mj_stateSize(m, spec))
            mujoco.mj_getState(m, d, s, spec)
            states.append(s)
        self.state0 = np.stack(states)
        self.control = np.stack([m.tendon_length0 for m in self.models])[:, None, :]

    def __call__(self, n_steps: int) -> np.ndarray:
        state = self.state0
        done = 0
        while done < n_steps:
            k = min(self.BLOCK, n_steps - done)
            out, _ = self.pool.rollout(self.models, self.datas, state, self.control, nstep=k)
            state = out[:, -1, :]
            done += k
        return state


class MjxPhysics:
    """mjx_physics: the MJX engine's batched models stepped by its mjx.step alone (controls held at home,
    no observation or hop logic), sharded over the devices in sub-batches as engine.simulate runs."""

    def __init__(self, designs: Design, opts) -> None:
        import jax
        import jax.numpy as jnp
        from mujoco import mjx

        from mjx_model import engine, sharded
        from mjx_model.variants import batch_model

        with jax.enable_x64(True):
            self.m, in_axes = batch_model(
                designs,
                opts.mode,
                opts.timestep_s,
                opts.iterations,
                opts.ls_iterations,
                reduced=engine.reduced(opts.mode),
            )
        step = jax.vmap(engine._mjx_step, in_axes=(in_axes, 0))
        make = jax.vmap(mjx.make_data, in_axes=(in_axes,))

        def run(m):
            d0 = make(m)
            d0 = d0.replace(ctrl=jnp.broadcast_to(m.tendon_length0, d0.ctrl.shape).astype(d0.ctrl.dtype))
            keep = lambda d: jax.tree.map(lambda a, b: b.astype(a.dtype), d, step(m, d))  # noqa: E731
            d, _ = jax.lax.scan(lambda d, _: (keep(d), None), d0, None, length=opts.n_steps)
            return d.qpos

        n_dev = jax.local_device_count()
        options = dict(engine.XLA_OPTIONS)
        self.fn = sharded.batch_jit(
            run, (in_axes,), n_dev, sub_batch=engine.SUB_BATCH, compiler_options=options
        )
        self()  # compile

    def __call__(self) -> np.ndarray:
        import jax

        with jax.enable_x64(True):
            return np.asarray(jax.block_until_ready(self.fn(self.m)))


def _mjx_runner(designs: Design, ctl, opts, **settings):
    """engine.simulate after its model building: the compiled call, the copy to numpy and the metrics.
    `settings`: engine module attributes (UNROLL_LINALG, XLA_OPTIONS; MAX_N, MAX_DOT_K of small_linalg) to
    trace and compile it under."""
    import jax

    from mjx_model import engine, metrics

    with jax.enable_x64(True):
        call = _call_with(designs, ctl, opts, settings) if settings else None
        fn, args = call or engine._call(designs, ctl, opts, None)

    def run():
        with jax.enable_x64(True):
            out = jax.tree.map(np.asarray, jax.block_until_ready(fn(*args)))
            return metrics.summarise(out[0], designs, engine._extra(ctl, out, designs, opts.mode == "3d"))

    return run


def _call_with(designs: Design, ctl, opts, settings: dict):
    """engine._call under other engine settings, traced and compiled before they are restored."""
    import jax

    from mjx_model import engine, small_linalg

    where = {k: small_linalg if k in ("MAX_N", "MAX_DOT_K") else engine for k in settings}
    saved = {k: getattr(where[k], k) for k in settings}
    try:
        for k, v in settings.items():
            setattr(where[k], k, v)
        fn, args = engine._call(designs, ctl, opts, None)
        jax.block_until_ready(fn(*args))
    finally:
        for k, v in saved.items():
            setattr(where[k], k, v)
    return fn, args


def throughput(sizes: list[int], repeats: int, mode: str, controller_kind: str, engines: list[str]) -> None:
    """Print the throughput rows: variant-steps/s per engine and size (medians of wall and of process CPU
    time), ratios to the peer and to open-loop rollout."""
    from mjx_model import native
    from mjx_model.contract import EngineOptions
    from mjx_model.controller import Controller
    from mjx_model.engine import model_indices

    opts = EngineOptions(mode, DURATION_S, TIMESTEP_S)
    ctl = Controller(controller_kind)
    for n in sizes:
        designs = peer_designs(n)
        c0 = time.process_time()
        if "native" in engines:
            native._batch(designs, opts, model_indices(mode, opts.timestep_s), 0)  # what simulate builds
        native_build_cpu = time.process_time() - c0  # inside native.simulate's CPU time, taken out below
        make = {
            "mjx": lambda d=designs: _mjx_runner(d, ctl, opts),
            "mjx_lapack": lambda d=designs: _mjx_runner(d, ctl, opts, UNROLL_LINALG=False),
            "mjx_solver": lambda d=designs: _mjx_runner(d, ctl, opts, LOWRANK_NEWTON=False),
            "mjx_mlir": lambda d=designs: _mjx_runner(d, ctl, opts, XLA_OPTIONS={}),
            "mjx_dots": lambda d=designs: _mjx_runner(d, ctl, opts, MAX_DOT_K=0, XLA_OPTIONS=DOTS_XLA),
            "peer": lambda d=designs: functools.partial(Peer(d, mode), opts.n_steps),
            "peer_x": lambda d=designs: functools.partial(ExpandedPeer(d, mode), opts.n_steps),
            "peer1": lambda d=designs: functools.partial(Peer(d, mode, reduced=True), opts.n_steps),
            "native": lambda d=designs: functools.partial(native.simulate, d, ctl, opts),
            "rollout": lambda d=designs: functools.partial(OpenLoop(d, mode), opts.n_steps),
            "mjx_physics": lambda d=designs: MjxPhysics(d, opts),
        }
        runners = {k: make[k]() for k in make if k in engines and (k != "peer1" or mode == "vertical")}
        t0 = time.perf_counter()
        runners["mjx"]()  # compile (or load from the persistent cache)
        first_s = time.perf_counter() - t0
        wall, cpu = defaultdict(list), defaultdict(list)
        for _ in range(repeats):
            for name, run in runners.items():
                t0, c0 = time.perf_counter(), time.process_time()
                out = run()
                w, c = time.perf_counter() - t0, time.process_time() - c0
                if name == "native":  # its own simulation time, model building apart
                    w, c = out.timings_s["run_s"], c - native_build_cpu
                wall[name].append(w)
                cpu[name].append(c)
        steps = n * opts.n_steps
        nan = defaultdict(lambda: float("nan"))
        r = nan | {k: steps / statistics.median(v) for k, v in wall.items()}
        rc = nan | {k: steps / statistics.median(v) for k, v in cpu.items()}
        spread = max((max(v) - min(v)) / statistics.median(v) for v in wall.values())
        best = np.nanmax([r["peer"], r["peer_x"]])  # the faster peer (either may be left out)
        best_c = np.nanmax([rc["peer"], rc["peer_x"]])
        print(
            f"| {mode} | {n} | {r['mjx']:.3g} ({rc['mjx']:.3g}) | {r['peer']:.3g} ({rc['peer']:.3g}) "
            f"| {r['peer_x']:.3g} ({rc['peer_x']:.3g}) "
            f"| {r['peer1']:.3g} ({rc['peer1']:.3g}) "
            f"| {r['native']:.3g} ({rc['native']:.3g}) | {r['rollout']:.3g} ({rc['rollout']:.3g}) "
            f"| **{r['mjx'] / best:.2f}** ({rc['mjx'] / best_c:.2f}) "
            f"| {r['mjx'] / r['peer1']:.2f} ({rc['mjx'] / rc['peer1']:.2f}) "
            f"| {r['mjx'] / r['rollout']:.2f} ({rc['mjx'] / rc['rollout']:.2f}) "
            f"| {r['mjx_physics']:.3g} | {r['mjx'] / r['mjx_physics']:.2f} "
            f"| {r['mjx_physics'] / r['rollout']:.2f} "
            f"| {r['native'] / r['peer']:.2f} "
            f"| {r['mjx_lapack']:.3g} | {r['mjx'] / r['mjx_lapack']:.2f} "
            f"| {r['mjx_solver']:.3g} | {r['mjx'] / r['mjx_solver']:.2f} "
            f"| {r['mjx_mlir']:.3g} | {r['mjx'] / r['mjx_mlir']:.2f} "
            f"| {r['mjx_dots']:.3g} | {r['mjx'] / r['mjx_dots']:.2f} "
            f"| {first_s:.1f} | {spread:.0%} | {os.getloadavg()[0]:.1f} |",
            flush=True,
        )
        del runners


E2E_CONFIG = """\
name: bench-peer-e2e
mode: {mode}
engine: mjx
duration_s: {duration}
timestep_s: {timestep}
seed: 0
samples: {n}
chunk_size: {n}
actuator_model: ideal  # the peer's ctrl = length0 + extension commands a position servo, not a duty
step_check: false      # the peer re-simulates nothing at half the step
design:
  body_mass_kg: {{uniform: [3.5, 6.5]}}
  spring_k_n_per_m: {{uniform: [2500, 6000]}}
controller:
  kind: ramp
"""

PEER_SCRIPT = """\
import sys, time
t_start = time.perf_counter()
import copy
import mujoco, numpy as np, pyarrow as pa, pyarrow.parquet as pq
from mujoco import batch as mjbatch

xml, out, n, steps = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
speed, stroke, foot_radius = float(sys.argv[5]), float(sys.argv[6]), float(sys.argv[7])
expanded = sys.argv[8] == "expanded"
rng = np.random.default_rng(0)
mass, k = rng.uniform(3.5, 6.5, n), rng.uniform(2500.0, 6000.0, n)
base = mujoco.MjModel.from_xml_path(xml)
base.opt.iterations, base.opt.ls_iterations = 2, 1
body, spring = base.body("base").id, base.joint("spring").id
if expanded:  # one model, the two varied fields per simulation, their constants from set_const
    sims = mjbatch.Batch(base, nsim=n)
    sims.expand("body_mass")[:, body] = mass
    sims.expand("jnt_stiffness")[:, spring] = k
    sims.set_const()
    mujoco.mj_setConst(base, mujoco.MjData(base))
    length0 = np.broadcast_to(base.tendon_length0, (n, base.ntendon))
else:  # one model per design
    models = []
    for i in range(n):
        m = copy.copy(base)
        m.body_mass[body] = mass[i]
        m.jnt_stiffness[spring] = k[i]
        mujoco.mj_setConst(m, mujoco.MjData(m))
        models.append(m)
    sims = mjbatch.Batch(models[0], nsim=n)
    sims.set_models(models)
    length0 = np.stack([m.tendon_length0 for m in models])
sims.reset()
ctrl, gx, qpos = sims.bind("ctrl"), sims.bind("geom_xpos"), sims.bind("qpos")
foot = base.geom("foot").id
ext, dv = np.zeros(n), speed * base.opt.timestep
peak = np.full(n, -np.inf)
for _ in range(steps):
    ctrl[:] = length0 + ext[:, None]
    sims.step()
    z = gx[:, foot, 2] - foot_radius
    peak = np.maximum(peak, z)
    ext = np.clip(ext + np.where(z < 0.0, dv, -dv), 0.0, stroke)
pq.write_table(pa.table({"body_mass_kg": mass, "spring_k_n_per_m": k, "peak_foot_m": peak}), out)
print(f"peer: {time.perf_counter() - t_start:.2f} s inside the script")
"""


def end_to_end(n: int, repeats: int, mode: str = "vertical") -> list[str]:
    """Second `hopsweep run` wall time against the peer script on the exported MJCF (child processes), in
    `mode` (3D: the tripod released upright under the ramp, its three actuators commanded alike)."""
    from mjx_model import params
    from mjx_model.mjcf import FOOT_RADIUS_M

    python = sys.executable
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")])
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env["HOPSWEEP_CACHE_DIR"] = str(tmp / "jax-cache")  # an empty cache: the first run compiles
        cfg = tmp / "e2e.yaml"
        cfg.write_text(E2E_CONFIG.format(mode=mode, duration=DURATION_S, timestep=TIMESTEP_S, n=n))
        xml = tmp / "hopper.xml"
        cli = [python, "-c", "from sweep.cli import main; main()"]
        subprocess.run(cli + ["mjcf", str(cfg), "--out", str(xml)], check=True, env=env, capture_output=True)
        script = tmp / "peer.py"
        script.write_text(PEER_SCRIPT)
        d = Design()
        speed, stroke = float(params.actuator_speed_m_per_s(d)), float(d.actuator_stroke_m)
        steps = str(round(DURATION_S / TIMESTEP_S))
        peer_cmd = [python, str(script), str(xml), str(tmp / "peer.parquet"), str(n), steps]
        peer_cmd += [repr(speed), repr(stroke), repr(FOOT_RADIUS_M)]
        run_cmd = cli + ["run", str(cfg), "--output", str(tmp / "run"), "--overwrite"]
        walls = defaultdict(list)
        cmds = (
            ("hopsweep", run_cmd),
            ("peer", [*peer_cmd, "per-variant"]),
            ("peer_x", [*peer_cmd, "expanded"]),
        )
        for r in range(repeats + 1):
            for name, cmd in cmds:
                t0 = time.perf_counter()
                subprocess.run(cmd, check=True, env=env, capture_output=True)
                wall = time.perf_counter() - t0
                walls[name if r else name + "_first"].append(wall)
    med = {k: statistics.median(v) for k, v in walls.items()}
    row = (
        f"| {mode} | {n} x {round(DURATION_S / TIMESTEP_S)} | {med['hopsweep_first']:.1f} "
        f"| {med['hopsweep']:.1f} | {med['peer']:.1f} | {med['peer_x']:.1f} "
        f"| **{min(med['peer'], med['peer_x']) / med['hopsweep']:.2f}** | {os.getloadavg()[0]:.1f} |"
    )
    print(row, flush=True)
    return [row]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="*", default=[1024, 4096, 8192])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--mode3d-sizes", type=int, nargs="*", default=[1024], help="3D rows (ramp control)")
    p.add_argument(
        "--engines",
        nargs="+",
        default=[
            "mjx",
            "mjx_lapack",
            "mjx_mlir",
            "mjx_dots",
            "peer",
            "peer_x",
            "peer1",
            "native",
            "rollout",
            "mjx_physics",
        ],
    )
    p.add_argument("--e2e", type=int, default=0, metavar="N", help="end-to-end comparison at N variants")
    p.add_argument("--e2e-modes", nargs="+", default=["vertical"], choices=["vertical", "3d"])
    args = p.parse_args()
    import jax

    print(f"# bench_peer: {len(os.sched_getaffinity(0))} cores, {jax.local_device_count()} XLA host devices")
    print(
        f"## Throughput, variant-steps/s ({DURATION_S} s at {TIMESTEP_S * 1e3:g} ms, {args.repeats} repeats)"
    )
    print("(in brackets: per second of this process's CPU time, all its threads; a shared machine's load")
    print(" stretches wall time but less so CPU time)")
    print(
        "| mode | variants | hopsweep MJX | lean native peer (per-variant models) | lean peer (expanded "
        "fields) | peer, reduced model | hopsweep native "
        "| mujoco.rollout open loop | MJX / faster peer | MJX / reduced peer | MJX / rollout "
        "| MJX physics alone | MJX / MJX physics | MJX physics / rollout | native / peer "
        "| MJX, LAPACK solves | MJX / MJX-LAPACK | MJX, MJX's solver | MJX / MJX-solver "
        "| MJX, MLIR emitters | MJX / MJX-MLIR "
        "| MJX, XLA's products | MJX / MJX-products "
        "| MJX first call s (compile or load + one run) | worst wall spread | load |"
    )
    print("|" + " --- |" * 26)
    throughput(args.sizes, args.repeats, "vertical", "ramp", args.engines)
    throughput(args.mode3d_sizes, args.repeats, "3d", "ramp", args.engines)
    if args.e2e:
        print("\n## End to end, wall s (child processes; the peer's script on `hopsweep mjcf`'s MJCF)")
        print(
            "| mode | variants x steps | first `hopsweep run` (empty cache) | second run | peer, per-variant "
            f"models | peer, expanded fields | faster peer / second | load |\n|{' --- |' * 8}"
        )
        for mode in args.e2e_modes:
            end_to_end(args.e2e, args.repeats, mode)


if __name__ == "__main__":
    from mjx_model import runtime

    runtime.configure()
    main()
