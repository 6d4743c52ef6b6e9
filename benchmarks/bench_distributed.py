"""`hopsweep run CONFIG` in one process against `--workers N` (a Dask LocalCluster) on this machine.

Runs both as child processes into fresh folders (wall time of the whole command), checks that their
rows are bit-identical, and splits the distributed run's time with its manifest (each chunk's worker,
start and timings, measured on the worker): the start-up before the first chunk (the cluster, and each
worker importing JAX and the engine), each worker's first chunk (compile, or a load from the persistent
cache), the steady simulation and table + parquet write per chunk, and the gap per chunk between one
chunk's end and the next's start on the same worker (scheduling, transfer, the client's manifest).
Those are the terms of the cost model in the README's "Running on a cluster".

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
        env={**os.environ, **(env or {})},
    )
    return time.perf_counter() - t0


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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", type=Path)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument(
        "--host-devices",
        type=int,
        help="XLA host devices per worker (HOPSWEEP_HOST_DEVICES; default: the worker's threads)",
    )
    args = p.parse_args()
    env = {"HOPSWEEP_HOST_DEVICES": str(args.host_devices)} if args.host_devices else {}
    with tempfile.TemporaryDirectory() as tmp:
        single, workers = Path(tmp) / "single", Path(tmp) / "workers"
        wall_1 = _run(args.config, single)
        wall_n = _run(args.config, workers, "--workers", str(args.workers), env=env)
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
    print(f"# bench_distributed: {args.config} ({rows} variants) on {os.cpu_count()} cores{devices}")
    print(f"rows of the two runs: {same}")
    print(f"| | one process | --workers {args.workers} |")
    print("| --- | --- | --- |")
    print(f"| wall of `hopsweep run` (s) | {wall_1:.1f} | {wall_n:.1f} |")
    print(f"| variants/s (whole command) | {rows / wall_1:.1f} | {rows / wall_n:.1f} |")
    for key in split_n:
        v1, vn = split_1[key], split_n[key]
        fmt = (lambda v: f"{v:d}") if isinstance(vn, int) else (lambda v: f"{v:.3f}")
        print(f"| {key} | {fmt(v1)} | {fmt(vn)} |")
    print(f"speed-up of --workers {args.workers}: {wall_1 / wall_n:.2f}x")
    per_chunk = wall_n * split_n["workers"] / split_n["chunks"] - split_n["steady chunk, engine (s)"]
    print(f"wall x workers / chunks - steady engine time: {per_chunk:.2f} s of overhead per chunk")


if __name__ == "__main__":
    main()
