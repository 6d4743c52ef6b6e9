"""A run written into an Optuna storage reads back, trial for trial, with optuna.load_study."""

from __future__ import annotations

import numpy as np
import optuna
import pandas as pd
import pytest

from design.search import optuna_export as ox
from results import constraints as cons


def _rows() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "variant": [0, 1, 2, 3],
            "actuator": ["CARE33A", "CARE33H", "CARE33H", "CARE33M"],
            "spring_k_n_per_m": [1000.0, 2000.0, 4000.0, 8000.0],
            "stance_time_s": [0.20, 0.15, np.nan, 0.08],
            "total_mass_kg": [5.0, 5.5, 6.0, 6.5],
            "margin_stance_time_s": [0.10, 0.05, np.nan, -0.02],
            "status": ["ok", "ok", "fell", "ok"],
            "feasible": [True, True, False, False],
        }
    )


def test_one_trial_per_row_read_back(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    axes = [
        ox.Axis("actuator", choices=("CARE33A", "CARE33M", "CARE33H")),
        ox.Axis("spring_k_n_per_m", log=True),
    ]
    objectives = [cons.Objective("minimise", "total_mass_kg"), cons.Objective("maximise", "stance_time_s")]
    constraints = [cons.Constraint.parse("stance_time_s", min=0.1)]
    ox.export(_rows(), axes, objectives, constraints, storage, "pitch", {"config_hash": "abc"})

    study = optuna.load_study(study_name="pitch", storage=storage)
    assert [d.name for d in study.directions] == ["MINIMIZE", "MAXIMIZE"]
    assert study.metric_names == ["total_mass_kg", "stance_time_s"]
    assert study.user_attrs == {"config_hash": "abc"}
    got = study.get_trials(deepcopy=False)
    assert len(got) == 4
    assert [t.state for t in got] == [optuna.trial.TrialState.COMPLETE] * 2 + [
        optuna.trial.TrialState.FAIL
    ] + [optuna.trial.TrialState.COMPLETE]
    assert got[0].params == {"actuator": "CARE33A", "spring_k_n_per_m": 1000.0}
    assert got[3].values == [6.5, 0.08]
    assert got[2].values is None and got[2].user_attrs["status"] == "fell"
    dist = got[0].distributions["spring_k_n_per_m"]
    assert (dist.low, dist.high, dist.log) == (1000.0, 8000.0, True)
    # Optuna's feasibility (every constraint value <= 0) is the run's: the margin with its sign flipped.
    assert got[0].system_attrs == {"constraints:stance_time_s": -0.10}
    assert got[3].system_attrs == {"constraints:stance_time_s": pytest.approx(0.02)}
    assert [t.user_attrs["feasible"] for t in got] == [True, True, False, False]


def test_an_existing_study_is_not_overwritten(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    args = (_rows(), [ox.Axis("spring_k_n_per_m")], [], [], storage, "s")
    ox.export(*args)
    with pytest.raises(ox.ExportError, match="already exists"):
        ox.export(*args)
    assert len(optuna.load_study(study_name="s", storage=storage).trials) == 4
