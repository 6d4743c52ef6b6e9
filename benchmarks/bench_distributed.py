"""`hopsweep run CONFIG` in one process against `--workers N` (a Dask LocalCluster) on this machine.

Runs both as child processes into fresh folders (wall time of the whole command), interleaved, `--repeats`
times after one untimed run of each (so both find their compiled functions in the persistent cache), and
prints each repeat's walls with the load average beside them, then the medians and the median of the
repeats' ratios cluster / one process (on a shared machine only the ratio means much). It checks that
the two runs' rows agree and splits the distributed run's time with its manifest (each chunk's worker,
start and timings, measured on the worker): the start-up before the first chunk (the cluster, and each
worker importing JAX and the engine), each worker's first chunk (compile, or a load from the persistent
cache), the steady simulation and table + parquet write per chunk, and the gap per chunk between one
chunk's end and the next's start on the same worker (scheduling, transfer, the client's manifest).
Those are the terms of the cost model in docs/guide/cluster.md.

Without CONFIG it runs the built-in one: vertical, MJX, ideal servo, 8192 variants x 1 s at 0.5 ms
(2000 steps), chunk_size 1024 (`--variants`, `--chunk-size` change it). `--compare-tree DIR` adds a
third arm: `--workers N` run from another checkout (e.g. the main branch before a change).

    python benchmarks/bench_distributed.py --workers 2 --repeats 3
    python benchmarks/bench_distributed.py configs/sweep-10k.yaml --workers 2 [--host-devices 2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd

from results import dataset

CLI = "from sweep.cli import main; main()"


def _run(config: Path, out: Path, *flags: str, env: dict[str, str] | None = None) -> float:
    """Wall seconds of `hopsweep run CONFIG --output OUT FLAGS` in a child process."""
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", CLI, "run", str(config), "--output", str(out), *flags],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, **(env or {})},
    )
    return time.perf_counter() - t0


BUILT_IN = """\
name: bench-distributed
mode: vertical
engine: mjx
duration_s: 1.0
timestep_s: 0.0005
actuator_model: ideal
chunk_size: {chunk}
step_check: false
design:
  actuator: CARE33H
  body_mass_kg: {{linspace: [2.0, 9.0, {masses}]}}
  spring_k_n_per_m: {{logspace: [1000, 20000, 128]}}
  drop_height_m: 0.05
controller:
  kind: ramp
constraints:
  stance_time_s: {{min: 0.10}}
"""
"""The benchmark's own config: body mass x spring (128 springs), so --variants must divide by 128."""


def _t(stamp: str) -> float:
    return datetime.fromisoformat(stamp).timestamp()


def _split(manifest: dict) -> dict[str, float]:
    """The distributed run's time by cost-model term (seconds; per chunk where it says so)."""
    chunks = [c for c in manifest["chunks"].values() if c.get("status") == "done"]
    by_worker: dict[str, list[dict]] = defaultdict(list)
    for c in chunks:
        by_worker[c.get("worker", "this process")].append(c)
    firsts, steady, gaps = [], [], []
    for cs in by_worker.values():
        cs.sort(key=lambda c: _t(c["started_utc"]))
        firsts.append(cs[0])
        steady += cs[1:]
        ends = [_t(c["started_utc"]) + c["wall_s"] for c in cs[:-1]]
        gaps += [_t(c["started_utc"]) - end for c, end in zip(cs[1:], ends, strict=True)]
    first_start = min(_t(c["started_utc"]) for c in chunks)
    mean = lambda xs: sum(xs) / len(xs) if xs else float("nan")  # noqa: E731
    sim = mean([c["engine_s"] for c in steady])
    return {
        "chunks": len(chunks),
        "workers": len(by_worker),
        "start-up to the first chunk (s)": first_start - _t(manifest["sessions"][-1]["started_utc"]),
        "first chunk per worker, engine (s, compile or cache load included)": mean(
            [c["engine_s"] for c in firsts]
        ),
        "  of which compile (s)": mean([c["engine_timings_s"].get("compile_s", 0.0) for c in firsts]),
        "steady chunk, engine (s)": sim,
        "steady chunk, table + parquet write (s)": mean([c["table_and_write_s"] for c in steady]),
        "gap between chunks on a worker (s)": mean(gaps),
    }


