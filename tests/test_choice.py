"""`hopsweep simulate`'s designs (design.search.choice) and its argument checks (design.report.simulate),
which run before anything is simulated."""

from __future__ import annotations

import pytest

from design.report import simulate
from design.search import choice
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.params import Design
from sweep import assemble, config

CONFIG = """
name: c
design:
  lead_m: 0.01
  spring_k_n_per_m: {values: [3000, 4000, 5000]}
"""


@pytest.fixture(scope="module")
def space():
    return assemble.design_space(config.parse(CONFIG, "c.yaml"))


def test_designs_then_rows_in_order_over_the_fixed_values(space):
    chosen = choice.choose(space, ["spring_k_n_per_m=4500", "spring_k_n_per_m=3500,body_mass_kg=6"], [2])
    assert [d.spring_k_n_per_m for d in chosen] == [4500.0, 3500.0, 5000.0]
    assert [d.body_mass_kg for d in chosen] == [Design().body_mass_kg, 6.0, Design().body_mass_kg]
    assert all(d.lead_m == 0.01 for d in chosen)


def test_a_varied_field_must_be_given(space):
    with pytest.raises(choice.ChoiceError, match=r"spring_k_n_per_m varies .* --row N \(0 <= N < 3\)"):
        choice.choose(space, [], [])


@pytest.mark.parametrize(
    ("designs", "rows", "message"),
    [
        ([], [3], r"--row 3 is not allowed: 0 <= N < 3"),
        (["spring_k_n_per_m"], [], r"is not KEY=VALUE; allowed: KEY=VALUE"),
        (["spring_k=1"], [], r"'spring_k' is not a design field; allowed: actuator, body_mass_kg"),
        (["spring_k_n_per_m=soft"], [], r"is not allowed: a number"),
        (["actuator=nope"], [], r"actuator='nope' is not allowed: one of CARE33"),
        ([" , "], [], r"sets no field"),
    ],
)
def test_bad_arguments_name_what_is_allowed(space, designs, rows, message):
    with pytest.raises(choice.ChoiceError, match=message):
        choice.choose(space, designs, rows)


def test_simulate_refuses_too_many_designs_or_a_bad_every(tmp_path):
    options, controller = EngineOptions("vertical", 0.1), Controller("energy")
    many = [Design()] * (simulate.MAX_DESIGNS + 1)
    with pytest.raises(simulate.SimulateError, match=f"at most {simulate.MAX_DESIGNS} per call"):
        simulate.run(many, controller, options, "c", tmp_path)
    with pytest.raises(simulate.SimulateError, match=r"--every 0 is not allowed"):
        simulate.run([Design()], controller, options, "c", tmp_path, every_n_steps=0)
    assert not any(tmp_path.iterdir())  # refused before anything ran or was written
