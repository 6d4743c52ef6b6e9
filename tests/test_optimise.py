"""Design search: jnp metrics, gradients (local and at design scale), the optimiser against a grid,
infeasible configs, the re-check by the forward engine, and the files written.

The optimiser runs on the thesis reduced model (cheap, pure JAX); MJX appears in one tiny forward-mode
gradient test. Compiled functions are shared through session fixtures (one Evaluator per problem).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from fake_engine import FakeEngine
from typer.testing import CliRunner

from design.search import optimise as opt
from design.search import problem as prob
from mjx_model import metrics, params
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.engine import final_hopstate
from mjx_model.engines import get_engine
from mjx_model.params import Design
from mjx_model.thesis import engine as thesis
from results import constraints as cons
from results import dataset, search_files
from sweep import assemble, config, runner
from sweep.cli import app

PITCH = dict(
    actuator_mass_kg=0.0, leg_mass_kg=0.0, foot_mass_kg=0.3, leg_damping_n_s_per_m=5.0, drop_height_m=0.10
)
"""The thesis design (configs/pitch-problem.yaml) without its body mass and spring."""

TWO_PARAMETERS = """
name: two
engine: thesis
duration_s: 1.5
design: {actuator: CARE33H, actuator_mass_kg: 0.0, leg_mass_kg: 0.0, drop_height_m: 0.05}
controller: {kind: ramp}
constraints:
  stance_time_s: {min: 0.16}
objectives:
  - minimise: total_mass_kg
optimise:
  parameters: [body_mass_kg, spring_k_n_per_m]
  bounds: {body_mass_kg: [1.0, 10.0], spring_k_n_per_m: [1000, 8000]}
  starts: 4
  steps: 40
