"""Rough run-time, memory and disk estimates for `hopsweep check`, per engine, from constants measured once.

The run-time constants (`ENGINES`) come from `python benchmarks/estimate_constants.py --engine mjx native
thesis`, which prints the entries below ready to paste: per engine the time per variant-step of a call
against its batch (a + b / batch: a call's fixed per-step cost is shared by its batch), the compile per
compiled shape from an empty and from a full compile cache, model building, the start-up and end-of-run
overhead of `hopsweep run`, and the DC motor's and the 3D mode's cost against the vertical ideal servo.
Measured on the 2-core development machine (2 XLA host devices, shared with other jobs: +-30%), thesis
robot designs, ramp control (raibert in 3D), float64, MJX at 2 iterations / 1 line-search step, 0.5 ms.
Other machines, solver settings, precisions and dry friction (the thesis engine's friction step is 5x
dearer) differ: the estimate is for planning, not a promise. benchmarks/bench_estimate.py compares it
with measured runs of the shipped configs (docs/performance.md).
"""

from __future__ import annotations

from dataclasses import dataclass

from design.search.space import DesignSpace
from mjx_model import params, timestep
from mjx_model.contract import EngineOptions
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design
from sweep import plan
from sweep.config import ConfigError, SweepConfig


@dataclass(frozen=True)
class EngineConstants:
    """One engine's run-time constants (vertical mode, ideal servo, unless a factor says otherwise)."""

    s_per_variant_step: tuple[float, float]
    """(a, b): seconds per variant-step of a compiled call of `batch` variants = a + b / batch."""
    compile_s: float
    """Compile per distinct (timestep, batch) shape with an empty compile cache (0: the engine has none)."""
    compile_warm_s: float
    """The same when the cache holds the function (a second run): loading it."""
    build_s: tuple[float, float]
    """(fixed, per variant): model building per call of `batch` variants = fixed + per variant x batch."""
    overhead_s: float
    """`hopsweep run`'s wall beyond its chunks: start-up, imports, config, manifest, end-of-run summary."""
    mode_factors: dict[str, tuple[float, float]]
    """Mode -> (time per variant-step, compile) against vertical; a mode missing here is not run."""
    actuator_factors: dict[str, tuple[float, float]]
    """Actuator model -> (time per variant-step, compile) against the ideal servo."""

    def s_per_step(self, batch: int) -> float:
        """Seconds per variant-step of a call of `batch` variants (vertical, ideal servo)."""
        a, b = self.s_per_variant_step
        return a + b / max(batch, 1)


