"""What the DC motor and the raibert controller cost per step: variant-steps per second, compile excluded.

One process, one batch of hopping designs around the thesis robot (mjx_model.draws's AROUND_THESIS,
CARE33H motors on 4-10 mm leads), the same timestep and duration. Per mode, MJX runs each case once to
compile and then `--repeats` times interleaved (case A, case B, A, B, ...), so a change in the machine's
load falls on both; the median rate of each case and the ratios are printed with the load average.

- vertical: ramp control, `actuator_model: ideal` (position servo, Euler) against `dc_motor` (affine motor,
  implicitfast, the duty and current limit per step, the electrical books); the thesis engine likewise.
- 3d: ramp and raibert control, each on the ideal servo and on the DC motor (one per tripod screw):
  dc_motor / ideal under each controller, and raibert / ramp under each actuator model.

    python benchmarks/bench_motor.py                          # batch 256, 0.5 s, both modes
    python benchmarks/bench_motor.py --mode 3d --batch 64 --duration 0.25
"""

from __future__ import annotations

import argparse
import os
import statistics

from mjx_model import runtime
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import AROUND_THESIS, random_designs
from mjx_model.engines import get_engine
from mjx_model.params import Design

CASES = {
    "vertical": [("ramp", "ideal"), ("ramp", "dc_motor")],
    "3d": [("ramp", "ideal"), ("ramp", "dc_motor"), ("raibert", "ideal"), ("raibert", "dc_motor")],
}
"""Per mode, the (controller kind, actuator model) cases timed against each other."""


def timed_run(engine: str, designs: Design, kind: str, options: EngineOptions) -> float:
    """Variant-steps per second of one compiled run (asserts it did not compile)."""
    out = get_engine(engine)(designs, Controller(kind), options)
    assert out.timings_s["compile_s"] < 1.0, "the timed run compiled"
    return len(designs) * options.n_steps / out.timings_s["run_s"]


def bench_mode(engine: str, mode: str, designs: Design, args: argparse.Namespace) -> dict[tuple, float]:
    """Median variant-steps per second of each case of `mode`, interleaved over args.repeats rounds."""
    cases = CASES[mode]
    options = {
        (kind, model): EngineOptions(
            mode=mode, duration_s=args.duration, timestep_s=args.timestep, actuator_model=model
        )
        for kind, model in cases
    }
    for kind, model in cases:  # compile each case once
        get_engine(engine)(designs, Controller(kind), options[kind, model])
    rates: dict[tuple, list[float]] = {case: [] for case in cases}
    for _ in range(args.repeats):
        for kind, model in cases:
            rates[kind, model].append(timed_run(engine, designs, kind, options[kind, model]))
    return {case: statistics.median(r) for case, r in rates.items()}


def report(engine: str, mode: str, med: dict[tuple, float]) -> None:
    """The medians and the ratios of step cost (time per variant-step, so > 1 means dearer)."""
    for (kind, model), r in med.items():
        print(f"{engine:7s} {mode:8s} {kind:8s} {model:9s} {r:.3g} variant-steps/s")
    for kind in sorted({k for k, _ in med}):
        ratio = med[kind, "ideal"] / med[kind, "dc_motor"]
        print(f"{engine:7s} {mode:8s} {kind:8s} step cost dc_motor / ideal: {ratio:.2f}")
    if mode == "3d":
        for model in ("ideal", "dc_motor"):
            ratio = med["ramp", model] / med["raibert", model]
            print(f"{engine:7s} {mode:8s} {model:9s} step cost raibert / ramp: {ratio:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=["vertical", "3d", "both"], default="both")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--timestep", type=float, default=0.0005)
    ap.add_argument("--repeats", type=int, default=3, help="interleaved timed rounds; the median is kept")
    args = ap.parse_args()
    runtime.configure()
    designs = random_designs(args.batch, 0, AROUND_THESIS)
    print(f"batch {args.batch}, {args.duration:g} s at {args.timestep:g} s, median of {args.repeats}")
    modes = ["vertical", "3d"] if args.mode == "both" else [args.mode]
    for mode in modes:
        engines = ("mjx", "thesis") if mode == "vertical" else ("mjx",)
        for engine in engines:
            report(engine, mode, bench_mode(engine, mode, designs, args))
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
