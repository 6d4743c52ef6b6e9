"""`hopsweep report` and `simulate`: a self-contained page that loads cleanly in headless Chromium, figures
that decode, trajectories that reproduce the sweep, and clear refusals."""

from __future__ import annotations

import base64
import math
import os
import re
import shutil
import tempfile
from pathlib import Path

import chromium_page
import matplotlib.image
import numpy as np
import pandas as pd
import plotly.offline
import pytest
import tiny_run

from design.report import document, figures, interactive, report
from design.report.document import fmt
from design.search import sampling
from mjx_model import trajectory
from mjx_model.metrics import METRIC_NAMES
from results import analyse, dataset
from results import sensitivity as sens
from sweep import config, runner

ARTIFACTS = Path(os.environ.get("HOPSWEEP_TEST_ARTIFACTS") or tempfile.gettempdir()) / "hopsweep-artifacts"
"""Where the report screenshot goes for a person to look at (not the repository)."""
REFERENCE = "{spring_k_n_per_m: 3500, body_mass_kg: 6.0}"
"""The report fixture's reference design: variant 5 of the tiny grid."""


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory):
    return tiny_run.build(tmp_path_factory.getbasetemp())


@pytest.fixture(scope="session")
def report_dir(run_dir, tmp_path_factory):
    """The report of a copy of the tiny run whose config asks for the Bode plot and two trajectories."""
    # The same rows with a `report:` section: it is outside the config hash, so the run is resumed as is.
    run = tmp_path_factory.mktemp("report") / "run"
    shutil.copytree(run_dir, run)
    text = tiny_run.CONFIG + "report:\n  bode: true\n  top_designs: 2\n  reference: " + REFERENCE + "\n"
    (run.parent / "tiny.yaml").write_text(text)
    runner.run(config.load(run.parent / "tiny.yaml"), output=run, resume=True)
    out = run.parent / "out"
    result = tiny_run.invoke("report", run, "--output", out)
    assert result.exit_code == 0, result.stderr
    return out


def _pngs(report_dir: Path) -> list[Path]:
    return sorted((report_dir / "figures").glob("*.png"))


def test_report_writes_html_markdown_and_figures_that_decode(report_dir):
    pngs = _pngs(report_dir)
    names = {p.stem for p in pngs}
    assert {
        "feasible_region",
        "pareto",
        "sensitivity",
        "trajectories",
        "actuation",
        "energy_budget",
        "pitch_problem",
        "bode",
        "energy_budget_reference",
    } <= names
    markdown = (report_dir / "report.md").read_text()
    for p in pngs:
        image = matplotlib.image.imread(p)
        assert image.shape[0] > 100 and image.shape[1] > 100
        assert f"](figures/{p.name})" in markdown


INTERACTIVE = {"feasible_region", "parallel", "pareto", "sensitivity"}
"""The report fixture's interactive figures (plotly): parallel coordinates only on the page."""
HOVER_JS = """(async () => {
  const gd = document.getElementById('plot-pareto');
  const i = gd.data.findIndex(t => t.name === 'feasible');
  Plotly.Fx.hover(gd, [{curveNumber: i, pointNumber: 0}]);
  await new Promise(r => setTimeout(r, 200));
  return Array.from(gd.querySelectorAll('.hoverlayer .hovertext tspan.line')).map(t => t.textContent);
})()"""
"""Hover over the first feasible design of the Pareto plot through plotly's own API; the label's lines."""


def test_html_embeds_exactly_the_figures_and_fetches_nothing(report_dir):
    html = (report_dir / "report.html").read_text()
    embedded = re.findall(r'<img [^>]*src="data:image/png;base64,([^"]+)"', html)
    assert sorted(base64.b64decode(e) for e in embedded) == sorted(p.read_bytes() for p in _pngs(report_dir))
    assert html.count(plotly.offline.get_plotlyjs()) == 1  # plotly's script, inlined once
    page = re.sub(r"<script>.*?</script>", "", html, flags=re.S)  # the page outside its scripts
    sources = re.findall(r'\b(?:src|href)="([^"]*)"', page)
    assert all(s.startswith(("data:", "#")) for s in sources), [s[:40] for s in sources]
    assert "<script" not in page and "<link" not in page and "@import" not in page
    assert set(re.findall(r'<div id="plot-([^"]+)"', html)) == INTERACTIVE
    markdown = (report_dir / "report.md").read_text()
    assert "(an interactive figure: see report.html)" in markdown  # the parallel coordinates
    # each version under its own caption: the page's dots, the Markdown's cells
    assert "Hover over a design for its parameters" in page and "Hover over a design" not in markdown
    assert "The green part of a cell" in markdown


