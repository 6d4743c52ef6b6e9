"""YAML for configs: parsed with the line of every key, numbers as a user writes them, and no aliases.

Kept apart from the schema (sweep.config): this module knows YAML and line numbers, nothing of hopsweep.
- `3e3` is a number (PyYAML follows YAML 1.1, which reads a float without a dot as a string).
- Aliases (`*name`) are refused: a few hundred bytes of nested aliases expand to gigabytes (the "billion
  laughs"), and a config has no need of them.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

KeyPath = tuple[str | int, ...]
"""A key path into the YAML document: mapping keys and list indices."""

_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)?
    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)


class YamlError(ValueError):
    """A document that is not valid YAML, or uses what configs refuse; `line` is 1-based."""

    def __init__(self, line: int, message: str):
        self.line, self.message = line, message
        super().__init__(f"line {line}: {message}")


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats (`3e3`, `1E-5`) and no aliases."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise YamlError(
                event.start_mark.line + 1,
                f"alias *{event.anchor} is not allowed in a config: write the value out",
            )
        return super().compose_node(parent, index)


_Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))
for _first in "0123456789":  # integers keep their own resolver, which must be tried first
    _Loader.yaml_implicit_resolvers[_first].sort(key=lambda r: r[0] != "tag:yaml.org,2002:int")


def load(text: str) -> tuple[Any, dict[KeyPath, int]]:
    """Parse YAML and record the (1-based) line of every mapping key and list item.

    Args:
      text: the YAML document.

    Returns:
      (data, lines): the plain Python data, and key path -> line number ((): 1).

    Raises:
      YamlError: invalid YAML (at the line where the broken construct starts), an alias, or a key given
        twice.
    """
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
        lines: dict[KeyPath, int] = {(): 1}
        if node is not None:
            _walk(loader, node, (), lines)
    except yaml.MarkedYAMLError as e:
        raise YamlError(*_located(e, text)) from None
    except yaml.YAMLError as e:
        raise YamlError(1, f"not valid YAML: {e}") from None
    finally:
        loader.dispose()
    return data, lines


def _located(e: yaml.MarkedYAMLError, text: str) -> tuple[int, str]:
    """Line and message of a parse error: an unclosed `{` or `[` is reported where it opens, with its key."""
    mark = e.problem_mark or e.context_mark
    line = mark.line + 1 if mark is not None else 1
    context = e.context or ""
    if e.context_mark is not None and ("flow mapping" in context or "flow sequence" in context):
        line = e.context_mark.line + 1
        lines = text.splitlines()
        src = lines[line - 1][: e.context_mark.column] if line <= len(lines) else ""
        key = re.search(r"([A-Za-z_][\w.-]*)\s*:\s*$", src)
        what = "{" if "mapping" in context else "["
        where = f" (the value of {key.group(1)})" if key else ""
        return line, f"not valid YAML: the {what} opened here{where} is not closed"
    return line, f"not valid YAML: {e.problem or e}"


def _walk(loader: _Loader, node: yaml.Node, path: KeyPath, lines: dict[KeyPath, int]) -> None:
    if isinstance(node, yaml.MappingNode):
        seen: dict[Any, int] = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise YamlError(
                    line,
                    f"{dotted(path + (key,))}: key given twice (first on line {seen[key]}); "
                    f"give each key once",
                )
            seen[key] = line
            lines[path + (key,)] = line
            _walk(loader, value_node, path + (key,), lines)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            lines[path + (i,)] = item.start_mark.line + 1
            _walk(loader, item, path + (i,), lines)


def dotted(path: KeyPath) -> str:
    """`design.spring_k_n_per_m`, `designs[2].lead_m`, or `(top level)`."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) and not isinstance(p, bool) else (f".{p}" if out else str(p))
    return out or "(top level)"
