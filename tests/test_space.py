"""Design spaces: grid products, seeded draws, Latin hypercubes, catalogue overrides, and padded chunks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from design.search import space
from mjx_model.params import Design
from sweep import assemble, config


def build(text: str) -> space.DesignSpace:
    return assemble.design_space(config.parse(text, "c.yaml"))


def all_rows(sp: space.DesignSpace) -> dict[str, np.ndarray]:
    return sp.rows(np.arange(sp.n_variants))[0]


def test_grids_combine_as_a_product_first_field_slowest():
    sp = build("""
name: g
design:
  spring_k_n_per_m: {linspace: [1000, 3000, 3]}
  body_mass_kg: {values: [4.0, 5.0]}
  base_radius_m: {logspace: [0.01, 1.0, 3]}
""")
    assert sp.n_variants == 3 * 2 * 3
    rows = all_rows(sp)
    got = list(zip(rows["body_mass_kg"], rows["spring_k_n_per_m"], rows["base_radius_m"], strict=True))
    # Design's field order: body_mass_kg, ..., spring_k_n_per_m, ..., base_radius_m.
    want = list(itertools.product([4.0, 5.0], [1000.0, 2000.0, 3000.0], [0.01, 0.1, 1.0]))
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=1e-12)


def test_fixed_values_and_defaults():
    sp = build("name: f\ndesign:\n  lead_m: 0.01\n")
    rows = all_rows(sp)
    assert rows["lead_m"].tolist() == [0.01]
    assert rows["spring_k_n_per_m"].tolist() == [Design().spring_k_n_per_m]


def test_catalogue_first_then_overrides():
    sp = build("name: c\ndesign:\n  actuator: CARE33A\n  lead_m: 0.004\n")
    d = sp.chunk(0).designs
    a = Design.from_catalogue("CARE33A")
    assert d.lead_m[0] == 0.004  # the override wins
    assert (
        d.push_load_n[0] == a.push_load_n == 2000.0 and d.actuator_max_stroke_m[0] == a.actuator_max_stroke_m
    )
    assert sp.chunk(0).actuator.tolist() == ["CARE33A"]


def test_actuator_grid_is_an_axis():
    sp = build(
        "name: a\ndesign:\n  actuator: {values: [CARE33A, CARE33H]}\n  body_mass_kg: {values: [3, 4, 5]}\n"
    )
    ch = sp.chunk(0)
    assert ch.actuator.tolist() == ["CARE33A"] * 3 + ["CARE33H"] * 3
    assert ch.designs.push_load_n.tolist() == [2000.0] * 3 + [800.0] * 3
    assert ch.designs.body_mass_kg.tolist() == [3.0, 4.0, 5.0] * 2


DRAWS = """
name: d
seed: {seed}
samples: 500
design:
  spring_k_n_per_m: {{values: [2000, 4000]}}
  base_radius_m: {{uniform: [0.05, 0.2]}}
  lead_m: {{loguniform: [0.001, 0.1]}}
  body_mass_kg: {{lhs: [2.0, 10.0]}}
  motor_speed_rev_per_s: {{lhs: [5.0, 50.0]}}
