"""The height laws side by side: ramp, energy and min_energy on the same designs, for their battery energy.

The ramp has no apex target: it pumps the whole stroke it can each stance, and its apex goes where that
takes it. The comparison therefore aims the energy law and min_energy at the apex the ramp reaches (its
last apex of the run), runs all three for the same time in native MuJoCo, and reads each one's battery
energy per hop twice: as the run's steady mean (`electrical_energy_per_hop_j`, hops after the first),
and at one common apex, interpolated along the hops' own records (a climbing run's hops pass through
each apex once), so that the three are compared at the same height where their runs overlap.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd

from mjx_model import native, timestep
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.hopstate import STATUS_NAMES
from mjx_model.params import Design

KINDS = ("ramp", "energy", "min_energy")
"""The laws compared, in the table's order."""
COLUMNS = (
    "design",
    "controller",
    "target_apex_m",
    "status",
    "n_hops",
    "apex_first_m",
    "apex_last_m",
    "electrical_energy_per_hop_j",
    "actuator_work_per_stance_j",
    "energy_margin_j",
    "motor_efficiency",
    "common_apex_m",
    "electrical_energy_at_common_apex_j",
    "profile_clipped_share",
    "profile_speed_limited_share",
)
"""The comparison's columns: the results columns of the same names, then the common apex, the battery
energy of a hop at it, and (min_energy) the share of stance time whose profile left [0, stroke] or moved
faster than the rated speed (NaN for the other laws)."""


def compare(designs: Design, options: EngineOptions, target_apex_m: float | None = None) -> pd.DataFrame:
    """Run ramp, energy and min_energy on every design and tabulate their battery energy per hop.

    Args:
      designs: a batch (vertical mode), run one design at a time at its own step (`timestep_s: auto`'s).
      options: mode, duration, step and actuator model of the run (dc_motor for battery energy).
      target_apex_m: the apex for energy and min_energy; None: each design's ramp's last apex.

    Returns:
      COLUMNS, one row per design and law.
    """
    rows = []
    for i in range(len(designs)):
        one = Design.stack([designs.row(i)])
        fixed = _fixed_step(one, options)
        ramp = _run(one, Controller("ramp"), fixed)
        apex = float(ramp[0]["apex_last_m"]) if target_apex_m is None else target_apex_m
        runs = {"ramp": (None, ramp)}
        if np.isfinite(apex) and apex > 0:
            for kind in KINDS[1:]:
                runs[kind] = (apex, _run(one, Controller(kind, target_apex_m=apex), fixed))
        rows += _rows(i, runs)
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _fixed_step(one: Design, options: EngineOptions) -> EngineOptions:
    """The options with the design's own step fixed (native's trace runs one step a call)."""
    return replace(options, timestep_s=float(timestep.timesteps_s(one, options)[0]), auto_timestep=False)


def _run(one: Design, c: Controller, options: EngineOptions) -> tuple[dict, dict, object]:
    """One design's metrics, hop records and final controller state, in native MuJoCo."""
    last: dict = {}
    res = native.simulate(one, c, options, trace=lambda s: last.update(cs=s.control))
    metrics = {k: np.asarray(v)[0] for k, v in res.metrics.items()}
    return metrics, {k: np.asarray(v)[0] for k, v in res.hops.items()}, last.get("cs")


def _rows(i: int, runs: dict) -> list[dict]:
    """One design's rows, with the battery energy of a hop at the apex all its runs' hops reach."""
    spans = [_span(h) for _, (_, h, _) in runs.values()]
    lo, hi = max(s[0] for s in spans), min(s[1] for s in spans)
    common = 0.5 * (lo + hi) if lo <= hi else np.nan
    rows = []
    for kind, (target, (m, h, cs)) in runs.items():
        rows.append(
            {
                "design": i,
                "controller": kind,
                "target_apex_m": np.nan if target is None else target,
                "status": STATUS_NAMES[int(m["status"])],
                **{c: float(m[c]) for c in COLUMNS[4:11]},
                "common_apex_m": common,
                "electrical_energy_at_common_apex_j": _at_apex(h, common),
                "profile_clipped_share": _share(cs, "clipped_s"),
                "profile_speed_limited_share": _share(cs, "speed_limited_s"),
            }
        )
    return rows


def _hop_pairs(h: dict) -> tuple[np.ndarray, np.ndarray]:
    """(apex of hop i's flight, battery energy of hop i) over the complete hops after the first."""
    electrical, apex = h["electrical_j"], h["apex_m"]
    ok = np.isfinite(electrical) & np.isfinite(apex)
    ok[:1] = False  # the drop's transient, as the steady means leave it out
    return apex[ok], electrical[ok]


def _span(h: dict) -> tuple[float, float]:
    apex, _ = _hop_pairs(h)
    return (float(apex.min()), float(apex.max())) if len(apex) else (np.inf, -np.inf)


def _at_apex(h: dict, apex_m: float) -> float:
    """Battery energy of a hop at apex_m, linear along the hops ordered by apex (NaN outside them)."""
    apex, electrical = _hop_pairs(h)
    if not np.isfinite(apex_m) or not len(apex):
        return np.nan
    order = np.argsort(apex)
    return float(np.interp(apex_m, apex[order], electrical[order], left=np.nan, right=np.nan))


def _share(cs, field: str) -> float:
    """A min_energy time counter over the stance time (NaN for the other laws)."""
    if cs is None or getattr(cs, "stance_s", None) is None:
        return np.nan
    stance = float(np.asarray(cs.stance_s)[0])
    return float(np.asarray(getattr(cs, field))[0]) / stance if stance > 0 else np.nan
