"""The engine contract: what every engine takes (designs, controller, EngineOptions) and returns (SimResult).

This module imports no engine and no MuJoCo, so configs, results tables and reports can name engine
options and results without loading MJX. An engine is any callable of the `Engine` shape; the registry
in `mjx_model.engines` names them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from mjx_model.controller import Controller
from mjx_model.mjcf import MODES, Mode, check_actuator_model
from mjx_model.params import Design

PRECISIONS: tuple[str, ...] = ("float64", "float32")
MAX_TIMESTEP_S = 0.005
"""The coarsest step any engine accepts: at 5 ms the ground spring of the default design is unresolved."""


@dataclass(frozen=True)
class EngineOptions:
    """How long and how finely to simulate, and the MJX solver settings.

    Solver defaults from benchmarks/bench_engine.py: 2 Newton iterations with 1 line-search step agree
    with native MuJoCo at its own defaults (100/50) to 1e-14 on this model; 1 iteration runs about 2x
    faster but is 0.3% off in apex and stance time. `precision="float32"` rounds the model and the designs
    to float32; MJX's data stays float64 under x64, so the step is no faster in 3D (docs/performance.md).
    """

    mode: Mode = "vertical"
    duration_s: float = 3.0
    timestep_s: float = 0.0005
    iterations: int = 2
    ls_iterations: int = 1
    precision: str = "float64"
    auto_timestep: bool = False
    """Run each design at the largest step of the ladder timestep_s / 2^k that resolves its fastest mode
    (mjx_model.timestep); timestep_s is then the top of the ladder."""
    actuator_model: str = "ideal"
    """`ideal` (the constant-speed servo) or `dc_motor` (mjx_model.motor; in 3D one per screw). The library
    keeps the old servo as its default; configs default to dc_motor (sweep.config)."""

    def __post_init__(self):
        check_actuator_model(self.actuator_model, self.mode)
        if self.mode not in MODES:
            raise ValueError(f"mode = {self.mode!r} is not allowed: one of {', '.join(MODES)}")
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise ValueError(f"duration_s = {self.duration_s!r} is not allowed: a time > 0")
        if not (0 < self.timestep_s <= MAX_TIMESTEP_S):
            raise ValueError(
                f"timestep_s = {self.timestep_s!r} is not allowed: 0 < timestep_s <= {MAX_TIMESTEP_S}"
            )
        if self.timestep_s > self.duration_s:
            raise ValueError(
                f"timestep_s = {self.timestep_s!r} is not allowed: at most duration_s = {self.duration_s!r}"
            )
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision = {self.precision!r} is not allowed: one of {', '.join(PRECISIONS)}")
        if self.iterations < 1 or self.ls_iterations < 1:
            raise ValueError("iterations and ls_iterations must be >= 1")

    @property
    def n_steps(self) -> int:
        """Steps per variant: duration over timestep, rounded (at the ladder's top step when auto)."""
        return int(round(self.duration_s / self.timestep_s))


@dataclass
class SimResult:
    """Per-variant metrics (METRIC_NAMES -> (n,)) and per-hop records (-> (n, MAX_HOPS))."""

    metrics: dict[str, np.ndarray]
    hops: dict[str, np.ndarray]
    timings_s: dict[str, float] = field(default_factory=dict)
    """build_s (model building), compile_s (XLA compilation in this call, 0 when cached), run_s."""
    timestep_s: np.ndarray | None = None
    """(n,) the step each variant ran at (mjx_model.timestep); None: EngineOptions.timestep_s for all."""


def gather(n: int, parts: list[tuple[np.ndarray, SimResult]]) -> SimResult:
    """One result for n variants from engine calls on parts of the batch: each (rows, result) puts the
    result's first len(rows) variants (the rest is padding) at `rows`; timings add up, and each variant's
    step is kept when every part reports it."""
    metrics: dict[str, np.ndarray] = {}
    hops: dict[str, np.ndarray] = {}
    timings: dict[str, float] = {}
    steps = np.empty(n) if all(r.timestep_s is not None for _, r in parts) else None
    for rows, res in parts:
        for out, part in ((metrics, res.metrics), (hops, res.hops)):
            for k, v in part.items():
                v = np.asarray(v)
                if k not in out:
                    out[k] = np.empty((n,) + v.shape[1:], dtype=v.dtype)
                out[k][rows] = v[: len(rows)]
        for k, v in res.timings_s.items():
            timings[k] = timings.get(k, 0.0) + float(v)
        if steps is not None:
            steps[rows] = np.asarray(res.timestep_s)[: len(rows)]
    return SimResult(metrics=metrics, hops=hops, timings_s=timings, timestep_s=steps)


class Engine(Protocol):
    """An engine: a batch of designs, one controller and the options -> every variant's metrics."""

    def __call__(self, designs: Design, controller: Controller, options: EngineOptions) -> SimResult: ...


def in_calls(
    engine: Engine, designs: Design, controller: Controller, options: EngineOptions, size: int
) -> SimResult:
    """The engine's result for `designs` from calls of exactly `size` variants each, the last padded with
    copies of the last design: every call has one shape, so one compiled program serves them all."""
    n = len(designs)
    cols = designs.columns()
    parts = []
    for start in range(0, n, size):
        rows = np.arange(start, min(start + size, n))
        take = np.minimum(np.arange(start, start + size), n - 1)
        parts.append((rows, engine(Design(**{f: v[take] for f, v in cols.items()}), controller, options)))
    return gather(n, parts)
