"""Pictures of the robot: frames rendered headless (MUJOCO_GL egl / osmesa) are not blank (issue 11)."""

from __future__ import annotations

import os

import matplotlib.image
import numpy as np
import pytest
import tiny_run
from PIL import Image

from design.report import video
from mjx_model import trajectory
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.draws import THESIS_ROBOT
from mjx_model.params import Design


@pytest.fixture(scope="module")
def gl() -> str:
    """The headless backend; a skip (with the reason) only outside CI, where .ci/run installs EGL."""
    try:
        return video.backend()
    except video.GLUnavailable as e:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no headless OpenGL here: {e}")


@pytest.fixture(scope="module")
def hop(gl):
    """0.4 s of the thesis robot in 3D under raibert from a 1-degree tilt: release, landing, stance."""
    designs = Design.stack([Design.from_catalogue("CARE33H", **THESIS_ROBOT, initial_tilt_deg=1.0)])
    options = EngineOptions("3d", 0.4, 0.0005)
    return designs, options, trajectory.simulate(designs, Controller("raibert", target_apex_m=0.05), options)


def test_frames_show_the_robot_against_the_floor(hop):
    designs, options, tr = hop
    times, frames = video.frames(designs, options, tr, fps=10)
    assert frames.shape == (len(times), video.HEIGHT, video.WIDTH, 3) and len(times) == 4
    np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-9)
    model = video.model_of(designs, options, 0)
    keep = tr.series["design"].to_numpy() == 0
    pick = np.searchsorted(tr.series["time_s"].to_numpy()[keep], times)
    at = tr.series[["com_x_m", "com_y_m"]].to_numpy()[keep][pick]
    seg = video.render_frames(model, tr.qpos[keep][pick], at, segmentation=True)
    ground = model.geom("ground").id
    for img, ids in zip(frames, seg, strict=True):
        assert img.std() > 20  # not one colour
        robot = (ids >= 0) & (ids != ground)
        floor = ids == ground
        assert robot.mean() > 0.01 and floor.mean() > 0.3  # the robot stands in the picture on its floor
        # ... and it shows: its pixels differ in colour from the floor's
        contrast = np.abs(img[robot].mean(axis=0) - img[floor].mean(axis=0)).max()
        assert contrast > 20
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.5  # it moved


def test_video_files_and_filmstrip(hop, tmp_path):
    designs, options, tr = hop
    _, frames = video.frames(designs, options, tr, fps=10, width=160, height=120)
    mp4 = video.write(tmp_path / "hop.mp4", frames, fps=10)
    assert mp4.read_bytes()[4:8] == b"ftyp" and mp4.stat().st_size > 1000
    gif = video.write(tmp_path / "hop.gif", frames, fps=10)
    with Image.open(gif) as im:
        assert im.n_frames == len(frames) and im.size == (160, 120)
    png = video.filmstrip_png(designs, options, tr, n_frames=3, title="thesis robot", width=96, height=96)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    (tmp_path / "strip.png").write_bytes(png)
    strip = matplotlib.image.imread(tmp_path / "strip.png")
    assert strip.shape[1] > 2 * strip.shape[0] and strip.std() > 0.05
    with pytest.raises(ValueError, match="suffix"):
        video.write(tmp_path / "hop.avi", frames)


def test_simulate_video_of_a_3d_design(gl, tmp_path):
    config = tmp_path / "thesis-3d.yaml"
    design = "\n".join(f"  {k}: {v}" for k, v in THESIS_ROBOT.items())
    config.write_text(
        "name: thesis-3d\nmode: 3d\nengine: native\nduration_s: 0.4\ntimestep_s: 0.0005\n"
        f"design:\n  actuator: CARE33H\n{design}\n  initial_tilt_deg: 1.0\n"
        "controller:\n  kind: raibert\n  target_apex_m: 0.05\n  target_velocity_m_per_s: [0.1, 0.0]\n"
    )
    out = tmp_path / "sim"
    result = tiny_run.invoke("simulate", config, "--output", out, "--video")
    assert result.exit_code == 0, result.stderr
    for name in ("path-0", "attitude-0", "velocity-0", "filmstrip-0"):
        assert matplotlib.image.imread(out / f"{name}.png").shape[0] > 100, name
    assert (out / "video-0.mp4").read_bytes()[4:8] == b"ftyp"
