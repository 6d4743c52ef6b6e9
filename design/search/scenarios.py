"""Scenarios: the operating conditions and part tolerances every design is judged under (`scenarios:`).

A scenario sets operating conditions (CONDITION_FIELDS: a value, a grid or a distribution, as in
`design:`) and multiplies toleranced design fields by a factor in [1 - t, 1 + t] (`tolerance: {field:
t}`, relative spreads), drawn as a Latin hypercube: one draw in each of `count` equal strata of the band,
so the band's ends are always met to within 2 t / count (8 uniform draws at seed 0 reached only +2.0% of
a +-10% band). Grids combine as a product; distributions and tolerances
draw `count` points, seeded (`seed`, default the config's), so scenario r > 0 is grid point (r - 1) //
count crossed with draw (r - 1) % count. Scenario 0 is the nominal one: the design exactly as the config
writes it. Every design meets the same scenarios (common random numbers), and design x scenario is just
more variants of one compiled batch.

A chunk holds whole designs with all of their scenarios (`designs_per_chunk`): the chunk file of robust
rows (results.robust) and the per-scenario rows beside it (results.scenario_files) are written from one
simulation, so a design's chunk stays the unit of atomic writes and resume. When one design's scenarios
exceed `chunk_size`, they are simulated in several batches of `chunk_size` for the one chunk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
import pyarrow as pa
from pydantic import Field, create_model

from design.search.space import _grid_points
from design.search.spec import (
    Count,
    Lhs,
    Linspace,
    Logspace,
    Loguniform,
    ParamSpec,
    SettingError,
    Strict,
    Uniform,
    Values,
)
from mjx_model.contract import Engine, EngineOptions, SimResult, in_calls
from mjx_model.controller import Controller
from mjx_model.params import Design, DesignError
from results import constraints as cons
from results import table
from results.robust import SCENARIO, Robust

CONDITION_FIELDS: tuple[str, ...] = (
    "drop_height_m",
    "ground_k_n_per_m",
    "ground_damping_n_s_per_m",
    "initial_tilt_deg",
    "foot_friction",
    "ambient_temperature_c",
)
"""Design fields that are operating conditions: a scenario sets them outright (the design does not
choose the drop, the ground, the tilt or the air temperature it meets)."""
SCENARIO_STREAM = 2
"""The draws come from numpy's default_rng([seed, SCENARIO_STREAM]): a stream of their own, so they are
not the design space's draws (default_rng(seed)) nor the optimiser's ([seed, 1, step])."""

Spread = Annotated[float, Field(gt=0, lt=1, strict=True, allow_inf_nan=False)]
"""A relative tolerance t, 0 < t < 1: the field is drawn in [(1 - t) x, (1 + t) x] (Latin hypercube)."""


class RobustSpec(Strict):
    """`scenarios.robust`: which value over the scenarios a design is judged by (results.robust)."""

    quantile: float = Field(0.0, ge=0.0, lt=0.5, allow_inf_nan=False, strict=True)
    """0: the worst case; q: the floor(q (S - 1))-th worst of the S scenarios (never above nominal)."""


ScenarioSpec = create_model(
    "ScenarioSpec",
    __base__=Strict,
    __doc__="`scenarios:` conditions (a value, grid or distribution each), tolerances, count, seed, robust.",
    count=(
        Count | None,
        Field(None, description="Draws of the distributions and tolerances per grid point."),
    ),
    seed=(
        Annotated[int, Field(ge=0, strict=True)] | None,
        Field(None, description="Their seed (default the config's)."),
    ),
    tolerance=(
        dict[str, Spread],
        Field(
            default_factory=dict,
            description="Design field -> relative spread t: drawn in [(1 - t) x, (1 + t) x].",
        ),
    ),
    robust=(
        RobustSpec,
        Field(default_factory=RobustSpec, description="How a design's scenarios make its robust row."),
    ),
    **{name: (ParamSpec | None, None) for name in CONDITION_FIELDS},
)


def _draw(spec: Any, rng: np.random.Generator, n: int) -> np.ndarray:
    if isinstance(spec, Uniform):
        return rng.uniform(*spec.uniform, size=n)
    if isinstance(spec, Loguniform):
        lo, hi = np.log(spec.loguniform)
        return np.exp(rng.uniform(lo, hi, size=n))
    lo, hi = spec.lhs  # Latin hypercube: one draw per stratum, strata shuffled per parameter
    return lo + (hi - lo) * (rng.permutation(n) + rng.uniform(size=n)) / n


@dataclass(frozen=True)
class Scenarios:
    """The scenario table: condition values (NaN in scenario 0: the design's own) and tolerance factors
    (1 in scenario 0), each (S,); and how rows over them become robust rows."""

    values: dict[str, np.ndarray]
    factors: dict[str, np.ndarray]
    robust: Robust
    n: int
    """Scenarios per design, the nominal included."""

    @classmethod
    def build(
        cls,
        spec: Any,
        seed: int,
        constraints: list[cons.Constraint] | tuple = (),
        objectives: list[cons.Objective] | tuple = (),
    ) -> Scenarios:
        """The scenarios of a validated `scenarios:` section (sweep.config checks count against draws)."""
        conditions = {f: getattr(spec, f) for f in CONDITION_FIELDS if getattr(spec, f) is not None}
        grids = {
            f: _grid_points(v) for f, v in conditions.items() if isinstance(v, Values | Linspace | Logspace)
        }
        draws = {f: v for f, v in conditions.items() if isinstance(v, Uniform | Loguniform | Lhs)}
        count = spec.count or 1
        rng = np.random.default_rng([spec.seed if spec.seed is not None else seed, SCENARIO_STREAM])
        drawn = {f: _draw(v, rng, count) for f, v in draws.items()}
        spreads = {f: spec.tolerance[f] for f in Design.field_names() if f in spec.tolerance}
        factors = {f: _draw(Lhs(lhs=(1.0 - t, 1.0 + t)), rng, count) for f, t in spreads.items()}
        n_grid = math.prod(len(g) for g in grids.values())
        g_idx, d_idx = np.divmod(np.arange(n_grid * count), count)
        picks = np.unravel_index(g_idx, [len(g) for g in grids.values()]) if grids else ()
        values = {f: np.full(n_grid * count, float(v)) for f, v in conditions.items() if isinstance(v, float)}
        values.update({f: g[p] for (f, g), p in zip(grids.items(), picks, strict=True)})
        values.update({f: v[d_idx] for f, v in drawn.items()})
        nominal = np.array([np.nan])
        return cls(
            values={f: np.concatenate([nominal, values[f]]) for f in CONDITION_FIELDS if f in values},
            factors={f: np.concatenate([[1.0], v[d_idx]]) for f, v in factors.items()},
            robust=Robust(spec.robust.quantile, tuple(constraints), tuple(objectives)),
            n=1 + n_grid * count,
        )

    def designs_per_chunk(self, chunk_size: int) -> int:
        """Whole designs per chunk so that a chunk's variants (design x scenario) fit chunk_size (at
        least one design: its scenarios are then simulated in several batches)."""
        return max(1, chunk_size // self.n)

    def expand(self, designs: Design) -> Design:
        """Every design under every scenario, design-major: design i's scenario s is row i S + s.

        Raises:
          DesignError: a scenario makes a design non-physical (naming the field).
        """
        s = self.n
        cols = {f: np.repeat(v, s) for f, v in designs.columns().items()}
        for f, v in self.values.items():
            tiled = np.tile(v, len(designs))
            cols[f] = np.where(np.isnan(tiled), cols[f], tiled)
        for f, v in self.factors.items():
            cols[f] = cols[f] * np.tile(v, len(designs))
        return Design.from_columns(cols, len(designs) * s)

    def check(self, designs: Design) -> None:
        """Raise SettingError naming the `scenarios:` key whose value makes one of `designs` non-physical."""
        try:
            self.expand(designs)
        except DesignError as e:
            f = e.field_name
            key = ("tolerance", f) if f in self.factors else (f,) if f in self.values else ()
            raise SettingError(("scenarios", *key), f"under a scenario, {e}") from None

    def frame(self) -> dict[str, list]:
        """The scenario table as JSON-ready columns: scenario, each condition (None: the design's own),
        each tolerance factor (`<field>_factor`)."""
        out: dict[str, list] = {SCENARIO: list(range(self.n))}
        out.update({f: [None if np.isnan(x) else float(x) for x in v] for f, v in self.values.items()})
        out.update({f"{f}_factor": [float(x) for x in v] for f, v in self.factors.items()})
        return out

    # ---- a chunk ------------------------------------------------------------------------------------
    def simulate(
        self,
        engine: Engine,
        designs: Design,
        controller: Controller,
        options: EngineOptions,
        max_batch: int | None,
        call_size: int | None = None,
    ) -> tuple[Design, SimResult]:
        """Every design (padding included) under every scenario, in batches of at most `max_batch`
        variants (each padded to max_batch when there are several, so one compiled shape serves all).
        `call_size`: every batch exactly this many variants (at most max_batch), even a single one.

        Returns:
          (the expanded designs, the engine's result for them).
        """
        expanded = self.expand(designs)
        total = len(expanded)
        if call_size is not None:
            size = call_size if max_batch is None else min(call_size, max_batch)
            return expanded, in_calls(engine, expanded, controller, options, size)
        if max_batch is None or total <= max_batch:
            return expanded, engine(expanded, controller, options)
        return expanded, in_calls(engine, expanded, controller, options, max_batch)

    def chunk_tables(
        self,
        start: int,
        index: int,
        expanded: Design,
        actuator: np.ndarray,
        result: SimResult,
        constraints: list[cons.Constraint],
        timestep_s: float,
    ) -> tuple[pa.Table, pa.Table]:
        """(robust rows, one per design; per-scenario rows) of one chunk.

        Args:
          start: the chunk's first design's row number (variant).
          index: the chunk's number.
          expanded: `expand` of the chunk's (padded) designs.
          actuator: (n,) catalogue name per real design.
          result: the engine's result for `expanded`.
          constraints: the run's constraints (each scenario row gets its margins).
          timestep_s: the engine's timestep.
        """
        n, s = len(actuator), self.n
        per = table.chunk_table(0, index, expanded, np.repeat(actuator, s), result, constraints, timestep_s)
        variant = pa.array(np.repeat(np.arange(start, start + n, dtype=np.int64), s))
        per = per.set_column(per.schema.get_field_index("variant"), "variant", variant)
        per = per.add_column(1, SCENARIO, pa.array(np.tile(np.arange(s, dtype=np.int64), n)))
        robust = self.robust.aggregate(per.to_pandas(), s)
        return _to_arrow(robust), per


def _to_arrow(frame) -> pa.Table:
    """A robust frame as arrow, text columns as strings (a column of only None stays a string column)."""
    return pa.table(
        {
            c: pa.array(frame[c].to_numpy(), type=pa.string() if frame[c].dtype == object else None)
            for c in frame.columns
        }
    )


MAX_SCENARIOS = 10_000
"""The most scenarios per design a config may ask for (each one is another simulation of every design)."""


def problems(spec: Any, design: Any, optimised: list[str], gradient: str | None) -> list[tuple[tuple, str]]:
    """What is wrong with a `scenarios:` section beside the config's `design:` and `optimise:`.

    Args:
      spec: the ScenarioSpec.
      design: the config's DesignSpec (gains merged in).
      optimised: optimise.parameters (empty without an `optimise:` section).
      gradient: optimise.gradient, or None.

    Returns:
      (key path, message) per problem; the key path starts at `scenarios`.
    """
    out: list[tuple[tuple, str]] = []
    conditions = {f: getattr(spec, f) for f in CONDITION_FIELDS if getattr(spec, f) is not None}
    if not conditions and not spec.tolerance:
        out.append(
            (
                ("scenarios",),
                f"sets no condition and no tolerance; allowed: {', '.join(CONDITION_FIELDS)} (a value, grid "
                "or distribution each) and tolerance: {field: relative spread}",
            )
        )
    fields = Design.field_names()
    for f in spec.tolerance:
        if f not in fields:
            out.append(
                (("scenarios", "tolerance", f), f"{f!r} is not a design field; allowed: {', '.join(fields)}")
            )
        elif f in conditions:
            out.append(
                (
                    ("scenarios", "tolerance", f),
                    f"{f} is a condition of the scenarios already; allowed: a condition or a tolerance",
                )
            )
    draws = [f for f, v in conditions.items() if isinstance(v, Uniform | Loguniform | Lhs)]
    if (draws or spec.tolerance) and spec.count is None:
        what = f"the distribution of {draws[0]}" if draws else "a tolerance"
        out.append((("scenarios",), f"{what} needs `count: N` (how many draws) in scenarios:"))
    if spec.count is not None and not draws and not spec.tolerance:
        out.append(
            (
                ("scenarios", "count"),
                f"count: {spec.count} but nothing to draw; allowed: a distribution or a tolerance in "
                "scenarios:, or no count",
            )
        )
    for f in conditions:
        varied = getattr(design, f, None) is not None and not isinstance(getattr(design, f), float)
        if varied or f in optimised:
            where = "optimise.parameters searches" if f in optimised else "design: varies"
            out.append(
                (
                    ("scenarios", f),
                    f"{where} {f}, which a scenario sets as an operating condition; allowed: one of them "
                    "(a fixed value in design: is the nominal condition)",
                )
            )
    n_grid = math.prod(
        len(_grid_points(v)) for v in conditions.values() if isinstance(v, Values | Linspace | Logspace)
    )
    if n_grid * (spec.count or 1) + 1 > MAX_SCENARIOS:
        out.append(
            (
                ("scenarios",),
                f"{n_grid * (spec.count or 1) + 1} scenarios per design; allowed: at most {MAX_SCENARIOS}",
            )
        )
    if gradient == "jvp":
        out.append(
            (
                ("optimise", "gradient"),
                "gradient: jvp differentiates one nominal design, not its scenarios; allowed with "
                "scenarios: smoothed",
            )
        )
    return out
