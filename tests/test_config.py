"""Sweep configs: the issue's shape validates; a bad config names its key, its line and what is allowed."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest

from sweep import assemble, config
from sweep.config import ConfigError

CONFIGS = Path(__file__).resolve().parent.parent / "configs"

ISSUE_EXAMPLE = """\
name: pitch-problem
mode: vertical
engine: mjx
duration_s: 3.0
timestep_s: 0.0005
seed: 0
samples: 2000
chunk_size: 1024
design:
  body_mass_kg: 5.1
  foot_mass_kg: 0.3
  spring_k_n_per_m: {linspace: [1000, 8000, 15]}
  leg_damping_n_s_per_m: 5.0
  actuator: CARE33H
  base_radius_m: {uniform: [0.05, 0.20]}
  drop_height_m: 0.10
controller:
  kind: ramp
  target_apex_m: 0.10
constraints:
  stance_time_s: {min: 0.10}
output: runs/pitch-problem
"""


def problems(text: str) -> list[str]:
    """The messages a config text fails with (schema, then the whole design space)."""
    with pytest.raises(ConfigError) as e:
        assemble.design_space(config.parse(textwrap.dedent(text), "c.yaml"))
    return e.value.problems


def one_problem(text: str) -> str:
    found = problems(text)
    assert len(found) == 1, found
    return found[0]


def test_issue_example_validates_with_its_meanings():
    cfg = config.parse(ISSUE_EXAMPLE, "c.yaml")
    assert cfg.engine_options().duration_s == 3.0 and cfg.engine_options().n_steps == 6000
    assert cfg.controller.build().kind == "ramp"
    assert cfg.output_dir() == Path("runs/pitch-problem")
    assert assemble.design_space(cfg).n_variants == 15 * 2000


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_configs_validate(path):
    assemble.design_space(config.load(path))


def test_thesis_design_has_the_thesis_sprung_mass_and_stance():
    sp = assemble.design_space(config.load(CONFIGS / "thesis-design.yaml"))
    d = sp.chunk(0).designs
    from mjx_model import params

    assert sp.n_variants == 1 and sp.chunk(0).actuator[0] == "CARE33H"
    assert params.sprung_mass_kg(d)[0] == pytest.approx(5.1066, abs=1e-12)
    assert d.spring_k_n_per_m[0] == 3500.0
    # PHYSICS.md: pi sqrt(5.1066 / 3500) = 0.1200 s (to the 4 digits the thesis prints).
    assert params.stance_time_thesis_s(d)[0] == pytest.approx(0.1200, abs=5e-5)


def test_sweep_10k_has_at_least_10000_variants_over_the_five_parameters():
    sp = assemble.design_space(config.load(CONFIGS / "sweep-10k.yaml"))
    assert sp.n_variants >= 10_000
    assert {name for name, _ in sp.axes} >= {
        "body_mass_kg",
        "spring_k_n_per_m",
        "lead_m",
        "motor_speed_rev_per_s",
        "base_radius_m",
    }


def test_defaults_fill_what_is_left_out():
    cfg = config.parse("name: x\n", "c.yaml")
    from mjx_model.contract import EngineOptions

    # The library keeps the ideal servo and a fixed step as its defaults; configs default to the DC motor
    # and to timestep_s: auto (issue 12).
    assert cfg.engine_options() == EngineOptions(actuator_model="dc_motor", auto_timestep=True)
    assert cfg.output_dir() == Path("runs/x")
    assert assemble.design_space(cfg).n_variants == 1


def test_unknown_top_level_key_names_line_and_allowed_keys():
    msg = one_problem("""\
        name: x
        duration_s: 1.0
        chunksize: 4
        """)
    assert msg.startswith("c.yaml:3: chunksize: unknown key")
    assert "did you mean chunk_size?" in msg and "allowed: name, mode, engine" in msg


def test_unknown_design_key_lists_the_design_fields():
    msg = one_problem("""\
        name: x
        design:
          body_mass_kg: 5.0
          spring_k_nm: 3000
        """)
    assert msg.startswith("c.yaml:4: design.spring_k_nm: unknown key (did you mean spring_k_n_per_m?)")
    assert "lead_m" in msg and "actuator" in msg


def test_unknown_controller_key():
    msg = one_problem("""\
        name: x
        controller:
          kind: ramp
          colour: red
        """)
    assert msg.startswith(
        "c.yaml:4: controller.colour: unknown key; allowed: kind, target_apex_m, gain_m_per_m"
    )


@pytest.mark.parametrize(
    ("line", "expect"),
    [
        ("body_mass_kg: heavy", "design.body_mass_kg: a number, a grid"),
        ("body_mass_kg: true", "design.body_mass_kg: a number, a grid"),
        ("body_mass_kg: {normal: [1, 2]}", "design.body_mass_kg: a number, a grid"),
        (
            "body_mass_kg: {linspace: [1, 2, many]}",
            "design.body_mass_kg.linspace[2]: Input should be a valid integer",
        ),
    ],
)
def test_wrong_type_names_key_and_line(line, expect):
    msg = one_problem(f"name: x\nseed: 1\ndesign:\n  {line}\n")
    assert msg.startswith(f"c.yaml:4: {expect}"), msg


def test_wrong_top_level_types_and_choices():
    found = problems("""\
        name: x
        mode: sideways
        chunk_size: 1.5
        duration_s: -1
        """)
    assert found[0].startswith("c.yaml:2: mode: Input should be 'vertical' or '3d'")
    assert found[1].startswith("c.yaml:3: chunk_size: Input should be a valid integer")
    assert found[2].startswith("c.yaml:4: duration_s: Input should be greater than 0")


@pytest.mark.parametrize(
    ("spec", "expect"),
    [
        ("{uniform: [0.2, 0.05]}", "design.base_radius_m.uniform: empty range [0.2, 0.05]"),
        ("{lhs: [0.1, 0.1]}", "design.base_radius_m.lhs: empty range [0.1, 0.1]"),
        ("{loguniform: [0.0, 0.1]}", "design.base_radius_m.loguniform[0]: Input should be greater than 0"),
        ("{linspace: [0.2, 0.1, 3]}", "design.base_radius_m.linspace: empty range [0.2, 0.1]"),
        (
            "{linspace: [0.1, 0.2, 0]}",
            "design.base_radius_m.linspace[2]: Input should be greater than or equal to 1",
        ),
        ("{values: []}", "design.base_radius_m.values: List should have at least 1 item"),
    ],
)
def test_empty_ranges(spec, expect):
    msg = one_problem(f"name: x\nsamples: 4\ndesign:\n  base_radius_m: {spec}\n")
    assert msg.startswith(f"c.yaml:4: {expect}"), msg


def test_value_outside_physical_bounds_names_key_line_and_allowed_range():
    msg = one_problem("""\
        name: x
        design:
          spring_k_n_per_m: 3500
          body_mass_kg: {values: [5.0, -1.0]}
        """)
    assert msg.startswith(
        "c.yaml:4: design.body_mass_kg: body_mass_kg = -1.0 is not allowed: a finite value > 0"
    )


def test_cross_field_bound_in_an_explicit_list_points_at_the_row():
    msg = one_problem("""\
        name: x
        design:
          actuator: CARE33A
        designs:
          - {body_mass_kg: 3.0, actuator_stroke_m: 0.2}
          - {body_mass_kg: 4.0, actuator: CARE33H, actuator_stroke_m: 0.4}
          - {body_mass_kg: 4.0, actuator_stroke_m: 0.4}
        """)
    # CARE33A's own stroke is 0.3 m, CARE33H's 0.5 m: only the third design is out of bounds.
    assert msg.startswith("c.yaml:7: designs[2].actuator_stroke_m: actuator_stroke_m = 0.4 is not allowed")
    assert "actuator_max_stroke_m = 0.3" in msg


def test_unknown_catalogue_name_lists_the_catalogue():
    msg = one_problem("name: x\ndesign:\n  actuator: CARE99\n")
    assert msg.startswith(
        "c.yaml:3: design.actuator: unknown actuator 'CARE99'; allowed: CARE33A, CARE33M, CARE33H"
    )


def test_constraint_and_objective_names_are_checked():
    found = problems("""\
        name: x
        constraints:
          stance_time_s: {min: 0.1}
          stance_tim_s: {min: 0.1}
          total_mass_kg: {max: rated}
          apex_ratio: {}
        objectives:
          - minimise: total_mass
          - {minimise: total_mass_kg, maximise: apex_ratio}
        """)
    assert found[0].startswith("c.yaml:6: constraints.apex_ratio: give min, max or both")
    assert found[1].startswith("c.yaml:9: objectives[1]: give exactly one of minimise")
    found = problems("""\
        name: x
        constraints:
          stance_time_s: {min: 0.1}
          stance_tim_s: {min: 0.1}
          total_mass_kg: {max: rated}
        objectives:
          - minimise: total_mass
        """)
    assert found[0].startswith("c.yaml:4: constraints.stance_tim_s: unknown constraint key 'stance_tim_s'")
    assert found[1].startswith(
        "c.yaml:5: constraints.total_mass_kg: `rated` is allowed only for "
        "peak_actuator_force_n, peak_actuator_speed_m_per_s, stroke_used_m"
    )
    assert found[2].startswith(
        "c.yaml:7: objectives[0].minimise: unknown column 'total_mass' (did you mean total_mass_kg?)"
    )


def test_distribution_needs_samples():
    msg = one_problem("name: x\ndesign:\n  lead_m: 0.005\n  base_radius_m: {uniform: [0.05, 0.2]}\n")
    assert msg.startswith("c.yaml:4: design.base_radius_m: a distribution needs `samples: N`")


def test_grid_beside_explicit_list_is_refused():
    msg = one_problem(
        "name: x\ndesign:\n  lead_m: {values: [0.005, 0.01]}\ndesigns:\n  - {body_mass_kg: 3}\n"
    )
    assert msg.startswith("c.yaml:3: design.lead_m: with an explicit `designs:` list")


def test_duplicate_key_and_bad_yaml_have_lines():
    assert one_problem("name: x\nseed: 1\nseed: 2\n").startswith(
        "c.yaml:3: seed: key given twice (first on line 2)"
    )
    assert one_problem("name: x\ndesign: {body_mass_kg: [1, 2\n").startswith(
        "c.yaml:2: not valid YAML: the [ opened here (the value of body_mass_kg) is not closed"
    )
    assert one_problem("- just\n- a list\n").startswith("c.yaml:1: the config must be a mapping")


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read the config"):
        config.load(tmp_path / "nope.yaml")


def test_hash_ignores_key_order_and_output_but_not_values():
    a = config.parse("name: x\nseed: 1\ndesign: {lead_m: 0.01, body_mass_kg: 4}\noutput: a\n")
    b = config.parse("design: {body_mass_kg: 4, lead_m: 0.01}\noutput: b\nseed: 1\nname: x\n")
    c = config.parse("name: x\nseed: 2\ndesign: {lead_m: 0.01, body_mass_kg: 4}\noutput: a\n")
    assert a.config_hash() == b.config_hash() != c.config_hash()


def test_config_as_run_round_trips():
    cfg = config.parse(ISSUE_EXAMPLE, "c.yaml")
    again = config.SweepConfig.model_validate(cfg.as_dict())
    assert again.as_dict() == cfg.as_dict() and again.config_hash() == cfg.config_hash()
    assert math.isclose(again.design.base_radius_m.uniform[1], 0.20)


def test_a_fixed_value_with_no_effect_is_warned_not_refused():
    text = (
        "name: w\nduration_s: 1.0\ndesign:\n  initial_tilt_deg: 5.0\n"
        "controller:\n  kind: ramp\n  attitude_kp_n_m_per_rad: 30\n"
    )
    warned = config.no_effect_warnings(config.parse(text, "w.yaml"))
    assert warned == [
        "warning: w.yaml:4: design.initial_tilt_deg: initial_tilt_deg = 5 acts in mode 3d only (mode is "
        "vertical): it changes nothing in this run",
        "warning: w.yaml:7: controller.attitude_kp_n_m_per_rad: attitude_kp_n_m_per_rad = 30 is a gain of "
        "kind raibert (kind is ramp): it changes nothing in this run",
    ]
    assert (
        config.no_effect_warnings(config.parse(text.replace("kind: ramp", "kind: raibert") + "mode: 3d\n"))
        == []
    )


@pytest.mark.parametrize(
    ("kind", "setting", "warned"),
    [
        ("min_energy", "gain_m_per_m: 0.5", True),
        ("ramp", "gain_m_per_m: 0.5", True),
        ("energy", "gain_m_per_m: 0.5", False),
        ("ramp", "pump: ramp", True),
        ("ramp", "target_velocity_m_per_s: [0.1, 0.0]", True),
    ],
)
def test_a_control_setting_the_kind_does_not_read_is_warned(kind, setting, warned):
    text = f"name: w\nduration_s: 1.0\ncontroller:\n  kind: {kind}\n  {setting}\n"
    got = config.no_effect_warnings(config.parse(text, "w.yaml"))
    key = setting.split(":")[0]
    assert len(got) == int(warned)
    for w in got:
        assert w.startswith(f"warning: w.yaml:5: controller.{key}: {key} ")
        assert w.endswith(f"(kind is {kind}): it changes nothing in this run")


def test_raibert_reads_the_energy_gain_only_with_its_energy_pump():
    text = (
        "name: w\nmode: 3d\nduration_s: 1.0\ncontroller:\n  kind: raibert\n  pump: {pump}\n"
        "  gain_m_per_m: 0.5\n"
    )
    assert config.no_effect_warnings(config.parse(text.format(pump="energy"), "w.yaml")) == []
    (w,) = config.no_effect_warnings(config.parse(text.format(pump="ramp"), "w.yaml"))
    assert w.startswith("warning: w.yaml:7: controller.gain_m_per_m: gain_m_per_m is the energy law's gain")


def test_no_shipped_config_is_warned():
    for path in sorted(CONFIGS.glob("*.yaml")):
        assert config.no_effect_warnings(config.load(path)) == [], path.name
