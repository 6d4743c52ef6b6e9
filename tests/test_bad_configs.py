"""Configs a determined user breaks (issue 10, B13-B15): each exits 2 naming its key, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from sweep import config
from sweep.cli import app

BASE = "name: bad\nduration_s: 1.0\n"
CONFIGS = Path(__file__).resolve().parent.parent / "configs"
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
    "name climbing out of runs/": ("name: ../../x\n", "name: '../../x' is not allowed"),
    "alias bomb": ("design:\n  body_mass_kg: &a 4.0\n  foot_mass_kg: *a\n", "alias"),
    "unclosed brace": ("design: {body_mass_kg: 4.0\n", "not closed"),
    "integer key": ("design:\n  1: 4.0\n", "bad.yaml:4: design[1]"),
    "planariser friction in 3d": (
        "mode: 3d\ndesign:\n  planariser_friction_n: 1.0\n",
        "design.planariser_friction_n",
    ),
}

OPT = (
    "objectives:\n  - minimise: total_mass_kg\noptimise:\n  parameters: [body_mass_kg]\n"
    "  bounds: {body_mass_kg: [3, 6]}\n"
)
"""An optimise section that passes (lines 3-7 after BASE): a case adds its one bad key on line 8."""
SLURM = "cluster:\n  kind: slurm\n  cores: 4\n  memory: 8GB\n"
"""A batch-queue section that passes (lines 3-6 after BASE)."""
LINED = {
    # the optimise problem, refused by `optimise` when it builds the search: now by check
    "thesis engine in 3d": ("mode: 3d\n" + OPT + "  engine: thesis\n", "9: optimise.engine", "vertical only"),
    "jvp on mjx": (OPT + "  engine: mjx\n  gradient: jvp\n", "9: optimise.gradient", "differentiates"),
    "reference beyond its own rest length": (
        OPT + "  reference: {actuator_attach_depth_m: 0.5}\n",
        "8: optimise.reference",
        "actuator_attach_depth_m",
    ),
    # finite numbers in every section
    "learning rate inf": (OPT + "  learning_rate: .inf\n", "8: optimise.learning_rate", "finite"),
    "penalty nan": (OPT + "  penalty: .nan\n", "8: optimise.penalty", "finite"),
    "smoothing inf": (OPT + "  smoothing: .inf\n", "8: optimise.smoothing", "finite"),
    "optimise reference nan": (
        OPT + "  reference: {spring_k_n_per_m: .nan}\n",
        "8: optimise.reference.spring_k_n_per_m",
        "finite",
    ),
    "optimise bounds inf": (
        OPT.replace("[3, 6]", "[3, .inf]"),
        "7: optimise.bounds.body_mass_kg[1]",
        "finite",
    ),
    "optimise starts true": (OPT + "  starts: true\n", "8: optimise.starts", "integer"),
    "report reference inf": ("report:\n  reference: {body_mass_kg: .inf}\n", "4: report.reference", "finite"),
    "report top designs 2.5": ("report:\n  top_designs: 2.5\n", "4: report.top_designs", "integer"),
    "scenario drop nan": ("scenarios:\n  drop_height_m: .nan\n", "4: scenarios.drop_height_m", "finite"),
    "robust quantile inf": (
        "scenarios:\n  drop_height_m: 0.1\n  robust: {quantile: .inf}\n",
        "5: scenarios.robust.quantile",
        "finite",
    ),
    "robust quantile true": (
        "scenarios:\n  drop_height_m: 0.1\n  robust: {quantile: true}\n",
        "5: scenarios.robust.quantile",
        "a valid number",
    ),
    "cluster timeout nan": (
        "cluster:\n  connect_timeout_s: .nan\n",
        "4: cluster.connect_timeout_s",
        "finite",
    ),
    "motor voltage inf": ("design:\n  supply_voltage_v: .inf\n", "4: design.supply_voltage_v", "finite"),
    "leg friction nan": ("design:\n  leg_friction_n: .nan\n", "4: design.leg_friction_n", "finite"),
    "raibert gain inf": (
        "mode: 3d\ncontroller:\n  kind: raibert\n  attitude_kp_n_m_per_rad: .inf\n",
        "6: controller.attitude_kp_n_m_per_rad",
        "finite",
    ),
    "target velocity nan": (
        "mode: 3d\ncontroller:\n  kind: raibert\n  target_velocity_m_per_s: [.nan, 0]\n",
        "6: controller.target_velocity_m_per_s[0]",
        "finite",
    ),
    # a distribution's bounds as a range, whatever the draws
    "scenario drop height below 0": (
        "scenarios:\n  drop_height_m: {uniform: [-0.05, 0.15]}\n  count: 4\n",
        "4: scenarios.drop_height_m",
        "the range [-0.05, 0.15] reaches -0.05; allowed: a range with both ends drop_height_m >= 0",
    ),
    "design lhs spring reaching 0": (
        "samples: 4\ndesign:\n  spring_k_n_per_m: {lhs: [0, 5000]}\n",
        "5: design.spring_k_n_per_m",
        "both ends spring_k_n_per_m > 0",
    ),
    "raibert gain range below 0": (
        "mode: 3d\nsamples: 2\ncontroller:\n  kind: raibert\n"
        "  foot_placement_gain_s: {uniform: [-0.1, 0.1]}\n",
        "7: controller.foot_placement_gain_s",
        ">= 0",
    ),
    "tilt range beyond 45 degrees": (
        "mode: 3d\nscenarios:\n  initial_tilt_deg: {uniform: [-5, 60]}\n  count: 2\n",
        "5: scenarios.initial_tilt_deg",
        "reaches 60",
    ),
    "stroke range past the actuator's own": (
        "samples: 4\ndesign:\n  actuator_stroke_m: {uniform: [0.1, 0.6]}\n",
        "5: design.actuator_stroke_m",
        "at an end of a range (whatever the seed draws): actuator_stroke_m = 0.6 is not allowed",
    ),
    "own stroke range below the stroke": (
        "samples: 4\ndesign:\n  actuator_stroke_m: 0.45\n  actuator_max_stroke_m: {uniform: [0.3, 0.6]}\n",
        "6: design.actuator_max_stroke_m",
        "actuator_max_stroke_m = 0.3",
    ),
    "stroke tolerance past the actuator's own": (
        "design:\n  actuator_stroke_m: 0.47\nscenarios:\n  tolerance: {actuator_stroke_m: 0.1}\n  count: 4\n",
        "6: scenarios.tolerance.actuator_stroke_m",
        "at an end of its band (whatever the seed draws): actuator_stroke_m = 0.517 is not allowed",
    ),
    "optimise bounds below 0": (
        OPT.replace("[3, 6]", "[-3, 6]"),
        "7: optimise.bounds.body_mass_kg",
        "the range [-3, 6] reaches -3",
    ),
    "optimise reference negative": (
        OPT + "  reference: {spring_k_n_per_m: -5}\n",
        "8: optimise.reference.spring_k_n_per_m",
        "spring_k_n_per_m = -5 is not allowed",
    ),
    "report reference zero mass": (
        "report:\n  reference: {body_mass_kg: 0}\n",
        "4: report.reference.body_mass_kg",
        "body_mass_kg > 0",
    ),
    # patterns as strict as their documentation
    "scheduler port 99999": ("cluster:\n  scheduler: tcp://head:99999\n", "4: cluster.scheduler", "1-65535"),
    "scheduler port 0": ("cluster:\n  scheduler: head:0\n", "4: cluster.scheduler", "1-65535"),
    "walltime 25:99:00": (SLURM + "  walltime: '25:99:00'\n", "7: cluster.walltime", "seconds < 60"),
    "walltime without seconds": (SLURM + "  walltime: '02:00'\n", "7: cluster.walltime", "HH:MM:SS"),
    "walltime 1-24:00:00": (SLURM + "  walltime: 1-24:00:00\n", "7: cluster.walltime", "HH:MM:SS"),
    # one line, at the key's own line
    "timestep 1.0": ("timestep_s: 1.0\n", "3: timestep_s", "must be auto or a fixed step in seconds"),
    "timestep fast": ("timestep_s: fast\n", "3: timestep_s", "must be auto or a fixed step in seconds"),
    "constraint min fast": (
        "constraints:\n  stance_time_s: {min: fast}\n",
        "4: constraints.stance_time_s.min",
        "must be a finite number or rated",
    ),
    "workers and scheduler": (
        "cluster:\n  workers: 2\n  scheduler: tcp://h:8786\n",
        "5: cluster.scheduler",
        "workers and scheduler both given",
    ),
    "a batch key on a local cluster": (
        "cluster:\n  workers: 2\n  cores: 4\n",
        "5: cluster.cores",
        "batch queue",
    ),
    "workers with slurm": (SLURM + "  workers: 2\n", "7: cluster.workers", "workers with kind: slurm"),
    "slurm without memory": ("cluster:\n  kind: slurm\n  cores: 4\n", "4: cluster.kind", "needs memory"),
    # a condition or key with no effect in the mode
    "tilt grid in vertical mode": (
        "scenarios:\n  initial_tilt_deg: {values: [-5, 5]}\n",
        "4: scenarios.initial_tilt_deg",
        "acts in mode 3d only",
    ),
    "foot friction grid in vertical design": (
        "design:\n  foot_friction: {values: [0.5, 1.0]}\n",
        "4: design.foot_friction",
        "acts in mode 3d only",
    ),
    "raibert gain grid under ramp": (
        "controller:\n  attitude_kp_n_m_per_rad: {values: [10, 20]}\n",
        "4: controller.attitude_kp_n_m_per_rad",
        "a gain of kind raibert",
    ),
    "optimising a 3d field in vertical mode": (
        OPT.replace("[body_mass_kg]", "[body_mass_kg, initial_tilt_deg]").replace(
            "{body_mass_kg: [3, 6]}", "{body_mass_kg: [3, 6], initial_tilt_deg: [-5, 5]}"
        ),
        "6: optimise.parameters[1]",
        "acts in mode 3d only",
    ),
    # the output folder, tried as run would make it
    "output under a missing root": ("output: /proc/hopsweep-no/run\n", "3: output", "cannot be created"),
}
"""Case -> (text after BASE, `LINE: key` the one message starts with, what it says)."""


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


@pytest.mark.parametrize("case", sorted(LINED))
def test_bad_config_prints_one_line_naming_key_and_line(case, tmp_path):
    text, where, phrase = LINED[case]
    p = tmp_path / "bad.yaml"
    p.write_text(BASE + text)
    result = CliRunner().invoke(app, ["check", str(p)])
    assert result.exit_code == 2, (case, result.output)
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines  # one problem, one line
    assert lines[0].startswith(f"error: {p}:{where}"), lines[0]
    assert phrase in lines[0], lines[0]
    assert "Traceback" not in result.output


def _heads(result) -> list[list[str]]:
    return [line.removeprefix("error: ").split(": ", 2)[:2] for line in result.stderr.strip().splitlines()]


def test_every_problem_of_the_newer_sections_at_once(tmp_path):
    """The schema's problems all at once, and (in a file that passes the schema) the checks across keys
    all at once, each at its own line: a user fixes a file in one round per kind, not one per key."""
    p = tmp_path / "bad.yaml"
    p.write_text(
        BASE
        + "cluster:\n  scheduler: tcp://head:99999\n  connect_timeout_s: -1\n"
        + "report:\n  reference: {body_mass_kg: .inf}\n"
        + OPT
        + "  learning_rate: .inf\n"
    )
    result = CliRunner().invoke(app, ["check", str(p)])
    assert result.exit_code == 2
    assert _heads(result) == [
        [f"{p}:4", "cluster.scheduler"],
        [f"{p}:5", "cluster.connect_timeout_s"],
        [f"{p}:7", "report.reference.body_mass_kg"],
        [f"{p}:13", "optimise.learning_rate"],
    ]
    p.write_text(
        BASE
        + "cluster:\n  workers: 2\n  cores: 4\n"
        + "report:\n  reference: {body_mass_kg: 0}\n"
        + "scenarios:\n  initial_tilt_deg: {values: [-5, 5]}\n"
        + OPT.replace("[3, 6]", "[-3, 6]")
    )
    result = CliRunner().invoke(app, ["check", str(p)])
    assert result.exit_code == 2
    assert sorted(_heads(result)) == sorted(
        [
            [f"{p}:5", "cluster.cores"],
            [f"{p}:7", "report.reference.body_mass_kg"],
            [f"{p}:9", "scenarios.initial_tilt_deg"],
            [f"{p}:14", "optimise.bounds.body_mass_kg"],
        ]
    )


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("section", ["scenarios", "design"])
def test_a_range_is_judged_by_its_ends_not_by_the_draws(seed, section):
    """{uniform: [-0.05, 0.15]} for a drop height is refused at every seed (draws once passed at some);
    [0, 0.15] (0 is allowed: the foot may start on the ground) passes at every seed."""
    from sweep import preflight

    def found(low: float) -> list[str]:
        count = "  count: 8\n" if section == "scenarios" else ""
        samples = "samples: 8\n" if section == "design" else ""
        text = (
            f"{BASE}seed: {seed}\n{samples}{section}:\n  drop_height_m: {{uniform: [{low}, 0.15]}}\n{count}"
        )
        try:
            return preflight.problems(config.parse(text, "c.yaml"))
        except config.ConfigError as e:
            return e.problems

    assert found(-0.05) == [
        f"c.yaml:{5 if section == 'scenarios' else 6}: {section}.drop_height_m: the range [-0.05, 0.15] "
        "reaches -0.05; allowed: a range with both ends drop_height_m >= 0 (foot clearance above the ground "
        "at release)"
    ]
    assert found(0.0) == []


@pytest.mark.parametrize("seed", range(6))
def test_checks_across_fields_are_judged_by_the_ends_too(seed):
    """A stroke drawn in [0.1, 0.6] m beside the actuator's own 0.5 m is refused at every seed, with one
    message (draws alone passed it at some seeds); [0.1, 0.4] passes at every seed."""
    from sweep import preflight

    def found(high: float) -> list[str]:
        text = f"{BASE}seed: {seed}\nsamples: 4\ndesign:\n  actuator_stroke_m: {{uniform: [0.1, {high}]}}\n"
        return preflight.problems(config.parse(text, "c.yaml"))

    assert found(0.6) == [
        "c.yaml:6: design.actuator_stroke_m: at an end of a range (whatever the seed draws): "
        "actuator_stroke_m = 0.6 is not allowed: at most the actuator's own stroke, "
        "actuator_max_stroke_m = 0.5"
    ]
    assert found(0.4) == []


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_configs_pass_check(path):
    result = CliRunner().invoke(app, ["check", str(path)])
    assert result.exit_code == 0, result.output


def test_an_absurd_ground_stiffness_is_a_warning_in_words_not_numpys(tmp_path):
    """1e308 N/m: its rate overflows to inf; check warns naming timestep_s (the rows would say
    timestep_too_coarse) and no numpy RuntimeWarning reaches the user (warnings are errors here)."""
    p = tmp_path / "hard.yaml"
    p.write_text(BASE + "design:\n  ground_k_n_per_m: 1.0e308\n")
    result = CliRunner().invoke(app, ["check", str(p)])
    assert result.exit_code == 0, result.output
    assert result.exception is None
    assert result.stderr.startswith("warning: timestep_s = auto (the ladder's finest step) is too coarse")
    assert "RuntimeWarning" not in result.output
    assert "fastest model rate x timestep: at most inf" in result.stdout