def test_report_states_the_question_and_provenance(report_dir, run_dir):
    html = (report_dir / "report.html").read_text()
    manifest = dataset.read_manifest(run_dir)
    for text in (
        "The question",
        "Provenance",
        "0.15 &lt;= stance_time_s",
        "minimise <code>total_mass_kg</code>",
        manifest["config_hash"],
        "The pitch problem",
        "Thesis transfer function (7.8)",
    ):
        assert text in html


def test_fixed_parameters_leave_out_what_does_nothing_in_the_run(report_dir):
    # a vertical run with the DC motor and the ramp controller: no 3D or raibert fields
    markdown = (report_dir / "report.md").read_text()
    fixed = markdown.split("Fixed parameters", 1)[1].split("Engine **", 1)[0]
    for name in ("initial_tilt_deg", "foot_friction", "foot_placement_gain_s", "attitude_kp_n_m_per_rad"):
        assert f"| {name} |" not in fixed and name in fixed.split("\n", 1)[0], name
    for name in ("planariser_friction_n", "leg_damping_n_s_per_m", "motor_resistance_ohm"):
        assert f"| {name} |" in fixed, name


def test_default_report_sits_in_the_run_folder_without_the_bode_plot(run_dir, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    paths = report.build(run, tiny_run.settings(run))
    assert paths["html"].parent == run / report.DEFAULT_DIR
    assert not (paths["figures"] / "bode.png").exists()  # the tiny config does not ask for it
    assert 'id="fig-bode"' not in paths["html"].read_text()
    assert len(pd.read_parquet(run)) == 8  # the figures beside the data are not read as data


def test_report_loads_in_headless_chromium(report_dir):
    if chromium_page.find_chromium() is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (apt-get install -y chromium)")
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    shot = ARTIFACTS / "report.png"
    page = chromium_page.inspect(report_dir / "report.html", shot, evaluate={"hover": HOVER_JS})
    assert page.console_errors == []
    assert page.failed_requests == []
    assert page.requests and all(u.startswith(("file:", "data:")) for u in page.requests), page.requests
    assert page.title == "hopsweep report: tiny"
    expected = {f"fig-{p.stem}" for p in _pngs(report_dir)} - {f"fig-{n}" for n in INTERACTIVE}
    assert {i["figure"] for i in page.images} == expected and len(page.images) == len(expected)
    for image in page.images:
        assert image["complete"] and image["width"] > 0 and image["height"] > 0, image
    plots = {p["figure"]: p for p in page.plots}
    assert set(plots) == {f"fig-{n}" for n in INTERACTIVE}
    assert all(p["svg"] > 0 for p in plots.values())
    assert plots["fig-feasible_region"]["points"] == 8 + 1  # two parameters: one map, and the reference
    assert plots["fig-parallel"]["parcoords"] >= 3 and plots["fig-parallel"]["gl_pixels"] > 1000
    assert plots["fig-pareto"]["points"] > 0 and plots["fig-sensitivity"]["heatmap"] == 1
    png = matplotlib.image.imread(shot)
    assert png.shape[1] == 1200 and png.shape[0] > 2000  # the whole page, not the first screen


@pytest.mark.parametrize("n_params", [1, 3, 4])
def test_feasible_region_of_one_to_four_parameters_draws_in_chromium(n_params, tmp_path):
    # one parameter: a strip (SVG); three or more: the lower half of a scatter-plot matrix (WebGL)
    if chromium_page.find_chromium() is None:
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    rng = np.random.default_rng(1)
    params = ["body_mass_kg", "spring_k_n_per_m", "lead_m", "base_radius_m"][:n_params]
    rows = pd.DataFrame({p: rng.choice([1.0, 2.0, 4.0, 8.0], 40) for p in params})
    rows = rows.assign(
        variant=range(40), status="ok", feasible=rng.random(40) < 0.5, margin_x=rng.normal(size=40)
    )
    labels = pd.Series(np.where(rows["feasible"], "feasible", "x"), index=rows.index)
    doc = document.Document("maps")
    doc.figure(
        "map",
        None,
        "a map",
        interactive.feasible_region(rows, labels, params, ["margin_x"], {}, {"lead_m"}, rows.iloc[0]),
    )
    page = chromium_page.inspect(doc.write(tmp_path)["html"], tmp_path / "map.png")
    assert page.console_errors == []
    (plot,) = page.plots
    if n_params == 1:
        assert plot["points"] == 40 + 1
    else:
        assert plot["traces"] == ["splom"] * 3 and plot["gl_pixels"] > 1000


def test_global_sensitivity_figure_is_interactive_in_chromium(tmp_path):
    # Sobol indices of y = x0 (x1 does nothing; x0 > 0.8 fails): one bar pair per output and parameter
    if chromium_page.find_chromium() is None:
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    params = [sens.Parameter("x0", 0.0, 1.0), sens.Parameter("x1", 0.0, 1.0)]
    unit = sampling.unit_sample("saltelli", 64, 2, seed=0)
    failed = unit[:, 0] > 0.8
    rows = pd.DataFrame({"x0": unit[:, 0], "x1": unit[:, 1], "status": np.where(failed, "fell", "ok")})
    rows = rows.assign(feasible=~failed, y=np.where(failed, np.nan, unit[:, 0]))
    s = sens.analyse(rows, params, ["y"], "sobol", seed=0)
    doc = document.Document("indices")
    doc.figure("what-matters", figures.global_sensitivity(s), "indices", interactive.global_sensitivity(s))
    page = chromium_page.inspect(doc.write(tmp_path)["html"], tmp_path / "indices.png")
    assert page.console_errors == [] and page.images == []  # the PNG sits in <noscript>
    (plot,) = page.plots
    assert plot["traces"] == ["bar"] * 2 * len(s.outputs)  # S1 and ST per output
    assert plot["bars"] == 2 * len(s.outputs) * len(params)


def test_hovering_a_point_shows_its_design_and_margins(report_dir, run_dir):
    if chromium_page.find_chromium() is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (apt-get install -y chromium)")
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    page = chromium_page.inspect(
        report_dir / "report.html", ARTIFACTS / "report-hover.png", evaluate={"hover": HOVER_JS}
    )
    lines = page.evaluated["hover"]
    assert lines and re.fullmatch(r"variant \d+", lines[0]), lines
    rows = analyse.load_run(run_dir).rows.set_index("variant")
    row = rows.loc[int(lines[0].split()[1])]
    assert row["feasible"]  # a point of the trace of feasible designs
    shown = dict(line.split(" = ", 1) for line in lines[1:] if " = " in line)
    for column in ("spring_k_n_per_m", "body_mass_kg", "margin_stance_time_s", "margin_energy_margin_j"):
        assert shown[column] == fmt(row[column]), (column, shown[column], row[column])


@pytest.mark.parametrize("case", sorted(tiny_run.BROKEN))
def test_report_refuses_a_broken_run_folder_with_exit_2(run_dir, tmp_path, case):
    bad, phrase = tiny_run.broken(case, run_dir, tmp_path)
    result = tiny_run.invoke("report", bad, "--output", tmp_path / "out")
    assert result.exit_code == 2
    assert result.stderr.startswith("error: ") and phrase in result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert not (tmp_path / "out").exists()


def test_resimulated_trajectories_reproduce_the_sweep(run_dir):
    # The sweep ran on the native engine (mujoco.batch, energies from mjENBL_ENERGY, constraint power
    # split from qfrc_constraint); trajectory.py steps MjData itself and measures energies with mj_mulM
    # and constraint rows. Same model, solver and float64: they differ by rounding only (measured
    # 1e-13 relative), so 1e-9 relative (1e-12 absolute for near-zero values) leaves room for the
    # order of summation and nothing else; event times must match to the step.
    run = analyse.load_run(run_dir)
    rows = run.rows.iloc[[0, 3, 5]]
    s = tiny_run.settings(run.path)
    tr = trajectory.simulate(report.designs_of(rows), s.controller, s.options)
    assert list(tr.metrics["status"]) == list(rows["status"])
    for name in METRIC_NAMES:
        if name != "status":
            np.testing.assert_allclose(
                tr.metrics[name].to_numpy(float),
                rows[name].to_numpy(float),
                rtol=1e-9,
                atol=1e-12,
                err_msg=name,
            )


@pytest.mark.slow
def test_resimulated_trajectories_reproduce_the_mjx_engine():
    # The MJX engine (float64) and trajectory.py run the same model, solver settings, controller and
    # hop logic; measured agreement is 4e-13 relative, so 1e-9 is rounding with room to spare. The
    # energy controller exercises the apex feedback (and the release height counted as an apex).
    from mjx_model.contract import EngineOptions
    from mjx_model.controller import Controller
    from mjx_model.engine import simulate
    from mjx_model.params import Design

    designs = Design.from_columns({"spring_k_n_per_m": [3000.0, 6000.0], "body_mass_kg": [4.0, 6.0]})
    options, controller = EngineOptions(duration_s=0.5), Controller("energy")
    engine = simulate(designs, controller, options).metrics
    tr = trajectory.simulate(designs, controller, options).metrics
    for name in METRIC_NAMES:
        if name != "status":
            np.testing.assert_allclose(
                tr[name].to_numpy(float), np.asarray(engine[name], float), rtol=1e-9, atol=1e-12, err_msg=name
            )


def test_series_is_every_step_and_agrees_with_the_hop_records(run_dir):
    run = analyse.load_run(run_dir)
    s = tiny_run.settings(run.path)
    options = s.options
    tr = trajectory.simulate(report.designs_of(run.rows.iloc[[2]]), s.controller, options)
    s = tr.series
    assert len(s) == options.n_steps
    np.testing.assert_allclose(np.diff(s["time_s"]), options.timestep_s, rtol=1e-9)
    # Each recorded apex is the foot clearance where the base is highest in that flight (the hop logic
    # takes the step at which the base stops rising: the highest step, or the one after it).
    hops = tr.hops
    assert np.isfinite(hops["apex_m"]).sum() >= 1
    lift = s["time_s"][~s["in_stance"] & s["in_stance"].shift(fill_value=False)].to_numpy()
    land = s["time_s"][s["foot_on_ground"] & ~s["foot_on_ground"].shift(fill_value=False)].to_numpy()
    for hop in hops.itertuples():
        if math.isfinite(hop.apex_m):
            end = land[land > lift[hop.hop]]
            flight = s[(s["time_s"] > lift[hop.hop]) & (s["time_s"] < (end[0] if len(end) else np.inf))]
            top = flight.index.get_loc(flight["base_height_m"].idxmax())
            candidates = flight["foot_clearance_m"].iloc[top : top + 2].to_numpy()
            assert np.min(np.abs(candidates - hop.apex_m)) < 1e-12


def test_bode_of_the_thesis_transfer_function():
    # The figure draws mjx_model.thesis.transfer's (7.8), the one definition of it: M = 50, c = 500,
    # k = 1000 give |H(0)| = 1/k = -60 dB and poles -5 +- sqrt(5) (the quadratic formula:
    # (-500 +- sqrt(500^2 - 4 * 50 * 1000)) / 100). At 1e-4 rad/s the magnitude is within 1e-6 dB of its
    # static value (c w / k = 5e-5).
    from mjx_model.thesis import transfer

    h = transfer.SecondOrder()
    bode = transfer.bode(h, np.array([1e-4, 1e4]))
    assert float(bode.magnitude_db[0]) == pytest.approx(-60.0, abs=1e-6)
    assert float(bode.magnitude_db[1]) == pytest.approx(20 * np.log10(1 / (50 * 1e8)), abs=1e-3)  # M w^2
    poles = np.sort_complex(np.asarray(transfer.poles_rad_per_s(h)))[::-1]
    np.testing.assert_allclose(poles.real, [-5 + math.sqrt(5), -5 - math.sqrt(5)], rtol=1e-12)
    np.testing.assert_allclose(poles.imag, 0.0, atol=1e-12)
    fig = figures.bode()
    lines = fig.axes[0].get_lines()
    np.testing.assert_allclose(lines[0].get_ydata()[0], 20 * np.log10(1 / 1000.0), atol=1e-3)
    drawn = sorted(ln.get_xdata()[0] for ln in lines[1:])  # the poles' dotted lines
    np.testing.assert_allclose(drawn, [5 - math.sqrt(5), 5 + math.sqrt(5)], rtol=1e-12)


def test_simulate_writes_series_and_plots(run_dir, tmp_path):
    config = run_dir.parent / "tiny.yaml"
    out = tmp_path / "sim"
    result = tiny_run.invoke(
        "simulate",
        config,
        "--design",
        "spring_k_n_per_m=3500,body_mass_kg=5.1",
        "--design",
        "spring_k_n_per_m=6000,body_mass_kg=4",
        "--output",
        out,
    )
    assert result.exit_code == 0, result.stderr
    assert "design 0: body_mass_kg = 5.1, spring_k_n_per_m = 3500" in result.stdout
    assert "  peak_actuator_force_n:" in result.stdout  # a constrained column of the config
    series = pd.read_parquet(out / "series.parquet")
    metrics = pd.read_parquet(out / "metrics.parquet")
    assert sorted(series["design"].unique()) == [0, 1]
    assert list(metrics["spring_k_n_per_m"]) == [3500.0, 6000.0]
    assert list(metrics["body_mass_kg"]) == [5.1, 4.0]
    assert list(metrics["drop_height_m"]) == [0.05, 0.05]  # the config's fixed value
    assert set(trajectory.SERIES_COLUMNS) <= set(series.columns)
    for name in ("trajectories", "actuation-0", "actuation-1"):
        assert matplotlib.image.imread(out / f"{name}.png").shape[0] > 100


def test_simulate_names_a_single_design_and_prints_the_configs_own_columns(tmp_path):
    # a 3D raibert config bounding tilt and drift: one --design prints its fields and those columns
    config = tmp_path / "c3d.yaml"
    config.write_text(
        "name: c3d\nmode: 3d\nengine: native\nduration_s: 0.3\ntimestep_s: 0.001\n"
        "design:\n  spring_k_n_per_m: {values: [3500, 5000]}\ncontroller:\n  kind: raibert\n"
        "constraints:\n  max_tilt_deg: {max: 10}\n  drift_m: {max: 0.2}\n"
    )
    result = tiny_run.invoke(
        "simulate", config, "--design", "spring_k_n_per_m=3500", "--output", tmp_path / "s"
    )
    assert result.exit_code == 0, result.stderr
    assert "design 0: spring_k_n_per_m = 3500\n" in result.stdout
    assert "  max_tilt_deg:" in result.stdout and "  drift_m:" in result.stdout


@pytest.mark.parametrize(
    "args, phrase",
    [
        (["--design", "spring_k_n_per_m=3500"], "body_mass_kg varies in the config"),
        (["--design", "no_such_field=1"], "not a design field"),
        (["--design", "spring_k_n_per_m=soft,body_mass_kg=5"], "a number"),
        (["--design", "spring_k_n_per_m=-1,body_mass_kg=5"], "spring_k_n_per_m"),
        (["--row", "99"], "--row 99"),
    ],
)
def test_simulate_refuses_bad_designs_with_exit_2(run_dir, tmp_path, args, phrase):
    result = tiny_run.invoke("simulate", run_dir.parent / "tiny.yaml", *args, "--output", tmp_path / "sim")
    assert result.exit_code == 2
    assert phrase in result.stderr and "Traceback" not in result.stderr + result.stdout


def test_simulate_a_row_of_the_space(run_dir, tmp_path):
    result = tiny_run.invoke("simulate", run_dir.parent / "tiny.yaml", "--row", "5", "--output", tmp_path)
    assert result.exit_code == 0, result.stderr
    metrics = pd.read_parquet(tmp_path / "metrics.parquet")
    row = analyse.load_run(run_dir).rows.set_index("variant").loc[5]
    # one design: named by what the config varies, not as "the config's design"
    line = next(x for x in result.stdout.splitlines() if x.startswith("design 0: "))
    assert f"spring_k_n_per_m = {row['spring_k_n_per_m']:.4g}" in line and "body_mass_kg = " in line
    assert "the config's design" not in result.stdout
    assert metrics["spring_k_n_per_m"].iloc[0] == row["spring_k_n_per_m"]
    assert metrics["stance_time_s"].iloc[0] == pytest.approx(row["stance_time_s"], rel=1e-9)


def test_report_settings_are_checked():
    base = "name: x\nreport:\n  "
    with pytest.raises(config.ConfigError, match="report.top_designs"):
        config.parse(base + "top_designs: 0\n")
    with pytest.raises(config.ConfigError, match="allowed: top_designs, bode, reference"):
        config.parse(base + "colour: red\n")
    with pytest.raises(config.ConfigError, match="report.reference.stiffness.*not a design parameter"):
        config.parse(base + "reference: {stiffness: 3500}\n")
    assert config.parse(base + "bode: true\n").report.bode
    assert config.parse(base + "reference: {lead_m: 0.005}\n").report.reference == {"lead_m": 0.005}
    assert config.parse("name: x\n").report.model_dump() == {"top_designs": 3, "bode": False, "reference": {}}


FELL_CONFIG = """\
name: all-fell
mode: 3d
engine: native
duration_s: 1.0
timestep_s: 0.0005
chunk_size: 8
design:
  actuator: CARE33H
  initial_tilt_deg: 10
  base_radius_m: {values: [0.05, 0.08, 0.12, 0.2]}
  spring_k_n_per_m: {values: [2500, 5000]}
  drop_height_m: 0.05
controller:
  kind: ramp
constraints:
  stance_time_s: {min: 0.10}
  energy_margin_j: {min: 0.0}
  peak_actuator_force_n: {max: rated}
objectives:
  - minimise: total_mass_kg
  - maximise: energy_margin_j
"""
"""Eight 3D hoppers released 10 degrees off vertical: with no balance control every one falls within
1 s (measured with the gripping foot: 0.39-0.54 s), the wider bases and stiffer springs last longer."""


@pytest.fixture(scope="module")
def fell_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("fell")
    (base / "fell.yaml").write_text(FELL_CONFIG)
    result = tiny_run.invoke("run", base / "fell.yaml", "--output", base / "run")
    assert result.exit_code == 0, result.stderr
    return base / "run", result.stdout


def test_run_summary_of_an_all_fell_sweep_does_not_contradict_itself(fell_run):
    _, stdout = fell_run
    assert "0 of 8 designs feasible (8 fell: excluded by their status)" in stdout
    assert "every constraint is met" not in stdout
    assert "excluded by its status (8 fell)" in stdout


def test_report_of_a_run_where_every_design_fell_says_what_happened(fell_run, tmp_path):
    run, _ = fell_run
    assert set(pd.read_parquet(run)["status"]) == {"fell"}
    out = tmp_path / "out"
    result = tiny_run.invoke("report", run, "--output", out)
    assert result.exit_code == 0, result.stderr
    html = (out / "report.html").read_text()
    assert "How the designs failed" in html and "Of 8 designs, 8 fell" in html
    # The report names the parameter time-to-fall moves most with, as analyse ranks it (with the gripping
    # foot: the spring, rho +0.87, before the base radius, +0.49; both delay the fall).
    sens = analyse.analyse(analyse.load_run(run)).sensitivity
    fall = sens[sens["target"] == "end_time_s"]
    top = fall.loc[fall["spearman_rho"].abs().idxmax(), "parameter"]
    assert fall.set_index("parameter").loc["base_radius_m", "spearman_rho"] > 0
    assert f"moves most with <code>{top}</code>" in html
    assert "The pitch problem" not in html  # a 3D run: the section does not apply
    names = {p.stem for p in _pngs(out)}
    assert {"time_to_fall", "sensitivity", "status_map", "paths_3d", "attitude_3d"} <= names
    assert "Hopping in 3D" in html and "seen from above, of the longest-lasting designs" in html
    assert not names & {"pareto", "feasible_region", "trajectories", "pitch_problem"}
    if chromium_page.find_chromium() is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (apt-get install -y chromium)")
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    page = chromium_page.inspect(out / "report.html", ARTIFACTS / "report-all-fell.png")
    assert page.console_errors == [] and page.failed_requests == []
    assert {i["figure"] for i in page.images} == {f"fig-{n}" for n in names - {"sensitivity"}}
    assert {p["figure"] for p in page.plots} == {"fig-sensitivity"}  # its interactive version
    assert all(i["complete"] and i["width"] > 0 for i in page.images)


def test_report_marks_the_reference_design_with_its_own_row_and_budget(report_dir, run_dir):
    html = (report_dir / "report.html").read_text()
    markdown = (report_dir / "report.md").read_text()
    row = analyse.load_run(run_dir).rows.set_index("variant").loc[5]
    assert "The reference design" in html and "variant 5 of the run" in html
    assert '<tr class="reference"><td class="text">reference' in html
    assert f"energy margin {row['energy_margin_j']:.4g} J per hop" in markdown
    assert 'id="fig-energy_budget_reference"' in html


def test_a_reference_outside_the_grid_is_re_simulated(run_dir, tmp_path):
    # k = 3000 is not on the tiny grid: the reference's row comes from the native re-simulation, its
    # other parameters (body mass 4) from the nearest design.
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    s = tiny_run.settings(run)
    s = report.Settings(
        s.report.model_copy(update={"reference": {"spring_k_n_per_m": 3000.0, "body_mass_kg": 4.0}}),
        s.options,
        s.controller,
    )
    paths = report.build(run, s)
    html = paths["html"].read_text()
    assert (
        "not in the run&#x27;s design space: re-simulated" in html or "not in the run's design space" in html
    )
    assert (paths["figures"] / "energy_budget_reference.png").exists()
