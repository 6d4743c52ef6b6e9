"""Engine throughput: MJX against native MuJoCo (mujoco.batch, every core) on the same model and timestep.

Prints two tables: variant-steps per second for each batch size (MJX per precision, native, their
ratio, MJX compile time apart, peak memory), then a sweep of MJX solver options with their speed and
their agreement with a converged native MuJoCo run (relative error of apex heights and stance time).

    python benchmarks/bench_engine.py                          # the full run: sizes 1 256 4096
    python benchmarks/bench_engine.py --sizes 1 64 --duration 0.5 --iterations 2 --ls-iterations 1 4
"""

from __future__ import annotations

import argparse
import os
import threading
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import psutil

from mjx_model import engine, native, runtime
from mjx_model.contract import PRECISIONS, EngineOptions, SimResult
from mjx_model.controller import Controller
from mjx_model.draws import AROUND_THESIS, random_designs  # the cross-checks' draws (tests/test_native.py)
from mjx_model.params import Design

MUJOCO_DEFAULT_ITERATIONS, MUJOCO_DEFAULT_LS_ITERATIONS = 100, 50
"""MuJoCo's own solver defaults: the converged reference the MJX options are judged against."""
CONTROLLER = Controller("ramp")


def thesis_like(n: int, seed: int = 0) -> Design:
    """n hopping designs around the thesis robot (the ranges of the MJX / native cross-check)."""
    return random_designs(n, seed, AROUND_THESIS)


class PeakRss:
    """Peak resident memory of this process while the block runs (sampled every 5 ms), in MiB."""

    def __enter__(self):
        self._proc = psutil.Process()
        self.start_mib = self.peak_mib = self._proc.memory_info().rss / 2**20
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _sample(self):
        while not self._stop.wait(0.005):
            self.peak_mib = max(self.peak_mib, self._proc.memory_info().rss / 2**20)

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak_mib = max(self.peak_mib, self._proc.memory_info().rss / 2**20)

    @property
    def growth_mib(self) -> float:
        return self.peak_mib - self.start_mib


def timed(fn: Callable[[], SimResult]) -> tuple[SimResult, float, PeakRss]:
    """Run fn once; return its result, wall time and peak memory."""
    with PeakRss() as mem:
        t0 = time.perf_counter()
        result = fn()
        wall = time.perf_counter() - t0
    return result, wall, mem


def run_mjx(designs: Design, options: EngineOptions) -> tuple[SimResult, float, float, PeakRss]:
    """MJX twice: the first call compiles (when this shape is new), the second is the timed run."""
    _, first_s, _ = timed(lambda: engine.simulate(designs, CONTROLLER, options))
    result, run_s, mem = timed(lambda: engine.simulate(designs, CONTROLLER, options))
    return result, run_s, max(first_s - run_s, 0.0), mem


