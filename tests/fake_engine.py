"""A fast stand-in engine for the runner's tests: metrics are closed-form functions of each design.

It has the engine signature (designs, controller, options) -> SimResult, so the runner takes it through
its `engine` parameter. Its numbers are not physics; they only need to be deterministic, to differ from
row to row, and to include NaNs and non-ok statuses.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from mjx_model import params
from mjx_model.contract import SimResult
from mjx_model.hopstate import STATUS_FELL, STATUS_OK
from mjx_model.metrics import METRIC_NAMES

FALL_RADIUS_M = 0.15
"""Designs with a base wider than this 'fall' (status 2), with NaN metrics."""


class FakeEngine:
    """Records the batch sizes it was called with; can sleep per call, or raise on the k-th call; with
    `marker_dir`, leaves a file `<pid>-<time ns>` there as each call starts (which process is
    simulating what, for the tests that kill a Dask worker mid-chunk)."""

    def __init__(
        self, delay_s: float = 0.0, interrupt_on_call: int | None = None, marker_dir: str | None = None
    ):
        self.calls: list[int] = []
        self.delay_s = delay_s
        self.interrupt_on_call = interrupt_on_call
        self.marker_dir = marker_dir

    def __call__(self, designs, controller, options) -> SimResult:
        if self.interrupt_on_call is not None and len(self.calls) == self.interrupt_on_call:
            raise KeyboardInterrupt
        if self.marker_dir is not None:
            (Path(self.marker_dir) / f"{os.getpid()}-{time.time_ns()}").touch()
        self.calls.append(len(designs))
        time.sleep(self.delay_s)
        n = len(designs)
        m = {name: np.zeros(n) for name in METRIC_NAMES}
        fell = np.asarray(designs.base_radius_m) > FALL_RADIUS_M
        m["status"] = np.where(fell, STATUS_FELL, STATUS_OK).astype(np.int64)
        m["n_hops"] = np.full(n, 3, dtype=np.int64)
        m["stance_time_s"] = np.asarray(params.stance_time_gravity_s(designs))
        m["energy_margin_j"] = np.asarray(designs.body_mass_kg) - 5.0
        m["peak_actuator_force_n"] = 0.1 * np.asarray(designs.spring_k_n_per_m)
        m["apex_ratio"] = np.ones(n)
        for k in ("stance_time_s", "energy_margin_j", "peak_actuator_force_n"):
            m[k] = np.where(fell, np.nan, m[k])
        return SimResult(metrics=m, hops={}, timings_s={"run_s": self.delay_s})
