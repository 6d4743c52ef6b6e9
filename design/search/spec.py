"""The vocabulary of design spaces: a parameter as a value, a grid or a distribution; explicit designs.

These pydantic models are what `design:` and `designs:` in a config hold; sweep.config composes them into
the whole config schema, and design.search.space turns them into numbered rows. Every number must be finite,
and a range must be one numpy can draw from (its width finite).
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    Discriminator,
    Field,
    Tag,
    create_model,
    model_validator,
)
from pydantic_core import PydanticCustomError

from design.settings import Count, Finite, Positive, Strict
from mjx_model import catalogue
from mjx_model.params import Design

KeyPath = tuple[str | int, ...]
"""Where in a config a setting came from: ("design", "spring_k_n_per_m"), ("designs", 3, "lead_m"), ..."""


class SettingError(ValueError):
    """A setting the design layer cannot use; `path` names the config key, so the CLI can give its line."""

    def __init__(self, path: KeyPath, message: str):
        self.path, self.message = path, message
        super().__init__(message)


def _range(a: float, b: float, what: str) -> None:
    if not a < b:
        raise PydanticCustomError(
            "empty_range", "empty range [{a}, {b}]: {what}", {"a": a, "b": b, "what": what}
        )
    if not (b - a) < float("inf"):
        raise PydanticCustomError(
            "range_too_wide",
            "range [{a}, {b}] is wider than a float can hold: {what}",
            {"a": a, "b": b, "what": what},
        )


class Values(Strict):
    """A grid of listed values."""

    values: list[Finite] = Field(min_length=1)


class Linspace(Strict):
    """A grid of n evenly spaced values from a to b inclusive."""

    linspace: tuple[Finite, Finite, Count]

    @model_validator(mode="after")
    def _check(self) -> Linspace:
        a, b, n = self.linspace
        if n > 1:
            _range(a, b, "linspace: [start, stop, n] needs start < stop when n > 1")
        return self


class Logspace(Strict):
    """A grid of n geometrically spaced values from a to b inclusive (the endpoints, as numpy.geomspace)."""

    logspace: tuple[Positive, Positive, Count]

    @model_validator(mode="after")
    def _check(self) -> Logspace:
        a, b, n = self.logspace
        if n > 1:
            _range(a, b, "logspace: [start, stop, n] needs 0 < start < stop when n > 1 (endpoints)")
        return self


class Uniform(Strict):
    """`samples` draws uniform in [a, b]."""

    uniform: tuple[Finite, Finite]

    @model_validator(mode="after")
    def _check(self) -> Uniform:
        _range(*self.uniform, "uniform: [low, high] needs low < high")
        return self


class Loguniform(Strict):
    """`samples` draws with a uniform logarithm in [a, b]."""

    loguniform: tuple[Positive, Positive]

    @model_validator(mode="after")
    def _check(self) -> Loguniform:
        _range(*self.loguniform, "loguniform: [low, high] needs 0 < low < high")
        return self


class Lhs(Strict):
    """`samples` Latin-hypercube draws in [a, b] (one hypercube over every lhs parameter)."""

    lhs: tuple[Finite, Finite]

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
    Annotated[Finite, Tag("value")]
    | Annotated[Values, Tag("values")]
    | Annotated[Linspace, Tag("linspace")]
    | Annotated[Logspace, Tag("logspace")]
    | Annotated[Uniform, Tag("uniform")]
    | Annotated[Loguniform, Tag("loguniform")]
    | Annotated[Lhs, Tag("lhs")],
    Discriminator(_spec_tag, custom_error_type="parameter_spec", custom_error_message=SPEC_HELP),
]
"""One design parameter in `design:`: a fixed value, a grid, or a distribution."""

ACTUATOR_DOC = (
    "A catalogue actuator: its lead, torque, push load, stroke, mass and motor set the design's fields."
)
ACTUATOR_HELP = f"a catalogue name ({', '.join(catalogue.CATALOGUE)}) or {{values: [name, ...]}}"


def _check_actuator(name: str) -> str:
    if name not in catalogue.CATALOGUE:
        raise PydanticCustomError(
            "unknown_actuator",
            "unknown actuator '{name}'; allowed: {allowed}",
            {"name": name, "allowed": ", ".join(catalogue.CATALOGUE)},
        )
    return name


class ActuatorValues(Strict):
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
    __base__=Strict,
    __doc__="`design:` each Design field (a value, grid or distribution) and `actuator` (catalogue).",
    actuator=(ActuatorSpec | None, Field(None, description=ACTUATOR_DOC)),
    **{name: (ParamSpec | None, None) for name in Design.field_names()},
)

DesignRow = create_model(
    "DesignRow",
    __base__=Strict,
    __doc__="One entry of an explicit `designs:` list: fixed values only.",
    actuator=(ActuatorName | None, Field(None, description=ACTUATOR_DOC)),
    **{name: (Finite | None, None) for name in Design.field_names()},
)
