"""Per-design timesteps: the largest step of a power-of-two ladder that resolves a design's
fastest mode (in 3D also no coarser than MAX_STEP_3D_S), and a batch run as one engine call per step (and
per dry-friction structure).

A design's step depends on the design alone (never on the others in its chunk), so its metrics do too.
The ladder keeps the number of distinct steps, and so of compiled functions, small: the top step is the
engine's `timestep_s`, each rung half the one above.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjx_model import mjcf
from mjx_model.contract import EngineOptions, SimResult, gather
from mjx_model.params import Design

MAX_RATE_DT = 0.5
"""Above this fastest-rate x timestep (mjcf.timestep_ratio) semi-implicit Euler no longer resolves a design:
measured on a passive 5 cm drop, a 0.1 kg foot at ratio 1.0 keeps 84.5% of its apex over 5 hops against
90.5% at ratio 0.5 or finer (0.05% apart), and above 2 it diverges."""
LADDER_RUNGS = 10
"""Rungs below the top step: 0.5 ms / 2^10 = 0.49 us resolves a 0.5 g foot on the default ground."""
MAX_STEP_3D_S = 0.00025
"""The coarsest step auto takes in 3D, whatever the stiffest mode allows: a 3D verdict (fall or hop, the
tilt) turns on the attitude and foot-placement loop, and on a seeded sample of raibert designs the share
whose verdict flips against a 16 times finer step is measured per step (docs/model/timestep.md)."""


def top_step_s(top_s: float, mode: str) -> float:
    """The coarsest rung auto may take in `mode`: top_s, in 3D no coarser than MAX_STEP_3D_S."""
    return top_s if mode == "vertical" else min(top_s, MAX_STEP_3D_S)


def ladder_timesteps_s(designs: Design, top_s: float, mode: str = "vertical") -> np.ndarray:
    """Each design's step: the largest top_s / 2^k (0 <= k <= LADDER_RUNGS) with timestep_ratio at most
    MAX_RATE_DT and, in 3D, at most MAX_STEP_3D_S, or the finest rung where none is (its row then says
    the step is too coarse)."""
    steps = np.full(len(designs), top_s * 0.5**LADDER_RUNGS)
    found = np.zeros(len(designs), dtype=bool)
    cap = top_step_s(top_s, mode)
    for k in range(LADDER_RUNGS + 1):
        dt = top_s * 0.5**k
        if dt > cap:
            continue
        fits = ~found & (np.atleast_1d(mjcf.timestep_ratio(designs, dt)) <= MAX_RATE_DT)
        steps[fits] = dt
        found |= fits
        if found.all():
            break
    return steps


def resolving_timestep_s(designs: Design, timestep_s: float) -> np.ndarray:
    """The step at which each design's fastest rate times the step is MAX_RATE_DT (from its rate at
    timestep_s; the servo's rate, capped per step, never exceeds mjcf.SERVO_MAX_RATE_DT)."""
    return timestep_s * MAX_RATE_DT / np.atleast_1d(mjcf.timestep_ratio(designs, timestep_s))


def timesteps_s(designs: Design, options: EngineOptions) -> np.ndarray:
    """The step every design runs at under `options`: its ladder step in options.mode when auto, else
    timestep_s."""
    if options.auto_timestep:
        return ladder_timesteps_s(designs, options.timestep_s, options.mode)
    return np.full(len(designs), options.timestep_s)


def padded_size(n: int) -> int:
    """A group of n designs is simulated padded to a power of two (at least 2): few batch shapes, so few
    compiles, and an even split over two host devices."""
    return max(2, 1 << int(n - 1).bit_length())


def split_needed(designs: Design, options: EngineOptions) -> bool:
    """Whether `designs` must be run as several engine calls: auto steps, or mixed dry-friction structure
    (mjcf.friction_keys: a friction row is part of a compiled model's structure)."""
    keys = mjcf.friction_keys(designs)
    return options.auto_timestep or not (keys == keys[0]).all()


def plan(designs: Design, options: EngineOptions) -> list[tuple[float, np.ndarray]]:
    """The engine calls a batch takes: (step, rows of the batch) per call, one per step (coarsest first)
    and friction structure."""
    steps = timesteps_s(designs, options)
    keys = mjcf.friction_keys(designs) @ np.array([1, 2])
    calls = []
    for dt in np.unique(steps)[::-1]:
        for key in np.unique(keys[steps == dt]):
            calls.append((float(dt), np.flatnonzero((steps == dt) & (keys == key))))
    return calls


def _padded(designs: Design, rows: np.ndarray) -> Design:
    """Rows of a batch padded to padded_size by repeating the last."""
    take = np.concatenate([rows, np.full(padded_size(len(rows)) - len(rows), rows[-1])])
    return Design(**{k: v[take] for k, v in designs.columns().items()})


def simulate_split(simulate, designs: Design, controller, options: EngineOptions) -> SimResult:
    """Run `designs` through `simulate` (an engine, called with fixed steps) one step of the ladder at a
    time, and put the results back in the batch's order with each variant's step in `timestep_s`.

    A batch whose designs all take one step is one call, unpadded, exactly as with that fixed step.
    """
    calls = plan(designs, options)
    steps = timesteps_s(designs, options)
    fixed = dataclasses.replace(options, auto_timestep=False)
    if len(calls) == 1:
        res = simulate(designs, controller, dataclasses.replace(fixed, timestep_s=calls[0][0]))
        return dataclasses.replace(res, timestep_s=steps)
    parts = [
        (rows, simulate(_padded(designs, rows), controller, dataclasses.replace(fixed, timestep_s=dt)))
        for dt, rows in calls
    ]
    return dataclasses.replace(gather(len(designs), parts), timestep_s=steps)
