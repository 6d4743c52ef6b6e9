"""Pictures of the hopper: headless frames from a trajectory's recorded qpos, as MP4 / GIF or a filmstrip.

`trajectory.simulate` keeps the state t's qpos of every recorded step (`Trajectories.qpos`, row for row
with `series`); this module puts those into the design's native model and renders them with
`mujoco.Renderer` under a camera that follows the centre of mass horizontally (the floor carries a
0.1 m grid so that travel shows), then writes a video (H.264 by imageio-ffmpeg's ffmpeg for .mp4, Pillow
for .gif) or a filmstrip of a few frames side by side (a matplotlib Figure, or PNG bytes).

Headless OpenGL: MuJoCo picks its GL backend from MUJOCO_GL when `mujoco` is first imported. When this
process imported it with MUJOCO_GL=egl or osmesa, frames are rendered here; otherwise (the usual case:
the CLI and the tests import mujoco long before) they are rendered in a child process
(`python -m design.report.video`) started with MUJOCO_GL set to the first of BACKENDS that works (EGL on
Mesa's software rasteriser here: Debian's libegl1, libegl-mesa0 and libgl1-mesa-dri; `.ci/run`
installs them). `GLUnavailable` says why when none works.
"""

from __future__ import annotations

import copy
import functools
import io
import math
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from matplotlib.figure import Figure

if TYPE_CHECKING:  # the rendering child (python -m design.report.video) needs mujoco and numpy only
    from mjx_model.contract import EngineOptions
    from mjx_model.params import Design

BACKENDS: tuple[str, ...] = ("egl", "osmesa")
"""Headless MUJOCO_GL backends tried in this order (an explicit MUJOCO_GL of one of them goes first)."""
WIDTH, HEIGHT = 480, 360
"""Default frame size (even, for H.264's 4:2:0; within the MJCF's 800 x 600 offscreen buffer)."""
FPS = 30
GRID_M = 0.1
"""Spacing of the floor grid drawn into the scene."""


class GLUnavailable(RuntimeError):
    """No headless OpenGL backend could render here."""


@dataclass(frozen=True)
class Camera:
    """A free camera looking at the tracked point (CoM x, y; fixed height) from `distance_m`."""

    azimuth_deg: float = 135.0
    elevation_deg: float = -18.0
    distance_m: float = 0.95
    lookat_z_m: float = 0.2


def _current_backend() -> str:
    """The MUJOCO_GL this process's mujoco was imported with ('' for the default, GLFW)."""
    from mujoco.rendering.classic import gl_context

    return getattr(gl_context, "_MUJOCO_GL", "")


def _add_grid(scene: mujoco.MjvScene, centre: np.ndarray, half_m: float = 1.5) -> None:
    """Thin dark lines on the floor every GRID_M around `centre` (user geoms appended to the scene)."""
    rgba = np.array([0.35, 0.35, 0.35, 1.0], dtype=np.float32)
    eye = np.eye(3).flatten()
    for axis in (0, 1):
        c = centre[axis]
        for k in range(math.floor((c - half_m) / GRID_M), math.ceil((c + half_m) / GRID_M) + 1):
            if scene.ngeom >= scene.maxgeom:
                return
            pos = np.array([centre[0], centre[1], 0.0005])
            pos[axis] = k * GRID_M
            size = np.array([half_m, half_m, 0.0004])
            size[axis] = 0.0015
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_BOX, size, pos, eye, rgba)
            scene.ngeom += 1


def _render_here(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    lookat: np.ndarray,
    width: int,
    height: int,
    camera: Camera,
    segmentation: bool,
) -> np.ndarray:
    """Frames (k, height, width, 3) uint8, or with `segmentation` (k, height, width) geom ids (-1: none)."""
    model = copy.copy(model)  # brighter headlight than MuJoCo's default (the MJCF has no light)
    model.vis.headlight.ambient[:] = 0.45
    model.vis.headlight.diffuse[:] = 0.7
    model.vis.headlight.specular[:] = 0.1
    d = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth, cam.elevation, cam.distance = camera.azimuth_deg, camera.elevation_deg, camera.distance_m
    shape = (len(qpos), height, width) if segmentation else (len(qpos), height, width, 3)
    out = np.empty(shape, dtype=np.int32 if segmentation else np.uint8)
    with mujoco.Renderer(model, height, width) as r:
        if segmentation:
            r.enable_segmentation_rendering()
        for i, (q, at) in enumerate(zip(qpos, lookat, strict=True)):
            d.qpos[:] = q
            mujoco.mj_forward(model, d)
            cam.lookat[:] = (at[0], at[1], camera.lookat_z_m)
            r.update_scene(d, camera=cam)
            if not segmentation:
                _add_grid(r.scene, np.asarray(at[:2], dtype=np.float64))
            img = r.render()
            if segmentation:
                ids = img[..., 0].astype(np.int32)
                out[i] = np.where(img[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), ids, -1)
            else:
                out[i] = img
    return out


