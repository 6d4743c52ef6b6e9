"""No restructuring changes a number: a shipped config's row against values pinned before the code moved.

The values below were written by `hopsweep run configs/thesis-design.yaml` at commit 8a4398d (before the
engine contract, the explicit JAX set-up and the layering moved code around). They are the ideal servo's
numbers on the full three-tendon model with LAPACK's solves, so the test asks for exactly that
(`actuator_model: ideal`, `engine.REDUCED_VERTICAL = False`, `engine.UNROLL_LINALG = False`); the
reduced model and the written-out solves are held to these paths by tests/test_reduced_model.py and
tests/test_small_linalg.py.

How the tolerances are chosen. Another CPU runs other vector code (XLA emits AVX-512, AVX2 or NEON
kernels, contracts multiply-adds into FMAs or not, reduces in another order), so the same run rounds
differently at every step. A step's arithmetic is allowed `ULPS_PER_STEP` units of round-off of the
numbers it works on, and over the run's `n_steps` those add up at most linearly:

    tolerance = ULPS_PER_STEP * eps * n_steps * scale

`scale` is the size of the numbers a quantity is computed from, not the quantity: a state quantity
(times, heights, stroke, force) is of its own size; the energies are differences of the cumulative
energy books at two touchdowns, which by the last hop have reached about n_hops x (work + losses per hop),
9.6 J here against a 0.48 J loss per hop. At 6000 steps that is 1.1e-11 relative for the state
quantities and 1.0e-10 J for the energies. Measured: the AVX-512 machine this was pinned on and an AMD
EPYC without AVX-512 part by 2.5e-12 J in energy_loss_per_hop_j (40x inside) and by under 1e-12
relative in the rest. A change of behaviour moves a row by far more: `test_a_change_is_seen` shows a
1e-8 relative change of one mass failing the check.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mjx_model import engine
from sweep import config, runner

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

BEFORE = {
    "n_hops": 7,
    "stance_time_s": 0.1430833333333391,
    "flight_time_s": 0.2656666666666844,
    "apex_first_m": 0.05811786249024739,
    "apex_last_m": 0.11005850900910101,
    "actuator_work_per_stance_j": 0.8985425074141801,
    "energy_loss_per_hop_j": 0.4765490410131236,
    "energy_margin_j": 0.42199346640105645,
    "peak_actuator_force_n": 136.02487611634822,
    "stroke_used_m": 0.005926655349194611,
    "status": "ok",
    "feasible": True,
}
ENERGIES = ("actuator_work_per_stance_j", "energy_loss_per_hop_j", "energy_margin_j")
ULPS_PER_STEP = 8
"""Round-off one step may add, in units of the last place of the numbers it works on (see above)."""
FOOT_LINE = "foot_mass_kg: 0.3"
"""configs/thesis-design.yaml's foot mass, which test_a_change_is_seen perturbs."""


def tolerances(pinned: dict, n_steps: int) -> dict[str, float]:
    """Absolute round-off tolerance per pinned float column, scaled to the numbers it is computed from."""
    per_scale = ULPS_PER_STEP * np.finfo(np.float64).eps * n_steps
    books_j = pinned["n_hops"] * (pinned["actuator_work_per_stance_j"] + pinned["energy_loss_per_hop_j"])
    return {
        name: per_scale * (books_j if name in ENERGIES else abs(want))
        for name, want in pinned.items()
        if isinstance(want, float)
    }


def mismatches(row: pd.Series, pinned: dict, n_steps: int) -> list[str]:
    """The pinned columns the row misses, each with its difference and tolerance."""
    tol = tolerances(pinned, n_steps)
    out = []
    for name, want in pinned.items():
        got = row[name]
        if name in tol:
            if not abs(got - want) <= tol[name]:
                out.append(f"{name}: {got!r} vs {want!r} ({abs(got - want):.2e} > {tol[name]:.2e})")
        elif got != want:
            out.append(f"{name}: {got!r} vs {want!r}")
    return out


@pytest.fixture
def thesis_run(tmp_path, monkeypatch):
    """Runs the shipped thesis design on the pinned model path; returns (row, steps) for a timestep."""
    text = (CONFIGS / "thesis-design.yaml").read_text()
    assert config.parse(text).actuator_model == "dc_motor"  # the shipped config takes the default
    assert FOOT_LINE in text
    monkeypatch.setattr(engine, "REDUCED_VERTICAL", False)
    monkeypatch.setattr(engine, "UNROLL_LINALG", False)

    def run(step, foot_mass_kg=None):
        edited = text if foot_mass_kg is None else text.replace(FOOT_LINE, f"foot_mass_kg: {foot_mass_kg!r}")
        cfg = config.parse(edited + "actuator_model: ideal\n", "thesis-design.yaml")
        cfg = cfg.model_copy(update={"timestep_s": step})
        out = runner.run(cfg, output=tmp_path / f"run-{len(list(tmp_path.iterdir()))}").output
        return pd.read_parquet(out).iloc[0], int(round(cfg.duration_s / 0.0005))

    return run


@pytest.mark.parametrize("step", [0.0005, "auto"])
def test_thesis_design_row_is_unchanged(thesis_run, step):
    # Under timestep_s: auto the design's ladder step is the fixed 0.5 ms, so its row is the same.
    row, n_steps = thesis_run(step)
    assert not mismatches(row, BEFORE, n_steps)
    assert row["timestep_s"] == 0.0005 and not row["timestep_too_coarse"]


def test_a_change_is_seen(thesis_run):
    # The tolerances sit far below physics: one part in 1e8 of the foot's mass moves the row past them.
    row, n_steps = thesis_run(0.0005, foot_mass_kg=0.3 * (1 + 1e-8))
    assert row["status"] == "ok" and row["n_hops"] == BEFORE["n_hops"]
    assert len(mismatches(row, BEFORE, n_steps)) >= 3
