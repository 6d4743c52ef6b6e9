"""The results schema: every column a run's parquet rows can hold, with its unit, dtype and definition.

One entry per column of the results table (results.table.chunk_table), of the robust rows of a run with
`scenarios:` (results.robust), of its per-scenario rows (results.scenario_files) and of an optimisation's
rows (design.search.optimise, design.search.optuna_search). Design fields take
their meaning from mjx_model.params.Design, derived columns from the docstrings of the functions that
compute them; metrics and the rest are defined here. Units are read from the name's suffix (`_n_per_m`:
N/m), the project's rule that a public name carries its unit, so a name and its unit cannot disagree.
results.table checks every chunk it builds against this schema, and the docs' column reference is
generated from it.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from collections.abc import Callable
from dataclasses import dataclass

from mjx_model import motor, params
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design

UNIT_SUFFIXES: dict[str, str] = {
    "_n_m_s_per_rad": "N·m·s/rad",
    "_n_m_per_rad": "N·m/rad",
    "_n_m_per_a": "N·m/A",
    "_n_s_per_m": "N·s/m",
    "_rev_per_s": "rev/s",
    "_m_per_s": "m/s",
    "_m_per_m": "m/m",
    "_n_per_m": "N/m",
    "_n_per_a": "N/A",
    "_k_per_w": "K/W",
    "_kg_m2": "kg·m²",
    "_n_m": "N·m",
    "_ohm": "Ω",
    "_deg": "deg",
    "_kg": "kg",
    "_m": "m",
    "_n": "N",
    "_v": "V",
    "_a": "A",
    "_w": "W",
    "_c": "°C",
    "_s": "s",
    "_j": "J",
    "_ratio": "1",
    "_share": "1",
    "_efficiency": "1",
    "_cosine": "1",
    "_friction": "1",
    "_of_transport": "1",
}
"""Name suffix -> unit (the longest matching suffix wins; `1`: dimensionless)."""


def unit_of(name: str) -> str | None:
    """The unit a name's suffix states (`spring_k_n_per_m`: N/m), or None when it states none."""
    for suffix in sorted(UNIT_SUFFIXES, key=len, reverse=True):
        if name.endswith(suffix) or name == suffix[1:]:
            return UNIT_SUFFIXES[suffix]
    return None


@dataclass(frozen=True)
class Column:
    """One results column (or a family of them: `name` with a `<...>` placeholder)."""

    name: str
    unit: str
    dtype: str
    """The parquet/pandas dtype: float64, int64, bool or string (null where unknown)."""
    group: str
    definition: str


NO_UNIT = "—"
"""The unit of a column that is no quantity (a name, a flag, an index)."""

GROUPS: dict[str, tuple[str, str]] = {
    "identity": ("Identity", "Which row it is."),
    "design": ("Design fields", "The design as simulated (mjx_model.params.Design)."),
    "metric": ("Metrics", "What the engine measured (mjx_model.metrics)."),
    "derived": ("Derived", "Computed from the design alone (mjx_model.params.derived)."),
    "timestep": ("Timestep", "The step each row ran at, and whether it resolved the design."),
    "constraints": ("Constraints", "One margin per constraint of the config, and feasibility."),
    "scenarios": (
        "Scenarios",
        "Runs with `scenarios:`: robust rows, and the per-scenario rows under _scenarios/.",
    ),
    "search": (
        "Search results",
        "`hopsweep run`'s _search/: feasible.parquet and pareto.parquet hold whole rows, best.parquet "
        "adds these.",
    ),
    "optimise": (
        "Optimise",
        "`hopsweep optimise`'s rows under _optimise/: the search's chunks and history.parquet, the "
        "re-checked designs (designs.parquet).",
    ),
}
"""Column group -> its heading and note in the docs, in the table's column order."""

