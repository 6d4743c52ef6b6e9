"""`hopsweep analyse`, `report` and `simulate` commands (registered on the main CLI app)."""

import typer


def register(app: typer.Typer) -> None:
    """Add the analysis and report commands to `app`."""
