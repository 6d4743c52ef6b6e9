"""`hopsweep analyse`, `report` and `simulate` commands (registered on the main CLI app).

Each parses its arguments, calls the library and turns a user error into a one-line message on stderr
and exit status 2 (never a traceback); stdout carries only the command's output.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from results.render import FORMATS, TABLES


def _fail(message: str) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(2)


def analyse_command(
    run_dir: Annotated[Path, typer.Argument(help="The run folder (written by hopsweep run).")],
    where: Annotated[
        str | None,
        typer.Option(
            help='Keep only rows for which this pandas query holds, e.g. "spring_k_n_per_m > 3000".'
        ),
    ] = None,
    format: Annotated[str, typer.Option(help=f"Output: {', '.join(FORMATS)}.")] = "table",
    table: Annotated[
        str | None,
        typer.Option(
            help=f"One table: {', '.join(TABLES)}; default: all but rows (table, json), rows (csv)."
        ),
    ] = None,
) -> None:
    """Counts by status and feasibility, best designs, binding constraints and sensitivities of a run."""
    from rich.console import Console

    from results import analyse, render

    if format not in FORMATS:
        raise _fail(f"--format {format!r} is not allowed: one of {', '.join(FORMATS)}")
    if table is not None and table not in TABLES:
        raise _fail(f"--table {table!r} is not allowed: one of {', '.join(TABLES)}")
    try:
        result = analyse.analyse(analyse.load_run(run_dir), where)
    except (analyse.RunFolderError, analyse.FilterError) as e:
        raise _fail(str(e)) from None
    if format == "json":
        typer.echo(render.to_json(result, table or "all"))
    elif format == "csv":
        typer.echo(render.to_csv(result, table or "rows"), nl=False)
    else:
        render.print_tables(result, Console(), table or "all")


def report_command(
    run_dir: Annotated[Path, typer.Argument(help="The run folder (written by hopsweep run).")],
    output: Annotated[Path | None, typer.Option(help="Output folder (default: RUN_DIR/_report).")] = None,
) -> None:
    """Write report.html (self-contained) and report.md with its figures for a run."""
    from design import report
    from results.analyse import RunFolderError, load_run
    from sweep.assemble import report_settings, stored_config

    try:
        run = load_run(run_dir)
        paths = report.build(run, report_settings(stored_config(run.manifest, run_dir)), output)
    except RunFolderError as e:
        raise _fail(str(e)) from None
    typer.echo(f"wrote {paths['html']} and {paths['markdown']} (figures in {paths['figures']})")


def simulate_command(
    config: Annotated[Path, typer.Argument(help="A sweep config (YAML).")],
    design: Annotated[
        list[str] | None,
        typer.Option(
            help="One design as FIELD=VALUE[,FIELD=VALUE...] (any Design field, or actuator=NAME); repeat "
            "for more designs. Fields the config varies must be given."
        ),
    ] = None,
    row: Annotated[
        list[int] | None, typer.Option(help="A row number of the config's design space; repeatable.")
    ] = None,
    output: Annotated[
        Path | None, typer.Option(help="Output folder (default: runs/<name>-simulate).")
    ] = None,
    every: Annotated[int, typer.Option(help="Keep one timestep in this many.")] = 1,
    video: Annotated[
        bool,
        typer.Option(
            help="Also render each design to video-N.mp4 and filmstrip-N.png (headless OpenGL: MUJOCO_GL "
            "egl or osmesa)."
        ),
    ] = False,
) -> None:
    """Simulate one or a few designs of a config at full time resolution: parquet time series and plots."""
    from design import simulate
    from design.video import GLUnavailable
    from mjx_model.params import DesignError
    from sweep import assemble
    from sweep.config import ConfigError, load

    try:
        cfg = load(config)
        out = output if output is not None else Path("runs") / f"{cfg.name}-simulate"
        paths = simulate.run(
            assemble.design_space(cfg),
            cfg.controller.build(),
            cfg.engine_options(),
            cfg.name,
            design or [],
            row or [],
            out,
            every,
            video,
        )
    except (ConfigError, DesignError, simulate.SimulateError, GLUnavailable) as e:
        raise _fail(str(e)) from None
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


def register(app: typer.Typer) -> None:
    """Add the analysis and report commands to `app`."""
    app.command("analyse")(analyse_command)
    app.command("report")(report_command)
    app.command("simulate")(simulate_command)