"""
"""Lightest hopper whose stance lasts 0.16 s: the answer lies on the stance-time constraint at the
softest spring, so it is a genuine constrained optimum (the body-mass bound does not bind)."""

GRID_N = 21
"""Grid points per parameter for the reference grid search (log-spaced: 12% steps in body mass)."""


@pytest.fixture(scope="session")
def two():
    cfg = config.parse(TWO_PARAMETERS)
    problem = assemble.optimise_problem(cfg)
    return cfg, problem, opt.Evaluator(problem)


# ---- metrics inside JAX ----------------------------------------------------------------------------


def test_jnp_metrics_equal_the_numpy_summary():
    d = Design.stack([Design.from_catalogue("CARE33H", **PITCH, body_mass_kg=m) for m in (3.0, 5.1066)])
    hs = thesis.compiled(Controller("ramp"), 2000, 0.0005)(thesis.designs_jax(d))
    got = metrics.summarise(hs, thesis.designs_jax(d))  # jax.numpy, as inside the optimiser's jit
    want = metrics.summarise(jax.tree.map(np.asarray, hs), d)
    assert int(want["n_hops"].min()) >= 2  # enough hops that the steady means are not the first hop alone
    for name in metrics.METRIC_NAMES:
        # Same arithmetic in float64, only the summation order may differ: agreement to 1e-12 relative.
        np.testing.assert_allclose(np.asarray(got[name]), want[name], rtol=1e-12, atol=1e-15, err_msg=name)


# ---- gradients -------------------------------------------------------------------------------------


def _pitch_problem(parameter: str, low: float, high: float, duration_s: float = 3.0) -> prob.Problem:
    """One-parameter problem on the pitch design: maximise energy_margin_j, unconstrained."""
    base = Design.from_catalogue("CARE33H", **PITCH, body_mass_kg=5.1066, spring_k_n_per_m=3500.0)
    return prob.Problem(
        axes=(prob.Axis(parameter, low, high),),
        base=base,
        actuator=None,
        constraints=(),
        objective=cons.Objective("maximise", "energy_margin_j"),
        controller=Controller("ramp"),
        options=EngineOptions(duration_s=duration_s),
        penalty=1.0,
    )


@pytest.fixture(scope="session")
def mass_problem():
    problem = _pitch_problem("body_mass_kg", 2.0, 15.0)
    return problem, opt.Evaluator(problem)


def test_jvp_matches_a_finite_difference_on_a_smooth_case():
    # 1 s: the drop, two stances and a flight. Over the +-h interval no event moves by a step and no
    # limit (force clip, stop) switches, so J is smooth there. (Over 3 s the same +-2e-6 relative
    # interval already holds a kink: the difference is 2% off the jvp, and agrees again at 1e-7.)
    problem = _pitch_problem("body_mass_kg", 2.0, 15.0, duration_s=1.0)
    ev = opt.Evaluator(problem)
    scales = {"objective": 1.0}
    t0 = float(problem.axes[0].coordinate(5.1066))
    h = 1e-6  # in the unit box: 2e-6 relative in body mass
    g, _ = ev.jvp_gradient(jnp.array([[t0]]), scales)
    pm = ev.parts(jnp.array([[t0 + h], [t0 - h]]), scales)
    cols = ev.columns(np.array([[t0 + h], [t0 - h]]))
    assert cols["n_hops"][0] == cols["n_hops"][1] >= 2
    assert cols["stance_time_s"][0] == cols["stance_time_s"][1]
    fd = float(pm["J"][0] - pm["J"][1]) / (2 * h)
    # Central difference error (h^2 times the third derivative) plus round-off (1e-16 |J| / h):
    # measured 4e-9 relative; 1e-6 leaves room for neither to matter.
    assert float(g[0, 0]) == pytest.approx(fd, rel=1e-6)


def test_smoothed_gradient_follows_the_trend_that_the_jvp_misses(mass_problem):
    problem, ev = mass_problem
    scales = {"objective": 1.0}
    t0 = float(problem.axes[0].coordinate(5.1066))
    # The trend at design scale: a straight line through J over body mass 4.2 to 6.2 kg (+-20%).
    span = np.log(1.2) / np.log(15.0 / 2.0)
    ts = np.linspace(t0 - span, t0 + span, 41)[:, None]
    j = np.asarray(ev.parts(jnp.asarray(ts), scales)["J"])
    trend = np.polyfit(ts[:, 0], j, 1)[0]
    central = [
        float(np.diff(np.asarray(ev.parts(jnp.array([[t0 - s], [t0 + s]]), scales)["J"]))[0]) / (2 * s)
        for s in (np.log(1.05) / np.log(7.5), np.log(1.10) / np.log(7.5))  # +-5% and +-10% of the mass
    ]
    jvp = float(ev.jvp_gradient(jnp.array([[t0]]), scales)[0][0, 0])
    eps = np.random.default_rng(0).standard_normal((64, 1))
    sigma = opt.smoothing_scales(problem, 0.05)
    g = float(opt.smoothed_gradient(ev, jnp.array([[t0]]), eps, sigma, scales)[0][0, 0])
    # The case is rugged: the local derivative is 10x or more off the trend (measured ~100x).
    assert abs(jvp - trend) > 10 * abs(trend)
    # Design-scale central differences have the trend's sign (their size still carries the sawtooth:
    # measured 1.4x and 1.1x the trend over +-5% and +-10%).
    assert all(np.sign(c) == np.sign(trend) for c in central)
    # The smoothed slope (64 antithetic pairs, sigma 5%) has the trend's sign and size: 64 pairs leave a
    # sampling error of about 15% (measured here 12%), and smoothing over +-5% adds the bend; so 30%.
    assert np.sign(g) == np.sign(trend) and g == pytest.approx(trend, rel=0.3)


class _Quadratic:
    """A stand-in evaluator whose J is a known quadratic: the smoothed slope must be its exact gradient."""

    A = np.array([[2.0, 0.5], [0.5, 1.0]])
    b = np.array([-1.0, 0.3])

    def parts(self, t, scales):
        x = np.asarray(t)
        return {"J": jnp.asarray(0.5 * np.einsum("np,pq,nq->n", x, self.A, x) + x @ self.b)}


def test_smoothed_gradient_is_exact_for_a_quadratic():
    t = jnp.array([[0.3, 0.6], [0.5, 0.5]])
    eps = np.random.default_rng(1).standard_normal((3, 2))
    g, _ = opt.smoothed_gradient(_Quadratic(), t, eps, np.array([0.2, 0.1]), {})
    # Antithetic differences cancel the even terms exactly, and least squares over 3 >= 2 directions
    # recovers the linear term: exact up to float64 round-off.
    np.testing.assert_allclose(np.asarray(g), np.asarray(t) @ _Quadratic.A + _Quadratic.b, rtol=1e-10)


@pytest.mark.slow  # ~30 s: an MJX compile for the primal and another for its jvp
def test_mjx_forward_mode_gradient_matches_finite_difference():
    options = EngineOptions(duration_s=0.3, timestep_s=0.0005)
    d = Design.stack([Design.from_catalogue("CARE33H", drop_height_m=0.05)] * 2)
    x0 = float(d.motor_speed_rev_per_s[0])

    def work(speed):
        dz = jax.tree.map(jnp.asarray, d).replace(motor_speed_rev_per_s=speed)
        return final_hopstate(d, Controller("ramp"), options, dz).work_j

    _, dwork = jax.jvp(work, (jnp.full(2, x0),), (jnp.ones(2),))
    h = 1e-5 * x0
    fd = work(jnp.array([x0 + h, x0 * 1.05])) - work(jnp.array([x0 - h, x0 / 1.05]))
    fd = np.asarray(fd) / np.array([2 * h, x0 * (1.05 - 1 / 1.05)])
    # First stance only (0.3 s): touchdown comes before the actuators move, so no event depends on the
    # speed and the work is smooth in it. The +-1e-5 difference has error ~h^2: 1e-6 relative; the
    # +-5% difference carries the curvature of the work (measured 4e-5 relative): 1e-3.
    assert float(dwork[0]) == pytest.approx(fd[0], rel=1e-6)
    assert float(dwork[0]) == pytest.approx(fd[1], rel=1e-3)


# ---- the optimiser ---------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def two_grid(two):
    _, problem, ev = two
    g = np.linspace(0.0, 1.0, GRID_N)
    t = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    return t, ev.columns(t)


@pytest.fixture(scope="session")
def two_outcome(two, tmp_path_factory):
    cfg, _, ev = two
    out = tmp_path_factory.mktemp("two")
    return runner.optimise(cfg, output=out, evaluator=ev), out


def test_optimiser_reaches_the_grid_best_from_several_starts(two, two_grid, two_outcome):
    _, problem, _ = two
    t, cols = two_grid
    feasible = cols["stance_time_s"] >= 0.16
    i = int(np.argmin(np.where(feasible, cols["total_mass_kg"], np.inf)))
    assert 0 < t[i, 0] < 1  # the constraint, not the mass bound, sets the answer
    outcome, _ = two_outcome
    best = opt.best_iterates(problem, outcome.history)
    met = best["margin_stance_time_s"] >= 0
    # Within the grid's resolution: one grid step (1 / (GRID_N - 1) of the unit box) in each parameter.
    coords = best[["t_body_mass_kg", "t_spring_k_n_per_m"]].to_numpy()
    near = (np.abs(coords - t[i]) <= 1.0 / (GRID_N - 1)).all(axis=1)
    assert (met & near).sum() >= 2, best
    # ... and no worse than the grid's best feasible mass by more than one grid step (12% in mass).
    assert best.loc[met, "total_mass_kg"].min() <= cols["total_mass_kg"][i]
    ratio = (10.0 / 1.0) ** (1.0 / (GRID_N - 1))
    assert best.loc[met, "total_mass_kg"].min() >= cols["body_mass_kg"][i] / ratio


def test_reported_designs_are_re_simulated_and_re_checked(two_outcome):
    outcome, out = two_outcome
    d = outcome.designs
    # The re-check ran the config's engine (thesis here) on every candidate: its rows have the engine's
    # metrics, the margins computed from them by design/constraints.py, and feasibility from those.
    again = get_engine("thesis")(
        Design.from_columns({f: d[f].to_numpy() for f in Design.field_names()}),
        Controller("ramp"),
        EngineOptions(duration_s=1.5, actuator_model="dc_motor"),  # the config's default actuator model
    )
    np.testing.assert_array_equal(d["stance_time_s"].to_numpy(), again.metrics["stance_time_s"])
    np.testing.assert_array_equal(d["margin_stance_time_s"].to_numpy(), d["stance_time_s"].to_numpy() - 0.16)
    assert (d["feasible"] == (d["margin_stance_time_s"] >= 0) & (d["status"] == "ok")).all()
    assert d["source"].iloc[0] == "reference" and d["source"].str.startswith("catalogue").sum() == 3
    assert outcome.summary.n_feasible >= 1
    # The history: per start and step, parameters, objective, penalties.
    h = pd.read_parquet(out / opt.FOLDER / "history.parquet")
    assert len(h) == 4 * 41 and set(h["step"]) == set(range(41))
    assert {"body_mass_kg", "spring_k_n_per_m", "total_mass_kg", "penalty", "margin_stance_time_s"} <= set(h)
    pd.testing.assert_frame_equal(pd.read_parquet(out / opt.FOLDER / "designs.parquet"), d)


def test_re_check_overrides_the_search_engine(two, tmp_path):
    cfg, _, ev = two
    # A forward engine with other numbers (FakeEngine: the analytic stance time with gravity): what is
    # reported must be its numbers and its verdicts, not the search engine's.
    cfg = cfg.model_copy(update={"optimise": cfg.optimise.model_copy(update={"steps": 2})})
    fake = FakeEngine()
    outcome = runner.optimise(cfg, output=tmp_path, engine=fake, evaluator=ev)
    d = outcome.designs
    assert fake.calls == [len(d)]
    np.testing.assert_allclose(d["stance_time_s"], d["stance_time_analytic_s"], rtol=1e-12)
    assert (d["feasible"] == (d["stance_time_s"] >= 0.16)).all()


INFEASIBLE = TWO_PARAMETERS.replace("stance_time_s: {min: 0.16}", "stance_time_s: {min: 5.0}").replace(
    "steps: 40", "steps: 3"
)


def test_a_config_no_design_meets_names_the_constraint_and_how_close(two, tmp_path):
    _, _, ev = two  # the same problem but for the bound, which is not part of the compiled function
    cfg = config.parse(INFEASIBLE)
    outcome = runner.optimise(cfg, output=tmp_path, evaluator=opt.Evaluator(assemble.optimise_problem(cfg)))
    s = outcome.summary
    assert s.n_feasible == 0
    b = s.binding
    assert b.constraint.key == "stance_time_s" and b.n_excluded == len(outcome.designs)
    closest = outcome.designs["stance_time_s"].max()
    assert b.nearest_margin == pytest.approx(closest - 5.0)
    text = opt.format_outcome(outcome)
    assert "binding constraint: 5 <= stance_time_s excludes" in text
    assert f"misses it by {5.0 - closest:.4g}" in text


# ---- grid search outputs ---------------------------------------------------------------------------


def test_search_files_hold_the_feasible_set_the_front_and_the_best(tmp_path):
    rng = np.random.default_rng(0)
    rows = pd.DataFrame(
        {
            "variant": np.arange(40),
            "status": "ok",
            "total_mass_kg": rng.uniform(3, 12, 40),
            "energy_margin_j": rng.normal(0, 1, 40),
        }
    )
    rows["feasible"] = rows["energy_margin_j"] > -0.5
    rows["margin_energy_margin_j"] = rows["energy_margin_j"] + 0.5
    objectives = [cons.Objective("minimise", "total_mass_kg"), cons.Objective("maximise", "energy_margin_j")]
    summary = cons.summarise(rows, [cons.Constraint.parse("energy_margin_j", min=-0.5)], objectives)
    paths = search_files.write(tmp_path, rows, objectives, summary)
    front = pd.read_parquet(paths["pareto"])
    f = rows[rows["feasible"]]
    # Brute force: a feasible row is on the front unless another is lighter-or-equal with more-or-equal
    # margin, strictly better in one.
    dominated = [
        (
            (f["total_mass_kg"] <= r.total_mass_kg)
            & (f["energy_margin_j"] >= r.energy_margin_j)
            & ((f["total_mass_kg"] < r.total_mass_kg) | (f["energy_margin_j"] > r.energy_margin_j))
        ).any()
        for r in f.itertuples()
    ]
    assert sorted(front["variant"]) == sorted(f["variant"][~np.array(dominated)])
    assert len(pd.read_parquet(paths["feasible"])) == int(rows["feasible"].sum())
    best = pd.read_parquet(paths["best"])
    assert list(best["objective"]) == ["total_mass_kg", "energy_margin_j"]
    assert best["variant"].iloc[0] == f.loc[f["total_mass_kg"].idxmin(), "variant"]
    assert best["variant"].iloc[1] == f.loc[f["energy_margin_j"].idxmax(), "variant"]
    assert paths["best"].parent.name.startswith("_")  # pyarrow's discovery skips it


# ---- the command line ------------------------------------------------------------------------------


def test_run_writes_search_files_beside_rows_that_read_parquet_ignores(tmp_path):
    p = tmp_path / "grid.yaml"
    p.write_text(
        "name: grid\nengine: thesis\nduration_s: 2.0\n"  # 3 hops at k = 2000 (results.constraints.MIN_HOPS)
        "design: {actuator: CARE33H, spring_k_n_per_m: {values: [2000, 3500, 6000]}}\n"
        "constraints: {stance_time_s: {min: 0.20}}\nobjectives: [{minimise: spring_k_n_per_m}]\n"
        f"output: {tmp_path / 'run'}\n"
    )
    r = CliRunner().invoke(app, ["run", str(p)])
    assert r.exit_code == 0, r.stderr
    rows = pd.read_parquet(tmp_path / "run")  # the sweep's rows only
    assert sorted(rows["variant"]) == [0, 1, 2]
    feasible = pd.read_parquet(tmp_path / "run" / search_files.FOLDER / "feasible.parquet")
    assert sorted(feasible["variant"]) == sorted(rows.loc[rows["feasible"], "variant"])
    assert 0 < len(feasible) < 3  # the stiffest spring's stance is too short
    best = pd.read_parquet(tmp_path / "run" / search_files.FOLDER / "best.parquet")
    assert best["spring_k_n_per_m"].iloc[0] == feasible["spring_k_n_per_m"].min()


def test_optimise_command_prints_the_summary_and_rejects_a_config_without_optimise(tmp_path):
    p = tmp_path / "two.yaml"
    p.write_text(TWO_PARAMETERS)
    r = CliRunner().invoke(app, ["optimise", str(p), "--output", str(tmp_path / "out"), "--steps", "2"])
    assert r.exit_code == 0, r.stderr
    assert "variant 0: reference" in r.stdout and "designs feasible" in r.stdout
    assert "best by minimise total_mass_kg" in r.stdout
    assert len(pd.read_parquet(tmp_path / "out" / opt.FOLDER / "history.parquet")) == 4 * 3
    p.write_text(TWO_PARAMETERS.split("optimise:")[0])
    r = CliRunner().invoke(app, ["optimise", str(p)])
    assert r.exit_code == 2 and "no `optimise:` section" in r.stderr and "Traceback" not in r.stderr


def test_optimise_section_errors_name_the_key_and_line():
    text = TWO_PARAMETERS.replace(
        "bounds: {body_mass_kg: [1.0, 10.0], spring_k_n_per_m: [1000, 8000]}",
        "bounds: {body_mass_kg: [1.0, 10.0]}\n  reference: {spring_k: 3000}",
    )
    with pytest.raises(config.ConfigError) as e:
        config.parse(text, "two.yaml")
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines, 1) if "parameters:" in line)
    ref = next(i for i, line in enumerate(lines, 1) if "reference:" in line)
    msg = str(e.value)
    assert f"two.yaml:{at}: optimise.parameters[1]: 'spring_k_n_per_m' has no bounds" in msg
    assert f"two.yaml:{ref}: optimise.reference.spring_k: 'spring_k' is not a design parameter" in msg


KILLED_SEARCH = """
import sys
from mjx_model import runtime
runtime.configure()
from sweep import config, runner
runner.optimise(config.load({cfg!r}), output={out!r})
"""


def test_optimise_killed_then_resumed_ends_with_the_uninterrupted_answer(two_outcome, tmp_path):
    outcome, _ = two_outcome
    p = tmp_path / "two.yaml"
    p.write_text(TWO_PARAMETERS)
    out = tmp_path / "killed"
    folder = out / opt.FOLDER
    proc = subprocess.Popen(
        [sys.executable, "-c", KILLED_SEARCH.format(cfg=str(p), out=str(out))],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 240
    while len(dataset.finished_chunks(folder)) < 8 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, err.decode()[-2000:]
    done = len(dataset.finished_chunks(folder))
    assert 8 <= done < 43  # 1 calibration + 40 steps + the final evaluation + the re-check
    resumed = runner.optimise(config.load(p), output=out, resume=True)
    # Replayed from the finished chunks, then continued: the same history, the same re-checked answers.
    pd.testing.assert_frame_equal(resumed.history, outcome.history)
    pd.testing.assert_frame_equal(resumed.designs, outcome.designs)
    m = dataset.read_manifest(folder)
    assert m["sessions"][-1]["chunks_run"] == 43 - done and m["status"] == "finished"


def test_optimise_warns_when_re_checked_designs_are_too_stiff_for_their_step():
    from sweep.stepscan import coarse_answer_warning

    designs = pd.DataFrame(
        {
            "timestep_s": [0.0005, 0.0005],
            "stiffest_mode_dt_ratio": [0.42, 0.83],
            "timestep_too_coarse": [False, True],
        }
    )
    warning = coarse_answer_warning(designs)
    assert warning is not None and "1 of 2 re-checked designs" in warning and "0.83" in warning
    assert "timestep_s: auto" in warning
    assert coarse_answer_warning(designs.assign(timestep_too_coarse=False)) is None


RECHECK_SCENARIOS = "scenarios:\n  tolerance: {spring_k_n_per_m: 0.05}\n  count: 2\n"


@pytest.mark.parametrize(
    ("engine", "scenarios", "padded"),
    [("thesis", "", True), ("thesis", RECHECK_SCENARIOS, True), ("mjx", "", False)],
)
def test_re_check_runs_in_the_search_batch_shape(monkeypatch, tmp_path, engine, scenarios, padded):
    """When the search ran on the re-check's engine, the re-check's engine calls have the search's batch
    shape (the candidates padded), so no second program compiles, and its rows are the candidates' own.
    A search on another engine (the thesis model for an MJX config) leaves the re-check's batch whole."""
    fake = FakeEngine()
    monkeypatch.setattr(runner, "get_engine", lambda name: fake)
    monkeypatch.setattr("sweep.chunk.get_engine", lambda name: fake)
    text = TWO_PARAMETERS.replace("engine: thesis", f"engine: {engine}")
    text = text.replace("starts: 4", "starts: 4\n  method: tpe").replace("steps: 40", "steps: 2") + scenarios
    out = runner.optimise(config.parse(text), output=tmp_path)
    per_design = 3 if scenarios else 1  # the nominal and 2 draws
    n = len(out.designs)
    assert fake.calls[:2] == [4 * per_design] * 2  # the search: 2 batches of 4 trials
    expected = [4 * per_design] * -(-n // 4) if padded else [n * per_design]
    assert fake.calls[2:] == expected
    if not scenarios:  # the fake's stance time is a formula of the design: each row is its own design's
        d = out.designs
        designs = Design(**{f: d[f].to_numpy() for f in Design.field_names()})
        np.testing.assert_array_equal(d["stance_time_s"], params.stance_time_gravity_s(designs))
