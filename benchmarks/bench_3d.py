"""3D throughput against vertical: MJX variant-steps per second on the same batch, compile excluded.

One process, the same batch of thesis robots (CARE33H, configs/thesis-design.yaml's values, released 1
degree off vertical in 3D), the same timestep and duration: vertical mode under the energy law, then 3D
under the raibert controller (three actuators through the tripod, foot placement, attitude servo, with
per-variant gains spread over the batch). Each is run twice and the second (compiled) run is timed.

    python benchmarks/bench_3d.py                      # batch 256, 0.5 s
    python benchmarks/bench_3d.py --batch 64 --duration 0.25
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mjx_model import engine, runtime
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import THESIS_ROBOT
from mjx_model.params import Design

THESIS = {**THESIS_ROBOT, "initial_tilt_deg": 1.0}


def batch(n: int) -> Design:
    """n thesis robots with their base radius and raibert gains spread (a gain sweep's batch)."""
    base = Design.from_catalogue("CARE33H", **THESIS)
    cols = {k: np.full(n, v) for k, v in base.columns().items()}
    cols["base_radius_m"] = np.linspace(0.06, 0.15, n)
    cols["foot_placement_gain_s"] = np.resize([0.02, 0.05, 0.1], n)
    cols["attitude_kp_n_m_per_rad"] = np.resize([10.0, 20.0, 40.0, 80.0], n)
    return Design.from_columns(cols, n)


def rate(designs: Design, controller: Controller, options: EngineOptions) -> tuple[float, float]:
    """(variant-steps per second of the compiled run, compile seconds of the first)."""
    first = engine.simulate(designs, controller, options)
    t = time.perf_counter()
    second = engine.simulate(designs, controller, options)
    wall = time.perf_counter() - t
    assert second.timings_s["compile_s"] < 1.0, "the timed run compiled"
    return len(designs) * options.n_steps / wall, first.timings_s["compile_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--timestep", type=float, default=0.0005)
    args = ap.parse_args()
    runtime.configure()
    designs = batch(args.batch)
    vertical = rate(designs, Controller("energy"), EngineOptions("vertical", args.duration, args.timestep))
    three = rate(designs, Controller("raibert"), EngineOptions("3d", args.duration, args.timestep))
    print(f"batch {args.batch}, {args.duration} s at {args.timestep * 1e3:g} ms, MJX, compile excluded")
    print(f"vertical (energy):  {vertical[0]:10.0f} variant-steps/s  (compile {vertical[1]:.1f} s)")
    print(f"3d (raibert):       {three[0]:10.0f} variant-steps/s  (compile {three[1]:.1f} s)")
    print(f"3d / vertical:      {three[0] / vertical[0]:10.3f}")


if __name__ == "__main__":
    main()