def _child(backend: str, args: list[str], timeout_s: float) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop("PYOPENGL_PLATFORM", None)  # mujoco.egl / mujoco.osmesa set their own
    if backend == "osmesa":
        env["PYOPENGL_PLATFORM"] = "osmesa"
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
    return subprocess.run(
        [sys.executable, "-m", "design.report.video", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
        close_fds=False,  # lets subprocess use posix_spawn: no fork of a process that runs JAX threads
        stdin=subprocess.DEVNULL,
    )


@functools.lru_cache(maxsize=1)
def backend() -> str:
    """The first headless backend that renders a frame here (probed in a child process, once).

    Raises:
      GLUnavailable: naming each backend's error.
    """
    asked = os.environ.get("MUJOCO_GL", "").lower()
    order = ([asked] if asked in BACKENDS else []) + [b for b in BACKENDS if b != asked]
    errors = []
    for b in order:
        try:
            p = _child(b, ["--probe"], 120)
        except subprocess.TimeoutExpired:
            errors.append(f"{b}: timed out")
            continue
        if p.returncode == 0 and p.stdout.strip().endswith("ok"):
            return b
        errors.append(f"{b}: " + (p.stderr.strip().splitlines() or ["exit status " + str(p.returncode)])[-1])
    raise GLUnavailable(
        "no headless OpenGL backend works (MUJOCO_GL " + "; ".join(errors) + "); on Debian: apt-get install "
        "libegl1 libegl-mesa0 libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)"
    )


def render_frames(
    model: mujoco.MjModel,
    qpos: np.ndarray,
    lookat: np.ndarray,
    width: int = WIDTH,
    height: int = HEIGHT,
    camera: Camera = Camera(),
    segmentation: bool = False,
) -> np.ndarray:
    """Render `model` at each row of `qpos` (k, nq), the camera looking at each row of `lookat` (k, >= 2).

    Returns:
      (k, height, width, 3) uint8 RGB, or with `segmentation` (k, height, width) int32 geom ids (-1 where
      no geom is seen), for checks that the robot is in the picture.

    Raises:
      GLUnavailable: no headless backend renders here.
    """
    qpos, lookat = np.asarray(qpos, dtype=np.float64), np.asarray(lookat, dtype=np.float64)
    if _current_backend() in BACKENDS:
        return _render_here(model, qpos, lookat, width, height, camera, segmentation)
    b = backend()
    with tempfile.TemporaryDirectory(prefix="hopsweep-video-") as tmp:
        mjb, job, out = (os.path.join(tmp, n) for n in ("model.mjb", "job.npz", "frames.npy"))
        mujoco.mj_saveModel(model, mjb, None)
        cam = np.array([camera.azimuth_deg, camera.elevation_deg, camera.distance_m, camera.lookat_z_m])
        np.savez(job, qpos=qpos, lookat=lookat, size=np.array([width, height, int(segmentation)]), camera=cam)
        p = _child(b, ["--render", mjb, job, out], 600)
        if p.returncode != 0:
            raise GLUnavailable(f"rendering with MUJOCO_GL={b} failed: {p.stderr.strip()[-2000:]}")
        return np.load(out)


def _samples(times: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Indices of the series rows nearest to each frame time (frames at fps, played at `speed`)."""
    if len(times) == 0:
        return np.zeros(0, dtype=int)
    want = np.arange(times[0], times[-1] + 1e-12, speed / fps)
    idx = np.clip(np.searchsorted(times, want), 0, len(times) - 1)
    prev = np.clip(idx - 1, 0, len(times) - 1)
    closer = np.abs(times[prev] - want) < np.abs(times[idx] - want)
    return np.where(closer, prev, idx)


def _design_rows(tr, design: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, qpos, CoM-or-base horizontal position) of one design's recorded rows."""
    keep = (tr.series["design"] == design).to_numpy()
    if not keep.any():
        raise ValueError(f"design {design} is not in the trajectories (0 <= design < {tr.metrics.shape[0]})")
    s = tr.series[keep]
    if len(tr.qpos) != len(tr.series):
        raise ValueError("the trajectories carry no qpos (record them with trajectory.simulate)")
    if "com_x_m" in s and np.isfinite(s["com_x_m"]).all():
        at = s[["com_x_m", "com_y_m"]].to_numpy(float)
    else:  # vertical mode: the base moves along z only
        at = np.zeros((len(s), 2))
    return s["time_s"].to_numpy(float), tr.qpos[keep], at


def model_of(designs: Design, options: EngineOptions, design: int) -> mujoco.MjModel:
    """The native model that `trajectory.simulate` stepped for one design of the batch."""
    from mjx_model.params import Design
    from mjx_model.variants import native_models

    return native_models(Design.stack([designs.row(design)]), options.mode, options.timestep_s)[0]


def frames(
    designs: Design,
    options: EngineOptions,
    tr,
    design: int = 0,
    fps: float = FPS,
    speed: float = 1.0,
    width: int = WIDTH,
    height: int = HEIGHT,
    camera: Camera = Camera(),
) -> tuple[np.ndarray, np.ndarray]:
    """Frames of one design of a trajectory run, `fps` per second of video, played at `speed` x real time.

    Args:
      designs, options: the batch and options `tr` was simulated with.
      tr: `trajectory.Trajectories` (with qpos).
      design: index in the batch.

    Returns:
      (simulated time of each frame (k,), frames (k, height, width, 3) uint8).
    """
    t, qpos, at = _design_rows(tr, design)
    pick = _samples(t, fps, speed)
    return t[pick], render_frames(
        model_of(designs, options, design), qpos[pick], at[pick], width, height, camera
    )


def write(path: str | Path, images: np.ndarray, fps: float = FPS) -> Path:
    """Write frames as .mp4 (H.264 through imageio-ffmpeg) or .gif (Pillow), by the path's suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        from PIL import Image

        pics = [Image.fromarray(f) for f in images]
        pics[0].save(path, save_all=True, append_images=pics[1:], duration=round(1000 / fps), loop=0)
    elif suffix == ".mp4":
        import imageio_ffmpeg  # the ffmpeg binary from PyPI; fed raw RGB on stdin

        h, w = images.shape[1:3]
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "rawvideo"]
        cmd += ["-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", f"{fps:g}", "-i", "-", "-an", "-c:v", "libx264"]
        cmd += ["-pix_fmt", "yuv420p", "-crf", "23", "-movflags", "+faststart", str(path)]
        # close_fds=False lets subprocess use posix_spawn: no fork of a process running JAX's threads.
        p = subprocess.run(
            cmd,
            input=np.ascontiguousarray(images, np.uint8).tobytes(),
            capture_output=True,
            close_fds=False,
            check=False,
        )
        if p.returncode != 0:
            raise RuntimeError(f"ffmpeg failed writing {path}: {p.stderr.decode(errors='replace')[-2000:]}")
    else:
        raise ValueError(f"video file {path.name!r}: the suffix must be .mp4 or .gif")
    return path


def filmstrip(
    designs: Design,
    options: EngineOptions,
    tr,
    design: int = 0,
    n_frames: int = 6,
    t_range_s: tuple[float, float] | None = None,
    title: str | None = None,
    width: int = 320,
    height: int = 320,
    camera: Camera = Camera(),
) -> Figure:
    """`n_frames` frames of one design side by side, evenly spaced in time, each labelled with its time.

    Args:
      designs, options, tr: as for `frames`.
      design: index in the batch.
      n_frames: how many pictures.
      t_range_s: (start, end) of the span shown; default the whole recorded run.
      title: the figure's title (e.g. the design's values).

    Returns:
      A matplotlib Figure (no pyplot); `filmstrip_png` gives PNG bytes.
    """
    t, qpos, at = _design_rows(tr, design)
    lo, hi = t_range_s if t_range_s is not None else (t[0], t[-1])
    want = np.linspace(lo, hi, n_frames)
    pick = np.clip(np.searchsorted(t, want), 0, len(t) - 1)
    images = render_frames(model_of(designs, options, design), qpos[pick], at[pick], width, height, camera)
    fig = Figure(figsize=(1.9 * n_frames, 2.25), layout="constrained")
    axes = fig.subplots(1, n_frames, squeeze=False)[0]
    for ax, img, ti in zip(axes, images, t[pick], strict=True):
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(f"t = {ti:.2f} s", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def filmstrip_png(*args, dpi: int = 110, **kw) -> bytes:
    """`filmstrip(...)` as PNG bytes (for embedding in a report)."""
    buf = io.BytesIO()
    filmstrip(*args, **kw).savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _main(argv: list[str]) -> int:
    """Child entry: `--probe` renders one frame of a tiny scene; `--render MJB JOB OUT` renders a job."""
    if argv[:1] == ["--probe"]:
        m = mujoco.MjModel.from_xml_string(
            '<mujoco><worldbody><geom type="plane" size="1 1 .1"/>'
            '<body pos="0 0 .2"><freejoint/><geom type="sphere" size=".05" rgba="1 0 0 1"/></body>'
            "</worldbody></mujoco>"
        )
        img = _render_here(m, np.zeros((1, m.nq)) + m.qpos0, np.zeros((1, 2)), 64, 48, Camera(), False)
        print("ok" if img.std() > 0 else "blank")
        return 0 if img.std() > 0 else 1
    if argv[:1] == ["--render"] and len(argv) == 4:
        mjb, job, out = argv[1:]
        m = mujoco.MjModel.from_binary_path(mjb)
        j = np.load(job)
        width, height, seg = (int(v) for v in j["size"])
        camera = Camera(*(float(v) for v in j["camera"]))
        np.save(out, _render_here(m, j["qpos"], j["lookat"], width, height, camera, bool(seg)))
        return 0
    print(
        "usage: python -m design.report.video --probe | --render MODEL.mjb JOB.npz OUT.npy", file=sys.stderr
    )
    return 2


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
