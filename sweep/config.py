"""Sweep configs: the YAML schema (pydantic), loading with line numbers, and errors that name key and line."""

from __future__ import annotations

import difflib
import hashlib
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    create_model,
    model_validator,
)
from pydantic_core import PydanticCustomError

from design import constraints as cons
from mjx_model import catalogue
from mjx_model.controller import KINDS, Controller
from mjx_model.engine import PRECISIONS, EngineOptions
from mjx_model.engines import ENGINE_NAMES
from mjx_model.mjcf import MODES
from mjx_model.params import Design

Path_ = tuple[str | int, ...]
"""A key path into the YAML document: mapping keys and list indices."""


class ConfigError(ValueError):
    """One or more config problems, each as `file:line: key.path: what is wrong; what is allowed`."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


# ---- YAML with line numbers --------------------------------------------------------------------


def load_yaml(text: str, source: str = "<config>") -> tuple[Any, dict[Path_, int]]:
    """Parse YAML and record the (1-based) line of every mapping key and list item.

    Args:
      text: the YAML document.
      source: file name for messages.

    Returns:
      (data, lines): the plain Python data, and key path -> line number.
    """
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark is not None else 1
        raise ConfigError([f"{source}:{line}: not valid YAML: {e.problem or e}"]) from None
    except yaml.YAMLError as e:
        raise ConfigError([f"{source}: not valid YAML: {e}"]) from None
    finally:
        loader.dispose()
    lines: dict[Path_, int] = {(): 1}
    if node is not None:
        _walk(node, (), lines, source)
    return data, lines


def _walk(node: yaml.Node, path: Path_, lines: dict[Path_, int], source: str) -> None:
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for key_node, value_node in node.value:
            key = str(key_node.value)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise ConfigError(
                    [
                        f"{source}:{line}: {_dotted(path + (key,))}: key given twice "
                        f"(first on line {seen[key]}); give each key once"
                    ]
                )
            seen[key] = line
            lines[path + (key,)] = line
            _walk(value_node, path + (key,), lines, source)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            lines[path + (i,)] = item.start_mark.line + 1
            _walk(item, path + (i,), lines, source)


def _dotted(path: Path_) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(top level)"


# ---- schema -------------------------------------------------------------------------------------


class _Model(BaseModel):
    """Frozen, and unknown keys are an error (reported with the allowed keys, see `_format`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def _range(a: float, b: float, what: str) -> None:
    if not a < b:
        raise PydanticCustomError(
            "empty_range", "empty range [{a}, {b}]: {what}", {"a": a, "b": b, "what": what}
        )


class Values(_Model):
    """A grid of listed values."""

    values: list[float] = Field(min_length=1)


class Linspace(_Model):
    """A grid of n evenly spaced values from a to b inclusive."""

    linspace: tuple[float, float, Annotated[int, Field(ge=1)]]

    @model_validator(mode="after")
    def _check(self) -> Linspace:
        a, b, n = self.linspace
        if n > 1:
            _range(a, b, "linspace: [start, stop, n] needs start < stop when n > 1")
        return self


class Logspace(_Model):
    """A grid of n geometrically spaced values from a to b inclusive (the endpoints, as numpy.geomspace)."""

    logspace: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)], Annotated[int, Field(ge=1)]]

    @model_validator(mode="after")
    def _check(self) -> Logspace:
        a, b, n = self.logspace
        if n > 1:
            _range(a, b, "logspace: [start, stop, n] needs 0 < start < stop when n > 1 (endpoints)")
        return self


class Uniform(_Model):
    """`samples` draws uniform in [a, b]."""

    uniform: tuple[float, float]

    @model_validator(mode="after")
    def _check(self) -> Uniform:
        _range(*self.uniform, "uniform: [low, high] needs low < high")
        return self


class Loguniform(_Model):
    """`samples` draws with a uniform logarithm in [a, b]."""

    loguniform: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]]

    @model_validator(mode="after")
    def _check(self) -> Loguniform:
        _range(*self.loguniform, "loguniform: [low, high] needs 0 < low < high")
        return self


class Lhs(_Model):
    """`samples` Latin-hypercube draws in [a, b] (one hypercube over every lhs parameter)."""

    lhs: tuple[float, float]

    @model_validator(mode="after")
    def _check(self) -> Lhs:
        _range(*self.lhs, "lhs: [low, high] needs low < high")
        return self


