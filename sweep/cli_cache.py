"""`hopsweep cache`: the compile cache's folder, size and entries; `--clear` empties it."""

from __future__ import annotations

from typing import Annotated

import typer

from sweep import cli_help
from sweep.cli_errors import user_errors


def cache_command(
    clear: Annotated[
        bool, typer.Option("--clear", help="Delete every entry (the next run of each config compiles).")
    ] = False,
) -> None:
    """Show the compile cache: its folder, its size against its cap, and its entries.

    Compiled engines are kept there so that a second run of a config skips the compile; past the cap
    (HOPSWEEP_CACHE_MAX_BYTES, default 1 GiB) the least recently used entries are deleted.
    """
    from sweep import cache

    try:
        if clear:
            gone = cache.clear()
            typer.echo(
                f"cleared {gone.entries} entries ({gone.size_bytes / 2**20:.1f} MiB) from {gone.folder}"
            )
        typer.echo(cache.describe(cache.info()))
    except OSError as e:
        typer.echo(f"error: the cache could not be cleared: {e.strerror or e} ({e.filename})", err=True)
        raise typer.Exit(1) from None


def register(app: typer.Typer) -> None:
    """Add the `cache` command to `app`."""
    app.command("cache", cls=cli_help.Command)(user_errors(cache_command))
