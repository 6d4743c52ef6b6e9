"""Sweep configs: the YAML schema (pydantic), loading with line numbers, and errors that name key and line."""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

from pydantic import (
    AfterValidator,
    BaseModel,
    Field,
    ValidationError,
    WrapValidator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from design.search import scenarios as scen
from design.search.sampling import FOR_SENSITIVITY, SAMPLINGS, needs_power_of_two
from design.search.spec import (
    DISTRIBUTIONS,
    ActuatorValues,
    Count,
    DesignRow,
    DesignSpec,
    Finite,
    ParamSpec,
    Positive,
    Values,
)
from design.settings import OptimiseSpec, ReportSpec, StepCheckSpec, Strict
from mjx_model.contract import MAX_TIMESTEP_S, PRECISIONS, EngineOptions
from mjx_model.controller import KINDS, VERTICAL_ONLY, Controller, default_apex_m, kinds_for
from mjx_model.engines import ENGINE_NAMES
from mjx_model.mjcf import MODES
from mjx_model.motor import ACTUATOR_MODELS, DEFAULT_ACTUATOR_MODEL
from mjx_model.params import CONTROLLER_FIELDS, Design
from results import constraints as cons
from sweep.cluster import ClusterSpec
from sweep.yaml_lines import KeyPath, YamlError, dotted
from sweep.yaml_lines import load as load_yaml


class ConfigError(ValueError):
    """One or more config problems, each as `file:line: key.path: what is wrong; what is allowed`."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


# ---- schema -------------------------------------------------------------------------------------


_ENGINE_DEFAULTS = EngineOptions()
MAX_DURATION_S = 3600.0
"""The longest simulated time a config may ask for (an hour of hopping: 7.2 million steps at 0.5 ms)."""
_DESIGN_DEFAULTS = Design()


def _non_negative(spec: Any) -> Any:
    """A gain's ParamSpec: every value it can take >= 0 (checked here, so the message names its line)."""
    if isinstance(spec, float):
        values = [spec]
    else:
        inner = next(iter(spec.model_dump().values()))
        values = list(inner[:2]) if not isinstance(spec, Values) else list(inner)
    if min(values) < 0:
        raise PydanticCustomError(
            "negative_gain",
            "a gain >= 0 (got {v}); allowed: a value, grid or distribution of gains >= 0",
            {"v": min(values)},
        )
    return spec


Gain = Annotated[ParamSpec, AfterValidator(_non_negative)]
"""A raibert gain under `controller:`: a value, a grid or a distribution, like a design parameter."""


def _one_error(message: str) -> WrapValidator:
    """A union's errors as one message (pydantic reports each member's, the first of which misleads)."""

    def wrap(value: Any, handler: Any) -> Any:
        try:
            return handler(value)
        except ValidationError:
            raise PydanticCustomError("one_of", message) from None

    return WrapValidator(wrap)


Timestep = Annotated[
    Literal["auto"] | Annotated[float, Field(gt=0, le=MAX_TIMESTEP_S, strict=True, allow_inf_nan=False)],
    _one_error(f"must be auto or a fixed step in seconds, 0 < timestep_s <= {MAX_TIMESTEP_S:g}"),
]
"""`timestep_s`: auto, or a fixed step."""
Bound = Annotated[Finite | Literal["rated"], _one_error("must be a finite number or rated")]
"""A constraint's min or max."""


class ControllerSpec(Strict):
    """`controller:` the control law (mjx_model.controller.Controller) and the raibert gains.

    The gains (params.CONTROLLER_FIELDS) are design fields, so each may be a value, a grid or a
    distribution: they enter the design space as axes (`SweepConfig.design_spec`) and the results table
    as columns of the same names, and one compiled function serves a whole gain sweep."""

    kind: Literal[KINDS] = "ramp"
    """The control law: none (actuators held at home, a passive drop), ramp (full stroke at rated speed each
    stance), energy (a per-stance stroke set by PI feedback on the apex error), raibert (3D: height law, foot
    placement and attitude servo), min_energy (vertical only: the thesis's minimum-energy stance profile,
    chapter 4.1, from the last apex to target_apex_m, clipped to the stroke and the rated speed)."""
    target_apex_m: Positive = Field(
        default_apex_m("ramp"),
        description="the apex the energy law and min_energy aim at; default 0.10 m, or 0.05 m for raibert",
    )
    gain_m_per_m: Finite = Field(Controller().gain_m_per_m, ge=0)
    """energy law: proportional gain, per-stance stroke (m) per metre of apex error."""
    # kind: raibert (mjx_model.raibert)
    pump: Literal["ramp", "energy"] = Controller().pump
    """raibert: the height law on the three actuators together, ramp or energy."""
    target_velocity_m_per_s: tuple[Finite, Finite] = Controller().target_velocity_m_per_s
    """raibert: the commanded horizontal velocity of the centre of mass, [x, y]."""
    foot_placement_gain_s: Gain = _DESIGN_DEFAULTS.foot_placement_gain_s
    attitude_kp_n_m_per_rad: Gain = _DESIGN_DEFAULTS.attitude_kp_n_m_per_rad
    attitude_kd_n_m_s_per_rad: Gain = _DESIGN_DEFAULTS.attitude_kd_n_m_s_per_rad

    @model_validator(mode="before")
    @classmethod
    def _apex_by_kind(cls, data: Any) -> Any:
        """target_apex_m's default depends on the kind (a dumped config keeps the value it ran with)."""
        if isinstance(data, dict) and "target_apex_m" not in data and isinstance(data.get("kind"), str):
            data = {**data, "target_apex_m": default_apex_m(data["kind"])}
        return data

    def build(self) -> Controller:
        """The compiled control law (without the per-variant gains: see `gains`)."""
        return Controller(**self.model_dump(exclude=set(CONTROLLER_FIELDS)))

    def gains(self) -> dict[str, Any]:
        """The gains' specs by Design field name (a float, a grid or a distribution)."""
        return {f: getattr(self, f) for f in CONTROLLER_FIELDS}


class ConstraintSpec(Strict):
    """A bound on a column: {min: x}, {max: x} or both; `rated` = the design's own actuator limit."""

    min: Bound | None = None
    """The lowest value allowed (a number in the column's unit, or `rated`: the design's own limit)."""
    max: Bound | None = None
    """The highest value allowed (a number in the column's unit, or `rated`: the design's own limit)."""

    @model_validator(mode="after")
    def _check(self) -> ConstraintSpec:
        if self.min is None and self.max is None:
            raise PydanticCustomError("empty_constraint", "give min, max or both (a number or rated)")
        if isinstance(self.min, float) and isinstance(self.max, float) and self.min > self.max:
            raise PydanticCustomError(
                "empty_constraint",
                "min = {lo} is above max = {hi}: no value can meet it",
                {"lo": self.min, "hi": self.max},
            )
        return self


class ObjectiveSpec(Strict):
    """One objective: {minimise: column} or {maximise: column}."""

    minimise: str | None = None
    """A results column to make as small as possible."""
    maximise: str | None = None
    """A results column to make as large as possible."""

    @model_validator(mode="after")
    def _check(self) -> ObjectiveSpec:
        if (self.minimise is None) == (self.maximise is None):
            raise PydanticCustomError("objective", "give exactly one of minimise: COLUMN or maximise: COLUMN")
        return self

    @property
    def column(self) -> str:
        return self.minimise if self.minimise is not None else self.maximise  # type: ignore[return-value]

    @property
    def sense(self) -> Literal["minimise", "maximise"]:
        return "minimise" if self.minimise is not None else "maximise"


def _check_name(name: str) -> str:
    if not NAME_RE.fullmatch(name):
        raise PydanticCustomError(
            "run_name",
            "'{name}' is not allowed: letters, digits, '.', '_' and '-', starting with a letter or digit "
            "(it names the folder runs/<name>)",
            {"name": name},
        )
    return name


NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
RunName = Annotated[str, AfterValidator(_check_name)]
"""A run's name: a plain folder name, so runs/<name> stays inside runs/."""


HASH_EXCLUDES = {
    False: ("output", "optimise", "report", "cluster", "step_check"),
    True: ("output", "report", "cluster", "step_check"),
}
"""Top-level keys config_hash leaves out: for a sweep's rows (False), for an optimise's (True)."""


class SweepConfig(Strict):
    """A whole sweep config (see configs/ for examples)."""

    name: RunName
    """The run's name: letters, digits, '.', '_' and '-'; its folder is runs/<name> unless `output` is set."""
    mode: Literal[MODES] = _ENGINE_DEFAULTS.mode
    """vertical: the hopper on a vertical slide (the planariser); 3d: a free base that can tip and travel."""
    engine: Literal[ENGINE_NAMES] = "mjx"
    """The simulator: mjx (MuJoCo MJX in JAX, batched), native (MuJoCo's C engine, no compile), thesis (the
    thesis's reduced model, vertical only)."""
    duration_s: Positive = Field(_ENGINE_DEFAULTS.duration_s, le=MAX_DURATION_S)
    """Simulated time per design."""
    timestep_s: Timestep = "auto"
    """`auto`: each design at the largest step of the ladder 0.5 ms / 2^k that resolves it (in 3D at most
    0.25 ms: docs/model/timestep.md)."""
    iterations: Count = _ENGINE_DEFAULTS.iterations
    """MJX solver iterations per step (the default agrees with native MuJoCo on this model)."""
    ls_iterations: Count = _ENGINE_DEFAULTS.ls_iterations
    """MJX line-search iterations per solver iteration."""
    precision: Literal[PRECISIONS] = _ENGINE_DEFAULTS.precision
    """The engine's floating-point precision (float32 rounds the model and the designs; MJX's step still
    computes in float64, docs/performance.md)."""
    actuator_model: Literal[ACTUATOR_MODELS] = DEFAULT_ACTUATOR_MODEL["vertical"]
    """ideal: the constant-speed position servo; dc_motor: the voltage-driven DC motor (the default, in both
    modes; in 3D one per tripod screw)."""
    seed: int = Field(0, ge=0, strict=True)
    """Seeds every random draw of the run (distributions, scenarios, the optimiser)."""
    samples: Count | None = None
    """How many designs to draw from the distributions in `design:` (needed exactly when there are some);
    under `sampling: saltelli` the base sample N (N x (D + 2) designs for D distributions), under
    `sampling: morris` the trajectories (N x (D + 1) designs)."""
    sampling: Literal[SAMPLINGS] = "random"
    """How the distributions are drawn: `random` (each alone; `lhs` ones jointly), `lhs` (one Latin
    hypercube), `sobol` (a scrambled Sobol' sequence), `saltelli` or `morris` (laid out for
    `hopsweep analyse RUN --sensitivity sobol|morris`)."""
    chunk_size: Count = 1024
    """Designs simulated per batch and written per parquet file (the unit of resume)."""
    design: DesignSpec = Field(default_factory=DesignSpec)  # type: ignore[valid-type]
    """The design space: each Design field as a value, a grid or a distribution, and the actuator."""
    designs: list[DesignRow] | None = Field(None, min_length=1)  # type: ignore[valid-type]
    """An explicit list of designs, fixed values each; `design:` then holds only fixed values (defaults for
    every listed design)."""
    controller: ControllerSpec = Field(default_factory=ControllerSpec)
    """The control law and its gains."""
    constraints: dict[str, ConstraintSpec] = Field(default_factory=dict)
    """Bounds on results columns, by column name: {min: x}, {max: x} or both; each adds a margin_<column>
    column."""
    objectives: list[ObjectiveSpec] = Field(default_factory=list)
    """What the analysis, report and optimiser rank designs by, in order."""
    optimise: OptimiseSpec | None = None
    """Settings of `hopsweep optimise` (absent: the config cannot be optimised)."""
    scenarios: scen.ScenarioSpec | None = None  # type: ignore[valid-type]
    """Operating conditions and part tolerances every design is judged under (robust rows)."""
    report: ReportSpec = Field(default_factory=ReportSpec)
    """What `hopsweep report` adds to the report."""
    step_check: StepCheckSpec | Annotated[bool, Field(strict=True)] = Field(default_factory=StepCheckSpec)
    """The end of `hopsweep run` re-simulates its reported designs and a sample of the others at half
    their step and flags those whose verdict flips (`off` or false: skip it; true: the defaults)."""
    cluster: ClusterSpec | None = None
    """Where the chunks run (absent: this process)."""
    output: str | None = None
    """The run folder (default runs/<name>, relative to the working directory)."""

    # Where each key was written, for messages after loading (not part of the config).
    _source: str = "<config>"
    _lines: dict = {}
    _text: str = ""

    # ---- what the rest of the package uses ----------------------------------------------------
    def engine_options(self) -> EngineOptions:
        """The engine's options from this config."""
        return EngineOptions(
            mode=self.mode,
            duration_s=self.duration_s,
            timestep_s=self.step_s,
            iterations=self.iterations,
            ls_iterations=self.ls_iterations,
            precision=self.precision,
            auto_timestep=self.timestep_s == "auto",
            actuator_model=self.actuator_model,
        )

    def step_check_spec(self) -> StepCheckSpec | None:
        """The step check's settings (None: `step_check: off`)."""
        if self.step_check is True:
            return StepCheckSpec()
        return self.step_check or None

    @property
    def step_s(self) -> float:
        """The fixed timestep, or under `timestep_s: auto` the top of the ladder (the engine's default)."""
        return _ENGINE_DEFAULTS.timestep_s if self.timestep_s == "auto" else float(self.timestep_s)

    def design_spec(self) -> DesignSpec:  # type: ignore[valid-type]
        """`design:` with the controller's gains merged in: the spec the design space is built from.

        A gain written under `controller:` (or left at its default) is that design field's spec; one
        written only under `design:` keeps that (both at once is refused when the config is parsed).
        """
        own = self.controller.model_fields_set
        merged = {
            f: spec
            for f, spec in self.controller.gains().items()
            if f in own or getattr(self.design, f) is None
        }
        return self.design.model_copy(update=merged)

    def constraint_list(self) -> list[cons.Constraint]:
        """The constraints, checked, in config order."""
        return [cons.Constraint.parse(k, c.min, c.max) for k, c in self.constraints.items()]

    def objective_list(self) -> list[cons.Objective]:
        """The objectives, in config order."""
        return [cons.Objective(o.sense, o.column) for o in self.objectives]

    def output_dir(self) -> Path:
        """The run folder: `output`, or runs/<name> (relative paths from the working directory)."""
        return Path(self.output) if self.output else Path("runs") / self.name

    def as_dict(self) -> dict[str, Any]:
        """The config as run (defaults filled in), JSON-ready."""
        return self.model_dump(mode="json", exclude_none=True)

    def config_hash(self, include_optimise: bool = False) -> str:
        """sha256 of what decides a folder's rows: the config without `output`, `report` and `cluster`, and
        without `optimise` for a sweep's rows (they do not depend on it; an optimise's search rows do)."""
        d = self.as_dict()
        for key in HASH_EXCLUDES[include_optimise]:
            d.pop(key, None)
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()

    @property
    def source(self) -> str:
        """The file the config was read from (`<config>` for text)."""
        return self._source

    @property
    def text(self) -> str:
        """The YAML text as read."""
        return self._text

    def where(self, path: KeyPath) -> str:
        """`file:line: key.path` for messages about a part of this config."""
        return f"{self._source}:{line_of(self._lines, path)}: {dotted(path)}"


def line_of(lines: dict[KeyPath, int], loc: tuple) -> int:
    """Line of the deepest part of `loc` that the YAML has (pydantic inserts union tags in locations)."""
    path: KeyPath = ()
    line = lines.get((), 1)
    for part in loc:
        nxt = path + (part,)
        if nxt in lines:
            path, line = nxt, lines[nxt]
    return line


def _loc_path(lines: dict[KeyPath, int], loc: tuple) -> KeyPath:
    path: KeyPath = ()
    for part in loc:
        if path + (part,) in lines:
            path = path + (part,)
    return path


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for a in get_args(annotation) for m in _models_in(a)]


