"""The reference pages, generated from the code at every `mkdocs build` so they cannot drift.

reference/config.md from the pydantic schema (sweep.config.SweepConfig and the models it nests),
reference/design.md from mjx_model.params.Design's fields, reference/columns.md from the results schema
(results.columns), reference/cli.md from the typer app (sweep.cli.app, walked as a click command tree).
mkdocs.yml names this module under `hooks:`; tests/test_docs.py calls the page functions directly.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import itertools
import json
import textwrap
import types
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Literal, Union, get_args, get_origin

import annotated_types
import typer.main
from pydantic import BaseModel, Discriminator
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from design.search.spec import SPEC_HELP
from mjx_model.params import Design
from results import columns as cols

# ---- config keys --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Key:
    """One config key as the reference lists it."""

    path: str
    type: str
    default: str
    unit: str
    allowed: str
    description: str


_BOUNDS = (
    (annotated_types.Gt, "gt", "> {}"),
    (annotated_types.Ge, "ge", ">= {}"),
    (annotated_types.Lt, "lt", "< {}"),
    (annotated_types.Le, "le", "<= {}"),
    (annotated_types.MinLen, "min_length", "at least {} entries"),
    (annotated_types.MaxLen, "max_length", "at most {} entries"),
)


def _ranked(metadata: list) -> list[tuple[int, str]]:
    out = []
    for m in metadata:
        if isinstance(m, FieldInfo):
            out += _ranked(m.metadata)
        for rank, (kind, attr, text) in enumerate(_BOUNDS):
            if isinstance(m, kind):
                value = getattr(m, attr)
                out.append((rank, "not empty" if attr == "min_length" and value == 1 else text.format(value)))
    return out


def _bounds(metadata: list) -> list[str]:
    """`> 0`, `<= 3600`, ... from a field's or an Annotated type's constraint metadata, lower bounds first."""
    return [text for _, text in sorted(_ranked(metadata))]


def _is_union(tp: Any) -> bool:
    return get_origin(tp) in (Union, types.UnionType)


def _strip_none(tp: Any) -> Any:
    """`X | None` -> X (a key left out is the same as null)."""
    if _is_union(tp):
        args = [a for a in get_args(tp) if a is not type(None)]
        return args[0] if len(args) == 1 else typing.Union[tuple(args)]  # noqa: UP007
    return tp


def _type(tp: Any) -> tuple[str, list[str]]:
    """A type as words, and the values or bounds it allows."""
    tp = _strip_none(tp)
    if get_origin(tp) is typing.Annotated:
        base, *meta = get_args(tp)
        for m in meta:
            if isinstance(m, Discriminator) and m.custom_error_message == SPEC_HELP:
                return "value, grid or distribution", []  # spelled out once, above the tables
            if isinstance(m, Discriminator) and m.custom_error_message:
                return "name or list", [m.custom_error_message]
        text, allowed = _type(base)
        return text, allowed + _bounds(meta)
    if get_origin(tp) is Literal:
        return "string" if all(isinstance(a, str) for a in get_args(tp)) else "value", [
            " \\| ".join(f"`{a}`" for a in get_args(tp))
        ]
    if _is_union(tp):
        parts = [_type(a) for a in get_args(tp)]
        return " or ".join(p[0] for p in parts), [a for p in parts for a in p[1]]
    origin, args = get_origin(tp), get_args(tp)
    if origin is list:
        return f"list of {_type(args[0])[0]}", []
    if origin is dict:
        return f"mapping of {_type(args[0])[0]} to {_type(args[1])[0]}", []
    if origin is tuple:
        return "[" + ", ".join(_type(a)[0] for a in args) + "]", []
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return "mapping", []
    names = {float: "number", int: "integer", str: "string", bool: "boolean"}
    return names.get(tp, getattr(tp, "__name__", str(tp))), []


def _section(tp: Any) -> tuple[type[BaseModel], str] | None:
    """The model a key's value is a section of, and how its sub-keys are written (`.`, `.<column>.`,
    `[].`); None for a leaf (a union of several models, e.g. a grid or a distribution, is a leaf)."""
    tp = _strip_none(tp)
    if get_origin(tp) is typing.Annotated:
        return None
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return tp, "."
    origin, args = get_origin(tp), get_args(tp)
    if origin is dict and isinstance(args[1], type) and issubclass(args[1], BaseModel):
        return args[1], ".<column>."
    if origin is list and isinstance(args[0], type) and issubclass(args[0], BaseModel):
        return args[0], "[]."
    return None


def _default(f: FieldInfo) -> str:
    if f.default_factory is not None:
        value = f.default_factory()
    elif f.default is PydanticUndefined:
        return "required"
    else:
        value = f.default
    if isinstance(value, BaseModel):
        return "(section)"
    if value is None:
        return "—"
    return f"`{json.dumps(value, default=str)}`"


DESIGN_MODELS = ("DesignSpec", "DesignRow")
"""Models whose keys are Design's fields: listed once, as `<field>`, on reference/design.md."""


