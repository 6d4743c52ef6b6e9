"""The one way a `hopsweep` command reports bad input: it raises a user error (a config, design, run-folder,
constraint, cluster, filter or simulate error, or UsageError for a command-line value), and `user_errors`
prints it as `error: ...` on stderr and exits with status 2, never a traceback.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any

import typer

EXIT_USAGE = 2
"""Exit status for a bad config, design or run folder, or a run folder in use (as for a usage error)."""


class UsageError(ValueError):
    """A command-line value the command cannot take (the message names the option and what is allowed)."""


USER_ERRORS: tuple[tuple[str, str], ...] = (
    ("sweep.cli_errors", "UsageError"),
    ("sweep.config", "ConfigError"),
    ("sweep.cluster", "ClusterError"),
    ("mjx_model.params", "DesignError"),
    ("results.dataset", "RunFolderError"),
    ("results.constraints", "ConstraintError"),
    ("results.analyse", "FilterError"),
    ("mjx_model.runtime", "CacheSettingError"),
    ("design.search.keyvalue", "KeyValueError"),
    ("design.search.choice", "ChoiceError"),
    ("design.search.optuna_export", "ExportError"),
    ("design.report.simulate", "SimulateError"),
    ("design.report.video", "GLUnavailable"),
    ("sweep.sensitivity", "SensitivityError"),
)
"""(module, class) of every error that is the user's input, not a bug. Looked up only in modules already
imported (an error of a module not imported cannot have been raised), so an error costs no import."""


def is_user_error(e: BaseException) -> bool:
    """Whether `e` is one of USER_ERRORS."""
    for module, name in USER_ERRORS:
        loaded = sys.modules.get(module)
        if loaded is not None and isinstance(e, getattr(loaded, name)):
            return True
    return False


def user_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a user error into a message on stderr and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as e:
            if not is_user_error(e):
                raise
            typer.echo(f"error: {e}", err=True)
            raise typer.Exit(EXIT_USAGE) from None

    return wrapper
