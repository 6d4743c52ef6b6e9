"""Measure the constants of `hopsweep check`'s rough estimates: compile time, time per variant-step, memory.

Run: python benchmarks/estimate_constants.py [BATCH ...]   (each batch size in its own process, for peak RSS)
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time


def _one(batch: int, steps: int) -> dict:
    from mjx_model import runtime

    runtime.configure()
    from mjx_model.contract import EngineOptions
    from mjx_model.controller import Controller
    from mjx_model.engine import simulate
    from mjx_model.params import Design

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    designs = Design.from_columns({"spring_k_n_per_m": [3500.0 + 10 * i for i in range(batch)]})
    opts = EngineOptions(duration_s=steps * 0.0005, timestep_s=0.0005)
    t0 = time.perf_counter()
    simulate(designs, Controller("ramp"), opts)
    t1 = time.perf_counter()
    simulate(designs, Controller("ramp"), opts)
    t2 = time.perf_counter()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {
        "batch": batch,
        "steps": steps,
        "first_call_s": t1 - t0,
        "second_call_s": t2 - t1,
        "s_per_variant_step": (t2 - t1) / (batch * steps),
        "rss_before_b": rss0,
        "peak_rss_b": rss1,
    }


if __name__ == "__main__":
    if sys.argv[1:2] == ["--one"]:
        print(json.dumps(_one(int(sys.argv[2]), int(sys.argv[3]))))
    else:
        for b in [int(a) for a in sys.argv[1:]] or [16, 128]:
            out = subprocess.run(
                [sys.executable, __file__, "--one", str(b), "400"], capture_output=True, text=True
            )
            print(out.stdout.strip().splitlines()[-1] if out.returncode == 0 else out.stderr[-2000:])