_IDENTITY = {
    "variant": ("int64", "the design's global row number in the design space, from 0"),
    "chunk": ("int64", "the chunk (parquet file) the row was simulated and written in"),
    "actuator": (
        "string",
        "the catalogue actuator (mjx_model.catalogue) the design was built from; null if none",
    ),
}

_METRICS: dict[str, str] = {
    "status": "ok; diverged (the state went non-finite or faster than "
    "mjx_model.hopstate.SPEED_LIMIT_M_PER_S); fell (3D: the base tilted past "
    "mjx_model.hopstate.MAX_TILT_DEG or its ring touched the ground); too_few_hops (ran to the end "
    "with fewer than results.constraints.MIN_HOPS hops, too few for steady metrics)",
    "n_hops": "lift-offs counted over the run",
    "stance_time_s": "mean stance time (touchdown to lift-off) over the hops after the first",
    "flight_time_s": "mean flight time (lift-off to touchdown) over the hops after the first",
    "apex_first_m": "foot clearance at the first apex after release",
    "apex_last_m": "foot clearance at the last apex reached",
    "apex_ratio": "apex_last_m / apex_first_m: above 1 the hop grows, below 1 it decays",
    "actuator_work_per_stance_j": "mechanical work the three actuators put in per stance (mean over the hops "
    "after the first)",
    "energy_loss_per_hop_j": "energy lost per hop to damping, contact, the stops and friction (mean over the "
    "hops after the first)",
    "energy_loss_damping_j": "of which in the leg's viscous damping",
    "energy_loss_contact_j": "of which in the ground contact",
    "energy_loss_stop_j": "of which in the mechanical stops",
    "energy_loss_friction_j": "of which in the slides' dry friction",
    "energy_margin_j": "actuator_work_per_stance_j - energy_loss_per_hop_j: above 0 the actuators can keep "
    "the hop going",
    "energy_residual_j": "largest |change of energy - (work - losses)| of a hop: the energy books' error",
    "energy_residual_ratio": "largest energy_residual_j of a hop over its hop energy (m g apex)",
    "peak_actuator_force_n": "largest force one actuator pushed",
    "peak_actuator_speed_m_per_s": "largest speed one actuator ran at",
    "stroke_used_m": "largest actuator stroke used",
    "max_tilt_deg": "largest tilt of the body from the vertical",
    "end_time_s": "when the run stopped early (diverged or fell); NaN if it ran to the end",
    "mean_velocity_x_m_per_s": "3D: mean CoM velocity along x over the second half of the run "
    "(or of the part before a fall); NaN in vertical mode",
    "mean_velocity_y_m_per_s": "3D: the same along y",
    "velocity_error_m_per_s": "3D: distance of the mean CoM velocity from the commanded velocity",
    "drift_m": "3D: the CoM's horizontal displacement from release to the end (or the fall)",
    "max_leg_angle_deg": "3D: largest leg angle from the vertical",
    "swing_speed_limited_share": "3D raibert: share of live steps on which the flight swing "
    "speed limit bound",
    "attitude_speed_limited_share": "3D raibert: share of live steps on which the stance attitude speed "
    "limit bound",
    "attitude_force_limited_share": "3D raibert: share of live steps on which the stance attitude force "
    "limit bound",
    "stroke_limited_share": "3D raibert: share of live steps on which the actuator stroke limit bound",
    "pump_starved_share": "3D raibert: share of live steps on which the attitude left the pumping no speed",
    "distance_m": "3D: the base's ground distance (net horizontal displacement) over the second half of the "
    "run (or of the part before a fall)",
    "cost_of_transport": "3D dc_motor: battery energy over that window / (total mass x g x distance_m); NaN "
    "when the base covers less than 0.02 m/s x the window (it does not travel) or under the ideal servo",
    "mechanical_cost_of_transport": "3D: the actuators' net work over that window / (total mass x g x "
    "distance_m); NaN when the robot does not travel",
    "max_motor_electrical_energy_per_hop_j": "3D dc_motor: the most loaded of the three motors' battery "
    "energy per hop over that window",
    "max_motor_rms_current_a": "3D dc_motor: the most loaded motor's rms current over that window",
    "motor_electrical_residual_j": "3D dc_motor: largest per-motor |electrical - (work + copper + "
    "transmission)| per hop over that window",
    "electrical_energy_per_hop_j": "dc_motor: battery energy in per hop (mean over the hops after the "
    "first); NaN under the ideal servo",
    "copper_loss_per_hop_j": "dc_motor: of which lost in the windings (I² R)",
    "transmission_loss_per_hop_j": "dc_motor: of which lost in the screw (efficiency < 1)",
    "electrical_residual_j": "dc_motor: largest |electrical - (work + copper + transmission)| of a hop",
    "peak_motor_current_a": "dc_motor: largest current of one actuator",
    "rms_motor_current_a": "dc_motor: rms current of the three actuators together (their mean square) over "
    "the hops after the first",
    "motor_efficiency": "dc_motor: actuator_work_per_stance_j / electrical_energy_per_hop_j",
    "electrical_margin_j": "dc_motor: the energy margin as battery energy, "
    "energy_margin_j / motor_efficiency",
    "duty_cycle_used": "dc_motor heat: (I_rms / motor_rated_current_a)² of the most loaded motor (the one "
    "with the highest rms current over the hops after the first; in vertical mode the three move alike and "
    "I_rms is rms_motor_current_a), the share of time at the rated current that heats the copper as much "
    "(`{max: rated}`: motor_duty_cycle_share, the catalogue's duty cycle); NaN under the ideal servo, which "
    "draws no current (mjx_model.thermal)",
    "motor_copper_loss_w": "dc_motor heat: the most loaded motor's mean copper loss R I_rms² over the hops "
    "after the first; NaN under the ideal servo",
    "winding_temperature_c": "dc_motor heat: the most loaded motor's winding's steady-state temperature "
    "when hopping goes on, "
    "ambient_temperature_c + motor_copper_loss_w × motor_thermal_resistance_k_per_w (`{max: rated}`: "
    "motor_winding_limit_c); NaN under the ideal servo",
    "winding_temperature_10min_c": "dc_motor heat: the most loaded motor's winding's temperature after 10 "
    "minutes of hopping "
    "from ambient, ambient + loss × R_th × (1 - exp(-600 s / motor_thermal_time_constant_s)) "
    "(`{max: rated}`: motor_winding_limit_c); NaN under the ideal servo",
}
_METRIC_DTYPES = {"status": "string", "n_hops": "int64"}
_METRIC_UNITS = {"n_hops": "count", "duty_cycle_used": "1"}
"""Metrics whose name states no unit suffix."""

