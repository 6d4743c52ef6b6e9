"""The hopsweep CLI: exit status 2 and a located message for bad input, check, mjcf, and one real MJX run."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from results import dataset
from sweep import estimate
from sweep.cli import app

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
cli = CliRunner()


@pytest.fixture
def bad_config(tmp_path) -> Path:
    p = tmp_path / "bad.yaml"
    p.write_text("name: bad\ndesign:\n  body_mass_kg: 5.0\n  spring_k: 3000\n")
    return p


@pytest.mark.parametrize("command", ["run", "check"])
def test_bad_config_exits_2_naming_key_and_line(command, bad_config):
    r = cli.invoke(app, [command, str(bad_config)])
    assert r.exit_code == 2 and r.stdout == ""
    assert r.stderr.startswith(
        f"error: {bad_config}:4: design.spring_k: unknown key (did you mean spring_k_n_per_m?)"
    )
    assert "Traceback" not in r.stderr


def test_bad_config_from_the_installed_command_has_no_traceback(bad_config, tmp_path):
    r = subprocess.run(
        [sys.executable, "-c", "from sweep.cli import main; main()", "run", str(bad_config)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert r.returncode == 2 and r.stdout == ""
    assert f"{bad_config}:4: design.spring_k" in r.stderr and "Traceback" not in r.stderr


EXIT_PROBE = """\
import atexit, concurrent.futures, sys, threading, time
from pathlib import Path
from sweep.cli import main
late = Path(sys.argv[1])
threading.Thread(target=lambda: (time.sleep(0.3), late.write_text("written"))).start()
concurrent.futures.ThreadPoolExecutor(1).submit(lambda: None).result()  # its idle worker, never shut down
atexit.register(lambda: print("atexit ran"))
sys.argv = ["hopsweep", *sys.argv[2:]]
main()
"""


@pytest.mark.parametrize(("argv", "status"), [(["--help"], 0), (["run", "--no-such-flag"], 2)])
def test_the_command_ends_as_the_interpreter_would_without_its_teardown(tmp_path, argv, status):
    # main() ends with os._exit: its status, its piped output, atexit handlers, non-daemon threads and an
    # executor left open must come out as a normal exit's would (the executor's worker: no hang)
    late = tmp_path / "late.txt"
    r = subprocess.run(
        [sys.executable, "-c", EXIT_PROBE, str(late), *argv],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert r.returncode == status, r.stderr
    assert r.stdout.endswith("atexit ran\n"), r.stdout
    assert ("Usage: hopsweep" in r.stdout) if status == 0 else ("No such option" in r.stderr)
    assert late.read_text() == "written"


def test_out_of_bounds_value_and_missing_file_exit_2(tmp_path):
    p = tmp_path / "neg.yaml"
    p.write_text("name: neg\ndesign:\n  foot_mass_kg: {values: [0.3, 0.0]}\n")
    r = cli.invoke(app, ["check", str(p)])
    assert r.exit_code == 2 and f"{p}:3: design.foot_mass_kg: foot_mass_kg = 0.0 is not allowed" in r.stderr
    r = cli.invoke(app, ["check", str(tmp_path / "missing.yaml")])
    assert r.exit_code == 2 and "cannot read the config" in r.stderr


def test_check_counts_variants_and_chunks_without_simulating():
    t0 = time.perf_counter()
    r = cli.invoke(app, ["check", str(CONFIGS / "sweep-10k.yaml")])
    assert r.exit_code == 0, r.stderr
    assert "variants: 10000\n" in r.stdout and "chunks: 10 of 1000 variants\n" in r.stdout
    assert "estimated run time:" in r.stdout and "rough:" in r.stdout and "estimated memory:" in r.stdout
    assert time.perf_counter() - t0 < 60  # no compile; generous for a loaded 2-core CI machine


def test_mjcf_of_a_config_variant_loads_with_its_masses(tmp_path):
    out = tmp_path / "thesis.xml"
    r = cli.invoke(app, ["mjcf", str(CONFIGS / "thesis-design.yaml"), "--out", str(out)])
    assert r.exit_code == 0, r.stderr
    m = mujoco.MjModel.from_xml_path(str(out))
    # The thesis design puts all of M = 5.1066 kg in the body and 0.3 kg in the foot; mjcf.py adds 1e-6 kg
    # to the massless hip body and to the (here massless) leg so that MuJoCo accepts them: 2e-6 kg.
    assert m.body_subtreemass[0] == pytest.approx(5.1066 + 0.3 + 2e-6, rel=1e-12)


def test_mjcf_from_design_arguments(tmp_path):
    out = tmp_path / "d.xml"
    r = cli.invoke(
        app,
        [
            "mjcf",
            "--set",
            "actuator=CARE33A",
            "--set",
            "spring_k_n_per_m=5000",
            "--mode",
            "3d",
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.stderr
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.jnt_stiffness[m.joint("spring").id] == 5000.0
    for bad in (
        ["--set", "body_mass_kg=-1"],
        ["--set", "mass=3"],
        ["--set", "lead_m=wide"],
        ["--mode", "2d"],
    ):
        r = cli.invoke(app, ["mjcf", *bad, "--out", str(out)])
        assert r.exit_code == 2 and r.stderr.startswith("error: ") and "Traceback" not in r.stderr, bad


TINY = """\
name: tiny
duration_s: 1.5  # 3 hops or more: results.constraints.MIN_HOPS (at 0.3 s they were too_few_hops)
chunk_size: 4
design:
  actuator: CARE33H
  body_mass_kg: {values: [4.0, 5.1]}
  spring_k_n_per_m: {values: [3000, 3500, 4000]}
