"""`hopsweep validate`: the two verdicts, the output formats, and the exit status following the checks."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math

import pytest
import typer
from typer.testing import CliRunner

from mjx_model.thesis import checks
from sweep import cli_validate


def _app() -> typer.Typer:
    app = typer.Typer()
    cli_validate.register(app)

    @app.command()
    def other():  # a second command, so typer keeps "validate" as a named subcommand
        """Placeholder."""

    return app


@pytest.fixture(scope="module")
def rows() -> list[checks.Check]:
    """The checks without MJX, computed once for the format tests (about 10 s)."""
    return checks.thesis_checks(None)


@pytest.fixture
def cached(monkeypatch, rows):
    """validate on the cached rows; the fake still reports each check's label as progress."""

    def fake(mjx, progress=None):
        for check in checks.CHECKS:
            progress(checks.check_label(check))
        return rows

    monkeypatch.setattr(checks, "thesis_checks", fake)
    return rows


def _invoke(*args: str, columns: int = 100):
    return CliRunner().invoke(_app(), ["validate", "--skip-mjx", *args], env={"COLUMNS": str(columns)})


def _by_equation(records: list[dict], equation: str) -> dict:
    (rec,) = [r for r in records if r["equation"] == equation]
    return rec


def test_validate_prints_every_check_and_passes_without_mjx():
    result = CliRunner().invoke(_app(), ["validate", "--skip-mjx"], env={"COLUMNS": "250"})
    assert result.exit_code == 0, result.output
    for text in ("(2.20), (6.1)", "(6.2)", "(7.14) vs (3.39)", "(7.8)", "(4.18)-(4.23)", "0.120 ms", "1.118"):
        assert text in result.stdout
    assert "FAIL" not in result.output
    assert "(6.2) thesis energy estimate" in result.stderr  # progress names each check, on stderr
    assert "thesis engine: passive drops" in result.stderr


def test_validate_exits_1_when_a_check_fails(monkeypatch):
    bad = checks.Check("a result", "(0.0)", "-", None, 1.0, 1.5, None, 0.1, "why", "verdict")
    assert not bad.passed
    monkeypatch.setattr(checks, "thesis_checks", lambda mjx, progress=None: [bad])
    result = CliRunner().invoke(_app(), ["validate", "--skip-mjx"], env={"COLUMNS": "250"})
    assert result.exit_code == 1
    assert "FAIL" in result.output and "0 of 1 pass" in result.output


def test_check_passes_only_within_tolerance_for_every_value():
    ok = checks.Check("r", "(e)", "-", None, 1.0, 1.05, 0.97, 0.06, "w", "v")
    assert ok.passed
    assert not ok.__class__(**{**ok.__dict__, "mjx": 0.9}).passed  # MJX outside
    assert not ok.__class__(**{**ok.__dict__, "thesis": float("nan")}).passed  # NaN never passes
    assert not ok.__class__(**{**ok.__dict__, "thesis": None, "mjx": None}).passed  # nothing computed


def test_thesis_holds_within_tolerance_or_the_printed_rounding():
    c = checks.Check("r", "(e)", "-", None, -2.7639, -2.7639, None, 1e-3, "w", "v")
    assert c.thesis_holds is None  # nothing printed
    assert dataclasses.replace(c, printed=-2.7635).thesis_holds  # within tolerance
    assert not dataclasses.replace(c, printed=-2.76).thesis_holds  # 0.0039 off, taken as exact
    assert dataclasses.replace(c, printed=-2.76, printed_resolution=0.01).thesis_holds  # rounds to it
    assert not dataclasses.replace(c, printed=-2.75, printed_resolution=0.01).thesis_holds
    assert not dataclasses.replace(c, printed=float("nan")).thesis_holds
    assert c.engines_agree is True  # the engines' verdict is `passed`
    erratum = dataclasses.replace(c, printed=0.0, thesis=None, kind="erratum")
    assert erratum.engines_agree is None and erratum.thesis_holds is False


def test_every_check_is_registered_once_and_named(rows):
    assert len(rows) == len(checks.CHECKS)
    labels = [checks.check_label(c) for c in checks.CHECKS]
    assert len(set(labels)) == len(labels)
    for label, row in zip(labels, rows, strict=True):
        assert label.startswith(row.equation), (label, row.equation)


