"""What each step runs, counted rather than timed: XLA's optimised program of the MJX rollout per case.

On a shared CPU a 5 % change in step cost hides in the noise; the number of kernels a step launches does
not. Per (mode, controller, actuator model) this compiles the engine's rollout on one device for `--batch`
variants and counts the instructions of the scan's step body (the largest computation that is not a
fusion's inside): each fusion, dot, gather, select or library call there is one kernel per step. The
module-wide LAPACK calls and XLA's cost analysis are printed beside them.

    python benchmarks/count_kernels.py --mode 3d --batch 128
"""

from __future__ import annotations

import argparse
import collections
import re
import time

from mjx_model import runtime

TRIVIAL = {"parameter", "get-tuple-element", "tuple", "constant", "bitcast"}
"""Instructions that launch no kernel."""
SHOWN = ("fusion", "dot", "gather", "select", "copy", "custom-call")
CASES = ["ramp:ideal", "ramp:dc_motor", "raibert:ideal", "raibert:dc_motor"]
"""controller:actuator model cases, as benchmarks/bench_motor.py times them."""


def step_body(hlo: str) -> collections.Counter:
    """Instruction counts of the largest non-fused computation of an optimised HLO module's text."""
    computations = re.split(r"\n(?=\S)", hlo)
    bodies = [c for c in computations if "fused" not in c.split("\n", 1)[0] and "{" in c.split("\n", 1)[0]]
    body = max(bodies, key=len)
    return collections.Counter(m.group(1) for m in re.finditer(r"= \S+ ([\w\-]+)\(", body))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=["vertical", "3d"], default="3d")
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--cases", nargs="+", default=CASES)
    args = ap.parse_args()
    runtime.configure(1)

    import jax
    import jax.numpy as jnp

    from mjx_model import engine
    from mjx_model.contract import EngineOptions
    from mjx_model.controller import Controller
    from mjx_model.draws import AROUND_THESIS, random_designs
    from mjx_model.mjcf import friction_key
    from mjx_model.variants import batch_model

    designs = random_designs(args.batch, 0, AROUND_THESIS).validated()
    dz = jax.tree.map(jnp.asarray, designs)
    dt = 0.0005
    print(f"# count_kernels: {args.mode}, {args.batch} variants, one device")
    print("| controller | actuator | step-body ops | " + " | ".join(SHOWN) + " | LAPACK calls | compile s |")
    print("| --- " * (5 + len(SHOWN)) + "|")
    for case in args.cases:
        kind, model = case.split(":")
        opts = EngineOptions(mode=args.mode, duration_s=32 * dt, timestep_s=dt, actuator_model=model)
        st = engine.model_indices(args.mode, dt, friction_key(designs), engine.reduced(args.mode))
        mx, in_axes = batch_model(
            designs, args.mode, dt, opts.iterations, opts.ls_iterations, model, st.copies > 1
        )
        fn = engine._rollout(st, Controller(kind), opts.n_steps, dt, model == "dc_motor", in_axes)
        t0 = time.perf_counter()
        hlo = jax.jit(fn, compiler_options=engine.XLA_OPTIONS).lower(mx, dz).compile().as_text()
        seconds = time.perf_counter() - t0
        ops = step_body(hlo)
        total = sum(n for op, n in ops.items() if op not in TRIVIAL)
        lapack = hlo.count('custom_call_target="lapack_')
        shown = " | ".join(str(ops[op]) for op in SHOWN)
        print(f"| {kind} | {model} | {total} | {shown} | {lapack} | {seconds:.0f} |", flush=True)


if __name__ == "__main__":
    main()
