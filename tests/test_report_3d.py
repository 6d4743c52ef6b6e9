"""`hopsweep report` of a 3D run: the "Hopping in 3D" section (status map over base radius, top designs'
paths, tilt and leg angle, filmstrip), loading cleanly in headless Chromium."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from types import SimpleNamespace

import chromium_page
import matplotlib.image
import pandas as pd
import pytest
import tiny_run

from design.report import report, video

ARTIFACTS = Path(os.environ.get("HOPSWEEP_TEST_ARTIFACTS") or tempfile.gettempdir()) / "hopsweep-artifacts"
CONFIG_3D = """\
name: tiny-3d
mode: 3d
engine: native
duration_s: 1.5
timestep_s: 0.0005
chunk_size: 6
design:
  base_radius_m: {values: [0.01, 0.1, 0.15]}
  spring_k_n_per_m: {values: [3500, 5000]}
  actuator: CARE33H
  initial_tilt_deg: 1.0
  drop_height_m: 0.05
controller:
  kind: raibert
  target_apex_m: 0.05
constraints:
  max_tilt_deg: {max: 10}
  drift_m: {max: 0.2}
objectives:
  - minimise: total_mass_kg
report:
  top_designs: 2
"""
"""Six raibert hoppers released 1 degree off vertical, 1.5 s (3-4 hops): the 0.01 m base has too little
leverage and falls (about 0.45 s), 0.1 and 0.15 m hop in place (measured: max tilt 2.1 and 1.5 deg)."""


@pytest.fixture(scope="module")
def report_3d(tmp_path_factory):
    base = tmp_path_factory.mktemp("r3d")
    (base / "tiny3d.yaml").write_text(CONFIG_3D)
    result = tiny_run.invoke("run", base / "tiny3d.yaml", "--output", base / "run")
    assert result.exit_code == 0, result.stderr
    result = tiny_run.invoke("report", base / "run", "--output", base / "out")
    assert result.exit_code == 0, result.stderr
    return base / "run", base / "out"


def _gl_works() -> bool:
    try:
        video.backend()
    except video.GLUnavailable:
        return False
    return True


def test_3d_report_has_the_section_map_and_paths(report_3d):
    run, out = report_3d
    rows = pd.read_parquet(run)
    assert set(rows.loc[rows["base_radius_m"] == 0.01, "status"]) == {"fell"}
    assert (rows.loc[rows["base_radius_m"] > 0.05, "status"] == "ok").all()
    html = (out / "report.html").read_text()
    markdown = (out / "report.md").read_text()
    assert "Hopping in 3D" in html
    names = {p.stem for p in (out / "figures").glob("*.png")}
    assert {"status_map", "paths_3d", "attitude_3d"} <= names
    for name in ("status_map", "paths_3d", "attitude_3d"):
        image = matplotlib.image.imread(out / "figures" / f"{name}.png")
        assert image.shape[0] > 200 and image.shape[1] > 200
        assert f"](figures/{name}.png)" in markdown
    # the map's caption says which radii hop, with numbers
    assert "4 of 6 designs hopped to the end" in markdown
    assert "0.01: 2 fell at" in markdown and "0.15: 2 ok (" in markdown and "max tilt" in markdown
    assert "gains are not among the run" in markdown  # no gain columns yet: spring on the other axis
    # a raibert run balances: no claim that it cannot; fields of the vertical model are left out
    assert "does not balance a 3D hopper" not in html and "no balance control" not in html
    fixed = markdown.split("Fixed parameters", 1)[1].split("Engine **", 1)[0]
    assert "left out, as they do nothing in a `3d` run" in fixed and "planariser_friction_n" in fixed
    assert "| planariser_friction_n |" not in fixed and "| foot_placement_gain_s |" in fixed
    assert "| motor_resistance_ohm |" in fixed  # 3D runs the DC motor by default: its fields act
    if _gl_works():
        assert "filmstrip" in names and "last whole hop" in markdown
    else:
        assert "No filmstrip of the top design" in markdown


def test_3d_report_loads_in_headless_chromium(report_3d):
    _, out = report_3d
    if chromium_page.find_chromium() is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (apt-get install -y chromium)")
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    page = chromium_page.inspect(out / "report.html", ARTIFACTS / "report-3d.png")
    assert page.console_errors == [] and page.failed_requests == []
    names = {p.stem for p in (out / "figures").glob("*.png")}
    plots = {p["figure"] for p in page.plots}  # interactive: their PNGs sit in <noscript>
    assert plots == {"fig-feasible_region", "fig-parallel", "fig-sensitivity"}
    assert {i["figure"] for i in page.images} == {f"fig-{n}" for n in names} - plots
    assert all(i["complete"] and i["width"] > 0 and i["height"] > 0 for i in page.images)


NO_SENSITIVITY = SimpleNamespace(sensitivity=pd.DataFrame())


def test_map_puts_base_radius_against_the_varied_gains():
    rows = pd.DataFrame(
        {
            "base_radius_m": [0.05, 0.1, 0.05, 0.1],
            "spring_k_n_per_m": [3000.0, 3000.0, 4000.0, 4000.0],
            "foot_placement_gain_s": [0.02, 0.02, 0.05, 0.05],
            "attitude_kp_n_m_per_rad": [10.0, 20.0, 10.0, 20.0],
        }
    )
    r = SimpleNamespace(rows=rows, params=["spring_k_n_per_m", "base_radius_m"], a=NO_SENSITIVITY)
    assert report._map_axes(r) == [
        ("base_radius_m", "foot_placement_gain_s"),
        ("base_radius_m", "attitude_kp_n_m_per_rad"),
    ]
    lone = SimpleNamespace(rows=rows[["base_radius_m"]], params=["base_radius_m"], a=NO_SENSITIVITY)
    assert report._map_axes(lone) == [("base_radius_m", None)]