GRIDS = {"values": Values, "linspace": Linspace, "logspace": Logspace}
DISTRIBUTIONS = {"uniform": Uniform, "loguniform": Loguniform, "lhs": Lhs}
SPEC_HELP = (
    "a number, a grid ({values: [x, ...]}, {linspace: [start, stop, n]}, {logspace: [start, stop, n]}) "
    "or a distribution ({uniform: [low, high]}, {loguniform: [low, high]}, {lhs: [low, high]})"
)


def _spec_tag(v: Any) -> str | None:
    if isinstance(v, BaseModel):  # serialising: the model's one key is its tag
        return next(iter(type(v).model_fields))
    if isinstance(v, bool):
        return None
    if isinstance(v, int | float):
        return "value"
    if isinstance(v, dict) and len(v) == 1 and next(iter(v)) in GRIDS | DISTRIBUTIONS:
        return next(iter(v))
    return None


ParamSpec = Annotated[
    Annotated[float, Tag("value")]
    | Annotated[Values, Tag("values")]
    | Annotated[Linspace, Tag("linspace")]
    | Annotated[Logspace, Tag("logspace")]
    | Annotated[Uniform, Tag("uniform")]
    | Annotated[Loguniform, Tag("loguniform")]
    | Annotated[Lhs, Tag("lhs")],
    Discriminator(_spec_tag, custom_error_type="parameter_spec", custom_error_message=SPEC_HELP),
]
"""One design parameter in `design:`: a fixed value, a grid, or a distribution."""

ACTUATOR_HELP = f"a catalogue name ({', '.join(catalogue.CATALOGUE)}) or {{values: [name, ...]}}"


def _check_actuator(name: str) -> str:
    if name not in catalogue.CATALOGUE:
        raise PydanticCustomError(
            "unknown_actuator",
            "unknown actuator '{name}'; allowed: {allowed}",
            {"name": name, "allowed": ", ".join(catalogue.CATALOGUE)},
        )
    return name


class ActuatorValues(_Model):
    """A grid over catalogue actuators."""

    values: list[str] = Field(min_length=1)

    @model_validator(mode="after")
    def _check(self) -> ActuatorValues:
        for name in self.values:
            _check_actuator(name)
        return self


def _actuator_tag(v: Any) -> str | None:
    if isinstance(v, str):
        return "name"
    if isinstance(v, ActuatorValues) or (isinstance(v, dict) and list(v) == ["values"]):
        return "values"
    return None


ActuatorName = Annotated[str, AfterValidator(_check_actuator)]
ActuatorSpec = Annotated[
    Annotated[ActuatorName, Tag("name")] | Annotated[ActuatorValues, Tag("values")],
    Discriminator(_actuator_tag, custom_error_type="actuator_spec", custom_error_message=ACTUATOR_HELP),
]

DesignSpec = create_model(
    "DesignSpec",
    __base__=_Model,
    __doc__="`design:` each Design field (a value, grid or distribution) and `actuator` (catalogue).",
    actuator=(ActuatorSpec | None, None),
    **{name: (ParamSpec | None, None) for name in Design.field_names()},
)

DesignRow = create_model(
    "DesignRow",
    __base__=_Model,
    __doc__="One entry of an explicit `designs:` list: fixed values only.",
    actuator=(ActuatorName | None, None),
    **{name: (float | None, None) for name in Design.field_names()},
)

_ENGINE_DEFAULTS = EngineOptions()
_CONTROLLER_DEFAULTS = Controller()


class ControllerSpec(_Model):
    """`controller:` the control law (mjx_model.controller.Controller)."""

    kind: Literal[KINDS] = _CONTROLLER_DEFAULTS.kind
    target_apex_m: float = Field(_CONTROLLER_DEFAULTS.target_apex_m, gt=0)
    gain_m_per_m: float = Field(_CONTROLLER_DEFAULTS.gain_m_per_m, ge=0)
    # kind: raibert (mjx_model.raibert)
    pump: Literal["ramp", "energy"] = _CONTROLLER_DEFAULTS.pump
    target_velocity_m_per_s: tuple[float, float] = _CONTROLLER_DEFAULTS.target_velocity_m_per_s
    foot_placement_gain_s: float = Field(_CONTROLLER_DEFAULTS.foot_placement_gain_s, ge=0)
    attitude_kp_n_m_per_rad: float = Field(_CONTROLLER_DEFAULTS.attitude_kp_n_m_per_rad, ge=0)
    attitude_kd_n_m_s_per_rad: float = Field(_CONTROLLER_DEFAULTS.attitude_kd_n_m_s_per_rad, ge=0)

    def build(self) -> Controller:
        return Controller(**self.model_dump())