_DERIVED: dict[str, Callable] = {
    "actuator_speed_m_per_s": params.actuator_speed_m_per_s,
    "actuator_force_n": params.actuator_force_n,
    "reflected_inertia_kg": params.reflected_inertia_kg,
    "actuator_cosine": params.actuator_cosine,
    "leg_force_n": params.leg_force_n,
    "leg_speed_m_per_s": params.leg_speed_m_per_s,
    "sprung_mass_kg": params.sprung_mass_kg,
    "total_mass_kg": params.total_mass_kg,
    "touchdown_speed_m_per_s": params.touchdown_speed_m_per_s,
    "stance_time_thesis_s": params.stance_time_thesis_s,
    "stance_time_analytic_s": params.stance_time_gravity_s,
    "flight_time_analytic_s": params.flight_time_s,
    "stroke_per_stance_m": params.stroke_per_stance_m,
    "thesis_energy_estimate_j": params.thesis_energy_estimate_j,
    "tip_angle_deg": params.tip_angle_deg,
    "hip_torque_limit_n_m": params.hip_torque_limit_n_m,
    "motor_force_constant_n_per_a": motor.force_constant_n_per_a,
    "motor_stall_force_n": motor.gain_n,
    "motor_back_emf_damping_n_s_per_m": motor.back_emf_damping_n_s_per_m,
    "motor_no_load_speed_m_per_s": motor.no_load_speed_m_per_s,
    "motor_force_limit_n": motor.force_limit_n,
    "motor_speed_at_push_load_m_per_s": motor.speed_at_load_m_per_s,
}
"""Derived column -> the function computing it (its docstring is the column's definition)."""
_DERIVED_NOTES = {"motor_speed_at_push_load_m_per_s": " At force_n = push_load_n."}

