"""`hopsweep export`: a run into another tool's storage (registered on the main CLI app).

The library is imported inside the command (Optuna and pandas take a second to import; `--help` should
not wait for them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from sweep import cli_help
from sweep.cli_errors import UsageError, user_errors


def export_command(
    run_dir: Annotated[
        Path,
        typer.Argument(
            metavar="RUN_DIR", help="The run folder (written by hopsweep run).", show_default=False
        ),
    ],
    optuna: Annotated[
        str,
        typer.Option(
            "--optuna",
            metavar="STORAGE_URL",
            help="An Optuna storage to write the run into: a database URL (sqlite:///runs/pitch.db) or a "
            "journal file path (runs/pitch.log, much faster for big runs); then `optuna-dashboard "
            "STORAGE_URL`.",
            show_default=False,
        ),
    ],
    study: Annotated[
        str | None, typer.Option(metavar="NAME", help="The study to create (default: the config's name).")
    ] = None,
) -> None:
    """Write a run into an Optuna storage: one trial per row, with its parameters, objectives, constraints
    and status."""
    from sqlalchemy.exc import SQLAlchemyError

    from results.analyse import load_run
    from sweep import export

    run = load_run(run_dir)
    name = study or run.config.get("name") or run_dir.name
    try:
        made = export.to_optuna(run, optuna, name)
    except SQLAlchemyError as e:  # a storage URL that Optuna (SQLAlchemy) cannot open
        raise UsageError(f"--optuna {optuna!r}: {str(e).splitlines()[0]}") from None
    done = sum(t.state.name == "COMPLETE" for t in made.get_trials(deepcopy=False))
    typer.echo(
        f"study {name!r} in {optuna}: {len(run.rows)} trials ({done} complete, {len(run.rows) - done} "
        f"failed); browse with `optuna-dashboard {optuna}`"
    )


def register(app: typer.Typer) -> None:
    """Add the export command to `app`."""
    app.command("export", cls=cli_help.Command)(user_errors(export_command))
