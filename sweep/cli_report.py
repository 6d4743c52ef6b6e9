"""`hopsweep analyse`, `report` and `simulate` commands (registered on the main CLI app).

Each parses its arguments and calls the library; a user error becomes a one-line message on stderr and
exit status 2 (sweep.cli_errors, never a traceback); stdout carries only the command's output. The
library is imported inside each command (pandas, JAX and MuJoCo take seconds to import; `--help` should
not wait for them).
"""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import Annotated

import typer

from sweep import cli_help
from sweep.cli_errors import UsageError, user_errors

FORMATS: tuple[str, ...] = ("table", "csv", "json")
"""results.render.FORMATS, spelt out here so that the help needs no pandas (tests/test_cli.py checks)."""
TABLES: tuple[str, ...] = ("counts", "best", "constraints", "sensitivity", "rows")
"""results.render.TABLES, likewise."""
SIMULATE_METRICS: tuple[str, ...] = (
    "status",
    "n_hops",
    "stance_time_s",
    "apex_first_m",
    "apex_last_m",
    "actuator_work_per_stance_j",
    "energy_loss_per_hop_j",
    "energy_margin_j",
    "peak_actuator_force_n",
)
"""The metrics `simulate` prints for each design (all are in its metrics.parquet)."""
RunDirArg = Annotated[
    Path,
    typer.Argument(metavar="RUN_DIR", help="The run folder (written by hopsweep run).", show_default=False),
]


def analyse_command(
    run_dir: RunDirArg,
    where: Annotated[
        str | None,
        typer.Option(
            metavar="EXPR",
            help='Keep only the rows for which this pandas query holds, e.g. "spring_k_n_per_m > 3000".',
        ),
    ] = None,
    format: Annotated[
        str, typer.Option(metavar="FORMAT", help=f"The output format: {', '.join(FORMATS)}.")
    ] = "table",
    table: Annotated[
        str | None,
        typer.Option(
            metavar="TABLE",
            help=f"Print one table: {', '.join(TABLES)} (default: all but rows for table and json, rows "
            "for csv).",
        ),
    ] = None,
    scenarios: Annotated[
        bool,
        typer.Option(
            "--scenarios",
            help="Instead, every design (that passes --where) under each of its scenarios, the critical one "
            "marked, and which scenarios break each design (a run with a `scenarios:` section).",
        ),
    ] = False,
    sensitivity: Annotated[
        str | None,
        typer.Option(
            metavar="METHOD",
            help="Instead, global sensitivity: sobol (a run with `sampling: saltelli`) or morris (`sampling: "
            "morris`): first-order and total indices with bootstrap intervals for every objective, "
            "constrained column and for failure itself.",
        ),
    ] = None,
) -> None:
    """Counts by status and feasibility, best designs, binding constraints and sensitivities of a run."""
    from rich.console import Console

    from results import analyse, render

    if format not in FORMATS:
        raise UsageError(f"--format {format!r} is not allowed: one of {', '.join(FORMATS)}")
    if table is not None and table not in TABLES:
        raise UsageError(f"--table {table!r} is not allowed: one of {', '.join(TABLES)}")
    if scenarios:
        _scenarios(run_dir, where, format)
        return
    if sensitivity is not None:
        _global_sensitivity(run_dir, sensitivity, format)
        return
    result = analyse.analyse(analyse.load_run(run_dir), where)
    if format == "json":
        typer.echo(render.to_json(result, table or "all"))
    elif format == "csv":
        typer.echo(render.to_csv(result, table or "rows"), nl=False)
    else:
        render.print_tables(result, Console(), table or "all")


def _global_sensitivity(run_dir: Path, method: str, format: str) -> None:
    """`analyse --sensitivity`: Sobol or Morris indices in the chosen format."""
    from rich.console import Console

    from results import analyse, render
    from results.sensitivity import METHODS
    from sweep import sensitivity

    if method not in METHODS:
        raise UsageError(f"--sensitivity {method!r} is not allowed: one of {', '.join(METHODS)}")
    s = sensitivity.analyse(analyse.load_run(run_dir), method)
    if format == "json":
        typer.echo(render.sensitivity_json(s))
    elif format == "csv":
        typer.echo(render.sensitivity_csv(s), nl=False)
    else:
        render.print_sensitivity(s, Console())


def _scenarios(run_dir: Path, where: str | None, format: str) -> None:
    """`analyse --scenarios`: the per-scenario rows in the chosen format."""
    from rich.console import Console

    from results import analyse, render, scenario_view

    run = analyse.load_run(run_dir)
    per = scenario_view.scenario_rows(run, where)
    if format == "csv":
        typer.echo(per.to_csv(index=False), nl=False)
    elif format == "json":
        typer.echo(render.scenarios_json(run, where, per, scenario_view.breaking_notes(per)))
    else:
        render.print_scenarios(
            run, where, scenario_view.compact(run, per), scenario_view.breaking_notes(per), Console()
        )


