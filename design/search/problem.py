"""An optimisation problem from a config: bounded parameters in a unit box, and a penalised objective in jnp.

A parameter with positive bounds maps from t in [0, 1] through log space, p = lo (hi / lo)^t, so equal
steps in t are equal ratios of p; other bounds map linearly. The penalised objective is

    J = sense * objective / scale + penalty * sum_c relu(buffer - margin_c / scale_c)^2,

each margin as design/constraints.py defines it, normalised so that constraints of any unit weigh alike;
a NaN margin (a metric the design never reached, e.g. no hops) or a design that diverged counts as a
violation of one whole scale. It is evaluated on the thesis reduced model (`engine: thesis`, pure JAX,
jitted and vmapped over every start and perturbation at once).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from design.search import jmetrics
from design.search.spec import ActuatorValues, DesignSpec, Linspace, Logspace, SettingError, Values
from design.settings import OptimiseSpec
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from mjx_model.params import CATALOGUE_FIELDS, Design
from results import constraints as cons

SEARCH_ENGINE = "thesis"
"""The engine the optimiser evaluates: differentiable, and about 20x cheaper per variant than MJX (measured
on the docs' performance page)."""
BUFFER = 0.01
"""Penalties start 1% of each constraint's scale inside the bound, so the optimum of the penalised
objective (which a quadratic penalty places slightly outside the bound) is met, not missed by a hair."""
NAN_OBJECTIVE = 10.0
"""Normalised objective given to a design whose objective is NaN: worse than any reachable value."""
MOTOR_FIELDS = (
    "screw_efficiency",
    "supply_voltage_v",
    "motor_resistance_ohm",
    "motor_torque_constant_n_m_per_a",
    "motor_current_limit_a",
    "motor_rated_current_a",
    "motor_duty_cycle_share",
    "motor_thermal_resistance_k_per_w",
    "motor_thermal_time_constant_s",
    "motor_winding_limit_c",
)
"""The DC motor's fields a catalogue actuator sets (its efficiency, R, K_t and heat are each model's own)."""
SCREW_FIELDS = ("lead_m", "motor_torque_n_m", "push_load_n", "actuator_max_stroke_m", *MOTOR_FIELDS)
"""What a catalogue swap always replaces."""


@dataclass(frozen=True)
class Axis:
    """One optimised parameter and its bounds; log-mapped when both bounds are positive."""

    name: str
    low: float
    high: float

    @property
    def log(self) -> bool:
        return self.low > 0

    def value(self, t):
        """Parameter value at unit-box coordinate t (numpy or jax)."""
        xp = jnp if isinstance(t, jax.Array) else np
        if self.log:
            return self.low * xp.exp(t * math.log(self.high / self.low))
        return self.low + t * (self.high - self.low)

    def coordinate(self, v):
        """Unit-box coordinate of parameter value v (numpy)."""
        v = np.asarray(v, dtype=np.float64)
        if self.log:
            return np.log(v / self.low) / math.log(self.high / self.low)
        return (v - self.low) / (self.high - self.low)


@dataclass(frozen=True)
class Problem:
    """Everything the optimiser needs, fixed: axes, base design, constraints, objective, engine settings."""

    axes: tuple[Axis, ...]
    base: Design
    actuator: str | None
    constraints: tuple[cons.Constraint, ...]
    objective: cons.Objective
    controller: Controller
    options: EngineOptions
    penalty: float
    fixed_fields: frozenset[str] = frozenset()
    objectives: tuple[cons.Objective, ...] = ()
    """Every objective of the config (multi-objective searchers); `objective` is the first searched."""
    engine: str = "thesis"
    """The engine the search evaluates designs on (optimise.engine)."""
    """Design fields the config's `design:` (or optimise.reference) sets: a catalogue swap keeps them,
    except the screw's own (lead, torque, push load, stroke), which are the choice being made."""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def values(self, t) -> dict:
        """Parameter name -> values for unit-box coordinates t (..., P)."""
        return {a.name: a.value(t[..., i]) for i, a in enumerate(self.axes)}

    def coordinates(self, values: dict) -> np.ndarray:
        """Unit-box coordinates (..., P) of parameter values."""
        return np.stack([a.coordinate(values[a.name]) for a in self.axes], axis=-1)

    def designs(self, t) -> Design:
        """The batch of designs at coordinates t (m, P): the base design with the parameters replaced."""
        xp = jnp if isinstance(t, jax.Array) else np
        m = t.shape[0]
        fields = {k: xp.full((m,), float(v[0]), dtype=xp.float64) for k, v in self.base.columns().items()}
        fields.update(self.values(t))
        return Design(**fields)

    def actuator_name(self) -> str | None:
        """The catalogue name of the optimised designs (None once an actuator field is optimised)."""
        return None if set(self.names) & set(CATALOGUE_FIELDS) else self.actuator


def _middle(spec) -> float:
    """The value a parameter varied in `design:` but not optimised takes: its grid's middle point, or
    the middle of a distribution's range (geometric for loguniform)."""
    if isinstance(spec, Values):
        return float(spec.values[len(spec.values) // 2])
    if isinstance(spec, Linspace | Logspace):
        a, b, n = spec.linspace if isinstance(spec, Linspace) else spec.logspace
        grid = np.linspace(a, b, n) if isinstance(spec, Linspace) else np.geomspace(a, b, n)
        return float(grid[n // 2])
    lo, hi = next(iter(spec.model_dump().values()))
    return math.sqrt(lo * hi) if "loguniform" in spec.model_dump() else 0.5 * (lo + hi)


def base_design(spec: DesignSpec, reference: dict[str, float]) -> tuple[Design, str | None]:
    """The config's design without the optimised parameters: catalogue actuator (the first listed),
    fixed values, the middle of anything varied, then the reference design's values on top.

    Returns:
      (scalar Design, catalogue actuator name or None).
    """
    actuator = spec.actuator.values[0] if isinstance(spec.actuator, ActuatorValues) else spec.actuator
    values = {}
    for f in Design.field_names():
        v = getattr(spec, f)
        if v is not None:
            values[f] = float(v) if isinstance(v, float) else _middle(v)
    values.update(reference)
    d = Design.from_catalogue(actuator, **values) if actuator else Design(**values).validated()
    return d, actuator


def build(
    opt: OptimiseSpec,
    design: DesignSpec,
    constraints: list[cons.Constraint],
    objectives: list[cons.Objective],
    controller: Controller,
    options: EngineOptions,
) -> Problem:
    """The optimisation problem of a config's `optimise:` section over its `design:`.

    Raises:
      SettingError: the search engine cannot serve the config (naming the key).
    """
    engine = opt.engine or (SEARCH_ENGINE if options.mode == "vertical" else "mjx")
    if engine == "thesis" and options.mode != "vertical":
        raise SettingError(
            ("optimise", "engine"),
            "the thesis model is vertical only; allowed in mode: 3d: engine: mjx or native",
        )
    if opt.gradient == "jvp" and engine != "thesis":
        raise SettingError(
            ("optimise", "gradient"),
            "gradient: jvp differentiates the thesis model; allowed with another engine: smoothed",
        )
    axes = tuple(Axis(p, *map(float, opt.bounds[p])) for p in opt.parameters)
    if opt.objective is not None:
        sense = next((o.sense for o in objectives if o.column == opt.objective), "minimise")
        objective = cons.Objective(sense, opt.objective)
    else:
        objective = objectives[0]
    base, actuator = base_design(design, opt.reference)
    return Problem(
        axes=axes,
        base=base,
        actuator=actuator,
        constraints=tuple(constraints),
        objective=objective,
        controller=controller,
        options=options,
        penalty=opt.penalty,
        fixed_fields=frozenset(f for f in Design.field_names() if getattr(design, f) is not None)
        | frozenset(opt.reference),
        objectives=tuple(objectives) or (objective,),
        engine=engine,
    )


# ---- the penalised objective (jnp) ----------------------------------------------------------------


def constraint_scale(c: cons.Constraint, cols: dict):
    """What a margin is divided by: the rated limit, a nonzero numeric bound, else None (`calibrate`)."""
    b = c.min if c.min is not None else c.max
    if b == "rated":
        return cols[cons.RATED[c.key]]
    if c.min is not None and c.max is not None and "rated" not in (c.min, c.max):
        return max(abs(float(c.max) - float(c.min)), 1e-12)
    if float(b) != 0.0:
        return abs(float(b))
    return None


def columns(problem: Problem, t) -> dict:
    """Every column (design, derived, metrics) of the designs at coordinates t (m, P), on the thesis model."""
    from mjx_model.thesis import engine as thesis

    d = problem.designs(t)
    slides = ("planariser_friction_n", "leg_friction_n")  # the thesis step skips friction where none can be
    friction = any(float(getattr(problem.base, f)) > 0 for f in slides) or bool(
        set(slides) & set(problem.names)
    )
    o = problem.options
    fn = thesis.compiled(problem.controller, o.n_steps, o.timestep_s, friction, o.actuator_model)
    return jmetrics.columns(fn(d), d)


def normalised_margin(c: cons.Constraint, cols: dict, scales: dict, xp):
    """(margin, margin / its scale): the scale the penalty and Optuna's constraints share; a margin never
    computed (NaN) counts as -1, a violation of one whole scale. Result rows carry their margins (robust
    rows their robust margins, results.robust), which are used as they are."""
    name = cons.margin_name(c.key)
    m = cols[name] if name in cols else c.margin(cols)
    s = constraint_scale(c, cols)
    s = scales[cons.margin_name(c.key)] if s is None else s
    with np.errstate(invalid="ignore", divide="ignore"):
        return m, xp.where(xp.isfinite(m), m / s, -1.0)


def penalised(problem: Problem, cols: dict, ok, scales: dict) -> dict:
    """The penalised objective J and its parts, over numpy (result rows) or jax (traced) columns alike.

    Args:
      problem: the problem.
      cols: every column the objective and constraints name (results rows, or `columns` in jit).
      ok: per design, whether its status is ok (a diverged design is penalised one whole scale).
      scales: objective and per-constraint scales for the columns without a natural one (see `calibrate`).

    Returns:
      {"J", "objective", "penalty", "margin_<key>"...}: arrays of the batch's shape.
    """
    xp = jnp if isinstance(ok, jax.Array) else np
    sign = 1.0 if problem.objective.sense == "minimise" else -1.0
    f = cols[problem.objective.column]
    f_norm = xp.where(xp.isfinite(f), sign * f / scales["objective"], NAN_OBJECTIVE)
    pen = xp.where(ok, 0.0, 1.0)
    out = {"objective": f}
    for c in problem.constraints:
        m, r = normalised_margin(c, cols, scales, xp)
        pen = pen + xp.maximum(BUFFER - r, 0.0) ** 2
        out[cons.margin_name(c.key)] = m
    out["penalty"] = pen
    out["J"] = f_norm + problem.penalty * pen
    return out


def calibrate(problem: Problem, cols: dict) -> dict:
    """Scales for the objective and the constraints without a natural one: the median magnitude of the
    column over the starts (fixed from then on, so J is one fixed function); 1 where that is 0 or NaN."""

    def typical(x) -> float:
        x = np.abs(np.asarray(x, dtype=np.float64))
        x = x[np.isfinite(x) & (x > 0)]
        return float(np.median(x)) if x.size else 1.0

    out = {"objective": typical(cols[problem.objective.column])}
    for c in problem.constraints:
        out[cons.margin_name(c.key)] = typical(cols[c.key])
    return out
