"""Whether a run's timestep resolves its designs, before and after it runs: the scan of a design space's
steps against its designs' fastest model rates (`check`'s timestep line, `run`'s and `check`'s warning),
and the warning on re-checked optimise answers that ran too coarse a step.

A design is too stiff for its step when its fastest model rate x timestep is above
mjx_model.timestep.MAX_RATE_DT (its rows then say timestep_too_coarse).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from design.search.space import DesignSpace
from mjx_model import timestep
from mjx_model.contract import EngineOptions
from mjx_model.mjcf import timestep_ratio
from mjx_model.timestep import MAX_RATE_DT


@dataclass(frozen=True)
class StepScan:
    """Per real row of a design space: its step, its fastest model rate x that step, and the step that
    resolves it."""

    options: EngineOptions
    steps_s: np.ndarray
    ratio: np.ndarray
    needed_s: np.ndarray

    @property
    def coarse(self) -> np.ndarray:
        """Which rows are too stiff for their step."""
        return self.ratio > MAX_RATE_DT


def scan(space: DesignSpace, options: EngineOptions) -> StepScan:
    """Every row's step, ratio and resolving step (the padding of the last chunk left out)."""
    parts = []
    for c in map(space.chunk, range(space.n_chunks)):
        steps = timestep.timesteps_s(c.designs, options)[: c.n_rows]
        rows = type(c.designs)(**{k: v[: c.n_rows] for k, v in c.designs.columns().items()})
        ratio = np.atleast_1d(timestep_ratio(rows, steps))
        parts.append((steps, ratio, timestep.resolving_timestep_s(rows, steps)))
    steps, ratio, needed = (np.concatenate(p) for p in zip(*parts, strict=True))
    return StepScan(options, steps, ratio, needed)


def warning(s: StepScan) -> str | None:
    """A warning naming timestep_s when some designs are too stiff for their step, and the step they need."""
    coarse, options = s.coarse, s.options
    if not coarse.any():
        return None
    what = "auto (the ladder's finest step)" if options.auto_timestep else f"{options.timestep_s:g}"
    return (
        f"warning: timestep_s = {what} is too coarse for {int(coarse.sum())} of {len(s.ratio)} designs "
        f"(fastest model rate x timestep above {MAX_RATE_DT}, column stiffest_mode_dt_ratio): they need "
        f"timestep_s <= {s.needed_s[coarse].min():.3g}"
        + ("" if options.auto_timestep else " (or timestep_s: auto)")
        + "; they may diverge or their energy books drift, and their rows say timestep_too_coarse"
    )


def line(s: StepScan) -> str:
    """The steps the run takes (under auto, how many designs at each) and how many are too stiff for it."""
    coarse = s.coarse
    head = ""
    if s.options.auto_timestep:
        values, counts = np.unique(s.steps_s, return_counts=True)
        each = ", ".join(f"{c} at {v:.3g} s" for v, c in zip(values[::-1], counts[::-1], strict=True))
        head = f"timestep_s: auto ({each}); "
    advice = (
        f"; {int(coarse.sum())} variants above {MAX_RATE_DT}: timestep_s <= {s.needed_s[coarse].min():.3g} "
        "resolves them"
        if coarse.any()
        else ""
    )
    return f"{head}fastest model rate x timestep: at most {s.ratio.max():.2f}{advice}"


def coarse_answer_warning(designs: pd.DataFrame) -> str | None:
    """A warning when re-checked designs are too stiff for their step (`timestep_too_coarse`): a light
    design the search reached may be the coarse step's answer, not the robot's."""
    if "timestep_too_coarse" not in designs or not designs["timestep_too_coarse"].astype(bool).any():
        return None
    coarse = designs[designs["timestep_too_coarse"].astype(bool)]
    steps = ", ".join(f"{t:g}" for t in sorted(set(coarse["timestep_s"])))
    return (
        f"warning: {len(coarse)} of {len(designs)} re-checked designs are too stiff for the step they ran at "
        f"(timestep_s {steps}; stiffest_mode_dt_ratio up to {coarse['stiffest_mode_dt_ratio'].max():.2f}, "
        f"above {MAX_RATE_DT}; their rows say timestep_too_coarse): their verdicts may be the coarse step's, "
        "not the robot's; optimise again with a finer timestep_s or timestep_s: auto"
    )
