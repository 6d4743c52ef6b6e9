"""The packages form layers, each importing only itself and the layers below (README, "How it is built").

    mjx_model  <-  results  <-  design  <-  sweep

mjx_model: the physics and the engines; results: the results table, constraints, the run folder and its
analysis; design: design spaces, searchers, the report; sweep: YAML configs, the runner, the CLI. Every
import in every module is read from its syntax tree, function-local imports included, so a lazy import
against the layering fails here too.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYERS = ("mjx_model", "results", "design", "sweep")


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in a module."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name.split(".")[0]) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module.split(".")[0]))
    return out


MODULES = sorted(p for layer in LAYERS for p in (ROOT / layer).rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_module_imports_no_layer_above_its_own(path):
    level = LAYERS.index(path.relative_to(ROOT).parts[0])
    above = [(line, pkg) for line, pkg in _imports(path) if pkg in LAYERS and LAYERS.index(pkg) > level]
    assert not above, f"{path.relative_to(ROOT)} imports {above} from a layer above {LAYERS[level]}"


def test_every_package_is_checked():
    assert {p.relative_to(ROOT).parts[0] for p in MODULES} == set(LAYERS)
    assert len(MODULES) > 40


def test_a_violation_is_seen(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("def f():\n    from sweep import config\n")
    assert _imports(bad) == [(2, "sweep")]


def test_importing_hopsweep_changes_no_jax_setting():
    # A fresh process: importing the engine, the analysis and the report leaves JAX at its defaults (a
    # user's float32 code stays float32, the CPU is not split) and loads no pyplot (no backend chosen);
    # only runtime.configure() changes JAX's settings.
    code = (
        "import sys, mjx_model.engine, results.analyse, design.report.report, jax; "
        "print(jax.config.jax_enable_x64, jax.config.jax_num_cpu_devices, 'matplotlib.pyplot' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.split() == ["False", "-1", "False"], out.stderr
