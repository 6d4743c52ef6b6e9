"""The packages form layers, each importing only itself and the layers below (README, "How it is built").

    mjx_model  <-  results  <-  design  <-  sweep

mjx_model: the physics and the engines; results: the results table, constraints, the run folder and its
analysis; design: design spaces, searchers, the report; sweep: YAML configs, the runner, the CLI. Every
import in every module is read from its syntax tree, function-local imports included, so a lazy import
against the layering fails here too; and the modules' imports of each other form no circle (a lazy import
that closes one only hides it: the two modules are one unit split across two files).
"""

from __future__ import annotations

import ast
import graphlib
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


def _module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: Path, packages: tuple[str, ...]) -> dict[str, set[str]]:
    """Module -> the modules of `packages` it imports (relative and function-local imports included;
    `from pkg import name` counts as an import of pkg.name where that is a module)."""
    paths = {_module_name(p, root): p for pkg in packages for p in (root / pkg).rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in paths.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found |= {alias.name for alias in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
                module = ".".join([*base, *([node.module] if node.module else [])])
                subs = {f"{module}.{alias.name}" for alias in node.names} & paths.keys()
                found |= subs or {module}
        graph[name] = {m for m in found if m in paths and m != name}
    return graph


def circle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of the graph (its modules, the first repeated at the end), or None."""
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as e:
        return list(e.args[1])
    return None


def test_no_import_circle():
    graph = import_graph(ROOT, LAYERS)
    assert len(graph) == len(MODULES)
    found = circle(graph)
    assert found is None, f"import circle: {' -> '.join(found)}"


def test_a_planted_circle_is_seen(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg import b\n")
    (pkg / "b.py").write_text("from .sub.c import f\n")
    (pkg / "sub" / "c.py").write_text("def f():\n    from ..a import g\n")  # lazy and relative
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg.a"] == {"pkg.b"} and graph["pkg.b"] == {"pkg.sub.c"} and graph["pkg.sub.c"] == {"pkg.a"}
    assert set(circle(graph)) == {"pkg.a", "pkg.b", "pkg.sub.c"}
    (pkg / "sub" / "c.py").write_text("def f():\n    import json\n")
    assert circle(import_graph(tmp_path, ("pkg",))) is None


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


def test_a_run_loads_none_of_the_searchers_the_reports_or_the_clusters_libraries():
    # What `hopsweep run` imports is the start-up every run pays (docs/performance.md): the optimiser's,
    # Optuna's, the report's and Dask's libraries load only where they are used, and MJX's mesh
    # libraries not at all (mjx_model.mjx_import).
    lazy = ("optax", "optuna", "cmaes", "SALib", "matplotlib", "plotly", "distributed", "dask")
    lazy += ("trimesh", "scipy.spatial", "mujoco.mjx._src.mesh")
    code = (
        "import sys, sweep.cli, sweep.runner, sweep.config, mjx_model.engine; "
        f"print([m for m in {lazy!r} if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout
