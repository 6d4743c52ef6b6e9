"""`hopsweep validate`: the table, and its exit status following the checks."""

from __future__ import annotations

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


def test_validate_prints_every_check_and_passes_without_mjx():
    result = CliRunner().invoke(_app(), ["validate", "--skip-mjx"], env={"COLUMNS": "250"})
    assert result.exit_code == 0, result.output
    for text in ("(2.20), (6.1)", "(6.2)", "(7.14) vs (3.39)", "(7.8)", "(4.18)-(4.23)", "0.120 ms", "1.118"):
        assert text in result.output
    assert "FAIL" not in result.output


def test_validate_exits_1_when_a_check_fails(monkeypatch):
    bad = checks.Check("a result", "(0.0)", "-", None, 1.0, 1.5, None, 0.1, "why", "verdict")
    assert not bad.passed
    monkeypatch.setattr(checks, "thesis_checks", lambda mjx: [bad])
    result = CliRunner().invoke(_app(), ["validate", "--skip-mjx"], env={"COLUMNS": "250"})
    assert result.exit_code == 1
    assert "FAIL" in result.output and "0 of 1 pass" in result.output


def test_check_passes_only_within_tolerance_for_every_value():
    ok = checks.Check("r", "(e)", "-", None, 1.0, 1.05, 0.97, 0.06, "w", "v")
    assert ok.passed
    assert not ok.__class__(**{**ok.__dict__, "mjx": 0.9}).passed  # MJX outside
    assert not ok.__class__(**{**ok.__dict__, "thesis": float("nan")}).passed  # NaN never passes
    assert not ok.__class__(**{**ok.__dict__, "thesis": None, "mjx": None}).passed  # nothing computed


@pytest.mark.slow
def test_validate_with_mjx_passes():
    """The whole table with MJX's column (three tiny MJX batches, about a minute on two cores)."""
    result = CliRunner().invoke(_app(), ["validate"], env={"COLUMNS": "250"})
    assert result.exit_code == 0, result.output
