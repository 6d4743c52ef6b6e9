"""`timestep_s: auto` in 3D: its rule (mjx_model.timestep.MAX_STEP_3D_S, chosen from the flip rates of
benchmarks/bench_step_3d.py, docs/model/timestep.md) and the step-dependent design it was chosen against:
the thesis robot on a 20 mm lead with 5 N s/m of leg damping, released at 5 degrees, which falls after 4
hops at 0.5 ms and hops at 0.25 ms and finer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from test_raibert import thesis

from mjx_model import native, timestep
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.params import Design
from results import layout
from sweep import config, runner, summary
from sweep import plan as plan_mod

ISSUE_DESIGN = dict(lead_m=0.02, leg_damping_n_s_per_m=5.0, initial_tilt_deg=5.0)
DURATION_S = 2.0
"""Long enough to see the coarse step's fall (after 4-5 hops, about 1.5 s, at 0.5 ms) and 5 hops at auto's
step; the 8 s answer (24 hops at 0.25 and 0.125 ms on both actuators) is benchmarks/bench_step_3d.py's.
The module's runs take about 100 s on a quiet 2-core machine (native: about 570 steps a second for one
design, the engine's per-step Python)."""
CONFIG = """\
name: issue-step
mode: 3d
engine: native
actuator_model: {actuator_model}
duration_s: {duration_s}
timestep_s: auto
design:
  actuator: CARE33H
  body_mass_kg: 5.1066
  actuator_mass_kg: 0.0
  leg_mass_kg: 0.0
  foot_mass_kg: 0.3
  spring_k_n_per_m: 3500.0
  drop_height_m: 0.05
  lead_m: 0.02
  leg_damping_n_s_per_m: 5.0
  initial_tilt_deg: 5.0
controller:
  kind: raibert
"""
ACTUATOR_MODELS = ("dc_motor", "ideal")


def test_auto_in_3d_is_capped_and_vertical_mode_is_not():
    d = Design.stack([thesis(**ISSUE_DESIGN), thesis(foot_mass_kg=0.05), thesis(foot_mass_kg=1.0)])
    np.testing.assert_array_equal(timestep.ladder_timesteps_s(d, 0.0005), [0.0005, 0.0005 / 8, 0.0005])
    three = timestep.ladder_timesteps_s(d, 0.0005, "3d")
    # The cap takes the coarse rungs away; a design the stiffest mode already puts finer keeps its rung.
    np.testing.assert_array_equal(three, [timestep.MAX_STEP_3D_S, 0.0005 / 8, timestep.MAX_STEP_3D_S])
    auto = EngineOptions("3d", 1.0, auto_timestep=True)
    np.testing.assert_array_equal(timestep.timesteps_s(d, auto), three)
    assert timestep.MAX_STEP_3D_S in [0.0005 / 2**k for k in range(timestep.LADDER_RUNGS + 1)]  # a rung
    fixed = dataclasses.replace(auto, auto_timestep=False)
    np.testing.assert_array_equal(timestep.timesteps_s(d, fixed), 0.0005)  # a fixed step is the user's


@pytest.fixture(scope="module")
def issue_runs(tmp_path_factory):
    """The design under `hopsweep run` (native, auto, step check on) on each actuator model, and the same
    design at a fixed 0.5 ms: {model: (rows, step_check table, summary line, 0.5 ms metrics)}."""
    out = {}
    for model in ACTUATOR_MODELS:
        folder = tmp_path_factory.mktemp(model)
        p = folder / "issue.yaml"
        p.write_text(CONFIG.format(actuator_model=model, duration_s=DURATION_S))
        the_plan = plan_mod.build(config.load(p))
        result = runner.run(the_plan, output=folder / "run")
        done = summary.summarise(result, the_plan)
        rows = pd.read_parquet(folder / "run" / "data")
        checked = pd.read_parquet(folder / "run" / layout.SEARCH_DIR / layout.table_name("step_check"))
        coarse = native.simulate(
            Design.stack([thesis(**ISSUE_DESIGN)]),
            Controller("raibert"),
            EngineOptions("3d", DURATION_S, 0.0005, actuator_model=model),
        )
        out[model] = (rows, checked, done.step_note, coarse.metrics)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("model", ACTUATOR_MODELS)
def test_the_step_dependent_design_is_right_at_autos_step(issue_runs, model):
    """At a fixed 0.5 ms the design falls after 4 hops on either actuator (the verdict the coarse step gives);
    under auto it runs at MAX_STEP_3D_S and hops, and the step check at half that step agrees: converged,
    so the row, the manifest and the summary report a settled verdict (0 flipped)."""
    rows, checked, note, coarse = issue_runs[model]
    assert coarse["status"][0] == 2 and coarse["n_hops"][0] <= 5  # fell at 0.5 ms
    row = rows.iloc[0]
    assert row["timestep_s"] == timestep.MAX_STEP_3D_S
    assert row["status"] == "ok" and row["n_hops"] >= 5  # a 0.35 s cycle after the release's drop
    assert len(checked) == 1 and checked["recheck_timestep_s"].iloc[0] == 0.5 * timestep.MAX_STEP_3D_S
    assert checked["status"].iloc[0] == "ok" and bool(checked["step_converged"].iloc[0])
    assert "0 verdicts flipped" in note
