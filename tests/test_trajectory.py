"""trajectory.simulate records through the native engine's loop: its numbers are the engine's, every step."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from design.report import video
from mjx_model import native, trajectory
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import THESIS_ROBOT
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design


@pytest.fixture(scope="module")
def run3d():
    designs = Design.stack(
        [
            Design.from_catalogue("CARE33H", **THESIS_ROBOT, initial_tilt_deg=1.0),
            Design.from_catalogue("CARE33H", **THESIS_ROBOT, initial_tilt_deg=1.0, lead_m=0.02),
        ]
    )
    options = EngineOptions("3d", 0.6, 0.0005)
    controller = Controller("raibert", target_apex_m=0.05, target_velocity_m_per_s=(0.05, 0.02))
    return designs, options, controller, trajectory.simulate(designs, controller, options)


def test_raibert_3d_metrics_are_the_native_engines(run3d):
    designs, options, controller, tr = run3d
    engine = native.simulate(designs, controller, options).metrics
    for name in METRIC_NAMES:
        if name == "status":
            assert list(tr.metrics["status"]) == ["ok", "ok"]
            continue
        np.testing.assert_allclose(
            tr.metrics[name].to_numpy(float), np.asarray(engine[name], float), rtol=1e-12, err_msg=name
        )


def test_3d_series_every_step_with_qpos_of_state_t(run3d):
    designs, options, controller, tr = run3d
    s = tr.series
    assert list(s.columns) == list(trajectory.ALL_COLUMNS)
    assert len(s) == 2 * options.n_steps and tr.qpos.shape[0] == len(s)
    for i in (0, 1):
        d = s[s["design"] == i]
        np.testing.assert_allclose(np.diff(d["time_s"]), options.timestep_s, rtol=1e-9)
        # One touchdown row per stance the hop logic counted (the last may still be under way).
        hops = tr.hops[tr.hops["design"] == i]
        assert d["touchdown"].sum() in (len(hops), len(hops) + 1)
        np.testing.assert_allclose(d["command_velocity_x_m_per_s"], 0.05)
        np.testing.assert_allclose(d["command_velocity_y_m_per_s"], 0.02)
        assert (
            math.isnan(d["velocity_x_m_per_s"].iloc[0])
            and np.isfinite(d["velocity_x_m_per_s"].iloc[1:]).all()
        )
        assert d["base_tilt_deg"].iloc[0] == pytest.approx(1.0, abs=1e-9)  # the release tilt
        assert (d["leg_angle_deg"] >= 0).all() and (d["leg_angle_deg"] < 30).all()
    # qpos is state t's: put back into the model it gives the recorded base height and CoM.
    model = video.model_of(designs, options, 1)
    data = mujoco.MjData(model)
    rows = np.flatnonzero(s["design"].to_numpy() == 1)[::97]
    base = model.body("base").id
    for r in rows:
        data.qpos[:] = tr.qpos[r]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        assert data.xpos[base, 2] == pytest.approx(s["base_height_m"].iloc[r], abs=1e-12)
        np.testing.assert_allclose(data.subtree_com[base, :2], s[["com_x_m", "com_y_m"]].iloc[r], atol=1e-12)


def test_vertical_series_and_every_n_steps():
    designs = Design.from_columns({"spring_k_n_per_m": [3500.0]})
    options = EngineOptions(duration_s=0.3)
    full = trajectory.simulate(designs, Controller("ramp"), options)
    thin = trajectory.simulate(designs, Controller("ramp"), options, every_n_steps=7)
    assert len(thin.series) == math.ceil(options.n_steps / 7) == len(thin.qpos)
    np.testing.assert_array_equal(thin.series["time_s"], full.series["time_s"].iloc[::7])
    assert full.series[list(trajectory.SERIES_COLUMNS_3D[1:])].isna().all().all()  # 3D columns: NaN
    assert full.series["touchdown"].dtype == bool
    with pytest.raises(ValueError, match="every_n_steps"):
        trajectory.simulate(designs, Controller("ramp"), options, every_n_steps=0)