class ConstraintSpec(_Model):
    """A bound on a column: {min: x}, {max: x} or both; `rated` = the design's own actuator limit."""

    min: float | Literal["rated"] | None = None
    max: float | Literal["rated"] | None = None

    @model_validator(mode="after")
    def _check(self) -> ConstraintSpec:
        if self.min is None and self.max is None:
            raise PydanticCustomError("empty_constraint", "give min, max or both (a number or rated)")
        return self


class ObjectiveSpec(_Model):
    """One objective: {minimise: column} or {maximise: column}."""

    minimise: str | None = None
    maximise: str | None = None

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


class OptimiseSpec(_Model):
    """`optimise:` settings for `hopsweep optimise` (see design/optimise.py for the method)."""

    parameters: list[str] = Field(min_length=1)
    bounds: dict[str, tuple[float, float]] = Field(default_factory=dict)
    starts: int = Field(16, ge=1)
    steps: int = Field(200, ge=1)
    objective: str | None = None
    """The column optimised (default the first of `objectives`), in the sense `objectives` gives it
    (minimised if `objectives` does not name it)."""
    reference: dict[str, float] = Field(default_factory=dict)
    """A design (Design fields over `design:`) reported first; the first start if it sets every parameter."""
    gradient: Literal["smoothed", "jvp"] = "smoothed"
    """smoothed: slope of the Gaussian-smoothed objective (design scale); jvp: forward-mode, local."""
    smoothing: float = Field(0.05, gt=0, le=0.5)
    """Gaussian smoothing scale: a share of each parameter (in log space for positive bounds)."""
    pairs: int = Field(4, ge=1)
    """Antithetic perturbation pairs per start and step (common to every start)."""
    learning_rate: float = Field(0.05, gt=0)
    """Adam's step, in the unit box of the bounds."""
    penalty: float = Field(100.0, gt=0)
    """Weight of the squared, normalised constraint violations."""


class ReportSpec(_Model):
    """What `hopsweep report` adds: how many top designs it re-simulates, and the thesis's Bode plot (7.8)."""

    top_designs: int = Field(3, ge=1)
    bode: bool = False


class SweepConfig(_Model):
    """A whole sweep config (issue 3's shape; see configs/ for examples)."""

    name: str = Field(min_length=1)
    mode: Literal[MODES] = _ENGINE_DEFAULTS.mode
    engine: Literal[ENGINE_NAMES] = "mjx"
    duration_s: float = Field(_ENGINE_DEFAULTS.duration_s, gt=0, allow_inf_nan=False)
    timestep_s: float = Field(_ENGINE_DEFAULTS.timestep_s, gt=0, le=0.005)
    iterations: int = Field(_ENGINE_DEFAULTS.iterations, ge=1)
    ls_iterations: int = Field(_ENGINE_DEFAULTS.ls_iterations, ge=1)
    precision: Literal[PRECISIONS] = _ENGINE_DEFAULTS.precision
    seed: int = Field(0, ge=0)
    samples: int | None = Field(None, ge=1)
    chunk_size: int = Field(1024, ge=1)
    design: DesignSpec = Field(default_factory=DesignSpec)  # type: ignore[valid-type]
    designs: list[DesignRow] | None = Field(None, min_length=1)  # type: ignore[valid-type]
    controller: ControllerSpec = Field(default_factory=ControllerSpec)
    constraints: dict[str, ConstraintSpec] = Field(default_factory=dict)
    objectives: list[ObjectiveSpec] = Field(default_factory=list)
    optimise: OptimiseSpec | None = None
    report: ReportSpec = Field(default_factory=ReportSpec)
    output: str | None = None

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
            timestep_s=self.timestep_s,
            iterations=self.iterations,
            ls_iterations=self.ls_iterations,
            precision=self.precision,
        )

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

    def config_hash(self) -> str:
        """sha256 of what decides the rows: the config without `output`, `optimise` and `report`."""
        d = self.as_dict()
        for key in ("output", "optimise", "report"):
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

    def where(self, path: Path_) -> str:
        """`file:line: key.path` for messages about a part of this config."""
        return f"{self._source}:{line_of(self._lines, path)}: {_dotted(path)}"