"""


def test_draws_are_seeded_and_inside_their_ranges():
    a, b, c = (all_rows(build(DRAWS.format(seed=s))) for s in (0, 0, 1))
    for k in ("base_radius_m", "lead_m", "body_mass_kg", "motor_speed_rev_per_s"):
        np.testing.assert_array_equal(a[k], b[k])
        assert not np.array_equal(a[k], c[k])
    assert a["base_radius_m"].min() >= 0.05 and a["base_radius_m"].max() <= 0.2
    assert a["lead_m"].min() >= 0.001 and a["lead_m"].max() <= 0.1
    # Log-uniform: log10(lead) is uniform on [-3, -1]; its mean over 500 draws is -2 within 4.6 standard
    # errors (std of U(-3, -1) = 2 / sqrt(12) = 0.577, / sqrt(500) = 0.026 -> 0.12).
    assert abs(np.mean(np.log10(a["lead_m"][:500])) + 2.0) < 0.12


def test_each_grid_point_sees_the_same_draws():
    sp = build(DRAWS.format(seed=0))
    rows = all_rows(sp)
    assert sp.n_variants == 2 * 500 and sp.n_samples == 500
    assert rows["spring_k_n_per_m"][:500].tolist() == [2000.0] * 500
    np.testing.assert_array_equal(rows["base_radius_m"][:500], rows["base_radius_m"][500:])


def test_lhs_puts_one_draw_in_every_stratum_of_every_parameter():
    rows = all_rows(build(DRAWS.format(seed=3)))
    for k, (lo, hi) in {"body_mass_kg": (2.0, 10.0), "motor_speed_rev_per_s": (5.0, 50.0)}.items():
        strata = np.floor((rows[k][:500] - lo) / (hi - lo) * 500).astype(int)
        assert sorted(strata.tolist()) == list(range(500)), k
    # The two parameters' strata are shuffled independently (not the same permutation).
    s1 = np.argsort(rows["body_mass_kg"][:500])
    s2 = np.argsort(rows["motor_speed_rev_per_s"][:500])
    assert not np.array_equal(s1, s2)


def test_explicit_list_uses_design_values_as_defaults():
    sp = build("""
name: e
design: {actuator: CARE33M, foot_mass_kg: 0.5}
designs:
  - {body_mass_kg: 3.0}
  - {body_mass_kg: 4.0, actuator: CARE33A, foot_mass_kg: 0.2}
""")
    ch = sp.chunk(0)
    assert sp.n_variants == 2 and ch.actuator.tolist() == ["CARE33M", "CARE33A"]
    assert ch.designs.body_mass_kg.tolist() == [3.0, 4.0]
    assert ch.designs.foot_mass_kg.tolist() == [0.5, 0.2]
    assert ch.designs.push_load_n.tolist() == [1400.0, 2000.0]


def test_chunks_cover_every_row_once_and_pad_the_last():
    sp = build("name: p\nchunk_size: 4\ndesign:\n  body_mass_kg: {linspace: [2, 7, 6]}\n")
    assert (sp.n_chunks, sp.chunk_size) == (2, 4)
    c0, c1 = sp.chunk(0), sp.chunk(1)
    assert (c0.start, c0.stop, c1.start, c1.stop) == (0, 4, 4, 6)
    assert len(c0.designs) == len(c1.designs) == 4  # one shape for one compiled function
    assert c1.n_rows == 2 and len(c1.actuator) == 2
    assert c1.designs.body_mass_kg.tolist() == [6.0, 7.0, 7.0, 7.0]  # padding repeats the last design
    joined = np.concatenate([c0.designs.body_mass_kg, c1.designs.body_mass_kg[: c1.n_rows]])
    np.testing.assert_array_equal(joined, all_rows(sp)["body_mass_kg"])
    with pytest.raises(IndexError):
        sp.chunk(2)


def test_chunk_is_addressable_on_its_own():
    text = (
        "name: p\nchunk_size: 3\nsamples: 5\n"
        "design:\n  body_mass_kg: {uniform: [2, 7]}\n  lead_m: {values: [0.005, 0.01]}\n"
    )
    whole = all_rows(build(text))
    alone = build(text).chunk(2)  # a fresh space, as a worker would build it
    np.testing.assert_array_equal(alone.designs.body_mass_kg, whole["body_mass_kg"][6:9])


def test_chunk_size_larger_than_the_space_is_one_unpadded_chunk():
    sp = build("name: s\nchunk_size: 1024\ndesign:\n  body_mass_kg: {values: [3, 4, 5]}\n")
    assert (sp.n_chunks, sp.chunk_size, len(sp.chunk(0).designs)) == (1, 3, 3)