def _design_key(model: type[BaseModel], path: str) -> Key:
    fixed = model.__name__ == "DesignRow"
    return Key(
        f"{path}<field>",
        "number" if fixed else "value, grid or distribution",
        "the Design default",
        "—",
        "any field of [the Design reference](design.md), in its unit and range",
        (model.__doc__ or "").strip(),
    )


@functools.cache
def _field_docstrings(model: type[BaseModel]) -> dict[str, str]:
    """Each field's docstring (the string literal under its annotation) in `model` and the models it
    inherits from, read from their source."""
    docs: dict[str, str] = {}
    for cls in reversed([c for c in model.__mro__ if issubclass(c, BaseModel) and c is not BaseModel]):
        try:
            source = inspect.getsource(cls)
        except OSError:  # made by pydantic's create_model: its fields carry description=
            continue
        body = ast.parse(textwrap.dedent(source)).body[0].body
        for field, doc in itertools.pairwise(body):
            if (
                isinstance(field, ast.AnnAssign)
                and isinstance(field.target, ast.Name)
                and isinstance(doc, ast.Expr)
                and isinstance(doc.value, ast.Constant)
                and isinstance(doc.value.value, str)
            ):
                docs[field.target.id] = doc.value.value
    return docs


def _description(model: type[BaseModel], name: str, f: FieldInfo) -> str:
    text = f.description or _field_docstrings(model).get(name)
    if text:
        return " ".join(text.split())
    if name in Design.field_names():  # a Design field as a config key (a condition, a gain)
        doc = next(x.metadata["doc"] for x in dataclasses.fields(Design) if x.name == name)
        return f"the design field {name}: {doc}"
    return ""


def config_keys(model: type[BaseModel] | None = None, prefix: str = "") -> list[Key]:
    """Every key of the config schema, sections before their keys, in schema order."""
    if model is None:
        from sweep.config import SweepConfig

        model = SweepConfig
    out: list[Key] = []
    design_fields = set(Design.field_names())
    if model.__name__ in DESIGN_MODELS:
        out.append(_design_key(model, prefix))
    for name, f in model.model_fields.items():
        if model.__name__ in DESIGN_MODELS and name in design_fields:
            continue
        text, allowed = _type(typing.Annotated[f.annotation, *f.metadata] if f.metadata else f.annotation)
        unit = cols.unit_of(name) or "—"
        out.append(
            Key(prefix + name, text, _default(f), unit, "; ".join(allowed), _description(model, name, f))
        )
        sub = _section(f.annotation)
        if sub is not None:
            out += config_keys(sub[0], prefix + name + sub[1])
    return out


def _cell(text: str) -> str:
    """A table cell: one line, `|` escaped, and `<...>` outside code spans shown, not read as HTML."""
    text = text.replace("\n", " ")
    if "\\|" not in text:
        text = text.replace("|", "\\|")
    parts = text.split("`")
    parts[::2] = [p.replace("<", "&lt;").replace(">", "&gt;") for p in parts[::2]]
    return "`".join(parts)


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _type_cell(k: Key) -> str:
    """`number in s: > 0; <= 3600`: the type, its unit and what it allows."""
    unit = f" in {k.unit}" if k.unit not in ("—", "1") else ""
    return k.type + unit + (f": {k.allowed}" if k.allowed else "")


def config_page() -> str:
    """reference/config.md."""
    keys = config_keys()
    top = [k for k in keys if "." not in k.path and "[" not in k.path]
    out = [
        "# Config keys\n",
        "Every key a YAML config may hold, generated from the schema (`sweep/config.py` and the models it "
        "nests). A key left out takes its default; `hopsweep check CONFIG` validates a config against this "
        "schema and names the key and line of every problem. Units are in the names (`duration_s`: seconds); "
        "`<column>` stands for a results column ([columns](columns.md)), `<field>` for a design field "
        "([Design fields](design.md)), `[]` for each entry of a list. A *value, grid or distribution* is "
        f"{SPEC_HELP}.\n",
    ]
    sections: dict[str, list[Key]] = {"top level": top}
    for k in keys:
        if k not in top:
            sections.setdefault(k.path.split(".")[0].split("[")[0], []).append(k)
    for title, rows in sections.items():
        out.append(f"## {title if title == 'top level' else '`' + title + ':`'}\n")
        out.append(
            _table(
                ("key", "type", "default", "description"),
                [(f"`{k.path}`", _type_cell(k), k.default, k.description) for k in rows],
            )
        )
    return "\n".join(out)


