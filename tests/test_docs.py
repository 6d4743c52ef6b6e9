"""The docs name everything: every config key, Design field, results column and CLI command has a reference
entry (docs/hooks/reference.py, generated at build time), mkdocs.yml's nav is the fixed layout, and the
Python API page's example runs as written."""

from __future__ import annotations

import dataclasses
import html
import importlib.util
import re
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import tiny_run
import typer.main
import yaml

from mjx_model.params import Design
from results import columns as cols
from results import dataset, scenario_files
from sweep import config, runner
from sweep.cli import app

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = [
    "index.md",
    *(
        f"guide/{p}.md"
        for p in (
            "configs",
            "design-spaces",
            "constraints-objectives",
            "scenarios",
            "search",
            "cluster",
            "results-reports",
            "control-3d",
            "python-api",
        )
    ),
    *(f"model/{p}.md" for p in ("physics", "engines", "dc-motor", "friction", "timestep", "limits")),
    "findings/pitch-problem.md",
    "findings/3d-hopping.md",
    "performance.md",
    *(f"reference/{p}.md" for p in ("config", "design", "columns", "cli")),
]
"""The handbook's pages, fixed (hand-written pages link to these paths)."""


def _load_reference():
    spec = importlib.util.spec_from_file_location("docs_reference", ROOT / "docs" / "hooks" / "reference.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


ref = _load_reference()


def _nav_paths(entries) -> list[str]:
    out = []
    for e in entries:
        value = next(iter(e.values())) if isinstance(e, dict) else e
        out += _nav_paths(value) if isinstance(value, list) else [value]
    return out


def test_nav_is_the_fixed_layout_and_the_reference_is_generated():
    mk = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    assert _nav_paths(mk["nav"]) == LAYOUT
    assert sorted(ref.PAGES) == sorted(p for p in LAYOUT if p.startswith("reference/"))
    assert "docs/hooks/reference.py" in mk["hooks"]
    for page in ref.PAGES:  # generated, never stored (a stored copy would drift)
        assert not (ROOT / "docs" / page).exists(), page


# ---- config keys --------------------------------------------------------------------------------


def test_every_config_key_has_a_described_entry():
    keys = ref.config_keys()
    assert len(keys) > 50
    undescribed = [k.path for k in keys if not k.description.strip()]
    assert not undescribed, f"config keys without a description (add a field docstring): {undescribed}"
    page = ref.config_page()
    for k in keys:
        assert f"| `{k.path}` |" in page
        assert k.type and k.default


def test_every_section_of_the_schema_is_walked():
    top = set(config.SweepConfig.model_fields)
    paths = {k.path for k in ref.config_keys()}
    assert top <= paths
    for section in ("controller", "optimise", "scenarios", "scenarios.robust", "report", "cluster"):
        assert any(p.startswith(section + ".") for p in paths), section
    assert {
        "constraints.<column>.min",
        "objectives[].maximise",
        "design.<field>",
        "designs[].<field>",
    } <= paths


def _documented(paths: set[str]):
    """A matcher from a key path as written in YAML (`design.spring_k_n_per_m`, `objectives[].minimise`)
    to its reference entry (`design.<field>`), or None."""
    patterns = {
        p: re.compile(
            re.escape(p).replace(re.escape("<column>"), r"[^.\[]+").replace(re.escape("<field>"), r"[^.\[]+")
        )
        for p in paths
    }

    def match(key: str) -> str | None:
        hits = [p for p, rx in patterns.items() if rx.fullmatch(key)]
        exact = [p for p in hits if p == key]
        return (exact or hits or [None])[0]

    return match


def _yaml_keys(data, path: str, match, sections: set[str]):
    """Every key the YAML sets, and what the reference calls it (None: no entry)."""
    for key, value in data.items():
        written = f"{path}{key}"
        entry = match(written)
        yield written, entry
        if entry is None or entry not in sections:
            continue
        if isinstance(value, dict):
            yield from _yaml_keys(value, written + ".", match, sections)
        elif isinstance(value, list):
            for item in value:
                if isinstance(item, dict):
                    yield from _yaml_keys(item, written + "[].", match, sections)


@pytest.mark.parametrize("path", sorted((ROOT / "configs").glob("*.yaml")), ids=lambda p: p.name)
def test_every_key_of_the_example_configs_is_documented(path):
    keys = ref.config_keys()
    paths = {k.path for k in keys}
    # A section: a key whose entries are written below it (`controller` -> `controller.kind`, ...).
    sections = {p for p in paths if any(q.startswith(p + ".") or q.startswith(p + "[].") for q in paths)}
    sections |= {p.rsplit(".<column>", 1)[0] + ".<column>" for p in paths if ".<column>." in p}
    match = _documented(paths | sections)
    data = yaml.safe_load(path.read_text())
    missing = [k for k, entry in _yaml_keys(data, "", match, sections) if entry is None]
    assert not missing, f"{path.name}: keys with no entry on reference/config.md: {missing}"


# ---- Design fields ------------------------------------------------------------------------------


def test_every_design_field_has_unit_range_and_meaning():
    page = html.unescape(ref.design_page())  # `>` is written &gt; outside code spans
    for f in dataclasses.fields(Design):
        assert f.metadata["doc"].strip(), f"{f.name}: no meaning (doc=) in mjx_model/params.py"
        assert cols.unit_of(f.name) is not None, f"{f.name}: its name states no unit"
        assert f"| `{f.name}` | {cols.unit_of(f.name)} | {f.default:g} | {ref.design_range(f)} |" in page


# ---- results columns ----------------------------------------------------------------------------

ARROW_DTYPES = {
    "double": "float64",
    "int64": "int64",
    "bool": "bool",
    "string": "string",
    "large_string": "string",
}


def _check_columns(table, where: str) -> set[str]:
    """Every column of a parquet table has a schema entry of its dtype; returns the entries met."""
    schema = cols.schema()
    met = set()
    for field in table.schema:
        entry = cols.lookup(field.name, schema)
        assert entry is not None, f"{where}: column {field.name!r} has no entry in results/columns.py"
        dtype = entry.dtype
        if entry.name == "nominal_<column>":
            dtype = cols.lookup(field.name[len("nominal_") :], schema).dtype
        got = ARROW_DTYPES.get(str(field.type), str(field.type))
        if not (got == "null" and dtype == "string"):  # a text column of only nulls is typed null
            assert got == dtype, f"{where}: column {field.name!r} is {got}, the schema says {dtype}"
        met.add(entry.name)
    return met


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """tests/tiny_run.py's sweep, run as `hopsweep run` (which writes _search/ too)."""
    base = tmp_path_factory.mktemp("docs-tiny")
    (base / "tiny.yaml").write_text(tiny_run.CONFIG)
    result = tiny_run.invoke("run", base / "tiny.yaml", "--output", base / "run")
    assert result.exit_code == 0, result.stderr
    return base / "run"


def test_every_column_of_a_real_run_is_in_the_schema_and_the_page(tiny):
    met = set()
    for c in dataset.chunk_files(tiny).values():
        met |= _check_columns(pq.read_table(c.path), str(c.path))
    fixed = {c.name for c in cols.schema() if c.group not in ("scenarios", "search", "optimise")}
    assert met == fixed, f"schema entries no run column has: {sorted(fixed - met)}"
    search = set()
    for path in sorted((tiny / "_search").glob("*.parquet")):
        search |= _check_columns(pq.read_table(path), str(path))
    assert {c.name for c in cols.schema() if c.group == "search"} <= search
    page = ref.columns_page()
    assert all(f"| `{c.name}` |" in page for c in cols.schema())


def test_every_column_of_a_3d_run_is_in_the_schema(tmp_path):
    cfg = config.parse(
        "name: d3\nmode: 3d\nengine: native\nduration_s: 0.4\ntimestep_s: 0.0005\n"
        "controller: {kind: raibert}\n"
    )
    out = runner.run(cfg, output=tmp_path / "run").output
    for c in dataset.chunk_files(out).values():
        _check_columns(pq.read_table(c.path), str(c.path))


def test_every_column_of_a_scenario_run_is_in_the_schema(tmp_path):
    cfg = config.parse(
        "name: sc\nengine: native\nduration_s: 1.5\ntimestep_s: 0.0005\n"
        "design: {actuator: CARE33H}\nconstraints: {energy_margin_j: {min: 0.0}}\n"
        "scenarios:\n  tolerance: {spring_k_n_per_m: 0.05}\n  count: 2\n"
    )
    out = runner.run(cfg, output=tmp_path / "run").output
    met = set()
    for index, c in dataset.chunk_files(out).items():
        met |= _check_columns(pq.read_table(c.path), str(c.path))
        met |= _check_columns(pq.read_table(scenario_files.scenario_path(out, index)), "per-scenario rows")
    assert {c.name for c in cols.schema() if c.group == "scenarios"} <= met


def test_column_families_resolve_only_onto_known_columns():
    assert cols.lookup("margin_energy_margin_j").name == "margin_<key>"
    assert cols.lookup("nominal_margin_energy_margin_j").name == "nominal_<column>"
    assert cols.unknown(["margin_bogus", "nominal_bogus", "margin_", "bogus", "status"]) == [
        "margin_bogus",
        "nominal_bogus",
        "margin_",
        "bogus",
    ]


# ---- CLI ----------------------------------------------------------------------------------------


def test_every_cli_command_and_option_has_an_entry():
    page = ref.cli_page()
    titles = [title for title, _ in ref.commands()]
    registered = {c.name or typer.main.get_command_name(c.callback.__name__) for c in app.registered_commands}
    assert registered and {f"hopsweep {n}" for n in registered} <= set(titles)
    for title, cmd in ref.commands():
        assert f"## `{title}`" in page
        section = page.split(f"## `{title}`", 1)[1].split("\n## ", 1)[0]
        for p in cmd.params:
            for opt in p.opts if p.param_type_name == "option" else []:
                assert f"`{opt}" in section, f"{title}: option {opt} has no entry"


# ---- the Python API page ------------------------------------------------------------------------


@pytest.mark.slow
def test_python_api_page_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "docs" / "guide" / "python-api.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    exec(compile("\n".join(blocks), "docs/guide/python-api.md", "exec"), {})
    run = tmp_path / "runs" / "api-example"
    assert len(dataset.read_run(run)) == 2
    assert (run / "_report" / "report.html").is_file()
    # The optimisation's rows (tpe: trial, step, t_<parameter>, ...) are in the schema too.
    met = set()
    for path in sorted((run / "_optimise").rglob("*.parquet")):
        met |= _check_columns(pq.read_table(path), str(path))
    optimise = {c.name for c in cols.schema() if c.group == "optimise"}
    assert optimise - met == {"start", "point"}  # adam's, not tpe's


@pytest.mark.slow
def test_every_column_of_an_adam_search_is_in_the_schema(tmp_path):
    cfg = config.parse(
        "name: adam\nengine: native\nduration_s: 0.6\ntimestep_s: 0.0005\ndesign: {actuator: CARE33H}\n"
        "objectives: [{maximise: energy_margin_j}]\n"
        "optimise: {parameters: [spring_k_n_per_m], bounds: {spring_k_n_per_m: [2000, 8000]}, starts: 1, "
        "steps: 1, pairs: 1}\n"
    )
    runner.optimise(cfg, output=tmp_path / "run")
    met = set()
    for path in sorted((tmp_path / "run" / "_optimise").rglob("*.parquet")):
        met |= _check_columns(pq.read_table(path), str(path))
    assert {"start", "point", "step", "t_<parameter>"} <= met


def test_python_api_functions_are_documented_on_the_page():
    from sweep import api

    text = (ROOT / "docs" / "guide" / "python-api.md").read_text()
    members = re.findall(r"^\s+- (\w+)$", text.split("::: sweep.api", 1)[1], re.M)
    functions = [
        n for n in api.__all__ if callable(getattr(api, n)) and not isinstance(getattr(api, n), type)
    ]
    assert members == functions
    for name in functions:
        assert (getattr(api, name).__doc__ or "").strip(), f"sweep.api.{name} has no docstring"
