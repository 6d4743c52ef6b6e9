"""End-to-end `hopsweep run` against the engine's own time for the same variants, and peak memory.

Runs the CLI on a config in a child process (wall time and peak RSS of the whole run), then splits the
time with the run's manifest, whose per-chunk timings the runner measures in that same process: design
space, engine (compile apart), results table and parquet write. The rest is start-up and config.

    python benchmarks/bench_sweep.py configs/sweep-10k.yaml
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results import dataset


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", type=Path)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cmd = [str(Path(sys.executable).with_name("hopsweep")), "run", str(args.config), "--output", str(out)]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        peak_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**10
        manifest = dataset.read_manifest(out)
    chunks = [c for c in manifest["chunks"].values() if c.get("status") == "done"]
    engine = sum(c["engine_s"] for c in chunks)
    steady = [c["engine_s"] for c in chunks[1:]]
    compile_only = chunks[0]["engine_s"] - (sum(steady) / len(steady) if steady else 0.0)
    space = sum(c["space_s"] for c in chunks)
    write = sum(c["table_and_write_s"] for c in chunks)
    rows = sum(c["rows"] for c in chunks)
    steps = manifest["engine_options"]["duration_s"] / manifest["engine_options"]["timestep_s"]
    print(f"# bench_sweep: {args.config} ({rows} variants, {len(chunks)} chunks, {steps:.0f} steps each)")
    print("| part | seconds | share of wall |")
    print("| --- | --- | --- |")
    for name, sec in (
        ("whole `hopsweep run` (wall)", wall),
        ("engine, all chunks", engine),
        ("  of which compile (first chunk, estimated)", compile_only),
        ("design space", space),
        ("results table + parquet", write),
        ("start-up, config, manifest (the rest)", wall - engine - space - write),
    ):
        print(f"| {name} | {sec:.1f} | {sec / wall:.1%} |")
    print(
        f"overhead beyond the engine: {(wall - engine) / wall:.1%} of wall; "
        f"engine throughput {rows * steps / (engine - compile_only):.3g} variant-steps/s after compile"
    )
    print(f"peak RSS of the run: {peak_mib:.0f} MiB")


if __name__ == "__main__":
    main()
