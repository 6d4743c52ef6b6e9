"""`sampling: saltelli` end to end: check's count, a run, `analyse --sensitivity`, the report's section,
and `export --optuna` read back with optuna.load_study (the thesis engine: seconds, not minutes)."""

from __future__ import annotations

import json

import optuna
import pytest
from typer.testing import CliRunner

from sweep.cli import app

cli = CliRunner()
CONFIG = """\
name: saltelli-tiny
mode: vertical
engine: thesis
duration_s: 1.0
samples: 32
sampling: saltelli
chunk_size: 128
design:
  actuator: CARE33H
  body_mass_kg: {loguniform: [3.0, 12.0]}
  spring_k_n_per_m: {loguniform: [1000, 20000]}
controller:
  kind: ramp
constraints:
  stance_time_s: {min: 0.10}
  peak_actuator_force_n: {max: rated}
objectives:
  - minimise: total_mass_kg
"""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("saltelli")
    config = folder / "saltelli.yaml"
    config.write_text(CONFIG + f"output: {folder / 'run'}\n")
    checked = cli.invoke(app, ["check", str(config)])
    assert checked.exit_code == 0, checked.output
    assert "variants: 128 (32 Saltelli blocks x 4 designs, for 2 distributions)" in checked.stdout
    r = cli.invoke(app, ["run", str(config)])
    assert r.exit_code == 0, r.output
    return folder / "run"


def test_analyse_sensitivity_json(run_dir):
    r = cli.invoke(app, ["analyse", str(run_dir), "--sensitivity", "sobol", "--format", "json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["method"] == "sobol" and doc["samples"] == 32
    outputs = doc["outputs"]
    assert list(outputs)[0] == "failed" or "failed" in doc["notes"]
    # Stance time is about pi sqrt(M / k): the spring's log-range (factor 20) dwarfs the mass's (factor 4).
    stance = outputs["stance_time_s"]
    assert set(stance["spring_k_n_per_m"]) == {"S1", "S1_conf", "ST", "ST_conf"}
    assert stance["spring_k_n_per_m"]["ST"] > stance["body_mass_kg"]["ST"]
    assert "margin_peak_actuator_force_n" in outputs  # a rated limit: its margin is not its column shifted
    assert "margin_stance_time_s" not in outputs


def test_analyse_refuses_the_other_method(run_dir):
    r = cli.invoke(app, ["analyse", str(run_dir), "--sensitivity", "morris"])
    assert r.exit_code == 2 and "sampling: morris" in r.stderr and "Traceback" not in r.output


def test_export_to_optuna_reads_back(run_dir, tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    r = cli.invoke(app, ["export", str(run_dir), "--optuna", storage, "--study", "tiny"])
    assert r.exit_code == 0, r.output
    study = optuna.load_study(study_name="tiny", storage=storage)
    trials = study.get_trials(deepcopy=False)
    assert len(trials) == 128
    assert set(trials[0].params) == {"body_mass_kg", "spring_k_n_per_m"}
    assert trials[0].distributions["spring_k_n_per_m"].log
    again = cli.invoke(app, ["export", str(run_dir), "--optuna", storage, "--study", "tiny"])
    assert again.exit_code == 2 and "already exists" in again.stderr
    journal = tmp_path / "study.log"  # a path, not a URL: Optuna's journal file
    assert cli.invoke(app, ["export", str(run_dir), "--optuna", str(journal)]).exit_code == 0
    backend = optuna.storages.journal.JournalFileBackend(str(journal))
    study = optuna.load_study(study_name="saltelli-tiny", storage=optuna.storages.JournalStorage(backend))
    assert len(study.trials) == 128


def test_report_says_what_matters(run_dir):
    r = cli.invoke(app, ["report", str(run_dir)])
    assert r.exit_code == 0, r.output
    md = (run_dir / "_report" / "report.md").read_text()
    assert "## What matters" in md and "what-matters.png" in md
