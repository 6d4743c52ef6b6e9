"""A run folder into an Optuna storage (`hopsweep export RUN --optuna URL`), parameters from its config.

The run's stored config says which parameters varied and on what scale (a logspace grid or a loguniform
draw is a log axis; the actuator a choice of catalogue names); an explicit `designs:` list varies the
columns whose values differ. The rows and the mapping to trials are design.search.optuna_export's.
"""

from __future__ import annotations

import optuna

from design.search.optuna_export import Axis, ExportError, export
from design.search.spec import Logspace
from results.analyse import Run, varied_parameters
from sweep import assemble

__all__ = ["ExportError", "axes", "to_optuna"]


def axes(run: Run) -> list[Axis]:
    """The run's varied parameters as Optuna axes, in the design space's order."""
    cfg = assemble.stored_config(run.manifest, run.path)
    space = assemble.design_space(cfg)
    if cfg.designs is not None:
        varied = varied_parameters(run.rows)
        names = tuple(sorted(run.rows["actuator"].dropna().unique())) if "actuator" in varied else ()
        return [Axis(n, choices=names) if n == "actuator" else Axis(n) for n in varied]
    out = []
    for name, values in space.axes:
        if name == "actuator":
            out.append(Axis(name, choices=tuple(str(v) for v in values)))
        elif len(values) > 1:
            out.append(Axis(name, log=isinstance(getattr(cfg.design_spec(), name), Logspace)))
    out += [Axis(p.name, log=p.log) for p in space.parameters()]
    return out


def storage(url: str) -> str | optuna.storages.BaseStorage:
    """An Optuna storage: a database URL as it is (`sqlite:///runs/pitch.db`), anything else a journal file
    (Optuna's append-only log: about 20x faster to write than SQLite, one trial per row being many rows)."""
    if "://" in url:
        return url
    from optuna.storages.journal import JournalFileBackend

    return optuna.storages.JournalStorage(JournalFileBackend(url))


def to_optuna(run: Run, url: str, study_name: str) -> optuna.Study:
    """Writes the run's rows as a new study (see design.search.optuna_export) and returns it.

    Raises:
      ExportError: the study exists already, or the run varies nothing.
    """
    cfg = assemble.stored_config(run.manifest, run.path)
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # no "A new study created" line on stderr
    attrs = {"run": str(run.path), "config_name": cfg.name, "config_hash": run.manifest.get("config_hash")}
    rows = run.rows.sort_values("variant", kind="stable").reset_index(drop=True)
    return export(
        rows, axes(run), cfg.objective_list(), cfg.constraint_list(), storage(url), study_name, attrs
    )
