"""Rough run-time, memory and disk estimates for `hopsweep check`, from constants measured once.

The constants come from benchmarks/estimate_constants.py (MJX engine, float64, vertical mode, ramp
controller, iterations 2 / ls_iterations 1, timestep 0.0005 s, 400 steps, batches 16, 128 and 1024) on the
2-core development machine (2 XLA host devices, shared with other jobs), 2026-12-12. Other machines, the
3d mode and other solver settings differ: the estimate is for planning, not a promise.
"""

from __future__ import annotations

from dataclasses import dataclass

from design.space import DesignSpace
from mjx_model import params, timestep
from mjx_model.contract import EngineOptions
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design

S_PER_VARIANT_STEP = 3.9e-6
"""Simulation time per variant per step at batch 1024 (8.6e-6 at batch 128, 2.2e-5 at batch 16)."""
COMPILE_S = 13.0
"""First call minus second call: 13.9, 12.7 and 12.7 s at batches 16, 128 and 1024 (no growth with the
batch; an earlier measurement that grew was taken while other jobs loaded the machine)."""
MODE_FACTORS = {"vertical": (1.0, 1.0), "3d": (1.0 / 0.35, 25.2 / 15.5)}
"""(time per variant-step, compile time) of each mode against the vertical constants above: 3D under
raibert ran at 0.35x vertical's variant-steps/s and compiled in 25.2 s against 15.5 s in one process
(benchmarks/bench_3d.py, batch 256, 2026-12-16)."""
ACTUATOR_FACTORS = {"ideal": (1.0, 1.0), "dc_motor": (4.72 / 4.41, 10.48 / 10.07)}
"""(time per variant-step, compile time) of each actuator model against the ideal servo's: the shipped
configs/pitch-problem.yaml (360 variants, 3 s) on a quiet machine, empty caches, run 4.72 s against
4.41 s and compile 10.5 s against 10.1 s (2026-12-16). benchmarks/bench_motor.py's short batch of 128
gives 0.60x the ideal servo's rate: the motor costs more where its step is a larger share of the work."""
BASE_RSS_B = 0.916e9
"""Peak resident memory of a process that imported and compiled the engine at batch 16."""
RSS_PER_VARIANT_B = 4.8e4
"""Extra peak memory per variant of a chunk: (0.964 GB - 0.916 GB) / (1024 - 16) variants."""
END_READ_B_PER_ROW = 2.2e3
"""Peak memory per row of the end-of-run summary, which reads every row (results.dataset.read_run) and
copies the feasible ones: 1.2 kB measured at 50,000 rows with 67% feasible (66 columns, 530 B of them the
frame itself); 2.2 kB is issue 10's measurement at 1M rows (2.2 GB), kept as the bound."""


@dataclass(frozen=True)
class Estimate:
    """Rough run time, peak memory and parquet size of a run, with the basis in words."""

    run_s: float
    memory_bytes: float
    disk_bytes: float
    basis: str
    memory_basis: str = ""
    """What sets the memory peak: the engine's chunk or the end-of-run read of every row."""


def estimate(sp: DesignSpace, options: EngineOptions, n_constraints: int, scenarios: int = 1) -> Estimate:
    """Estimate a run of `sp` without simulating.

    Args:
      sp: the design space (chunks are simulated padded to the chunk size).
      options: the run's duration and timestep.
      n_constraints: constraints (one margin column each).
      scenarios: scenarios per design (design.scenarios): each is one more simulation of every design,
        and its per-scenario row is written beside the robust one.

    Returns:
      Estimate: COMPILE_S per compiled (step, batch shape) plus padded variants x steps x
      S_PER_VARIANT_STEP (under auto_timestep each design's ladder step, mjx_model.timestep.plan);
      BASE_RSS_B plus the larger of one chunk's variants x RSS_PER_VARIANT_B and the end-of-run
      summary's read of every row (END_READ_B_PER_ROW); parquet at 8 bytes per value before compression.
    """
    variant_steps, shapes = _variant_steps(sp, options)
    variant_steps *= scenarios  # every design once per scenario (the ladder's step is the design's)
    n_columns = 3 + len(Design.field_names()) + len(METRIC_NAMES) + len(params.derived(Design()))
    n_columns += n_constraints + 1
    step_factor, compile_factor = MODE_FACTORS[options.mode]
    motor_step, motor_compile = ACTUATOR_FACTORS[options.actuator_model]
    step_factor, compile_factor = step_factor * motor_step, compile_factor * motor_compile
    compile_s = COMPILE_S * compile_factor * shapes
    s_per_step = S_PER_VARIANT_STEP * step_factor
    engine_b, summary_b = sp.chunk_size * scenarios * RSS_PER_VARIANT_B, sp.n_variants * END_READ_B_PER_ROW
    return Estimate(
        run_s=compile_s + variant_steps * s_per_step,
        memory_bytes=BASE_RSS_B + max(engine_b, summary_b),
        memory_basis="the engine's chunk" if engine_b >= summary_b else "the summary reads every row",
        disk_bytes=sp.n_variants * n_columns * 8.0 * (1 if scenarios == 1 else scenarios + 2),
        basis=f"rough: {compile_s:.0f} s compile ({shapes} compiled shape{'s' if shapes > 1 else ''}) + "
        f"{s_per_step * 1e6:.1f} us per variant-step, "
        f"measured for the MJX {options.mode} mode ({options.actuator_model}) on a 2-core CPU; "
        "see sweep/estimate.py",
    )


def _variant_steps(sp: DesignSpace, options: EngineOptions) -> tuple[float, int]:
    """(variant-steps simulated, distinct (step, batch shape) compiled) over every padded chunk."""
    if not options.auto_timestep:
        return float(sp.n_chunks * sp.chunk_size * options.n_steps), 1
    total, shapes = 0.0, set()
    for i in range(sp.n_chunks):
        calls = timestep.plan(sp.chunk(i).designs, options)
        for dt, rows in calls:
            size = len(rows) if len(calls) == 1 else timestep.padded_size(len(rows))
            total += size * round(options.duration_s / dt)
            shapes.add((dt, size))
    return total, len(shapes)