_TIMESTEP = {
    "timestep_s": ("float64", None, "the step this row ran at (under `timestep_s: auto`, the design's own)"),
    "stiffest_mode_dt_ratio": (
        "float64",
        None,
        "the model's fastest rate (stiffest mode or fastest damping) times the step "
        "(mjx_model.mjcf.timestep_ratio); semi-implicit Euler needs it well below 1",
    ),
    "timestep_too_coarse": (
        "bool",
        NO_UNIT,
        "stiffest_mode_dt_ratio above mjx_model.timestep.MAX_RATE_DT: the step did not resolve the design",
    ),
}
_CONSTRAINTS = {
    "margin_<key>": (
        "float64",
        "unit of <key>",
        "the margin of the constraint on column <key>, in <key>'s unit: value - min, max - value, or the "
        "smaller of the two (`rated`: the design's own limit column, results.constraints.RATED); >= 0 when "
        "met, NaN when the value is NaN",
    ),
    "feasible": ("bool", NO_UNIT, "status ok and every constraint met (every margin >= 0)"),
}
_SCENARIOS = {
    "scenario": (
        "int64",
        NO_UNIT,
        "per-scenario rows (_scenarios/): the scenario's number, 0 the nominal one",
    ),
    "robust_scenario": (
        "int64",
        NO_UNIT,
        "robust rows: the design's critical scenario, whose values the row's other non-design columns take",
    ),
    "scenario_count": ("int64", "count", "robust rows: how many scenarios the design ran under"),
    "scenarios_feasible": ("int64", "count", "robust rows: in how many of them it was feasible"),
    "nominal_<column>": (
        "same as <column>",
        "unit of <column>",
        "robust rows: <column>'s value in the nominal scenario (every column that is not a design field "
        "or variant, chunk, actuator)",
    ),
}
_OPTIMISE = {
    "start": ("int64", NO_UNIT, "adam: the search (start) the row belongs to"),
    "trial": ("int64", NO_UNIT, "cmaes, nsga2, tpe: the Optuna trial's number"),
    "point": (
        "int64",
        NO_UNIT,
        "adam's search chunks: 0 the start's current point, +j and -j the j-th antithetic pair's points",
    ),
    "step": (
        "int64",
        NO_UNIT,
        "the search step (adam) or batch (cmaes, nsga2, tpe) that asked for the design",
    ),
    "t_<parameter>": (
        "float64",
        "1",
        "an optimised parameter's coordinate in the unit box of optimise.bounds (0 at low, 1 at high; "
        "log-scaled for positive bounds)",
    ),
    "penalised_objective": (
        "float64",
        "1",
        "what the search minimises: the normalised objective (negated when maximised) plus optimise.penalty "
        "times penalty",
    ),
    "penalty": ("float64", "1", "the squared, normalised constraint violations on the search engine"),
    "feasible_on_search_engine": (
        "bool",
        NO_UNIT,
        "feasible as the search engine judged it (history.parquet)",
    ),
    "source": (
        "string",
        NO_UNIT,
        "re-checked designs: where the design came from (reference, start N or trial N, "
        "catalogue NAME at ...)",
    ),
}
_SEARCH = {
    "objective": (
        "string",
        NO_UNIT,
        "best.parquet: the objective column this row is the best feasible design by",
    ),
    "sense": ("string", NO_UNIT, "best.parquet: minimise or maximise"),
    "recheck_timestep_s": (
        "float64",
        None,
        "step_check.parquet: the step the row was re-simulated at, half its timestep_s (sweep.step_check); "
        "the file's status, n_hops, feasible and metric columns are the re-check's",
    ),
    "verdict_flipped": (
        "bool",
        NO_UNIT,
        "step_check.parquet: at half its step the row's status or feasibility changed, or its hop count by "
        "more than 1: its verdict depends on the step",
    ),
    "step_converged": (
        "bool",
        NO_UNIT,
        "step_check.parquet, best.parquet, pareto.parquet: at half its step the row kept its status, its "
        "hop count within 1, its feasibility and (if it hops at both steps) each constrained or "
        "objective metric within the tolerances of results.step_check; null where the row was not re-checked",
    ),
}
_OTHERS = {
    "timestep": _TIMESTEP,
    "constraints": _CONSTRAINTS,
    "scenarios": _SCENARIOS,
    "search": _SEARCH,
    "optimise": _OPTIMISE,
}

