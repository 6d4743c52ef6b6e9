"""A first and a second process to their first 3D variant, on one fresh compile cache.

Each child process (this script with --child), from its own start (imports included), runs one
`engine.simulate` of 16 thesis robots under raibert on the DC motor for 0.05 s in 3D (bench_3d.py's
batch), the first with an empty cache (it compiles), the second on the cache the first filled (it loads).
Printed per process: the wall time the parent measured, the process's CPU time, its imports, the
engine's compile counter (tracing, lowering and XLA, or the cache load) and the rest. Each repeat takes a
fresh cache.

    python benchmarks/bench_first_variant.py --repeats 2
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

T_START = time.perf_counter()


def child() -> None:
    """One process's first 3D variant, its times printed as JSON."""
    from bench_3d import batch

    from mjx_model import engine, runtime
    from mjx_model.contract import EngineOptions
    from mjx_model.controller import Controller

    runtime.configure(quiet=True)
    t1 = time.perf_counter()
    counter = runtime.compile_counter()
    options = EngineOptions("3d", 0.05, 0.0005, actuator_model="dc_motor")
    engine.simulate(batch(16), Controller("raibert"), options)
    t2 = time.perf_counter()
    ru = resource.getrusage(resource.RUSAGE_SELF)
    times = {"imports_s": t1 - T_START, "compile_s": counter.seconds, "after_imports_s": t2 - t1}
    print(json.dumps({**times, "cpu_s": ru.ru_utime + ru.ru_stime}))


def _run_child(cache: str) -> dict:
    env = {**os.environ, "HOPSWEEP_CACHE_DIR": cache}
    t0 = time.perf_counter()
    cmd = [sys.executable, __file__, "--child"]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{out.stderr[-3000:]}")
    return {"wall_s": time.perf_counter() - t0, **json.loads(out.stdout.strip().splitlines()[-1])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=1, help="pairs of processes, each pair on a fresh cache")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child()
        return
    print("| process | wall s | CPU s | imports s | compile or load s | the rest s | load |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as cache:
            for name in ("first (empty cache)", "second (cache filled)"):
                r = _run_child(cache)
                rest = r["after_imports_s"] - r["compile_s"]
                print(
                    f"| {name} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['imports_s']:.1f} | "
                    f"{r['compile_s']:.1f} | {rest:.1f} | {os.getloadavg()[0]:.1f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