def _model_at(loc: tuple) -> type[BaseModel]:
    """The schema model an error location points into (skipping dict keys, list indices, union tags)."""
    models: list[type[BaseModel]] = [SweepConfig]
    for part in loc:
        inner = [
            m for M in models if part in M.model_fields for m in _models_in(M.model_fields[part].annotation)
        ]
        models = inner or models
    return models[0]


def _format(err: dict, lines: dict[KeyPath, int], source: str) -> str:
    loc = tuple(err["loc"])
    if err["type"] == "extra_forbidden":
        allowed = list(_model_at(loc[:-1]).model_fields)
        near = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        hint = f" (did you mean {near[0]}?)" if near else ""
        return (
            f"{source}:{line_of(lines, loc)}: {dotted(_loc_path(lines, loc))}: unknown key{hint}; "
            f"allowed: {', '.join(allowed)}"
        )
    path = _loc_path(lines, loc)
    msg = err["msg"]
    if err["type"] == "missing":
        path = path + tuple(p for p in loc[len(path) :] if isinstance(p, str))[-1:]
        msg = "required key missing"
    elif err["type"] == "model_type":
        msg = f"expected a mapping with keys {', '.join(_model_at(loc).model_fields)} (got {err['input']!r})"
    elif (
        "input" in err
        and not isinstance(err["input"], dict | list)
        and err["type"] not in ("unknown_actuator", "cluster_value")
    ):
        msg = f"{msg} (got {err['input']!r})"
    return f"{source}:{line_of(lines, loc)}: {dotted(path)}: {msg}"


