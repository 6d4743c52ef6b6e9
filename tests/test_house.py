"""The house rules the syntax tree can check: short library functions, design's two wings apart, no issue
tags in library code, benchmarks that import only the library.

Every function and method of the four packages (nested ones too) is measured from its `def` line to its
last line, docstring included; MJCF_TEMPLATE, the model's XML written out in one f-string, is the one
function allowed over MAX_FUNCTION_LINES.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("mjx_model", "results", "design", "sweep")
MAX_FUNCTION_LINES = 100
MJCF_TEMPLATE = ("mjx_model/mjcf.py", "build_xml")
"""(module, function) exempt from MAX_FUNCTION_LINES."""
WINGS = ("design.search", "design.report")
"""design's two sub-packages: each may import design.settings, neither the other."""
TAGGED = ("mjx_model", "results", "design", "sweep")
"""Packages whose comments and docstrings name no issue (sweep's are being reworked on another branch)."""
ISSUE_TAG = re.compile(r"\b[Ii]ssues? [0-9]+")


def _modules(*packages: str) -> list[Path]:
    return sorted(p for pkg in packages for p in (ROOT / pkg).rglob("*.py"))


def _long_functions(path: Path, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, int]]:
    """(name, lines) of every function or method in a module longer than `limit` lines."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            lines = node.end_lineno - node.lineno + 1
            if lines > limit:
                out.append((node.name, lines))
    return out


def _imported(path: Path) -> set[str]:
    """Every module an absolute import in `path` names (`from a.b import c` names a.b and a.b.c)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out |= {node.module} | {f"{node.module}.{alias.name}" for alias in node.names}
    return out


@pytest.mark.parametrize("path", _modules(*PACKAGES), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_library_function_is_over_100_lines(path):
    rel = path.relative_to(ROOT).as_posix()
    long = [(name, n) for name, n in _long_functions(path) if (rel, name) != MJCF_TEMPLATE]
    assert not long, f"{rel}: {long} over {MAX_FUNCTION_LINES} lines: split at their seams"


def test_the_template_exemption_is_still_needed():
    # Once the template is short the exemption goes too: it names a real, long function.
    module, name = MJCF_TEMPLATE
    assert name in [f for f, _ in _long_functions(ROOT / module)]


def test_a_long_function_is_seen(tmp_path):
    bad = tmp_path / "m.py"
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    bad.write_text(f"class A:\n    def ok(self):\n        pass\n\n\ndef f():\n{body}")
    assert _long_functions(bad) == [("f", MAX_FUNCTION_LINES + 1)]


@pytest.mark.parametrize("wing", WINGS)
def test_design_wings_share_only_settings(wing):
    other = next(w for w in WINGS if w != wing)
    folder = ROOT / Path(*wing.split("."))
    modules = sorted(folder.glob("*.py"))
    assert len(modules) > 5
    for path in modules:
        crossing = {m for m in _imported(path) if m == other or m.startswith(other + ".")}
        assert not crossing, f"{path.relative_to(ROOT)} imports {sorted(crossing)} from the other wing"
    assert not {m for m in _imported(ROOT / "design" / "settings.py") if m.startswith(WINGS)}


def test_design_holds_only_the_wings_and_their_settings():
    top = {p.name for p in (ROOT / "design").iterdir() if p.suffix == ".py" or (p / "__init__.py").exists()}
    assert top == {"__init__.py", "settings.py", "search", "report"}


@pytest.mark.parametrize("path", _modules(*TAGGED), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_issue_tags_in_library_code(path):
    lines = enumerate(path.read_text().splitlines(), 1)
    hits = [f"{i}: {line.strip()}" for i, line in lines if ISSUE_TAG.search(line)]
    assert not hits, f"{path.relative_to(ROOT)} names issues (they belong in docs and CHANGELOG.md): {hits}"


@pytest.mark.parametrize("path", sorted((ROOT / "benchmarks").glob("*.py")), ids=lambda p: p.name)
def test_benchmarks_import_the_library_not_the_tests(path):
    text = path.read_text()
    assert "sys.path" not in text, f"{path.name} changes sys.path: import what it needs from the library"
    tests = {p.stem for p in (ROOT / "tests").glob("*.py")}
    reached = {m.split(".")[0] for m in _imported(path)} & (tests | {"tests"})
    assert not reached, f"{path.name} imports {sorted(reached)} from tests/"
