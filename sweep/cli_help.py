"""How the `hopsweep` help reads: plain flags (`--resume`, `--help`) without a type label, and required
arguments in the usage line as `CONFIG`, as the help's own panels name them, not typer's `{CONFIG}`.

Through typer's supported `cls=` of a command and of the app (subclasses of its command and group classes
overriding the public click methods `get_params` and `collect_usage_pieces`), so every command and the app
take these classes, and no typer function is replaced.
"""

from __future__ import annotations

from typing import Any

import typer
import typer.core


def _plain(params: list[Any]) -> list[Any]:
    """A flag with no metavar of its own gets an empty one, which the help shows as no type label."""
    for p in params:
        if isinstance(p, typer.core.TyperOption) and p.is_flag and p.metavar is None:
            p.metavar = ""
    return params


def _unbraced(pieces: list[str]) -> list[str]:
    return [p[1:-1] if p.startswith("{") and p.endswith("}") else p for p in pieces]


class Command(typer.core.TyperCommand):
    """A command whose help shows plain flags and unbraced required arguments."""

    def get_params(self, ctx: typer.Context) -> list[Any]:
        return _plain(super().get_params(ctx))

    def collect_usage_pieces(self, ctx: typer.Context) -> list[str]:
        return _unbraced(super().collect_usage_pieces(ctx))


class Group(typer.core.TyperGroup):
    """The app: its own help shows plain flags too."""

    def get_params(self, ctx: typer.Context) -> list[Any]:
        return _plain(super().get_params(ctx))

    def collect_usage_pieces(self, ctx: typer.Context) -> list[str]:
        return _unbraced(super().collect_usage_pieces(ctx))