# ---- loading ------------------------------------------------------------------------------------


def parse(text: str, source: str = "<config>") -> SweepConfig:
    """Validate a YAML config text.

    Args:
      text: the YAML document.
      source: its file name, for messages.

    Returns:
      The validated SweepConfig (which remembers each key's line for later messages).

    Raises:
      ConfigError: every problem found, each naming the key, its line and what is allowed.
    """
    try:
        data, lines = load_yaml(text)
    except YamlError as e:
        raise ConfigError([f"{source}:{e.line}: {e.message}"]) from None
    if not isinstance(data, dict):
        raise ConfigError([f"{source}:1: the config must be a mapping of keys (name, design, ...)"])
    try:
        cfg = SweepConfig.model_validate(data)
    except ValidationError as e:
        problems = [_format(err, lines, source) for err in e.errors()]
        raise ConfigError(sorted(problems, key=_line_key)) from None
    cfg._source, cfg._lines, cfg._text = source, lines, text
    problems = _semantic_problems(cfg)
    if problems:
        raise ConfigError(sorted(problems, key=_line_key))
    return cfg


def _line_key(problem: str) -> int:
    """Sort messages by their line number (`file:LINE: ...`)."""
    head = problem.split(": ", 1)[0]
    return int(head.rsplit(":", 1)[1]) if head.rsplit(":", 1)[-1].isdigit() else 0