PATTERNS: dict[str, tuple[str, str | None]] = {
    "margin_<key>": ("margin_", None),
    "nominal_<column>": ("nominal_", None),
    "t_<parameter>": ("t_", "design"),
}
"""A family's name -> the prefix its columns' names start with, and the group the rest must name a column
of (None: any)."""


def _doc(fn: Callable) -> str:
    """The first paragraph of a function's docstring, on one line."""
    return " ".join(inspect.getdoc(fn).split("\n\n")[0].split())


def _defined(entries: dict, name: str):
    if name not in entries:
        raise KeyError(f"results column {name!r} has no definition in results/columns.py")
    return entries[name]


def _column(name: str, dtype: str, group: str, definition: str, unit: str | None = None) -> Column:
    if unit is None:
        unit = unit_of(name) if dtype in ("float64", "int64") else NO_UNIT
    if unit is None:
        raise ValueError(f"column {name!r}: its name states no unit (results.columns.UNIT_SUFFIXES)")
    return Column(name, unit, dtype, group, definition)


@functools.cache
def schema() -> tuple[Column, ...]:
    """Every column, in the results table's order (families as one entry each, e.g. `margin_<key>`).

    Raises:
      KeyError: a metric or derived column without a definition here.
      ValueError: a numeric column whose name states no unit.
    """
    out = [_column(n, t, "identity", d, NO_UNIT) for n, (t, d) in _IDENTITY.items()]
    for f in dataclasses.fields(Design):
        out.append(_column(f.name, "float64", "design", f.metadata["doc"]))
    for name in METRIC_NAMES:
        unit = _METRIC_UNITS.get(name)
        out.append(
            _column(name, _METRIC_DTYPES.get(name, "float64"), "metric", _defined(_METRICS, name), unit)
        )
    for name in params.derived(Design()):
        definition = _doc(_defined(_DERIVED, name)) + _DERIVED_NOTES.get(name, "")
        out.append(_column(name, "float64", "derived", definition))
    for group, entries in _OTHERS.items():
        out += [_column(n, t, group, d, unit) for n, (t, unit, d) in entries.items()]
    return tuple(out)


def lookup(name: str, columns: tuple[Column, ...] | None = None) -> Column | None:
    """The schema entry of a column name (for a family's column, `margin_<key>` ..., with a known column
    after the prefix: the family's entry), or None."""
    by_name = {c.name: c for c in (columns if columns is not None else schema())}
    if name in by_name:
        return by_name[name]
    for family, (prefix, group) in PATTERNS.items():
        inner = lookup(name[len(prefix) :], columns) if name.startswith(prefix) else None
        if inner is not None and group in (None, inner.group):
            return by_name[family]
    return None


def unknown(names: list[str] | tuple[str, ...]) -> list[str]:
    """The names among `names` that the schema has no entry for."""
    columns = schema()
    return [n for n in names if lookup(n, columns) is None]
