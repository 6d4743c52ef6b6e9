"""Rough run-time, memory and disk estimates for `hopsweep check`, per engine, from constants measured once.

The run-time constants (`ENGINES`) come from `python benchmarks/estimate_constants.py --engine mjx native
thesis`, which prints the entries below ready to paste: per engine and per case (mode x actuator model, each
its own: the DC motor and the 3D mode do not cost the same share at every batch) the time per variant-step
of a call at each measured batch (joined as a + b / batch between neighbours: a call's fixed per-step cost
is shared by its batch) and the compile per compiled shape from an empty compile cache; the compile from a
full cache, model building, the start-up and end-of-run overhead of `hopsweep run`, and what the other
controller kinds cost (`--controllers`). The end-of-run step check (sweep.step_check) is counted as the
calls it makes, its reported designs as the expected Pareto front (expected_front). Measured on the
2-core development machine (2 XLA host devices), thesis robot designs, ramp control (raibert in 3D),
float64, MJX at 2 iterations / 1 line-search step, 0.5 ms. Other machines, solver settings, precisions
and dry friction (the thesis engine's friction step is 5x dearer) differ: the estimate is for planning,
not a promise.
benchmarks/bench_estimate.py compares it with measured runs (docs/performance.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from design.search.space import DesignSpace
from design.settings import StepCheckSpec
from mjx_model import params, timestep
from mjx_model.contract import EngineOptions
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design
from sweep import plan
from sweep import step_check as check_run
from sweep.config import ConfigError, SweepConfig

CONSTANTS_KIND: dict[str, str] = {"vertical": "ramp", "3d": "raibert"}
"""Mode -> the controller kind its constants are measured with (EngineConstants.controllers prices the
others)."""


@dataclass(frozen=True)
class ControllerCost:
    """What a controller kind costs against the mode's CONSTANTS_KIND, on one engine."""

    compile_x: float = 1.0
    """Compile per compiled shape, as a multiple."""
    load_x: float = 1.0
    """The same from a full compile cache."""
    step_x: float = 1.0
    """Time per variant-step, as a multiple."""
    first_call_s: float = 0.0
    """Seconds added to the first call of each batch size, cache or not: work outside a compiled engine's
    program (the native engine traces the min_energy profiles' JAX function, whatever the step, in every
    process)."""


def case(mode: str, actuator_model: str) -> str:
    """The key of a (mode, actuator model) case in EngineConstants' tables: "mode:actuator_model"."""
    return f"{mode}:{actuator_model}"


@dataclass(frozen=True)
class EngineConstants:
    """One engine's run-time constants, per case (`case(mode, actuator_model)`): each case costs its own."""

    s_per_variant_step: dict[str, tuple[tuple[int, float], ...]]
    """Case -> ((batch, seconds per variant-step of a compiled call of that batch), ...), batches rising, at
    least two; a case missing here is not run by the engine."""
    compile_s: dict[str, float]
    """Case -> compile per distinct (timestep, batch) shape with an empty compile cache (0: none)."""
    compile_warm_s: dict[str, float]
    """Case -> the same when the cache holds the function (a second run): loading it (a 3D program, the
    larger, loads slower)."""
    build_s: tuple[float, float]
    """(fixed, per variant): model building per call of `batch` variants = fixed + per variant x batch."""
    overhead_s: float
    """`hopsweep run`'s wall beyond its chunks: start-up, imports, config, manifest, end-of-run summary."""
    controllers: dict[str, ControllerCost] = field(default_factory=dict)
    """"mode:kind" -> what that controller kind costs against the one the cases were measured with
    (CONSTANTS_KIND), from benchmarks/estimate_constants.py --controllers: only the kinds that two runs put
    more than 20 % off on the same side (a second's load varies by a third); any other costs the same."""

    def controller(self, mode: str, kind: str) -> ControllerCost:
        """What controller `kind` costs in `mode` (see controllers)."""
        return self.controllers.get(f"{mode}:{kind}", ControllerCost())

    def s_per_step(self, batch: int, mode: str = "vertical", actuator_model: str = "ideal") -> float:
        """Seconds per variant-step of a call of `batch` variants of one case: the measured points joined by
        straight lines in 1 / batch (a + b / batch between neighbours), the two smallest batches' line below
        them (a per-step fixed cost that fewer variants share), the largest batch's rate above it (where a
        bigger batch shares nothing more and its memory traffic grows: a fit of a + b / batch through every
        point would sit below the largest batches, the ones a long run takes)."""
        points = self.s_per_variant_step[case(mode, actuator_model)]
        x = 1.0 / max(batch, 1)
        (b0, y0), (b1, y1) = points[0], points[1]
        if batch < b0:
            slope = max((y0 - y1) / (1.0 / b0 - 1.0 / b1), 0.0)
            return y0 + slope * (x - 1.0 / b0)
        inverse = [1.0 / b for b, _ in reversed(points)]
        return float(np.interp(x, inverse, [y for _, y in reversed(points)]))

    def runs(self, mode: str, actuator_model: str = "ideal") -> bool:
        """Whether the engine runs this case (and has constants for it)."""
        return case(mode, actuator_model) in self.s_per_variant_step


