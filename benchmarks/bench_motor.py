"""The DC motor against the ideal servo: variant-steps per second on the same batch, compile excluded.

One process, one batch of hopping designs around the thesis robot (mjx_model.draws's AROUND_THESIS,
CARE33H motors on 4-10 mm leads), ramp control, the same timestep and duration: MJX and the thesis engine,
each with `actuator_model: ideal` (position servo, Euler) and `dc_motor` (affine motor, implicitfast,
the duty and current limit per step, the electrical books). Each is run twice and the second (compiled)
run is timed; the ratio dc_motor / ideal is printed per engine.

    python benchmarks/bench_motor.py                      # batch 256, 0.5 s
    python benchmarks/bench_motor.py --batch 64 --duration 0.25
"""

from __future__ import annotations

import argparse
import time

from mjx_model import runtime
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import AROUND_THESIS, random_designs
from mjx_model.engines import get_engine
from mjx_model.params import Design


def rate(engine: str, designs: Design, options: EngineOptions) -> tuple[float, float]:
    """(variant-steps per second of the compiled run, compile seconds of the first)."""
    sim = get_engine(engine)
    first = sim(designs, Controller("ramp"), options)
    t = time.perf_counter()
    second = sim(designs, Controller("ramp"), options)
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
    designs = random_designs(args.batch, 0, AROUND_THESIS)
    print(f"batch {args.batch}, {args.duration:g} s at {args.timestep:g} s, ramp")
    for engine in ("mjx", "thesis"):
        out = {}
        for model in ("ideal", "dc_motor"):
            options = EngineOptions(duration_s=args.duration, timestep_s=args.timestep, actuator_model=model)
            out[model] = rate(engine, designs, options)
            steps_s, compile_s = out[model]
            print(f"{engine:7s} {model:9s} {steps_s:.3g} variant-steps/s (compile {compile_s:.1f} s)")
        print(f"{engine:7s} dc_motor / ideal: {out['dc_motor'][0] / out['ideal'][0]:.2f}")


if __name__ == "__main__":
    main()