def load(path: str | Path) -> SweepConfig:
    """Read and validate the config file at `path` (see `parse`)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise ConfigError([f"{p}: cannot read the config: {e.strerror or e}"]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise ConfigError(
            [f"{p}:{line}: not UTF-8 text (byte {e.start}); save the config as UTF-8"]
        ) from None
    return parse(text, str(p))


def _semantic_problems(cfg: SweepConfig) -> list[str]:
    """Checks that span keys, each job in its own function."""
    return [
        *_timing_problems(cfg),
        *_planariser_problems(cfg),
        *_controller_problems(cfg),
        *_space_problems(cfg),
        *_column_problems(cfg),
        *(_optimise_problems(cfg) if cfg.optimise is not None else []),
        *(_scenario_problems(cfg) if cfg.scenarios is not None else []),
        *_report_problems(cfg),
        *_range_problems(cfg),
        *_no_effect_problems(cfg),
        *_cluster_problems(cfg),
    ]


def _timing_problems(cfg: SweepConfig) -> list[str]:
    """The step must fit in the duration (else no step is simulated and every metric is NaN)."""
    if cfg.step_s > cfg.duration_s:
        return [
            f"{cfg.where(('timestep_s',))}: timestep_s = {cfg.step_s:g} is longer than duration_s = "
            f"{cfg.duration_s:g}; allowed: timestep_s <= duration_s"
        ]
    return []


def _planariser_problems(cfg: SweepConfig) -> list[str]:
    """The planariser is the vertical mode's slide: in 3D its friction must stay 0."""
    if cfg.mode != "3d":
        return []
    specs = [(("design", "planariser_friction_n"), cfg.design.planariser_friction_n)]
    specs += [
        (("designs", i, "planariser_friction_n"), getattr(r, "planariser_friction_n", None))
        for i, r in enumerate(cfg.designs or [])
    ]
    return [
        f"{cfg.where(key)}: planariser_friction_n is not allowed in mode 3d; allowed: 0 (the planariser is "
        "the vertical mode's slide; the 3D base is free)"
        for key, spec in specs
        if spec is not None and spec != 0
    ]