ENGINES: dict[str, EngineConstants] = {
    # 2026-12-25, at 0.5 ms, compile (s) per case, the 3D cases on the solver by Woodbury's identity
    # (mjx_model.newton), two runs of `--cases`: the vertical cases at load 0.2-1.4 (a quiet hour), the 3D
    # cases at load 1.6-1.8:
    # vertical:ideal (3000 steps): compile 10.0, 11.5, 11.1, 11.4
    # vertical:dc_motor (3000 steps): compile 9.1, 10.1, 13.5, 14.6
    # 3d:ideal (2000 steps): compile 17.1, 19.3, 19.3, 19.7
    # 3d:dc_motor (2000 steps): compile 17.0, 18.6, 17.5, 21.0
    # build 0.01, 0.01, 0.02, 0.03 s; the start-up and end-of-run overhead 1.7 s in both runs. From a full
    # cache, each case's first call's compile counter at batch 1024 (`--batches 16 1024 --calls 2`, load
    # 0.8-1.6): 1.0, 1.0, 1.3 and 1.5 s
    "mjx": EngineConstants(
        s_per_variant_step={
            "vertical:ideal": ((16, 1.62e-06), (128, 7.53e-07), (1024, 6.39e-07), (4096, 5.62e-07)),
            "vertical:dc_motor": ((16, 1.96e-06), (128, 9.25e-07), (1024, 5.83e-07), (4096, 5.99e-07)),
            "3d:ideal": ((16, 8.03e-06), (128, 3.78e-06), (1024, 4.26e-06), (4096, 5.04e-06)),
            "3d:dc_motor": ((16, 7.95e-06), (128, 5.05e-06), (1024, 5.01e-06), (4096, 5.45e-06)),
        },
        compile_s={"vertical:ideal": 11.2, "vertical:dc_motor": 11.8, "3d:ideal": 19.3, "3d:dc_motor": 18.0},
        compile_warm_s={"vertical:ideal": 1.0, "vertical:dc_motor": 1.0, "3d:ideal": 1.3, "3d:dc_motor": 1.5},
        build_s=(0.0116, 5.21e-06),
        overhead_s=1.7,  # the step check's wall apart (its calls are counted)
        # `--controllers 128`, two runs (2026-12-25, load 0.8-1.3): no kind outside the runs' spread
        # (0.58-1.61 of ramp's or raibert's compile, load and step in one run, 0.90-1.35 in the other)
    ),
    # 2026-12-25, load 0.7-1.3, at 0.5 ms (batches 1-1024, 2 calls each; the batch stepped with each design's
    # fields expanded), compile (s) per case (the native engine compiles nothing: its 'compile' is the
    # first call's noise):
    # vertical:ideal (2000 steps): compile -0.1, 0.1, 0.3, 0.6
    # vertical:dc_motor (2000 steps): compile -0.1, 0.1, 0.6, -0.1
    # 3d:ideal (2000 steps): compile -0.7, -0.2, -0.4, 0.5
    # 3d:dc_motor (2000 steps): compile -0.0, -0.0, 0.4, -1.1
    # build 0.00, 0.00, 0.01, 0.01 s
    "native": EngineConstants(
        s_per_variant_step={
            "vertical:ideal": ((1, 0.000443), (16, 3.51e-05), (128, 6.45e-06), (1024, 4.47e-06)),
            "vertical:dc_motor": ((1, 0.000602), (16, 3.11e-05), (128, 7.22e-06), (1024, 5.65e-06)),
            "3d:ideal": ((1, 0.00142), (16, 8.54e-05), (128, 2.63e-05), (1024, 8.96e-06)),
            "3d:dc_motor": ((1, 0.00107), (16, 8.66e-05), (128, 2.05e-05), (1024, 1.2e-05)),
        },
        compile_s={"vertical:ideal": 0.0, "vertical:dc_motor": 0.0, "3d:ideal": 0.0, "3d:dc_motor": 0.0},
        compile_warm_s={"vertical:ideal": 0.0, "vertical:dc_motor": 0.0, "3d:ideal": 0.0, "3d:dc_motor": 0.0},
        build_s=(0.00341, 1.1e-05),
        overhead_s=1.8,  # the step check's wall apart
        # `--controllers 128`, two runs (2026-12-25, load 0.8-1.3): in 3D the kinds other than raibert step
        # at 0.63 and 0.48 (ramp), 0.61 and 0.44 (energy), 0.65 and 0.65 (none) of its time (raibert's foot
        # placement is numpy per step here); min_energy 2.91 and 2.46 s where ramp takes 1.85-1.87 s (the
        # constants' and the second run's; the first run's 3.19 s was disturbed), and its profiles' JAX
        # function traced in each process, 2.7-3.3 s (batch 3); every other vertical kind within 0.58-1.15
        # of ramp in one run or the other
        controllers={
            "vertical:min_energy": ControllerCost(step_x=1.32, first_call_s=3.0),
            "3d:ramp": ControllerCost(step_x=0.56),
            "3d:energy": ControllerCost(step_x=0.53),
            "3d:none": ControllerCost(step_x=0.65),
        },
    ),
    # 2026-12-25, load 0.5-1.3, at 0.5 ms (batches 1-4096), compile (s) per case:
    # vertical:ideal (6000 steps): compile 3.1, 3.1, 2.7, 3.0, 3.4; 0.4 s from a full cache
    # vertical:dc_motor (6000 steps): compile 4.0, 3.0, 3.3, 3.7, 5.1; 0.3 s from a full cache
    # build 0.00, 0.00, 0.00, 0.00, 0.00 s
    "thesis": EngineConstants(
        s_per_variant_step={
            "vertical:ideal": (
                (1, 1.12e-05),
                (16, 4.2e-07),
                (128, 1.03e-07),
                (1024, 3.68e-08),
                (4096, 3.36e-08),
            ),
            "vertical:dc_motor": (
                (1, 1.86e-05),
                (16, 3.97e-07),
                (128, 1.12e-07),
                (1024, 5.33e-08),
                (4096, 4.87e-08),
            ),
        },
        compile_s={"vertical:ideal": 3.1, "vertical:dc_motor": 3.7},
        compile_warm_s={"vertical:ideal": 0.4, "vertical:dc_motor": 0.3},
        build_s=(0.0, 0.0),
        # the step check's wall apart: 1.68-2.33 s in four runs at load 0.9-1.0 (2.9 s in one at 1.3)
        overhead_s=1.8,
        # `--controllers 128`, two runs (2026-12-25, load 0.8-1.3): compile 2.28 and 2.28, load 2.23 and
        # 2.24, step 1.49 and 1.25; every other kind within 0.63-1.39 of ramp in one run or the other
        controllers={"vertical:min_energy": ControllerCost(compile_x=2.28, load_x=2.24, step_x=1.37)},
    ),
}
"""Engine name (mjx_model.engines) -> its constants, as benchmarks/estimate_constants.py prints them."""
BASE_RSS_B: dict[str, float] = {"vertical": 0.62e9, "3d": 0.75e9}
"""Mode -> peak resident memory of a `hopsweep run` of 16 variants from an empty compile cache: the CLI's
imports (pandas and pyarrow alone 0.11e9), JAX, and one compile (0.07e9 of it: 0.55e9 from a full cache).
The 3D model compiles to more (bench_memory.py: 0.128 GiB more than vertical at 256 variants)."""
RSS_PER_VARIANT_B: dict[str, float] = {
    "vertical:ideal": 2.36e4,
    "vertical:dc_motor": 2.49e4,
    "3d:ideal": 6.11e4,
    "3d:dc_motor": 5.99e4,
}
"""Case -> extra peak memory per variant of a chunk: bench_memory.py's slope from 256 to 4096 variants."""
END_READ_B_PER_VALUE = 19.4
"""Peak memory per value (row x column) of the end-of-run summary's read of every row (results.dataset.
read_run): 0.240e9 for 100,000 rows x 124 columns; the frame itself is 8 of the 19.4 bytes."""
FEASIBLE_COPY_SHARE = 0.5
"""The summary copies the feasible rows (results.constraints.summarise): their share is unknown before the
run, so half is counted (0 to 100 % feasible is then -11 % to +12 % of a 100,000-row run's peak)."""
CHECK_COMPILE_B = 0.064e9
"""What the step check's compile of its own shape (half the step, 256 rows) adds to the peak after the
chunks, when the summary's rows are in memory."""