def line_of(lines: dict[Path_, int], loc: tuple) -> int:
    """Line of the deepest part of `loc` that the YAML has (pydantic inserts union tags in locations)."""
    path: Path_ = ()
    line = lines.get((), 1)
    for part in loc:
        nxt = path + (part,)
        if nxt in lines:
            path, line = nxt, lines[nxt]
    return line


def _loc_path(lines: dict[Path_, int], loc: tuple) -> Path_:
    path: Path_ = ()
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


def _format(err: dict, lines: dict[Path_, int], source: str) -> str:
    loc = tuple(err["loc"])
    if err["type"] == "extra_forbidden":
        allowed = list(_model_at(loc[:-1]).model_fields)
        near = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
        hint = f" (did you mean {near[0]}?)" if near else ""
        return (
            f"{source}:{line_of(lines, loc)}: {_dotted(_loc_path(lines, loc))}: unknown key{hint}; "
            f"allowed: {', '.join(allowed)}"
        )
    path = _loc_path(lines, loc)
    msg = err["msg"]
    if err["type"] == "missing":
        path = path + tuple(p for p in loc[len(path) :] if isinstance(p, str))[-1:]
        msg = "required key missing"
    elif err["type"] == "model_type":
        msg = f"expected a mapping with keys {', '.join(_model_at(loc).model_fields)} (got {err['input']!r})"
    elif "input" in err and not isinstance(err["input"], dict | list) and err["type"] != "unknown_actuator":
        msg = f"{msg} (got {err['input']!r})"
    return f"{source}:{line_of(lines, loc)}: {_dotted(path)}: {msg}"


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
    data, lines = load_yaml(text, source)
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
        raise ConfigError(problems)
    return cfg


def _line_key(problem: str) -> int:
    """Sort messages by their line number (`file:LINE: ...`)."""
    head = problem.split(": ", 1)[0]
    return int(head.rsplit(":", 1)[1]) if head.rsplit(":", 1)[-1].isdigit() else 0


def load(path: str | Path) -> SweepConfig:
    """Read and validate the config file at `path` (see `parse`)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ConfigError([f"{p}: cannot read the config: {e.strerror or e}"]) from None
    return parse(text, str(p))


def _semantic_problems(cfg: SweepConfig) -> list[str]:
    """Checks that span keys: samples for distributions, grids beside `designs`, column names."""
    problems = []
    specs = {k: v for k, v in cfg.design if v is not None and k != "actuator"}
    sampled = [k for k, v in specs.items() if isinstance(v, tuple(DISTRIBUTIONS.values()))]
    varied = [k for k, v in specs.items() if not isinstance(v, float)]
    if sampled and cfg.samples is None:
        problems.append(
            f"{cfg.where(('design', sampled[0]))}: a distribution needs `samples: N` "
            f"(how many draws) at the top level"
        )
    if cfg.designs is not None:
        if isinstance(cfg.design.actuator, ActuatorValues):
            varied.insert(0, "actuator")
        if varied:
            problems.append(
                f"{cfg.where(('design', varied[0]))}: with an explicit `designs:` list, "
                f"`design:` may hold only fixed values (the defaults of every listed design)"
            )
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
    if cfg.optimise is not None:
        fields = Design.field_names()
        for i, name in enumerate(cfg.optimise.parameters):
            if name not in fields:
                problems.append(
                    f"{cfg.where(('optimise', 'parameters', i))}: {name!r} is not a design "
                    f"parameter; allowed: {', '.join(fields)}"
                )
        for i, name in enumerate(cfg.optimise.parameters):
            if name in fields and name not in cfg.optimise.bounds:
                problems.append(
                    f"{cfg.where(('optimise', 'parameters', i))}: {name!r} has no bounds; "
                    f"allowed: optimise.bounds.{name}: [low, high]"
                )
        for name in cfg.optimise.reference:
            if name not in fields:
                problems.append(
                    f"{cfg.where(('optimise', 'reference', name))}: {name!r} is not a design "
                    f"parameter; allowed: {', '.join(fields)}"
                )
        objective = cfg.optimise.objective
        if objective is not None and objective not in columns:
            problems.append(
                f"{cfg.where(('optimise', 'objective'))}: unknown column {objective!r}; allowed: a "
                f"metric, design or derived column name"
            )
        if objective is None and not cfg.objectives:
            problems.append(
                f"{cfg.where(('optimise',))}: nothing to optimise; allowed: `objectives:` or "
                f"optimise.objective: COLUMN"
            )
        for name, (lo, hi) in cfg.optimise.bounds.items():
            if name not in cfg.optimise.parameters:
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
