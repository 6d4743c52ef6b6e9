"""A small real sweep for the analysis and report tests, built once per process, and broken copies of it.

Eight variants (4 spring stiffnesses x 2 body masses), 1.5 s each, on the native engine (no compile: a
few seconds), with constraints that some designs meet and some do not. 1.5 s gives every design 3 or 4
hops, the results.constraints.MIN_HOPS the metrics need (at 0.8 s they made 1 or 2, now too_few_hops).
"""

from __future__ import annotations

import functools
import json
import shutil
from pathlib import Path

from typer.testing import CliRunner

from results import dataset
from sweep import assemble, config, runner
from sweep.cli import app

CONFIG = """\
name: tiny
mode: vertical
engine: native
duration_s: 1.5
timestep_s: 0.0005
chunk_size: 4
design:
  spring_k_n_per_m: {values: [2500, 3500, 5000, 8000]}
  body_mass_kg: {values: [4.0, 6.0]}
  actuator: CARE33H
  drop_height_m: 0.05
controller:
  kind: ramp
constraints:
  stance_time_s: {min: 0.15}
  energy_margin_j: {min: 0.0}
  peak_actuator_force_n: {max: rated}
objectives:
  - minimise: total_mass_kg
  - maximise: energy_margin_j
"""
K_VALUES = (2500.0, 3500.0, 5000.0, 8000.0)
MASS_VALUES = (4.0, 6.0)


@functools.cache
def build(base: Path) -> Path:
    """Write the config under `base` and run it; returns the run folder (once per process and base)."""
    (base / "tiny.yaml").write_text(CONFIG)
    cfg = config.load(base / "tiny.yaml")
    return runner.run(cfg, output=base / "tiny-run").output


def settings(run: Path):
    """The report settings of a run folder, as `hopsweep report` takes them (its stored config re-parsed)."""
    return assemble.report_settings(assemble.stored_config(dataset.read_manifest(run), run))


def invoke(*args: str):
    """Run `hopsweep ARGS` in-process; the result has exit_code, stdout and stderr apart."""
    return CliRunner().invoke(app, [str(a) for a in args])


def _manifest_only(good: Path, bad: Path) -> None:
    bad.mkdir()
    shutil.copy(good / dataset.MANIFEST_NAME, bad / dataset.MANIFEST_NAME)


def _data_only(good: Path, bad: Path) -> None:
    bad.mkdir()
    shutil.copytree(good / dataset.DATA_DIR, bad / dataset.DATA_DIR)


def _corrupt_chunk(good: Path, bad: Path) -> None:
    shutil.copytree(good, bad)
    chunk = dataset.chunk_path(bad, 1)
    chunk.write_bytes(chunk.read_bytes()[: chunk.stat().st_size // 2])  # a torn write


def _bad_json(good: Path, bad: Path) -> None:
    shutil.copytree(good, bad)
    (bad / dataset.MANIFEST_NAME).write_text('{"schema_version": 1, "config": ')


def _old_schema(good: Path, bad: Path) -> None:
    shutil.copytree(good, bad)
    m = json.loads((bad / dataset.MANIFEST_NAME).read_text())
    m["schema_version"] = dataset.SCHEMA_VERSION - 1
    (bad / dataset.MANIFEST_NAME).write_text(json.dumps(m))


BROKEN = {
    "missing": (lambda good, bad: None, "does not exist"),
    "empty": (lambda good, bad: bad.mkdir(), "is not a run folder"),
    "manifest_without_data": (_manifest_only, "has a manifest but no data"),
    "data_without_manifest": (_data_only, f"has data but no {dataset.MANIFEST_NAME}"),
    "corrupt_parquet": (_corrupt_chunk, "cannot be read as parquet"),
    "corrupt_manifest": (_bad_json, "is not valid JSON"),
    "older_schema": (_old_schema, "schema_version"),
}
"""Case name -> (make the broken folder from the good one, a phrase the error message must contain)."""


def broken(case: str, good: Path, where: Path) -> tuple[Path, str]:
    """A broken run folder for `case` under `where`, and the phrase its error must contain."""
    make, phrase = BROKEN[case]
    bad = where / f"broken-{case}"
    make(good, bad)
    return bad, phrase