@dataclass(frozen=True)
class Estimate:
    """Rough run time (empty and full compile cache), peak memory and parquet size, with the basis."""

    run_s: float
    """With an empty compile cache (a first run): every compiled shape compiles."""
    memory_bytes: float
    disk_bytes: float
    basis: str
    memory_basis: str = ""
    """What sets the memory peak: the engine's chunk or the end-of-run read of every row."""
    run_cached_s: float | None = None
    """With the compile cache holding the run's functions (a second run of the same config)."""


def estimate(
    sp: DesignSpace,
    options: EngineOptions,
    n_constraints: int,
    scenarios: int = 1,
    engine: str = "mjx",
    max_batch: int | None = None,
    check: StepCheckSpec | None = None,
    controller: str | None = None,
    n_objectives: int = 0,
) -> Estimate:
    """Estimate a run of `sp` on `engine` without simulating.

    Args:
      sp: the design space (chunks are simulated padded to the chunk size).
      options: the run's mode, actuator model, duration and timestep.
      n_constraints: constraints (one margin column each).
      scenarios: scenarios per design (design.search.scenarios): each is one more simulation of every design,
        and its per-scenario row is written beside the robust one.
      engine: the run's engine, a key of ENGINES.
      max_batch: with scenarios, the most variants per engine call (the config's chunk_size).
      check: the run's step check (None: off), whose re-simulations at half the step are counted.
      controller: the run's controller kind (None: the mode's CONSTANTS_KIND).
      n_objectives: the run's objectives (how many designs it reports, step_check_calls).

    Returns:
      Estimate: the engine's overhead_s, plus per distinct compiled (step, batch) shape its compile_s
      (compile_warm_s for run_cached_s), plus per engine call (design.search.scenarios' batches, the timestep
      ladder's calls under auto_timestep, mjx_model.timestep.plan, the step check's calls) its model building
      and its variants x steps x s_per_step(batch) of the run's case; the mode's BASE_RSS_B plus the larger of
      one chunk's variants x RSS_PER_VARIANT_B of the case and the end-of-run summary (its read of every
      row and copy of the feasible ones, END_READ_B_PER_VALUE and FEASIBLE_COPY_SHARE, and the step check's
      compile, CHECK_COMPILE_B); parquet at 8 bytes per value before compression. The compiles and the
      steps are priced by the controller's cost (EngineConstants.controllers).

    Raises:
      ValueError: the engine does not run options.mode (the thesis engine is vertical only).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r} is not allowed: one of {', '.join(ENGINES)}")
    c = ENGINES[engine]
    if not c.runs(options.mode, options.actuator_model):
        modes = sorted({k.split(":")[0] for k in c.s_per_variant_step})
        raise ValueError(
            f"mode = {options.mode!r} is not allowed for engine {engine!r}: only {', '.join(modes)}"
        )
    key = case(options.mode, options.actuator_model)
    kind = controller or CONSTANTS_KIND[options.mode]
    cost = c.controller(options.mode, kind)
    ladder = _ladder(sp, options)
    calls = engine_calls(sp, options, scenarios, max_batch, ladder)
    checked = step_check_calls(
        sp, options, check, scenarios, pad=c.compile_s[key] > 0, ladder=ladder, n_objectives=n_objectives
    )
    every = calls + checked
    shapes = len({(dt, n) for dt, n, _ in every})

    def rate(n: int) -> float:
        """Seconds per variant-step of a call of n variants under the run's controller."""
        return cost.step_x * c.s_per_step(n, options.mode, options.actuator_model)

    sim_s = sum(
        count * (n * round(options.duration_s / dt) * rate(n) + c.build_s[0] + c.build_s[1] * n)
        for dt, n, count in every
    )
    first_calls_s = len({n for _, n, _ in every}) * cost.first_call_s
    compile_s = shapes * c.compile_s[key] * cost.compile_x + first_calls_s
    compile_warm_s = shapes * c.compile_warm_s[key] * cost.load_x + first_calls_s
    n_columns = 3 + len(Design.field_names()) + len(METRIC_NAMES) + len(params.derived(Design()))
    n_columns += n_constraints + 1
    engine_b = sp.chunk_size * scenarios * RSS_PER_VARIANT_B[key]
    summary_b = sp.n_variants * n_columns * END_READ_B_PER_VALUE * (1 + FEASIBLE_COPY_SHARE)
    summary_b += CHECK_COMPILE_B if checked else 0.0
    batches = sorted({n for _, n, _ in calls})
    rates = ", ".join(_us(rate(n)) for n in batches)
    compiled = (
        f"{compile_s:.0f} s compile ({compile_warm_s:.0f} s from the cache) for {shapes} compiled "
        f"shape{'s' if shapes > 1 else ''}"
        if c.compile_s[key]
        else "no compile" + (f", {compile_s:.0f} s of first calls ({kind} control)" if compile_s else "")
    )
    rechecked = sum(n * count for _, n, count in checked)
    check_part = f", the step check's {rechecked} rows at half the step included" if checked else ""
    return Estimate(
        run_s=c.overhead_s + compile_s + sim_s,
        run_cached_s=c.overhead_s + compile_warm_s + sim_s,
        memory_bytes=BASE_RSS_B[options.mode] + max(engine_b, summary_b),
        memory_basis="the engine's chunk" if engine_b >= summary_b else "the summary reads every row",
        disk_bytes=sp.n_variants * n_columns * 8.0 * (1 if scenarios == 1 else scenarios + 2),
        basis=f"rough: {c.overhead_s:.0f} s start-up + {compiled} + {sim_s:.0f} s simulating at "
        f"{rates} us per variant-step (batch {', '.join(map(str, batches))}){check_part}, measured for the "
        f"{engine} engine, {options.mode} mode ({options.actuator_model}, {kind} control) on a 2-core CPU; "
        "see sweep/estimate.py",
    )


