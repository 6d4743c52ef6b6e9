"""Peak memory of one engine call against its batch size: is it linear in the chunk, and at what slope?

Each batch size runs in its own child process (so each peak is that size's alone): the MJX engine on
designs drawn around the thesis robot, ramp control, `--duration-s` at 0.5 ms. The child prints its peak
resident memory (ru_maxrss) after the call; the slope between sizes is the memory per variant, which
`sweep/estimate.py` uses as RSS_PER_VARIANT_B. The hop carry is fixed-size (48 hop records), so memory
grows with the batch and not with batch x steps: the slope must not grow with the duration either.

    python benchmarks/bench_memory.py --sizes 256 1024 4096 --duration-s 1.0
    python benchmarks/bench_memory.py --case vertical:dc_motor 3d:ideal 3d:dc_motor --sizes 256 2048
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CHILD = """
import json, resource, sys
import numpy as np
from mjx_model import runtime
runtime.configure()
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.engine import simulate
from mjx_model.params import Design
n, duration, (mode, actuator) = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3].split(":")
rng = np.random.default_rng(0)
tilt = {"initial_tilt_deg": np.full(n, 1.0)} if mode == "3d" else {}
designs = Design.from_columns({
    "body_mass_kg": rng.uniform(3.0, 8.0, n), "spring_k_n_per_m": rng.uniform(2000.0, 6000.0, n), **tilt})
options = EngineOptions(mode=mode, duration_s=duration, actuator_model=actuator)
simulate(designs, Controller("raibert" if mode == "3d" else "ramp"), options)
print(json.dumps({"n": n, "peak_b": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}))
"""


def peak_bytes(n: int, duration_s: float, case: str) -> float:
    """Peak RSS of a fresh process that simulates n variants of `case` once."""
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(n), str(duration_s), case],
        check=True,
        capture_output=True,
        text=True,
    )
    return float(json.loads(out.stdout.strip().splitlines()[-1])["peak_b"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[256, 1024, 4096])
    p.add_argument("--duration-s", type=float, nargs="+", default=[1.0])
    p.add_argument("--case", nargs="+", default=["vertical:ideal"], help="mode:actuator_model")
    args = p.parse_args()
    for case in args.case:
        for duration in args.duration_s:
            peaks = [(n, peak_bytes(n, duration, case)) for n in args.sizes]
            base_n, base_b = peaks[0]
            for n, b in peaks:
                per = (b - base_b) / max(n - base_n, 1) / 1e3
                slope = "" if n == base_n else f"  {per:.1f} kB per variant above {base_n}"
                print(
                    f"{case:18s} duration {duration:g} s  batch {n:6d}  peak {b / 2**30:.3f} GiB{slope}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
