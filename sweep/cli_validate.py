"""`hopsweep validate`: each thesis result, its printed and reference values, the thesis models' and MJX's."""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from enum import StrEnum
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich import box
from rich.console import Console, Group
from rich.table import Table
from rich.text import Text

from sweep import cli_help

if TYPE_CHECKING:
    from mjx_model.thesis.checks import Check


class OutputFormat(StrEnum):
    """How `validate` prints its rows."""

    table = "table"
    csv = "csv"
    json = "json"
    markdown = "markdown"


FIELDS = (
    "equation",
    "name",
    "kind",
    "unit",
    "printed",
    "printed_resolution",
    "reference",
    "thesis",
    "mjx",
    "tolerance",
    "thesis_holds",
    "engines_agree",
    "why",
    "verdict",
)
"""The fields of csv, json and markdown, in order: every field of a Check and both verdicts."""


def _fmt(v: float | None) -> str:
    """A number in at most 9 characters (4 significant digits), '-' for None."""
    if v is None:
        return "-"
    if not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if v == 0 or 1e-3 <= abs(v) < 1e4:
        return f"{v:.4g}"
    mantissa, exponent = f"{v:.3e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def holds_word(v: bool | None) -> str:
    """thesis_holds in words: yes, no, or n.a. where the thesis prints no number."""
    return "n.a." if v is None else ("yes" if v else "no")


def agree_word(v: bool | None) -> str:
    """engines_agree in words: pass, FAIL, or '-' for an erratum row (nothing simulated)."""
    return "-" if v is None else ("pass" if v else "FAIL")


def _record(r: Check) -> dict[str, Any]:
    """Every field of `r` and both verdicts, as JSON values (None for a value not computed)."""
    rec: dict[str, Any] = {f: getattr(r, f) for f in FIELDS}
    for k, v in rec.items():
        if isinstance(v, float) and not math.isfinite(v):
            rec[k] = None  # strict JSON has no NaN; engines_agree says the value failed
    return rec


