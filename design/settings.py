"""What the two wings of design share: the base of every config schema (`Strict`), and the schemas of the
`optimise:` and `report:` sections, what the searchers (design.search) and the report (design.report) take.

Kept apart from the wings so that a config can be parsed without loading JAX or matplotlib; sweep.config
composes them into the whole config.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from mjx_model.engines import ENGINE_NAMES

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
"""A finite number: not .inf or .nan, and not a boolean (YAML's `yes` is not 1.0)."""
Positive = Annotated[float, Field(gt=0, strict=True, allow_inf_nan=False)]
Count = Annotated[int, Field(ge=1, strict=True)]
"""A whole number >= 1 (not a boolean, not 2.0)."""


class Strict(BaseModel):
    """Frozen, and unknown keys are an error (sweep.config reports them with the allowed keys); a field's
    docstring is its description, which the docs' config reference reads from the source (pydantic's
    use_attribute_docstrings would read it at every class definition, at each start: docs/performance.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


METHODS: tuple[str, ...] = ("adam", "cmaes", "nsga2", "tpe")
"""adam: the smoothed-gradient search (design/search/optimise.py); cmaes, nsga2, tpe: Optuna's samplers
(design/search/optuna_search.py), derivative-free."""


class OptimiseSpec(Strict):
    """`optimise:` settings for `hopsweep optimise` (see design/search/optimise.py and optuna_search.py).

    For adam, `starts` searches run at once for `steps` steps; for cmaes, nsga2 and tpe, each of `steps`
    batches asks for `starts` designs (the population), simulated as one chunk.
    """

    parameters: list[str] = Field(min_length=1)
    """The Design fields searched (each needs `bounds`); the others keep their `design:` values."""
    method: Literal[METHODS] = "adam"
    """adam: the smoothed-gradient search; cmaes, nsga2, tpe: Optuna's derivative-free samplers."""
    engine: Literal[ENGINE_NAMES] | None = None
    """The engine the search evaluates on: default the thesis model in vertical mode (cheap and smooth),
    MJX in 3D, which the thesis model cannot run. The config's own engine always re-checks."""
    bounds: dict[str, tuple[Finite, Finite]] = Field(default_factory=dict)
    """Each searched parameter's [low, high], in its unit."""
    starts: Count = 16
    """adam: searches run at once; cmaes, nsga2, tpe: designs asked per batch (the population)."""
    steps: Count = 200
    """adam: steps of every search; cmaes, nsga2, tpe: batches."""
    objective: str | None = None
    """The column optimised (default the first of `objectives`), in the sense `objectives` gives it
    (minimised if `objectives` does not name it)."""
    reference: dict[str, Finite] = Field(default_factory=dict)
    """A design (Design fields over `design:`) reported first; the first start if it sets every parameter."""
    gradient: Literal["smoothed", "jvp"] = "smoothed"
    """smoothed: slope of the Gaussian-smoothed objective (design scale); jvp: forward-mode, local."""
    smoothing: Positive = Field(0.05, le=0.5)
    """Gaussian smoothing scale: a share of each parameter (in log space for positive bounds)."""
    pairs: Count = 4
    """Antithetic perturbation pairs per start and step (common to every start)."""
    learning_rate: Positive = 0.05
    """Adam's step, in the unit box of the bounds."""
    penalty: Positive = 100.0
    """Weight of the squared, normalised constraint violations."""
    refine: Annotated[Finite, Field(ge=0, lt=1)] | None = None
    """tpe: the share of the batches (the last ones) asked in a box of side `refine_width` around the best
    trial so far, by a new study of the same sampler told the trials already inside it (default 0.25)."""
    refine_width: Positive = Field(0.1, le=1)
    """The refining box's side, a share of each parameter's range in the unit box."""


class ReportSpec(Strict):
    """What `hopsweep report` adds: how many top designs it re-simulates, the thesis's Bode plot (7.8),
    and a reference design to mark."""

    top_designs: Count = 3
    """How many of the best designs the report re-simulates and shows (trajectories, energy budget)."""
    bode: bool = Field(False, strict=True)
    """Add the thesis's Bode plot of the leg (figure 7.8) to the report."""
    reference: dict[str, Finite] = Field(default_factory=dict)
    """A design (Design fields over the run's designs) marked in every figure, with its own row in the
    top-designs table and its own energy budget (e.g. the thesis's robot); default optimise.reference."""


class StepCheckSpec(Strict):
    """`step_check:` how many designs `hopsweep run` re-simulates at half their step to see that their
    verdicts hold (sweep.step_check): the reported ones and a seeded sample of the others. `step_check:
    off` (or false) skips it."""

    share: float = Field(0.05, ge=0, le=1, strict=True, allow_inf_nan=False)
    """The share of the run's rows re-checked besides the reported designs (seeded by `seed`)."""
    min_rows: Annotated[int, Field(ge=0, strict=True)] = 32
    """At least this many besides the reported designs (a run this size or smaller is re-checked whole)."""
    whole_up_to: Annotated[int, Field(ge=0, strict=True)] = 48
    """A run of at most this many rows is re-checked whole."""
    max_reported: Count = 64
    """At most this many reported designs (best by each objective first, then the Pareto set)."""
