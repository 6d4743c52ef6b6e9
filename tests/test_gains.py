"""Raibert gains under `controller:` are design-space axes (issue 11): value, grid or distribution."""

from __future__ import annotations

import numpy as np
import pytest

from sweep.assemble import design_space
from sweep.config import ConfigError, parse

BASE = "name: g\nmode: 3d\ndesign:\n  base_radius_m: {values: [0.08, 0.1]}\ncontroller:\n  kind: raibert\n"


def test_a_gain_grid_is_an_axis_and_a_column():
    cfg = parse(
        BASE + "  foot_placement_gain_s: {values: [0.02, 0.05, 0.1]}\n  attitude_kp_n_m_per_rad: 10.0\n"
    )
    space = design_space(cfg)
    assert [a for a, _ in space.axes] == ["base_radius_m", "foot_placement_gain_s"]
    d = space.chunk(0).designs
    np.testing.assert_array_equal(d.foot_placement_gain_s, [0.02, 0.05, 0.1] * 2)
    np.testing.assert_array_equal(d.attitude_kp_n_m_per_rad, 10.0)
    np.testing.assert_array_equal(d.attitude_kd_n_m_s_per_rad, 1.0)  # the default
    assert "foot_placement_gain_s" in d.columns()
    assert cfg.controller.build().target_apex_m == 0.05  # raibert's default hop height


def test_scalar_gains_and_other_kinds_dump_as_before():
    cfg = parse("name: g\ncontroller: {kind: energy, attitude_kp_n_m_per_rad: 30}\n")
    c = cfg.as_dict()["controller"]
    assert c["target_apex_m"] == 0.10 and c["attitude_kp_n_m_per_rad"] == 30.0
    assert design_space(cfg).chunk(0).designs.attitude_kp_n_m_per_rad[0] == 30.0


def test_a_gain_distribution_needs_samples_and_draws():
    raibert = (
        "name: g\nmode: 3d\ncontroller:\n  kind: raibert\n  attitude_kp_n_m_per_rad: {uniform: [1, 2]}\n"
    )
    with pytest.raises(ConfigError, match=r":5: controller.attitude_kp_n_m_per_rad: a distribution needs"):
        parse(raibert)
    cfg = parse(raibert + "samples: 5\n")
    kp = design_space(cfg).chunk(0).designs.attitude_kp_n_m_per_rad
    assert len(set(kp)) == 5 and ((1 <= kp) & (kp <= 2)).all()


@pytest.mark.parametrize(
    "text, match",
    [
        (
            "controller:\n  attitude_kp_n_m_per_rad: -1\n",
            r":3: controller.attitude_kp_n_m_per_rad: a gain >= 0",
        ),
        (
            "controller:\n  foot_placement_gain_s: {linspace: [-1, 1, 3]}\n",
            r"controller.foot_placement_gain_s",
        ),
        (
            "design:\n  attitude_kd_n_m_s_per_rad: 2\ncontroller:\n  attitude_kd_n_m_s_per_rad: 3\n",
            r"set under both",
        ),
    ],
)
def test_bad_gains_name_their_key(text, match):
    with pytest.raises(ConfigError, match=match):
        parse("name: g\n" + text)
