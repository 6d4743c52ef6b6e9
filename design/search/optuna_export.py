"""A run's rows as an Optuna study, so optuna-dashboard and Optuna's own tools can browse a sweep.

One trial per row, in row order: the varied parameters with their distributions, the objectives as the
trial's values in the config's directions, each constraint's margin as an Optuna constraint (Optuna
counts a trial feasible when every constraint value is <= 0: the margin with its sign flipped), and the
row's status, feasibility and variant number as user attributes. A row that did not hop (status other
than ok) or whose objective is undefined is a FAIL trial, Optuna's word for an evaluation with no value;
its margins are still attached where they are finite.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import optuna
import pandas as pd

from results import constraints as cons


class ExportError(ValueError):
    """The study cannot be written: it already exists, or the run has nothing to put in it."""


@dataclass(frozen=True)
class Axis:
    """One varied parameter of the run: numeric (log scale or not) or a catalogue choice."""

    name: str
    log: bool = False
    choices: tuple[str, ...] | None = None

    def distribution(self, values: pd.Series) -> optuna.distributions.BaseDistribution:
        """The Optuna distribution that holds every value the run gave this parameter."""
        if self.choices is not None:
            return optuna.distributions.CategoricalDistribution(self.choices)
        low, high = float(values.min()), float(values.max())
        return optuna.distributions.FloatDistribution(low, high, log=self.log and low > 0)


def _number(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def trials(
    rows: pd.DataFrame, axes: list[Axis], objectives: list[cons.Objective], constraints: list[cons.Constraint]
) -> list[optuna.trial.FrozenTrial]:
    """The run's rows as finished Optuna trials (see the module docstring for the mapping)."""
    dists = {a.name: a.distribution(rows[a.name]) for a in axes}
    out = []
    for _, row in rows.iterrows():
        values = [_number(row[o.column]) for o in objectives]
        ok = row["status"] == "ok" and all(v is not None for v in values)
        margins = {c.key: _number(row[cons.margin_name(c.key)]) for c in constraints}
        out.append(
            optuna.trial.create_trial(
                state=optuna.trial.TrialState.COMPLETE if ok else optuna.trial.TrialState.FAIL,
                values=values if ok else None,
                params={a.name: row[a.name] if a.choices else float(row[a.name]) for a in axes},
                distributions=dists,
                user_attrs={
                    "variant": int(row["variant"]),
                    "status": str(row["status"]),
                    "feasible": bool(row["feasible"]),
                    **{cons.margin_name(k): m for k, m in margins.items() if m is not None},
                },
                constraints={k: -m for k, m in margins.items() if m is not None} if ok else None,
            )
        )
    return out


def export(
    rows: pd.DataFrame,
    axes: list[Axis],
    objectives: list[cons.Objective],
    constraints: list[cons.Constraint],
    storage: str | optuna.storages.BaseStorage,
    study_name: str,
    attrs: dict[str, object] | None = None,
) -> optuna.Study:
    """Writes the run into a new study of an Optuna storage and returns it.

    Args:
      rows: the run's rows (`results.dataset.read_run`), in variant order.
      axes: the varied parameters (fixed ones go to the study's user attributes through `attrs`).
      objectives: the trial values, in order; with none, every trial has one value, its feasibility.
      constraints: the run's constraints (their margin columns must be in `rows`).
      storage: an Optuna storage or its URL (`sqlite:///file.db`).
      study_name: the study to create.
      attrs: study user attributes (the config's name and hash, the fixed design values).

    Raises:
      ExportError: the study already exists in the storage, or the run has no rows or no varied parameter.
    """
    if rows.empty or not axes:
        raise ExportError("the run has no rows or no varied parameter: nothing for a study to show")
    if not objectives:
        objectives = [cons.Objective("maximise", "feasible")]
        rows = rows.assign(feasible=rows["feasible"].astype(np.float64))
    directions = ["maximize" if o.sense == "maximise" else "minimize" for o in objectives]
    try:
        study = optuna.create_study(storage=storage, study_name=study_name, directions=directions)
    except optuna.exceptions.DuplicatedStudyError:
        where = storage if isinstance(storage, str) else "this storage"
        raise ExportError(f"study {study_name!r} already exists in {where}: pass another --study") from None
    with warnings.catch_warnings():  # experimental since Optuna 3.2; the dashboard labels its axes with it
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.set_metric_names([o.column for o in objectives])
    for key, value in (attrs or {}).items():
        study.set_user_attr(key, value)
    study.add_trials(trials(rows, axes, objectives, constraints))
    return study