constraints:
  stroke_used_m: {max: rated}
  peak_actuator_force_n: {max: rated}
objectives:
  - minimise: total_mass_kg
"""


def test_real_mjx_run_resume_and_summary(tmp_path):
    """6 variants in chunks of 4 through the MJX engine, then chunk 0 deleted and resumed."""
    cfg_path = tmp_path / "tiny.yaml"
    cfg_path.write_text(TINY)
    out = tmp_path / "run"
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(out)])
    assert r.exit_code == 0, r.stderr
    assert f"{out}: 6 rows (2 chunks run, 0 already written)" in r.stdout
    assert "designs feasible" in r.stdout and "best by minimise total_mass_kg" in r.stdout
    assert "variants 6/6" in r.stderr  # plain progress lines: CliRunner's stderr is not a terminal
    df = pd.read_parquet(out)
    assert len(df) == 6 and set(df["status"]) == {"ok"}
    first = dataset.read_run(out)
    # The ramp controller acted in the first stance (touchdown after ~0.1 s), within the rated stroke.
    assert (first["stroke_used_m"] > 0).all() and first["feasible"].any()
    # Analytic columns belong to their own row: (2.20) pi sqrt(M / k), M = body + 3 actuators + leg.
    sprung = first["body_mass_kg"] + 3 * first["actuator_mass_kg"] + first["leg_mass_kg"]
    np.testing.assert_allclose(
        first["stance_time_thesis_s"], np.pi * np.sqrt(sprung / first["spring_k_n_per_m"]), rtol=1e-12
    )
    dataset.chunk_path(out, 0).unlink()
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(out), "--resume"])
    assert r.exit_code == 0, r.stderr
    assert "(1 chunks run, 1 already written)" in r.stdout
    pd.testing.assert_frame_equal(dataset.read_run(out), first)  # MJX is deterministic: same rows


# ---- help, verbs, check (issue 10: A9, A10, B18) -----------------------------------------------------


def test_help_imports_no_heavy_module_and_answers_fast(tmp_path):
    code = (
        "import sys, time; t = time.perf_counter(); import sweep.cli; "
        "heavy = [m for m in ('jax', 'mujoco', 'pandas', 'pyarrow', 'numpy') if m in sys.modules]; "
        "print(heavy, time.perf_counter() - t)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    heavy, seconds = r.stdout.rsplit(" ", 1)
    assert heavy == "[]", heavy  # each command imports what it needs when it runs
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-c", "from sweep.cli import main; main()", "run", "--help"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=60,
    )
    assert r.returncode == 0 and "Usage: hopsweep run [OPTIONS] CONFIG" in r.stdout
    assert time.perf_counter() - t0 < 5  # about 0.3 s here; generous for a loaded machine


@pytest.mark.parametrize("command", ["", "run", "check", "optimise", "mjcf", "simulate", "analyse", "report"])
def test_help_labels_no_flag_bool_and_names_arguments_alike(command):
    r = cli.invoke(app, [*([command] if command else []), "--help"], terminal_width=100)
    assert r.exit_code == 0, r.stderr
    assert "<bool>" not in r.stdout and "{" not in r.stdout.split("\n\n")[0]
    usage = next(line for line in r.stdout.splitlines() if "Usage:" in line)
    if command in ("run", "check", "optimise", "simulate"):
        assert usage.rstrip().endswith(" CONFIG"), usage
    if command in ("analyse", "report"):
        assert usage.rstrip().endswith(" RUN_DIR"), usage
    if command == "mjcf":
        assert usage.rstrip().endswith(" [CONFIG]"), usage


def test_analyse_help_lists_the_formats_and_tables_render_has():
    from results import render
    from sweep import cli_report

    assert cli_report.FORMATS == render.FORMATS and cli_report.TABLES == render.TABLES


def test_mjcf_set_takes_a_comma_list_as_simulate_design_does(tmp_path):
    one, two = tmp_path / "one.xml", tmp_path / "two.xml"
    r = cli.invoke(app, ["mjcf", "--set", "actuator=CARE33A,spring_k_n_per_m=5000", "--out", str(one)])
    assert r.exit_code == 0, r.stderr
    r = cli.invoke(
        app, ["mjcf", "--set", "actuator=CARE33A", "--set", "spring_k_n_per_m=5000", "--out", str(two)]
    )
    assert r.exit_code == 0, r.stderr
    assert one.read_text() == two.read_text()
    r = cli.invoke(app, ["mjcf", "--set", "spring_k_n_per_m=5000,spring_k_n_per_m=6000", "--out", str(one)])
    assert r.exit_code == 2 and "given twice" in r.stderr


def test_check_warns_in_hours_above_an_hour_and_counts_the_end_of_run_read(tmp_path):
    p = tmp_path / "big.yaml"
    p.write_text(
        "name: big\nduration_s: 60.0\nsamples: 100000\nchunk_size: 1000\nstep_check: off\n"
        "design:\n  spring_k_n_per_m: {uniform: [2000, 5000]}\n"
    )
    r = cli.invoke(app, ["check", str(p)])
    assert r.exit_code == 0, r.stderr
    # 100 chunks of 1000 variants x 120,000 steps at the MJX engine's batch-1000 rate of the DC motor
    # (the configs' default), plus model building, one compile and the start-up
    c = estimate.ENGINES["mjx"]
    hours = (
        c.overhead_s
        + c.compile_s["vertical:dc_motor"]
        + 100
        * (1000 * 120_000 * c.s_per_step(1000, "vertical", "dc_motor") + c.build_s[0] + 1000 * c.build_s[1])
    ) / 3600
    assert hours > 1 and f"estimated run time: {hours:.1f} h (" in r.stdout
    assert r.stderr.startswith(f"warning: the run would take about {hours:.1f} hours here")
    assert "the summary reads every row" in r.stdout  # 1e5 rows x 2.2 kB > one chunk in the engine


def test_simulate_prints_each_designs_values_and_metrics(tmp_path):
    p = tmp_path / "short.yaml"
    p.write_text((CONFIGS / "thesis-design.yaml").read_text().replace("duration_s: 3.0", "duration_s: 0.5"))
    out = tmp_path / "sim"
    r = cli.invoke(
        app,
        [
            "simulate",
            str(p),
            "--output",
            str(out),
            "--design",
            "spring_k_n_per_m=3000,lead_m=0.01",
            "--design",
            "spring_k_n_per_m=4000",
        ],
    )
    assert r.exit_code == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "2 designs simulated (differing in spring_k_n_per_m, lead_m)"
    assert lines[1] == "design 0: spring_k_n_per_m = 3000, lead_m = 0.01"
    assert "  status: ok" in lines and any(line.startswith("  stance_time_s: 0.1") for line in lines)
    assert "design 1: spring_k_n_per_m = 4000, lead_m = 0.005" in lines
    assert lines[-1].startswith("wrote ") and f" files in {out}/: series.parquet, hops.parquet, " in lines[-1]


def test_every_user_error_the_cli_catches_names_an_exception_class():
    # cli_errors looks the classes up by name (so that an error costs no import): a moved or renamed one
    # would turn its messages back into tracebacks.
    import importlib

    from sweep import cli_errors

    for module, name in cli_errors.USER_ERRORS:
        cls = getattr(importlib.import_module(module), name)
        assert isinstance(cls, type) and issubclass(cls, Exception), (module, name)
    assert cli_errors.is_user_error(cli_errors.UsageError("x")) and not cli_errors.is_user_error(KeyError())