def _csv(rows: list[Check]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=FIELDS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        rec = {f: getattr(r, f) for f in FIELDS}
        rec.update(thesis_holds=holds_word(r.thesis_holds), engines_agree=agree_word(r.engines_agree))
        w.writerow({k: "" if v is None else (repr(v) if isinstance(v, float) else v) for k, v in rec.items()})
    return buf.getvalue()


def _markdown(rows: list[Check]) -> str:
    def cell(f: str, r: Check) -> str:
        v = getattr(r, f)
        if f == "thesis_holds":
            return holds_word(v)
        if f == "engines_agree":
            return agree_word(v)
        text = _fmt(v) if isinstance(v, float) or v is None else str(v)
        return text.replace("|", "\\|")

    lines = ["| " + " | ".join(FIELDS) + " |", "|" + "---|" * len(FIELDS)]
    lines += ["| " + " | ".join(cell(f, r) for f in FIELDS) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _table(rows: list[Check]) -> Group:
    """The rich table and, under it, each row's notes (which holds, why the tolerance).

    At 100 columns no number wraps: numbers never exceed 9 characters and their columns do not wrap;
    the prose (the result's name, the notes) wraps at spaces.
    """
    table = Table(
        title="thesis results",
        caption="holds: the thesis's printed number agrees with the reference (n.a.: it prints none). "
        "agree: the engines agree with it, which decides the exit status ('-': an erratum, not simulated).",
        caption_justify="left",
        box=box.SIMPLE_HEAD,
        padding=(0, 1),
        collapse_padding=True,
        pad_edge=False,
    )
    table.add_column("#", justify="right", no_wrap=True)
    table.add_column("eq.", max_width=10)
    table.add_column("result [unit]", min_width=16, ratio=1)
    for head in ("printed", "reference", "thesis", "MJX", "tol."):
        table.add_column(head, justify="right", no_wrap=True)
    table.add_column("holds", no_wrap=True)
    table.add_column("agree", no_wrap=True)
    for i, r in enumerate(rows, 1):
        holds, agree = holds_word(r.thesis_holds), agree_word(r.engines_agree)
        table.add_row(
            str(i),
            Text(r.equation.replace(")-(", ")-\n(")),  # (4.18)-(4.23) on two lines: rich wraps at spaces
            Text(r.name if r.unit == "-" else f"{r.name} [{r.unit}]"),
            _fmt(r.printed),
            _fmt(r.reference),
            _fmt(r.thesis),
            _fmt(r.mjx),
            _fmt(r.tolerance),
            {"yes": "[green]yes", "no": "[yellow]no"}.get(holds, holds),
            {"pass": "[green]pass", "FAIL": "[red]FAIL"}.get(agree, agree),
        )
    notes = []
    for i, r in enumerate(rows, 1):
        note = Text(f"{i:>2}. ", style="bold")
        note.append(f"{r.equation}: {r.verdict}. ")
        note.append(f"Tolerance {r.why}.", style="dim")
        notes.append(note)
    return Group(table, Text("Which holds, and why each tolerance:", style="bold"), *notes)


@contextmanager
def _progress(console: Console, total: int) -> Iterator[Callable[[str], None]]:
    """A progress bar on `console` (stderr) naming the step; plain lines where it is not a terminal."""
    if not console.is_terminal:
        count = 0

        def line(label: str) -> None:
            nonlocal count
            count += 1
            console.print(f"validate [{count}/{total}] {label}", highlight=False, soft_wrap=True)

        yield line
        return

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(  # the label last: a narrow terminal cuts it, not the counts
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        BarColumn(bar_width=20),
        TextColumn("{task.description}"),
        console=console,
        transient=True,
    ) as bar:
        task = bar.add_task("starting", total=total)
        started = False

        def step(label: str) -> None:
            nonlocal started
            bar.update(task, description=label, advance=1 if started else 0)
            started = True

        yield step


def validate(
    skip_mjx: Annotated[
        bool,
        typer.Option(
            "--skip-mjx",
            help="Leave MJX out (its column stays empty): the check takes about 10 s instead of 50 s.",
        ),
    ] = False,
    output_format: Annotated[
        OutputFormat,
        typer.Option(
            "--format",
            case_sensitive=False,
            metavar="FORMAT",
            help="How to print the rows: table (rich, with notes under it); csv or json (a list of "
            "objects), full precision; or markdown (a pipe table, 4 significant digits). Every format "
            "prints every field and both verdicts on stdout and the summary on stderr; progress always "
            "goes to stderr.",
        ),
    ] = OutputFormat.table,
):
    """Check the thesis's results against corrected equations, the thesis models and MJX.

    Each row has two verdicts: thesis holds (yes / no / n.a.: the thesis's printed number against the
    reference) and engines agree (pass / FAIL: the thesis models and MJX against the reference). The exit
    status is 1 when any engines_agree fails, else 0; a thesis that is wrong does not fail it.
    """
    from mjx_model import runtime
    from mjx_model.thesis import checks

    runtime.configure(quiet=True)
    err = Console(stderr=True)
    n_runs = len(checks.ENGINE_RUNS)
    total = n_runs * (1 if skip_mjx else 2) + len(checks.CHECKS)
    with _progress(err, total) as progress:
        mjx = None if skip_mjx else checks.mjx_values(progress)
        rows = checks.thesis_checks(mjx, progress=progress)

    engine_rows = [r for r in rows if r.engines_agree is not None]
    n_fail = sum(r.engines_agree is False for r in rows)
    printed = [r for r in rows if r.thesis_holds is not None]
    n_hold = sum(bool(r.thesis_holds) for r in printed)
    summary = (
        f"{len(engine_rows) - n_fail} of {len(engine_rows)} pass (engines agree); the thesis's printed "
        f"number holds in {n_hold} of {len(printed)}"
    )
    if output_format is OutputFormat.table:
        out = Console()
        out.print(_table(rows))
        out.print(summary)
    else:
        text = {
            OutputFormat.csv: _csv,
            OutputFormat.markdown: _markdown,
            OutputFormat.json: lambda rs: json.dumps([_record(r) for r in rs], indent=2) + "\n",
        }[output_format](rows)
        sys.stdout.write(text)
        err.print(summary)
    raise typer.Exit(1 if n_fail else 0)


def register(app: typer.Typer) -> None:
    """Add the `validate` command to `app`."""
    app.command("validate", cls=cli_help.Command)(validate)