def report_command(
    run_dir: RunDirArg,
    output: Annotated[
        Path | None, typer.Option(metavar="DIR", help="The output folder (default: RUN_DIR/_report).")
    ] = None,
) -> None:
    """Write report.html (self-contained) and report.md with its figures for a run."""
    from design.report import report
    from results.analyse import load_run
    from sweep.assemble import report_settings, stored_config
    from sweep.sensitivity import of_sampled_run

    run = load_run(run_dir)
    try:
        settings = report_settings(stored_config(run.manifest, run_dir), of_sampled_run(run))
        paths = report.build(run, settings, output)
    except OSError as e:
        from results import write_failure

        again = shlex.join(
            ["hopsweep", "report", str(run_dir), *(["--output", str(output)] if output else [])]
        )
        typer.echo(write_failure.message(e, run_dir, again, "the report", "writes it again"), err=True)
        raise typer.Exit(1) from None
    typer.echo(f"wrote {paths['html']} and {paths['markdown']} (figures in {paths['figures']})")


def simulate_command(
    config: Annotated[
        Path, typer.Argument(metavar="CONFIG", help="A sweep config (YAML).", show_default=False)
    ],
    design: Annotated[
        list[str] | None,
        typer.Option(
            metavar="KEY=VALUE[,...]",
            help="One design as FIELD=VALUE[,FIELD=VALUE...] (any Design field, or actuator=NAME); repeat "
            "the option for more designs. Fields the config varies must be given.",
        ),
    ] = None,
    row: Annotated[
        list[int] | None,
        typer.Option(metavar="N", help="A row number of the config's design space; repeatable."),
    ] = None,
    output: Annotated[
        Path | None,
        typer.Option(
            metavar="DIR",
            help="The output folder (default: runs/NAME-simulate under the current directory, NAME being "
            "the config's name).",
        ),
    ] = None,
    every: Annotated[int, typer.Option(metavar="N", help="Keep one timestep in this many.")] = 1,
    video: Annotated[
        bool,
        typer.Option(
            help="Also render each design to video-N.mp4 and filmstrip-N.png (headless OpenGL: MUJOCO_GL "
            "egl or osmesa)."
        ),
    ] = False,
) -> None:
    """Simulate one or a few designs of a config at full time resolution: parquet time series, plots, and
    each design's metrics on stdout."""
    from design.report import simulate
    from design.search import choice
    from sweep import assemble
    from sweep.config import load

    cfg = load(config)
    out = output if output is not None else Path("runs") / f"{cfg.name}-simulate"
    space = assemble.design_space(cfg)
    chosen = choice.choose(space, design or [], row or [])
    paths = simulate.run(chosen, cfg.controller.build(), cfg.engine_options(), cfg.name, out, every, video)
    metrics = next((p for p in paths if p.name == "metrics.parquet"), None)
    if metrics is not None:
        named = [kv.split("=", 1)[0].strip() for d in design or [] for kv in d.split(",") if "=" in kv]
        named += [f for f, _ in space.axes] + list(space.distributions) if row else []  # a row: what varies
        own = [*cfg.constraints, *(o.column for o in cfg.objectives)]
        typer.echo(_metrics_text(metrics, named, own, bool(design or row)))
    typer.echo(f"wrote {len(paths)} files in {out}/: " + ", ".join(p.name for p in paths))


def _metrics_text(path: Path, named: list[str], own: list[str], chosen: bool) -> str:
    """Each simulated design's fields and metrics, one block per design: the fields that differ between
    the designs and those named with --design; SIMULATE_METRICS, then the config's own constrained and
    objective columns (`own`). `chosen`: the designs came from --design or --row (not the config's)."""
    import pandas as pd

    from mjx_model.params import Design

    df = pd.read_parquet(path)
    fields = ["actuator", *Design.field_names()] if "actuator" in df else list(Design.field_names())
    varied = [c for c in fields if c in df and df[c].nunique(dropna=False) > 1]
    shown = list(dict.fromkeys([*varied, *(c for c in named if c in df)]))
    metrics = list(dict.fromkeys(m for m in (*SIMULATE_METRICS, *own) if m in df))
    lines = [
        f"{len(df)} design{'s' if len(df) != 1 else ''} simulated"
        + (f" (differing in {', '.join(varied)})" if varied else "")
    ]
    for _, r in df.iterrows():
        title = ", ".join(f"{c} = {_num(r[c])}" for c in shown)
        title = title or ("the chosen design" if chosen else "the config's design")
        lines.append(f"design {int(r['design'])}: {title}")
        lines += [f"  {m}: {_num(r[m])}" for m in metrics]
    return "\n".join(lines)


def _num(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def register(app: typer.Typer) -> None:
    """Add the analysis and report commands to `app`."""
    app.command("analyse", cls=cli_help.Command)(user_errors(analyse_command))
    app.command("report", cls=cli_help.Command)(user_errors(report_command))
    app.command("simulate", cls=cli_help.Command)(user_errors(simulate_command))