def _worst(a: pd.DataFrame, b: pd.DataFrame) -> str:
    """How far apart two runs' float columns are: rows that differ, and the largest relative difference."""
    cols = [c for c in a.columns if a[c].dtype.kind == "f"]
    x, y = a[cols].to_numpy(), b[cols].to_numpy()
    differ = ~((x == y) | (np.isnan(x) & np.isnan(y)))
    rel = np.abs(x - y)[differ] / np.maximum(np.abs(x[differ]), 1e-300)
    exact = [c for c in a.columns if a[c].dtype.kind != "f" and not a[c].equals(b[c])]
    return (
        f"{int(differ.any(axis=1).sum())} of {len(a)} rows differ, largest relative difference "
        f"{rel.max() if rel.size else 0:.2g}; non-float columns that differ: {exact or 'none'}"
    )


def _load() -> str:
    return "{:.1f}/{:.1f}/{:.1f}".format(*os.getloadavg())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", type=Path, nargs="?", help="default: the built-in config (module docstring)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--variants", type=int, default=8192, help="built-in config: variants (x 128)")
    p.add_argument("--chunk-size", type=int, default=1024, help="built-in config: chunk_size")
    p.add_argument("--compare-tree", type=Path, help="a checkout whose --workers N runs as a third arm")
    p.add_argument(
        "--host-devices",
        type=int,
        help="XLA host devices per worker (HOPSWEEP_HOST_DEVICES; default: the worker's threads)",
    )
    args = p.parse_args()
    env = {"HOPSWEEP_HOST_DEVICES": str(args.host_devices)} if args.host_devices else {}
    flags = ("--workers", str(args.workers))
    with tempfile.TemporaryDirectory() as tmp:
        config = args.config
        if config is None:
            config = Path(tmp) / "bench.yaml"
            text = BUILT_IN.format(chunk=args.chunk_size, masses=args.variants // 128)
            config.write_text(text)
        arms = {"one process": ((), {}), f"--workers {args.workers}": (flags, env)}
        if args.compare_tree:
            tree = {**env, "PYTHONPATH": str(args.compare_tree.resolve())}
            arms[f"--workers {args.workers} ({args.compare_tree})"] = (flags, tree)
        walls: dict[str, list[float]] = {name: [] for name in arms}
        loads = []
        for r in range(args.repeats + 1):  # the first round warms the compile cache, untimed
            for i, (name, (f, e)) in enumerate(arms.items()):
                out = Path(tmp) / f"{i}-{r}"
                wall = _run(config, out, *f, env=e)
                if r:
                    walls[name].append(wall)
                if i == 0:
                    single = out
                elif i == 1:
                    workers = out
            if r:
                loads.append(_load())
                each = ", ".join(f"{n} {w[-1]:.1f} s" for n, w in walls.items())
                print(f"repeat {r}: {each}; load {loads[-1]}", flush=True)
        a, b = dataset.read_run(single), dataset.read_run(workers)
        try:
            pd.testing.assert_frame_equal(a, b, check_exact=True)
            same = "bit-identical"
        except AssertionError as e:
            same = f"NOT identical: {str(e).splitlines()[:3]}; {_worst(a, b)}"
        m1, mn = dataset.read_manifest(single), dataset.read_manifest(workers)
    split_1, split_n = _split(m1), _split(mn)
    rows = len(a)
    devices = f", {args.host_devices} XLA devices per worker" if args.host_devices else ""
    print(f"# bench_distributed: {config.name} ({rows} variants) on {os.cpu_count()} cores{devices}")
    print(f"rows of the two runs (last repeat): {same}")
    names = list(arms)
    print("| | " + " | ".join(names) + " |")
    print("| --- |" + " --- |" * len(names))
    med = {n: float(np.median(w)) for n, w in walls.items()}
    print("| wall of `hopsweep run`, median (s) | " + " | ".join(f"{med[n]:.1f}" for n in names) + " |")
    print("| variants/s (whole command) | " + " | ".join(f"{rows / med[n]:.1f}" for n in names) + " |")
    for key in split_n:
        v1, vn = split_1[key], split_n[key]
        fmt = (lambda v: f"{v:d}") if isinstance(vn, int) else (lambda v: f"{v:.3f}")
        print(f"| {key} (last repeat) | {fmt(v1)} | {fmt(vn)} |" + " |" * (len(names) - 2))
    one = walls[names[0]]
    for n in names[1:]:
        ratios = [w / o for w, o in zip(walls[n], one, strict=True)]
        print(
            f"{n} / one process: median {np.median(ratios):.2f} "
            f"(repeats {', '.join(f'{x:.2f}' for x in ratios)}; load averages {', '.join(loads)})"
        )
    per_chunk = med[names[1]] * split_n["workers"] / split_n["chunks"] - split_n["steady chunk, engine (s)"]
    print(f"wall x workers / chunks - steady engine time: {per_chunk:.2f} s of overhead per chunk")


if __name__ == "__main__":
    main()