def _us(seconds: float) -> str:
    """Microseconds to two significant digits, without an exponent."""
    us = seconds * 1e6
    return f"{us:.2g}" if us < 100 else f"{us:.0f}"


def for_config(cfg: SweepConfig) -> tuple[DesignSpace, Estimate]:
    """The design space of `cfg` and the estimate of its run (what `hopsweep check` prints).

    Raises:
      ConfigError: the space is not valid, or the engine does not run the config's mode.
    """
    p = plan.build(cfg)
    n_scenarios = p.scenarios.n if p.scenarios is not None else 1
    try:
        est = estimate(
            p.space,
            p.options,
            len(p.constraints),
            scenarios=n_scenarios,
            engine=p.engine,
            max_batch=p.chunk_size,
            check=p.step_check,
            controller=p.controller.kind,
            n_objectives=len(p.objectives),
        )
    except ValueError as e:
        raise ConfigError([f"{cfg.where(('engine',))}: {e}"]) from None
    return p.space, est


def engine_calls(
    sp: DesignSpace,
    options: EngineOptions,
    scenarios: int = 1,
    max_batch: int | None = None,
    ladder: list[list[tuple[float, int]]] | None = None,
) -> list[tuple[float, int, int]]:
    """(timestep, batch, how many such calls) of every engine call of the run, chunks padded.

    A chunk is chunk_size x scenarios variants; with scenarios over max_batch, k = ceil(that / max_batch)
    batches of max_batch each (design.search.scenarios pads them to one shape). Under auto_timestep each batch
    takes the ladder's calls (mjx_model.timestep.plan of the chunk's designs, the scenarios' own changes
    to a design's step not counted): a step's share of the batch, padded to a power of two when the
    batch takes several steps, as the engines pad them. `ladder`: _ladder(sp, options), if already known.
    """
    total = sp.chunk_size * scenarios
    k = -(-total // max_batch) if scenarios > 1 and max_batch is not None and total > max_batch else 1
    batch = total if k == 1 else max_batch
    if not options.auto_timestep:
        return [(options.timestep_s, batch, sp.n_chunks * k)]
    counts: dict[tuple[float, int], int] = {}
    for steps in ladder if ladder is not None else _ladder(sp, options):
        for dt, rows in steps:
            n = batch if len(steps) == 1 else timestep.padded_size(-(-rows * scenarios // k))
            counts[(dt, n)] = counts.get((dt, n), 0) + k
    return [(dt, n, count) for (dt, n), count in counts.items()]


def _ladder(sp: DesignSpace, options: EngineOptions) -> list[list[tuple[float, int]]]:
    """Per chunk, (timestep, rows at it) of its designs under auto_timestep ([] when auto is off)."""
    if not options.auto_timestep:
        return []
    return [
        [(dt, len(rows)) for dt, rows in timestep.plan(sp.chunk(i).designs, options)]
        for i in range(sp.n_chunks)
    ]


def step_check_calls(
    sp: DesignSpace,
    options: EngineOptions,
    check: StepCheckSpec | None,
    scenarios: int = 1,
    pad: bool = True,
    ladder: list[list[tuple[float, int]]] | None = None,
    n_objectives: int = 0,
) -> list[tuple[float, int, int]]:
    """(timestep, batch, calls) of the step check (sweep.step_check): its rows at half their step.

    The rows: the whole run up to check.whole_up_to, else the reported designs (reported_designs, at most
    max_reported) and share x the run (at least min_rows).
    Under auto_timestep they are spread over the steps as the run's rows are. A run with scenarios
    re-checks each chosen design under every one of its scenarios. `pad`: calls padded to one size
    (sweep.step_check.run pads for a compiled engine)."""
    n = sp.n_variants
    if check is None or n == 0:
        return []
    reported = reported_designs(n, n_objectives, check.max_reported)
    designs = (
        n if n <= check.whole_up_to else min(n, reported + max(check.min_rows, math.ceil(check.share * n)))
    )
    rows = designs * scenarios
    per_step: dict[float, int] = {}
    for steps in (ladder if ladder is not None else _ladder(sp, options)) or [[(options.timestep_s, n)]]:
        for dt, k in steps:
            per_step[dt] = per_step.get(dt, 0) + k
    groups = {dt: max(1, round(rows * k / n)) for dt, k in per_step.items()}
    size = min(check_run.MAX_BATCH, timestep.padded_size(max(groups.values())))
    out = []
    for dt, k in groups.items():
        batch = size if pad else min(check_run.MAX_BATCH, k)
        out.append((0.5 * dt, batch, -(-k // batch)))
    return out


def reported_designs(n: int, n_objectives: int, cap: int) -> int:
    """How many of n designs a run is expected to report (the best by each objective, then the Pareto set),
    at most `cap`: known only after the run, so counted as expected_front rounded up. With no objectives
    every feasible design is reported: the cap is counted."""
    if n_objectives == 0 or n <= 1:
        return min(cap, n)
    return min(cap, math.ceil(expected_front(n, n_objectives)))


def expected_front(n: int, k: int) -> float:
    """The expected Pareto front of n designs whose k objectives are independent and continuous: 1 for one
    objective, the harmonic number H_n for two (6.5 of 360), M(n, k) = sum over i <= n of M(i, k - 1) / i
    for k (Bentley, Kung, Schkolnick and Thompson, 1978). Designs that trade one objective against another
    have a larger front, and only the feasible ones are on it."""
    front = np.ones(n)
    for _ in range(k - 1):
        front = np.cumsum(front / np.arange(1, n + 1))
    return float(front[-1])