def _controller_problems(cfg: SweepConfig) -> list[str]:
    """A controller kind that runs in vertical mode only (controller.VERTICAL_ONLY) under mode 3d."""
    if cfg.mode != "3d" or cfg.controller.kind not in VERTICAL_ONLY:
        return []
    allowed = ", ".join(kinds_for("3d"))
    return [
        f"{cfg.where(('controller', 'kind'))}: {cfg.controller.kind} is not allowed in mode 3d; "
        f"allowed: one of {allowed} (the thesis's minimum-energy stance model is vertical: run it with mode: "
        "vertical)"
    ]


def _space_problems(cfg: SweepConfig) -> list[str]:
    """Samples exactly when there are distributions; only fixed values beside an explicit list."""
    problems = []
    both = [f for f in CONTROLLER_FIELDS if f in cfg.controller.model_fields_set and getattr(cfg.design, f)]
    for f in both:
        problems.append(
            f"{cfg.where(('design', f))}: {f} is set under both `controller:` and `design:`; "
            f"allowed: one of them (a raibert gain belongs under `controller:`)"
        )
    # Where each spec was written: a gain under `controller:` is located there.
    origin = {f: ("controller", f) for f in CONTROLLER_FIELDS if f in cfg.controller.model_fields_set}
    specs = {k: v for k, v in cfg.design_spec() if v is not None and k != "actuator"}
    sampled = [k for k, v in specs.items() if isinstance(v, tuple(DISTRIBUTIONS.values()))]
    varied = [k for k, v in specs.items() if not isinstance(v, float)]
    if sampled and cfg.samples is None:
        problems.append(
            f"{cfg.where(origin.get(sampled[0], ('design', sampled[0])))}: a distribution needs `samples: N` "
            f"(how many draws) at the top level"
        )
    if cfg.samples is not None and not sampled:
        problems.append(
            f"{cfg.where(('samples',))}: samples: {cfg.samples} but no parameter has a distribution to draw "
            f"from; allowed: a distribution ({{uniform: [low, high]}}, ...) in design:, or no samples:"
        )
    problems += _sampling_problems(cfg, sampled, varied, origin)
    if cfg.designs is not None:
        if isinstance(cfg.design.actuator, ActuatorValues):
            varied.insert(0, "actuator")
        if varied:
            problems.append(
                f"{cfg.where(origin.get(varied[0], ('design', varied[0])))}: with an explicit `designs:` "
                f"list, `design:` and the controller's gains may hold only fixed values (the defaults of "
                f"every listed design)"
            )
    return problems