# ---- Design fields ------------------------------------------------------------------------------


def design_range(f: dataclasses.Field) -> str:
    """A Design field's physical range as its validation (Design.validated) checks it."""
    low, high, strict = f.metadata["low"], f.metadata["high"], f.metadata["strict"]
    text = f"{'>' if strict else '>='} {low:g}"
    return text + ("" if high is None else f", <= {high:g}")


def design_page() -> str:
    """reference/design.md."""
    rows = [
        (f"`{f.name}`", cols.unit_of(f.name) or "—", f"{f.default:g}", design_range(f), f.metadata["doc"])
        for f in dataclasses.fields(Design)
    ]
    return (
        "# Design fields\n\n"
        "Every field of `mjx_model.params.Design`, generated from the dataclass: a config's `design:` and "
        "`designs:` keys, and a column of the results table of the same name. Defaults are the thesis's "
        "robot with a CARE33H actuator; a value outside its range is refused, naming the field. Some fields "
        "are set under other keys too: the operating conditions under `scenarios:`, the raibert gains under "
        "`controller:` (see [config keys](config.md)).\n\n"
        + _table(("field", "unit", "default", "range", "meaning"), rows)
    )


# ---- results columns ----------------------------------------------------------------------------


def columns_page() -> str:
    """reference/columns.md."""
    schema = cols.schema()
    out = [
        "# Results columns\n",
        "Every column a run's parquet rows can hold, generated from the results schema "
        "(`results/columns.py`), in the table's order. `pandas.read_parquet(run_dir)` reads one row per "
        "design; a run with `scenarios:` holds robust rows there and its per-scenario rows under "
        "`_scenarios/`. Units are read from the names' suffixes (`1`: dimensionless, `—`: no quantity).\n",
    ]
    for group, (title, note) in cols.GROUPS.items():
        rows = [(f"`{c.name}`", c.unit, c.dtype, c.definition) for c in schema if c.group == group]
        out += [f"## {title}\n", note + "\n", _table(("column", "unit", "dtype", "definition"), rows)]
    return "\n".join(out)


# ---- CLI ----------------------------------------------------------------------------------------


def commands(group: Any = None, path: tuple[str, ...] = ()) -> Iterator[tuple[str, Any]]:
    """(`hopsweep run`, its command) for every command of the typer app, subcommands included (typer's
    own click command tree, typer.main.get_command)."""
    if group is None:
        from sweep.cli import app

        group = typer.main.get_command(app)
    ctx = typer.Context(group, info_name="hopsweep")
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        words = (*path, name)
        yield "hopsweep " + " ".join(words), cmd
        if hasattr(cmd, "list_commands"):
            yield from commands(cmd, words)


def cli_page() -> str:
    """reference/cli.md."""
    out = [
        "# Command line\n",
        "Every `hopsweep` command and option, generated from the typer app (`sweep/cli.py`); "
        "`hopsweep COMMAND --help` prints the same. A bad config or argument exits with status 2 and a "
        "message naming the key and line.\n",
    ]
    for title, cmd in commands():
        ctx = typer.Context(cmd, info_name=title)
        usage = " ".join(cmd.collect_usage_pieces(ctx))
        out += [f"## `{title}`\n", f"```\n{title} {usage}\n```\n", (cmd.help or "").strip() + "\n"]
        records = [p.get_help_record(ctx) for p in cmd.params if not p.hidden]
        rows = [(f"`{name}`", " ".join(text.split())) for name, text in filter(None, records)]
        if rows:
            out.append(_table(("argument or option", "help"), rows))
    return "\n".join(out)


PAGES: dict[str, Callable[[], str]] = {
    "reference/config.md": config_page,
    "reference/design.md": design_page,
    "reference/columns.md": columns_page,
    "reference/cli.md": cli_page,
}
"""Page path under docs/ -> the function writing it."""


def on_files(files, config):  # mkdocs hook: add the generated pages to the build
    from mkdocs.structure.files import File

    for path, page in PAGES.items():
        files.append(File.generated(config, path, content=page()))
    return files
