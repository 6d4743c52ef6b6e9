"""Configs a determined user breaks (issue 10, B13-B15): each exits 2 naming its key, never a traceback."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from sweep import config
from sweep.cli import app

BASE = "name: bad\nduration_s: 1.0\n"
BAD = {
    "uniform to inf": ("samples: 4\ndesign:\n  body_mass_kg: {uniform: [3, .inf]}\n", "design.body_mass_kg"),
    "range wider than a float": (
        "samples: 4\ndesign:\n  body_mass_kg: {uniform: [-1.0e308, 1.0e308]}\n",
        "design.body_mass_kg",
    ),
    "a trillion samples": ("samples: 1000000000000\ndesign:\n  body_mass_kg: {uniform: [3, 6]}\n", "samples"),
    "a trillion grid points": (
        "design:\n  body_mass_kg: {linspace: [3, 6, 1000000000000]}\n",
        "body_mass_kg",
    ),
    "timestep longer than the run": ("timestep_s: 0.005\nduration_s: 0.001\n", "timestep_s"),
    "an hour and more": ("duration_s: 1.0e12\n", "duration_s"),
    "min above max": ("constraints:\n  stance_time_s: {min: 0.2, max: 0.1}\n", "constraints.stance_time_s"),
    "min nan": ("constraints:\n  stance_time_s: {min: .nan}\n", "constraints.stance_time_s"),
    "target apex inf": ("controller:\n  kind: energy\n  target_apex_m: .inf\n", "controller.target_apex_m"),
    "chunk_size true": ("chunk_size: true\n", "chunk_size"),
    "duration yes": ("duration_s: yes\n", "duration_s"),
    "samples without a distribution": ("samples: 10\ndesign:\n  body_mass_kg: 4.0\n", "samples"),
    "name climbing out of runs/": ("name: ../../x\n", "name"),
    "alias bomb": ("design:\n  body_mass_kg: &a 4.0\n  foot_mass_kg: *a\n", "alias"),
    "unclosed brace": ("design: {body_mass_kg: 4.0\n", "not closed"),
    "integer key": ("design:\n  1: 4.0\n", "bad.yaml:4: design[1]"),
    "planariser friction in 3d": (
        "mode: 3d\ndesign:\n  planariser_friction_n: 1.0\n",
        "design.planariser_friction_n",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_config_exits_2_naming_the_key(case, tmp_path):
    text, key = BAD[case]
    body = text if text.startswith("name:") else BASE + text
    if "duration_s" in text:
        body = body.replace("duration_s: 1.0\n", "", 1)
    p = tmp_path / "bad.yaml"
    p.write_text(body)
    result = CliRunner().invoke(app, ["check", str(p)])
    assert result.exit_code == 2, (case, result.output)
    assert key in result.stderr, (case, result.stderr)
    assert (
        "Traceback" not in result.stderr
        and result.exception is None
        or isinstance(result.exception, SystemExit)
    )


def test_exponent_notation_is_a_number_everywhere():
    cfg = config.parse(
        "name: x\nduration_s: 5e-1\ndesign:\n  spring_k_n_per_m: 3e3\n  body_mass_kg: {values: [4e0, 5]}\n"
    )
    assert cfg.duration_s == 0.5 and cfg.design.spring_k_n_per_m == 3000.0
    assert cfg.design.body_mass_kg.values == [4.0, 5.0]


def test_non_utf8_config_exits_2(tmp_path):
    p = tmp_path / "latin1.yaml"
    p.write_bytes("name: x\n# caf\xe9\n".encode("latin-1"))
    result = CliRunner().invoke(app, ["check", str(p)])
    assert result.exit_code == 2 and "not UTF-8" in result.stderr and "Traceback" not in result.stderr


def test_a_timestep_too_coarse_for_some_designs_is_named_before_the_run(tmp_path):
    # A 5 g foot on the default ground and stops: its stop damping B / m is 4e4 /s, so a user-fixed
    # 0.5 ms step is 40x too coarse for it. check (and run, through the same function) warn on stderr.
    p = tmp_path / "light.yaml"
    p.write_text(
        "name: light\nduration_s: 0.2\ntimestep_s: 0.0005\ndesign:\n  foot_mass_kg: {values: [0.005, 0.3]}\n"
    )
    result = CliRunner().invoke(app, ["check", str(p)])
    assert result.exit_code == 0
    assert "1 variants above 0.5: timestep_s <= 1.25e-05 resolves them" in result.stdout
    assert result.stderr.startswith("warning: timestep_s = 0.0005 is too coarse for 1 of 2 designs")
    assert "they need timestep_s <= 1.25e-05 (or timestep_s: auto)" in result.stderr
    from sweep import assemble, stepscan

    cfg = config.load(p)
    warning = stepscan.warning(stepscan.scan(assemble.design_space(cfg), cfg.engine_options()))
    assert warning.startswith("warning: timestep_s = 0.0005 is too coarse for 1 of 2 designs")


def test_the_auto_step_fits_every_design_and_check_says_which_steps(tmp_path):
    # The default, timestep_s: auto, puts the 5 g foot on 0.5 ms / 2^6 (ratio 0.31) and the 0.3 kg foot
    # on 0.5 ms: no warning.
    p = tmp_path / "light.yaml"
    p.write_text("name: light\nduration_s: 0.2\ndesign:\n  foot_mass_kg: {values: [0.005, 0.3]}\n")
    result = CliRunner().invoke(app, ["check", str(p)])
    assert result.exit_code == 0 and result.stderr == ""
    assert (
        "timestep_s: auto (1 at 0.0005 s, 1 at 7.81e-06 s); fastest model rate x timestep: at most 0.41"
        in (result.stdout)
    )