def _sampling_problems(cfg: SweepConfig, sampled: list[str], varied: list[str], origin: dict) -> list[str]:
    """A sampling other than random draws every distribution at once; the sensitivity ones lay out whole
    blocks, which a grid axis or an explicit list would cut."""
    if cfg.sampling == "random":
        return []
    where = cfg.where(("sampling",))
    if not sampled:
        return [f"{where}: {cfg.sampling} needs a distribution ({{uniform: [low, high]}}, ...) in design:"]
    problems = []
    n = cfg.samples or 0
    if needs_power_of_two(cfg.sampling) and n & (n - 1):
        problems.append(
            f"{cfg.where(('samples',))}: {n} under sampling: {cfg.sampling}; allowed: a power of two (a "
            f"Sobol' sequence is balanced only there), e.g. {1 << max(n.bit_length() - 1, 0)} or "
            f"{1 << n.bit_length()}"
        )
    grids = [k for k in varied if k not in sampled]
    if isinstance(cfg.design.actuator, ActuatorValues):
        grids.insert(0, "actuator")
    if cfg.sampling in FOR_SENSITIVITY and (grids or cfg.designs is not None):
        key = origin.get(grids[0], ("design", grids[0])) if grids else ("designs",)
        problems.append(
            f"{cfg.where(key)}: sampling: {cfg.sampling} varies parameters through distributions only; "
            f"allowed: a fixed value here, or sampling: random to cross a grid with the draws"
        )
    return problems


def _column_problems(cfg: SweepConfig) -> list[str]:
    """Constraints and objectives must name columns the results table has."""
    problems = []
    for key, spec in cfg.constraints.items():
        try:
            cons.Constraint.parse(key, spec.min, spec.max)
        except cons.ConstraintError as e:
            problems.append(f"{cfg.where(('constraints', key))}: {e}")
    columns = set(cons.column_names()) | {cons.margin_name(k) for k in cfg.constraints}
    for i, obj in enumerate(cfg.objectives):
        if obj.column not in columns:
            near = difflib.get_close_matches(obj.column, sorted(columns), n=1)
            hint = f" (did you mean {near[0]}?)" if near else ""
            problems.append(
                f"{cfg.where(('objectives', i, obj.sense))}: unknown column {obj.column!r}{hint}; "
                f"allowed: a metric, design or derived column name, or margin_<constraint>"
            )
    return problems


def _scenario_problems(cfg: SweepConfig) -> list[str]:
    """`scenarios:` against `design:` and `optimise:` (design.search.scenarios.problems)."""
    opt = cfg.optimise
    found = scen.problems(
        cfg.scenarios,
        cfg.design_spec(),
        list(opt.parameters) if opt is not None else [],
        opt.gradient if opt is not None else None,
    )
    return [f"{cfg.where(path)}: {message}" for path, message in found]