def test_foot_placement_erratum(rows):
    (row,) = [r for r in rows if r.equation == "(5.3) vs (5.7)"]
    assert row.kind == "erratum" and row.engines_agree is None
    assert row.thesis is None and row.mjx is None
    assert row.reference == pytest.approx(math.asin(0.05 / 0.35))  # (5.3): arcsin(x_S / R), R = L
    assert row.printed == pytest.approx(math.asin(0.05))  # (5.7) as printed: arcsin of a length
    assert row.thesis_holds is False


def test_json_has_both_verdicts(cached):
    result = _invoke("--format", "json")
    assert result.exit_code == 0, result.output
    records = json.loads(result.stdout)  # progress and summary went to stderr
    assert isinstance(records, list) and len(records) == len(cached)
    assert all(set(r) == set(cli_validate.FIELDS) for r in records)
    energy = _by_equation(records, "(6.2)")
    assert energy["thesis_holds"] is False and energy["engines_agree"] is True
    assert energy["printed"] == 0.0437 and energy["tolerance"] > 0 and energy["why"]
    stance = _by_equation(records, "(2.20), (6.1)")
    assert stance["thesis_holds"] is False and stance["engines_agree"] is True
    assert _by_equation(records, "(7.13)")["thesis_holds"] is None  # n.a.: nothing printed
    assert all(r["thesis_holds"] is True for r in records if r["equation"] == "(7.8)")  # the poles
    erratum = _by_equation(records, "(5.3) vs (5.7)")
    assert erratum["engines_agree"] is None and erratum["kind"] == "erratum"
    assert "(6.2) thesis energy estimate" in result.stderr


def test_csv_parses_with_every_column(cached):
    result = _invoke("--format", "csv")
    assert result.exit_code == 0, result.output
    reader = csv.DictReader(io.StringIO(result.stdout))
    assert tuple(reader.fieldnames) == cli_validate.FIELDS
    records = list(reader)
    assert len(records) == len(cached)
    energy = _by_equation(records, "(6.2)")
    assert (energy["thesis_holds"], energy["engines_agree"]) == ("no", "pass")
    assert float(energy["reference"]) == pytest.approx(0.782, rel=1e-2)
    assert _by_equation(records, "(7.13)")["thesis_holds"] == "n.a."
    assert _by_equation(records, "(5.3) vs (5.7)")["engines_agree"] == "-"


def test_markdown_is_a_pipe_table(cached):
    result = _invoke("--format", "markdown")
    assert result.exit_code == 0, result.output
    lines = result.stdout.strip().splitlines()
    assert len(lines) == len(cached) + 2
    assert all(line.startswith("| ") and line.endswith(" |") for line in lines[:1] + lines[2:])
    assert lines[1] == "|" + "---|" * len(cli_validate.FIELDS)
    assert [c.strip() for c in lines[0].strip("|").split("|")] == list(cli_validate.FIELDS)
    assert all(line.count(" | ") == len(cli_validate.FIELDS) - 1 for line in lines[2:])


def _tokens(text: str) -> set[str]:
    return {t.strip(".,;:") for t in text.split()}


def _numeric_tokens(text: str) -> set[str]:
    return {t for t in _tokens(text) if any(ch.isdigit() for ch in t)}


@pytest.mark.parametrize("with_mjx", [False, True])
def test_table_fits_100_columns_and_no_number_wraps(monkeypatch, cached, with_mjx):
    rows = [dataclasses.replace(r, mjx=r.thesis) for r in cached] if with_mjx else cached
    monkeypatch.setattr(checks, "thesis_checks", lambda mjx, progress=None: rows)
    result = _invoke()
    assert result.exit_code == 0, result.output
    assert all(len(line) <= 100 for line in result.stdout.splitlines())
    printed = _tokens(result.stdout)
    for r in rows:
        cells = [cli_validate._fmt(v) for v in (r.printed, r.reference, r.thesis, r.mjx, r.tolerance)]
        expected = _numeric_tokens(" ".join([r.name, r.verdict, r.why, *cells]))
        assert expected <= printed, (r.equation, expected - printed)


def test_bad_format_exits_2_naming_the_choices():
    result = _invoke("--format", "xml")
    assert result.exit_code == 2
    for text in ("--format", "table", "csv", "json", "markdown"):
        assert text in result.output


@pytest.mark.slow
def test_validate_with_mjx_passes():
    """The whole table with MJX's column (two tiny MJX batches, about a minute on two cores)."""
    result = CliRunner().invoke(_app(), ["validate"], env={"COLUMNS": "250"})
    assert result.exit_code == 0, result.output