ENGINES: dict[str, EngineConstants] = {
    # 2026-12-16, load 1.3, 3000 steps at 0.5 ms, per variant-step:
    # 2e-06 at batch 16, 7.7e-07 at batch 128, 7.9e-07 at batch 1024 s;
    # compile (first minus fastest later call) 8.4, 8.3, 8.2 s
    # at those batches, 0.5 s from a full cache; build 0.01, 0.02, 0.09 s
    "mjx": EngineConstants(
        s_per_variant_step=(6.98e-07, 1.95e-05),
        compile_s=8.3,
        compile_warm_s=0.5,
        build_s=(0.0122, 7.77e-05),
        overhead_s=2.5,
        mode_factors={"vertical": (1.0, 1.0), "3d": (7.28, 1.48)},  # 3d at batch 64
        actuator_factors={"ideal": (1.0, 1.0), "dc_motor": (1.0, 0.998)},
    ),
    # 2026-12-16, load 1.2, 2000 steps at 0.5 ms, per variant-step:
    # 2.6e-05 at batch 16, 6.5e-06 at batch 128, 3.1e-06 at batch 1024 s;
    # compile (first minus fastest later call) 0.2, 0.3, 1.0 s
    # at those batches, 0.1 s from a full cache; build 0.01, 0.05, 0.33 s
    "native": EngineConstants(
        s_per_variant_step=(2.85e-06, 0.000388),
        compile_s=0.0,
        compile_warm_s=0.0,
        build_s=(0.00371, 0.000336),
        overhead_s=3.7,
        mode_factors={"vertical": (1.0, 1.0), "3d": (2.74, 1.0)},  # 3d at batch 64
        actuator_factors={"ideal": (1.0, 1.0), "dc_motor": (1.17, 1.0)},
    ),
    # 2026-12-16, load 1.3, 6000 steps at 0.5 ms, per variant-step:
    # 2.7e-07 at batch 16, 7.1e-08 at batch 128, 4.5e-08 at batch 1024 s;
    # compile (first minus fastest later call) 1.5, 2.0, 1.8 s
    # at those batches, 0.3 s from a full cache; build 0.00, 0.00, 0.00 s
    "thesis": EngineConstants(
        s_per_variant_step=(4.15e-08, 3.63e-06),
        compile_s=1.8,
        compile_warm_s=0.3,
        build_s=(0.0, 0.0),
        overhead_s=2.5,
        mode_factors={"vertical": (1.0, 1.0)},
        actuator_factors={"ideal": (1.0, 1.0), "dc_motor": (1.15, 1.25)},
    ),
}
"""Engine name (mjx_model.engines) -> its constants, as benchmarks/estimate_constants.py prints them."""
BASE_RSS_B = 0.516e9
"""Peak resident memory of a process that imported and compiled the MJX engine at batch 16
(estimate_constants.py; about 0.9e9 before XLA's direct emitters)."""
RSS_PER_VARIANT_B = 3.1e4
"""Extra peak memory per variant of a chunk: (0.547 GB - 0.516 GB) / (1024 - 16) variants
(bench_memory.py: 23-24 kB from 256 to 4096 variants)."""
END_READ_B_PER_ROW = 2.2e3
"""Peak memory per row of the end-of-run summary, which reads every row (results.dataset.read_run) and
copies the feasible ones: 1.2 kB measured at 50,000 rows with 67% feasible (66 columns, 530 B of them the
frame itself); 2.2 kB was measured at 1M rows (2.2 GB), kept as the bound."""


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

    Returns:
      Estimate: the engine's overhead_s, plus per distinct compiled (step, batch) shape its compile_s
      (compile_warm_s for run_cached_s), plus per engine call (design.search.scenarios' batches, the timestep
      ladder's calls under auto_timestep, mjx_model.timestep.plan) its model building and its variants x
      steps x s_per_step(batch) x the mode's and actuator's factors; BASE_RSS_B plus the larger of one
      chunk's variants x RSS_PER_VARIANT_B and the end-of-run summary's read of every row
      (END_READ_B_PER_ROW); parquet at 8 bytes per value before compression.

    Raises:
      ValueError: the engine does not run options.mode (the thesis engine is vertical only).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r} is not allowed: one of {', '.join(ENGINES)}")
    c = ENGINES[engine]
    if options.mode not in c.mode_factors:
        raise ValueError(
            f"mode = {options.mode!r} is not allowed for engine {engine!r}: only {', '.join(c.mode_factors)}"
        )
    mode_step, mode_compile = c.mode_factors[options.mode]
    motor_step, motor_compile = c.actuator_factors[options.actuator_model]
    step_factor, compile_factor = mode_step * motor_step, mode_compile * motor_compile
    calls = engine_calls(sp, options, scenarios, max_batch)
    shapes = len({(dt, n) for dt, n, _ in calls})
    sim_s = sum(
        count
        * (
            n * round(options.duration_s / dt) * c.s_per_step(n) * step_factor
            + c.build_s[0]
            + c.build_s[1] * n
        )
        for dt, n, count in calls
    )
    compile_s, compile_warm_s = (shapes * compile_factor * x for x in (c.compile_s, c.compile_warm_s))
    n_columns = 3 + len(Design.field_names()) + len(METRIC_NAMES) + len(params.derived(Design()))
    n_columns += n_constraints + 1
    engine_b, summary_b = sp.chunk_size * scenarios * RSS_PER_VARIANT_B, sp.n_variants * END_READ_B_PER_ROW
    batches = sorted({n for _, n, _ in calls})
    rates = ", ".join(_us(c.s_per_step(n) * step_factor) for n in batches)
    compiled = (
        f"{compile_s:.0f} s compile ({compile_warm_s:.0f} s from the cache) for {shapes} compiled "
        f"shape{'s' if shapes > 1 else ''}"
        if c.compile_s
        else "no compile"
    )
    return Estimate(
        run_s=c.overhead_s + compile_s + sim_s,
        run_cached_s=c.overhead_s + compile_warm_s + sim_s,
        memory_bytes=BASE_RSS_B + max(engine_b, summary_b),
        memory_basis="the engine's chunk" if engine_b >= summary_b else "the summary reads every row",
        disk_bytes=sp.n_variants * n_columns * 8.0 * (1 if scenarios == 1 else scenarios + 2),
        basis=f"rough: {c.overhead_s:.0f} s start-up + {compiled} + {sim_s:.0f} s simulating at "
        f"{rates} us per variant-step (batch {', '.join(map(str, batches))}), measured for the "
        f"{engine} engine, {options.mode} mode ({options.actuator_model}) on a 2-core CPU; "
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
        est = estimate(p.space, p.options, len(p.constraints), n_scenarios, p.engine, p.chunk_size)
    except ValueError as e:
        raise ConfigError([f"{cfg.where(('engine',))}: {e}"]) from None
    return p.space, est


def engine_calls(
    sp: DesignSpace, options: EngineOptions, scenarios: int = 1, max_batch: int | None = None
) -> list[tuple[float, int, int]]:
    """(timestep, batch, how many such calls) of every engine call of the run, chunks padded.

    A chunk is chunk_size x scenarios variants; with scenarios over max_batch, k = ceil(that / max_batch)
    batches of max_batch each (design.search.scenarios pads them to one shape). Under auto_timestep each batch
    takes the ladder's calls (mjx_model.timestep.plan of the chunk's designs, the scenarios' own changes
    to a design's step not counted): a step's share of the batch, padded to a power of two when the
    batch takes several steps, as the engines pad them.
    """
    total = sp.chunk_size * scenarios
    k = -(-total // max_batch) if scenarios > 1 and max_batch is not None and total > max_batch else 1
    batch = total if k == 1 else max_batch
    if not options.auto_timestep:
        return [(options.timestep_s, batch, sp.n_chunks * k)]
    counts: dict[tuple[float, int], int] = {}
    for i in range(sp.n_chunks):
        plan = timestep.plan(sp.chunk(i).designs, options)
        for dt, rows in plan:
            n = batch if len(plan) == 1 else timestep.padded_size(-(-len(rows) * scenarios // k))
            counts[(dt, n)] = counts.get((dt, n), 0) + k
    return [(dt, n, count) for (dt, n), count in counts.items()]