def _report_problems(cfg: SweepConfig) -> list[str]:
    """`report.reference` names design parameters."""
    fields = Design.field_names()
    return [
        f"{cfg.where(('report', 'reference', name))}: {name!r} is not a design parameter; allowed: "
        f"{', '.join(fields)}"
        for name in cfg.report.reference
        if name not in fields
    ]


def _optimise_problems(cfg: SweepConfig) -> list[str]:
    """`optimise:` names design parameters with bounds, a known objective column, and a reference design."""
    opt = cfg.optimise
    problems = []
    fields = Design.field_names()
    columns = set(cons.column_names()) | {cons.margin_name(k) for k in cfg.constraints}
    for i, name in enumerate(opt.parameters):
        if name not in fields:
            problems.append(
                f"{cfg.where(('optimise', 'parameters', i))}: {name!r} is not a design "
                f"parameter; allowed: {', '.join(fields)}"
            )
        elif name not in opt.bounds:
            problems.append(
                f"{cfg.where(('optimise', 'parameters', i))}: {name!r} has no bounds; "
                f"allowed: optimise.bounds.{name}: [low, high]"
            )
    for name in opt.reference:
        if name not in fields:
            problems.append(
                f"{cfg.where(('optimise', 'reference', name))}: {name!r} is not a design "
                f"parameter; allowed: {', '.join(fields)}"
            )
    if opt.objective is not None and opt.objective not in columns:
        problems.append(
            f"{cfg.where(('optimise', 'objective'))}: unknown column {opt.objective!r}; allowed: a "
            f"metric, design or derived column name"
        )
    if opt.objective is None and not cfg.objectives:
        problems.append(
            f"{cfg.where(('optimise',))}: nothing to optimise; allowed: `objectives:` or "
            f"optimise.objective: COLUMN"
        )
    if opt.refine is not None and opt.method != "tpe":
        problems.append(
            f"{cfg.where(('optimise', 'refine'))}: only method: tpe refines (method is "
            f"{opt.method!r}); allowed: leave optimise.refine out"
        )
    for name, (lo, hi) in opt.bounds.items():
        if name not in opt.parameters:
            problems.append(
                f"{cfg.where(('optimise', 'bounds', name))}: bounds for {name!r}, which is "
                f"not in optimise.parameters"
            )
        elif not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            problems.append(
                f"{cfg.where(('optimise', 'bounds', name))}: empty range [{lo}, {hi}]; "
                f"allowed: [low, high] with low < high"
            )
    return problems


THREE_D_FIELDS = ("initial_tilt_deg", "foot_friction")
"""Design fields only the 3D model uses (the vertical mode's foot has no tilt and slides on no ground)."""


def _ends(spec: Any) -> tuple[float, float] | None:
    """The lowest and highest value a distribution can draw (None for a value or a grid: their rows are
    checked one by one, design.search.space)."""
    if isinstance(spec, tuple(DISTRIBUTIONS.values())):
        lo, hi = next(iter(spec.model_dump().values()))
        return float(lo), float(hi)
    return None


def _field_range_problem(name: str, lo: float, hi: float) -> str | None:
    """What is wrong when values from `lo` to `hi` of Design field `name` reach outside its allowed range."""
    meta = next(f.metadata for f in dataclasses.fields(Design) if f.name == name)
    low, high, strict = meta["low"], meta["high"], meta["strict"]
    below = lo <= low if strict else lo < low
    above = high is not None and hi > high
    if not (below or above):
        return None
    allowed = f"{name} {'>' if strict else '>='} {low:g}" + ("" if high is None else f" and <= {high:g}")
    if lo == hi:
        return f"{name} = {lo:g} is not allowed; allowed: {allowed} ({meta['doc']})"
    return (
        f"the range [{lo:g}, {hi:g}] reaches {lo if below else hi:g}; allowed: a range with both ends "
        f"{allowed} ({meta['doc']})"
    )