def throughput_table(args) -> None:
    """Variant-steps per second per batch size: MJX (each precision) and native, side by side."""
    base = EngineOptions(args.mode, args.duration, args.timestep)
    print(
        f"\n## Throughput: {args.mode} mode, {args.duration} s at {args.timestep * 1e3:g} ms "
        f"({base.n_steps} steps), MJX iterations={base.iterations} ls_iterations={base.ls_iterations}"
    )
    print("| variants | engine | variant-steps/s | MJX / native | compile s | run s | peak RSS growth MiB |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for n in args.sizes:
        designs = thesis_like(n)
        steps = n * base.n_steps
        _, nat_s, nat_mem = timed(lambda d=designs: native.simulate(d, CONTROLLER, base, args.threads))
        nat_rate = steps / nat_s
        print(
            f"| {n} | native (float64, {args.threads or os.cpu_count()} threads) | {nat_rate:.3g} | 1 | - "
            f"| {nat_s:.2f} | {nat_mem.growth_mib:.0f} |"
        )
        for precision in args.precisions:
            options = replace(base, precision=precision)
            _, run_s, compile_s, mem = run_mjx(designs, options)
            rate = steps / run_s
            print(
                f"| {n} | MJX {precision} | {rate:.3g} | {rate / nat_rate:.3g} | {compile_s:.1f} "
                f"| {run_s:.2f} | {mem.growth_mib:.0f} |"
            )


def _errors(result: SimResult, reference: SimResult) -> dict[str, float]:
    """Largest relative error over the batch of apex (first, last) and stance time against the reference."""
    out = {}
    for key in ("apex_first_m", "apex_last_m", "stance_time_s"):
        a, b = result.metrics[key], reference.metrics[key]
        with np.errstate(all="ignore"):
            rel = np.abs(a - b) / np.abs(b)
        out[key] = float(np.nanmax(np.where(np.isfinite(a) == np.isfinite(b), rel, np.inf)))
    out["status_mismatch"] = int(np.sum(result.metrics["status"] != reference.metrics["status"]))
    return out


def sweep_table(args) -> None:
    """MJX solver options: speed at one batch size and agreement with converged native MuJoCo."""
    n = args.sweep_size
    designs = thesis_like(n, seed=1)
    base = EngineOptions(args.mode, args.duration, args.timestep)
    steps = n * base.n_steps
    ref_options = replace(
        base, iterations=MUJOCO_DEFAULT_ITERATIONS, ls_iterations=MUJOCO_DEFAULT_LS_ITERATIONS
    )
    reference, ref_s, _ = timed(lambda: native.simulate(designs, CONTROLLER, ref_options, args.threads))
    same, same_s, _ = timed(lambda: native.simulate(designs, CONTROLLER, base, args.threads))
    print(
        f"\n## MJX options: {n} variants, {args.mode} mode, {args.duration} s at "
        f"{args.timestep * 1e3:g} ms; errors are the largest relative error over the batch against native "
        f"MuJoCo at its defaults (iterations={MUJOCO_DEFAULT_ITERATIONS}, "
        f"ls_iterations={MUJOCO_DEFAULT_LS_ITERATIONS}, {steps / ref_s:.3g} variant-steps/s)"
    )
    print("(compile s is 0 where this run already compiled that shape and those options)")
    print(
        "| engine | precision | iterations | ls_iterations | variant-steps/s | compile s | apex first err "
        "| apex last err | stance err | status mismatches |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    e = _errors(same, reference)
    print(
        f"| native | float64 | {base.iterations} | {base.ls_iterations} | {steps / same_s:.3g} | - "
        f"| {e['apex_first_m']:.2g} | {e['apex_last_m']:.2g} | {e['stance_time_s']:.2g} "
        f"| {e['status_mismatch']} |"
    )
    for precision in args.precisions:
        for it in args.iterations:
            for ls in args.ls_iterations:
                options = replace(base, precision=precision, iterations=it, ls_iterations=ls)
                result, run_s, compile_s, _ = run_mjx(designs, options)
                e = _errors(result, reference)
                print(
                    f"| MJX | {precision} | {it} | {ls} | {steps / run_s:.3g} | {compile_s:.1f} "
                    f"| {e['apex_first_m']:.2g} | {e['apex_last_m']:.2g} | {e['stance_time_s']:.2g} "
                    f"| {e['status_mismatch']} |"
                )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 256, 4096], help="batch sizes (variants)")
    p.add_argument("--duration", type=float, default=1.0, help="simulated seconds per variant")
    p.add_argument("--timestep", type=float, default=0.0005, help="timestep in seconds (both engines)")
    p.add_argument("--mode", choices=("vertical", "3d"), default="vertical")
    p.add_argument("--threads", type=int, default=0, help="native threads; 0 uses every CPU")
    p.add_argument("--precisions", nargs="+", default=["float64", "float32"], choices=PRECISIONS)
    p.add_argument("--sweep-size", type=int, default=256, help="variants in the options sweep (0 skips it)")
    p.add_argument("--iterations", type=int, nargs="+", default=[1, 2, 4])
    p.add_argument("--ls-iterations", type=int, nargs="+", default=[1, 2, 4])
    args = p.parse_args()
    import jax

    print(f"# bench_engine: {os.cpu_count()} CPUs, {jax.local_device_count()} XLA host devices")
    throughput_table(args)
    if args.sweep_size:
        sweep_table(args)


if __name__ == "__main__":
    runtime.configure()  # float64 and one XLA host device per core, before any JAX use
    main()
