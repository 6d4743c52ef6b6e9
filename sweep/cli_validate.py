"""`hopsweep validate`: each thesis result, its printed and analytic values, the thesis models' and MJX's."""

from __future__ import annotations

import math

import typer
from rich.console import Console
from rich.table import Table


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    if not math.isfinite(v):
        return "nan"
    return f"{v:.4g}" if v == 0 or 1e-3 <= abs(v) < 1e4 else f"{v:.3e}"


def validate(
    skip_mjx: bool = typer.Option(False, "--skip-mjx", help="leave MJX out (its column stays empty)"),
):
    """Check the thesis's results against its corrected equations, the thesis models and MJX."""
    from mjx_model.thesis import checks

    console = Console()
    with console.status("simulating (MJX compiles take about 10 s each)"):
        rows = checks.thesis_checks(None if skip_mjx else checks.mjx_values())
    table = Table(title="thesis results", show_lines=True)
    for col in (
        "result",
        "eq.",
        "unit",
        "printed",
        "analytic",
        "thesis models",
        "MJX",
        "tol.",
        "pass",
        "which holds",
    ):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(
            r.name,
            r.equation,
            r.unit,
            _fmt(r.printed),
            _fmt(r.reference),
            _fmt(r.thesis),
            _fmt(r.mjx),
            f"{_fmt(r.tolerance)}\n({r.why})",
            "[green]pass" if r.passed else "[red]FAIL",
            r.verdict,
        )
    console.print(table)
    n_fail = sum(not r.passed for r in rows)
    console.print(f"{len(rows) - n_fail} of {len(rows)} pass")
    raise typer.Exit(1 if n_fail else 0)


def register(app: typer.Typer) -> None:
    """Add the `validate` command to `app`."""
    app.command("validate")(validate)