def _range_problems(cfg: SweepConfig) -> list[str]:
    """A distribution's bounds, optimise.bounds and the reference designs inside each field's allowed range:
    checked as a range, so whether a config passes does not depend on what the seed draws."""
    origin = {f: ("controller", f) for f in CONTROLLER_FIELDS if f in cfg.controller.model_fields_set}
    ranges: list[tuple[KeyPath, str, tuple[float, float] | None]] = [
        (origin.get(k, ("design", k)), k, _ends(v)) for k, v in cfg.design_spec() if k != "actuator"
    ]
    if cfg.scenarios is not None:
        ranges += [(("scenarios", f), f, _ends(getattr(cfg.scenarios, f))) for f in scen.CONDITION_FIELDS]
    fields = Design.field_names()
    opt = cfg.optimise
    if opt is not None:
        ranges += [(("optimise", "bounds", k), k, (lo, hi)) for k, (lo, hi) in opt.bounds.items()]
        ranges += [(("optimise", "reference", k), k, (v, v)) for k, v in opt.reference.items()]
    ranges += [(("report", "reference", k), k, (v, v)) for k, v in cfg.report.reference.items()]
    problems = []
    for path, name, ends in ranges:
        problem = _field_range_problem(name, *ends) if ends is not None and name in fields else None
        if problem:
            problems.append(f"{cfg.where(path)}: {problem}")
    return problems


def _no_effect_problems(cfg: SweepConfig) -> list[str]:
    """A key varied (or set as a scenario) where it changes nothing: each value would only repeat the same
    simulation (a tilt grid in vertical mode, raibert gains under another controller)."""
    inert = list(THREE_D_FIELDS) if cfg.mode == "vertical" else []
    why = {f: f"{f} acts in mode 3d only (mode is {cfg.mode})" for f in inert}
    if cfg.controller.kind != "raibert":
        inert += CONTROLLER_FIELDS
        why.update(
            {f: f"{f} is a gain of kind raibert (kind is {cfg.controller.kind})" for f in CONTROLLER_FIELDS}
        )
    spec = cfg.design_spec()
    origin = {f: ("controller", f) for f in CONTROLLER_FIELDS if f in cfg.controller.model_fields_set}
    found = [
        (origin.get(f, ("design", f)), f)
        for f in inert
        if getattr(spec, f) is not None and not isinstance(getattr(spec, f), float)
    ]
    if cfg.scenarios is not None:
        found += [(("scenarios", f), f) for f in inert if getattr(cfg.scenarios, f, None) is not None]
    if cfg.optimise is not None:
        found += [
            (("optimise", "parameters", i), f) for i, f in enumerate(cfg.optimise.parameters) if f in inert
        ]
    return [
        f"{cfg.where(path)}: {why[f]}: every value would repeat the same simulation; allowed: leave it out "
        "(or a fixed value in design:)"
        for path, f in found
    ]


def no_effect_warnings(cfg: SweepConfig) -> list[str]:
    """A fixed value set where it changes nothing (a 3D-only field in vertical mode, a raibert gain under
    another controller): kept, since a design file may serve both, but said, one `warning:` line each."""
    inert = (
        {f: f"acts in mode 3d only (mode is {cfg.mode})" for f in THREE_D_FIELDS}
        if cfg.mode == "vertical"
        else {}
    )
    if cfg.controller.kind != "raibert":
        inert |= {f: f"is a gain of kind raibert (kind is {cfg.controller.kind})" for f in CONTROLLER_FIELDS}
    spec = cfg.design_spec()
    origin = {f: ("controller", f) for f in CONTROLLER_FIELDS if f in cfg.controller.model_fields_set}
    out = [
        f"warning: {cfg.where(origin.get(f, ('design', f)))}: {f} = {getattr(spec, f):g} {why}: it changes "
        "nothing in this run"
        for f, why in inert.items()
        if isinstance(getattr(spec, f), float) and f in cfg.design.model_fields_set | set(origin)
    ]
    return out + [
        f"warning: {cfg.where(('controller', f))}: {f} {why} (kind is {cfg.controller.kind}): it changes "
        "nothing in this run"
        for f, why in _inert_settings(cfg.controller).items()
        if f in cfg.controller.model_fields_set
    ]


def _inert_settings(c: ControllerSpec) -> dict[str, str]:
    """The control law's own settings (not the raibert gains) that the chosen kind does not read, with why
    (target_apex_m is left out: its default is filled in by kind, so a config always holds it)."""
    energy_law = c.kind == "energy" or (c.kind == "raibert" and c.pump == "energy")
    out = (
        {}
        if energy_law
        else {"gain_m_per_m": "is the energy law's gain (kind energy, or raibert's pump energy)"}
    )
    if c.kind != "raibert":
        out |= {f: "is a setting of kind raibert" for f in ("pump", "target_velocity_m_per_s")}
    return out


def _cluster_problems(cfg: SweepConfig) -> list[str]:
    """`cluster:` keys that do not fit together, each at its own line."""
    if cfg.cluster is None:
        return []
    return [f"{cfg.where(('cluster', key))}: {message}" for key, message in cfg.cluster.problems()]
