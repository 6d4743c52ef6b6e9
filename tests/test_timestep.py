"""No silent divergence (issue 12): timestep_s: auto runs each design at the ladder step that resolves it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import FOOT_SWEEP_KG, FOOT_SWEEP_OPTIONS, finite

from mjx_model import params, timestep
from mjx_model.controller import Controller
from mjx_model.engine import simulate
from mjx_model.hopstate import STATUS_OK
from mjx_model.params import Design
from sweep import config


def test_the_ladder_step_is_the_designs_own():
    # The step depends on the design alone: the same in any batch, in any order.
    d = Design.from_columns({"foot_mass_kg": [0.005, 0.01, 0.05, 0.1, 0.2, 0.3, 1.0]})
    steps = timestep.ladder_timesteps_s(d, 0.0005)
    np.testing.assert_array_equal(steps, 0.0005 / 2.0 ** np.array([6, 5, 3, 2, 1, 0, 0]))
    for i in range(len(d)):
        assert timestep.ladder_timesteps_s(Design.stack([d.row(i)]), 0.0005)[0] == steps[i]
    # Each rung is the coarsest that resolves the design: the next coarser one does not.
    from mjx_model.mjcf import timestep_ratio

    assert np.all(timestep_ratio(d, steps) <= timestep.MAX_RATE_DT)
    coarser = steps[steps < 0.0005] * 2
    assert np.all(
        timestep_ratio(Design(**{k: v[steps < 0.0005] for k, v in d.columns().items()}), coarser) > 0.5
    )


def test_config_default_is_the_auto_ladder_from_half_a_millisecond():
    # The foot sweep below runs the library's default actuator (the ideal servo, one compile shared with
    # other tests); configs default to the DC motor. Measured for the passive drops here, 5 g foot: stance
    # 0.14864 s with the motor against 0.14894 s, apex 0.04983 -> 0.04915 m against 0.04980 -> 0.04902 m.
    options = config.parse("name: x\nduration_s: 1.8\n").engine_options()
    assert options == dataclasses.replace(FOOT_SWEEP_OPTIONS, actuator_model="dc_motor")


@pytest.mark.slow
def test_five_gram_foot_hops_at_default_settings(foot_sweep):
    # Default ground (1e5 N/m, 100 N s/m) and stops (2e5 N/m, 200 N s/m), no leg damping: at a fixed
    # 0.5 ms this design diverged with 0 hops. At its auto step (7.8 us) every stance is within the issue's
    # 3% of the gravity formula (measured +0.89 to +1.00%: the ground's and the servo's series compliance)
    # and the apex keeps 98% over 5 hops (measured 98.7%: the servo's damping and the foot's impacts).
    designs, res = foot_sweep
    i = FOOT_SWEEP_KG.index(0.005)
    assert res.timestep_s[i] == 0.0005 / 64
    assert res.metrics["status"][i] == STATUS_OK
    stance = finite(res.hops["stance_s"][i])
    assert len(stance) >= 5
    np.testing.assert_allclose(stance, params.stance_time_gravity_s(designs.row(i)), rtol=0.03)
    apex = finite(res.hops["apex_m"][i])[:5]
    drop = designs.drop_height_m[i]
    assert len(apex) == 5 and apex[-1] >= 0.98 * drop
    assert np.all(np.diff(np.concatenate([[drop], apex])) <= 1e-6)  # never gained


@pytest.mark.slow
def test_foot_mass_sweep_has_no_diverged_rows_and_neighbours_change_nothing(foot_sweep):
    designs, res = foot_sweep
    assert np.all(res.metrics["status"] == STATUS_OK)
    assert np.all(res.metrics["n_hops"] >= 5)
    np.testing.assert_array_equal(res.timestep_s, [0.0005 / 64, 0.0005, 0.0005])
    # The heavy feet without the 5 g one and in the other order, and at the fixed 0.5 ms: every metric
    # identical (a design's step and its batch's results are its own; the compiled functions are reused).
    swapped = Design(**{k: v[[2, 1]] for k, v in designs.columns().items()})
    again = simulate(swapped, Controller("none"), FOOT_SWEEP_OPTIONS)
    fixed = dataclasses.replace(FOOT_SWEEP_OPTIONS, auto_timestep=False)
    at_fixed = simulate(Design(**{k: v[1:] for k, v in designs.columns().items()}), Controller("none"), fixed)
    for name, values in res.metrics.items():
        np.testing.assert_array_equal(again.metrics[name], values[[2, 1]], err_msg=name)
        np.testing.assert_array_equal(at_fixed.metrics[name], values[1:], err_msg=name)


@pytest.mark.slow
@pytest.mark.parametrize("step", ["auto", "0.0005"])
def test_rows_and_manifest_record_each_designs_step(tmp_path, step):
    # Through the runner on the (cheap) thesis engine: each row's timestep_s, whether it was too coarse,
    # and the manifest's count of rows per step. A fixed 0.5 ms is too coarse for the 5 g foot: its row
    # says so (and the 5 g foot diverges there).
    from results import dataset
    from sweep import runner

    text = (
        f"name: steps\nengine: thesis\nduration_s: 0.05\ntimestep_s: {step}\ncontroller: {{kind: none}}\n"
        "design:\n  foot_mass_kg: {values: [0.005, 0.3]}\n"
    )
    out = runner.run(config.parse(text), output=tmp_path / "run").output
    rows = dataset.read_run(out).sort_values("variant")
    manifest = dataset.read_manifest(out)
    if step == "auto":
        assert rows["timestep_s"].tolist() == [0.0005 / 64, 0.0005]
        assert not rows["timestep_too_coarse"].any()
        assert manifest["chunks"]["0"]["timesteps_s"] == {"7.8125e-06": 1, "0.0005": 1}
        assert manifest["engine_options"]["auto_timestep"] is True
    else:
        assert rows["timestep_s"].tolist() == [0.0005, 0.0005]
        assert rows["timestep_too_coarse"].tolist() == [True, False]
        assert rows["stiffest_mode_dt_ratio"].iloc[0] > 20
        assert manifest["chunks"]["0"]["timesteps_s"] == {"0.0005": 2}
