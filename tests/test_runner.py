"""The runner with a fake engine: the run folder, the manifest, resume after SIGINT/SIGKILL, determinism."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from fake_engine import FakeEngine

from mjx_model import params
from mjx_model.metrics import METRIC_NAMES
from mjx_model.params import Design
from results import dataset
from results.dataset import RunFolderError
from sweep import config, progress, runner

TESTS = Path(__file__).resolve().parent

CONFIG = """\
name: fake
duration_s: 0.3
chunk_size: {chunk_size}
design:
  actuator: CARE33H
  body_mass_kg: {{values: [4.0, 5.5]}}
  base_radius_m: {{values: [0.1, 0.12, 0.18, 0.2, 0.22]}}
constraints:
  stance_time_s: {{min: 0.1}}
  energy_margin_j: {{min: 0.0}}
  peak_actuator_force_n: {{max: rated}}
objectives:
  - minimise: total_mass_kg
"""
N_VARIANTS = 10


@pytest.fixture
def cfg_path(tmp_path) -> Path:
    p = tmp_path / "fake.yaml"
    p.write_text(CONFIG.format(chunk_size=4))
    return p


@pytest.fixture
def cfg(cfg_path):
    return config.load(cfg_path)


@pytest.fixture
def reference(cfg, tmp_path) -> pd.DataFrame:
    """The rows of an uninterrupted run."""
    runner.run(cfg, output=tmp_path / "reference", engine=FakeEngine())
    return dataset.read_run(tmp_path / "reference")


def test_run_writes_a_folder_plain_pandas_reads(cfg, tmp_path):
    engine = FakeEngine()
    result = runner.run(cfg, output=tmp_path / "run", engine=engine)
    assert engine.calls == [4, 4, 4]  # every chunk padded to one shape
    assert sorted(p.name for p in (tmp_path / "run" / "data").iterdir()) == [
        "chunk-00000.parquet",
        "chunk-00001.parquet",
        "chunk-00002.parquet",
    ]
    df = pd.read_parquet(tmp_path / "run")  # the folder itself, as the issue asks
    assert len(df) == N_VARIANTS  # padding dropped
    assert sorted(df["variant"]) == list(range(N_VARIANTS))
    assert df.groupby("chunk")["variant"].count().tolist() == [4, 4, 2]
    assert (result.chunks_run, result.chunks_skipped) == (3, 0)


def test_columns(cfg, tmp_path):
    runner.run(cfg, output=tmp_path / "run", engine=FakeEngine())
    df = dataset.read_run(tmp_path / "run")
    derived = list(params.derived(Design()))
    margins = ["margin_stance_time_s", "margin_energy_margin_j", "margin_peak_actuator_force_n"]
    assert list(df.columns) == (
        [
            "variant",
            "chunk",
            "actuator",
            *Design.field_names(),
            *METRIC_NAMES,
            *derived,
            "timestep_s",
            "stiffest_mode_dt_ratio",
            "timestep_too_coarse",
            *margins,
            "feasible",
        ]
    )
    assert set(df["status"]) == {"ok", "fell"} and set(df["actuator"]) == {"CARE33H"}
    assert df["feasible"].dtype == bool
    # Each row's derived columns come from that row's own design.
    assert df["stance_time_thesis_s"].tolist() == pytest.approx(
        params.stance_time_thesis_s(Design.from_columns({c: df[c] for c in Design.field_names()})).tolist()
    )
    # Rows are in variant order: body mass is the slow axis, base radius the fast one.
    assert df["body_mass_kg"].tolist() == [4.0] * 5 + [5.5] * 5
    assert df["base_radius_m"].tolist() == [0.1, 0.12, 0.18, 0.2, 0.22] * 2


def test_manifest(cfg, tmp_path):
    runner.run(cfg, output=tmp_path / "run", engine=FakeEngine())
    m = dataset.read_manifest(tmp_path / "run")
    assert m["schema_version"] == dataset.SCHEMA_VERSION and m["status"] == "finished"
    assert m["config_hash"] == cfg.config_hash() and m["config"] == cfg.as_dict()
    assert m["engine"] == "mjx" and m["engine_options"]["duration_s"] == 0.3
    assert (m["n_variants"], m["chunk_size"], m["n_chunks"]) == (N_VARIANTS, 4, 3)
    assert [m["chunks"][str(i)]["rows"] for i in range(3)] == [4, 4, 2]
    assert all(c["status"] == "done" and c["wall_s"] >= c["engine_s"] for c in m["chunks"].values())
    assert m["versions"]["numpy"] and m["platform"]["python"] and m["started_utc"] <= m["finished_utc"]


def test_same_config_same_rows(cfg, tmp_path, reference):
    runner.run(cfg, output=tmp_path / "again", engine=FakeEngine())
    pd.testing.assert_frame_equal(dataset.read_run(tmp_path / "again"), reference)


def test_a_finished_folder_needs_resume_or_overwrite(cfg, tmp_path):
    runner.run(cfg, output=tmp_path / "run", engine=FakeEngine())
    with pytest.raises(RunFolderError, match="already holds a run"):
        runner.run(cfg, output=tmp_path / "run", engine=FakeEngine())
    engine = FakeEngine()
    assert runner.run(cfg, output=tmp_path / "run", resume=True, engine=engine).chunks_run == 0
    assert engine.calls == []
    assert runner.run(cfg, output=tmp_path / "run", overwrite=True, engine=engine).chunks_run == 3


def test_resume_refuses_another_config(cfg, tmp_path):
    runner.run(cfg, output=tmp_path / "run", engine=FakeEngine())
    other = config.parse(CONFIG.format(chunk_size=4).replace("4.0, 5.5", "4.0, 6.0"), "other.yaml")
    with pytest.raises(RunFolderError, match="different config"):
        runner.run(other, output=tmp_path / "run", resume=True, engine=FakeEngine())


def test_resume_runs_only_missing_chunks(cfg, tmp_path, reference):
    out = tmp_path / "run"
    runner.run(cfg, output=out, engine=FakeEngine())
    dataset.chunk_path(out, 1).unlink()  # as if the run had died before chunk 1 was renamed into place
    engine = FakeEngine()
    result = runner.run(cfg, output=out, resume=True, engine=engine)
    assert engine.calls == [4] and (result.chunks_run, result.chunks_skipped) == (1, 2)
    pd.testing.assert_frame_equal(dataset.read_run(out), reference)


def test_keyboard_interrupt_leaves_whole_chunks_then_resume_completes(cfg, tmp_path, reference):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        runner.run(cfg, output=out, engine=FakeEngine(interrupt_on_call=2))
    assert sorted(dataset.finished_chunks(out)) == [0, 1]
    assert not [p for p in out.rglob(".*")]  # no temporary files
    assert dataset.read_manifest(out)["status"] == "interrupted"
    runner.run(cfg, output=out, resume=True, engine=FakeEngine())
    pd.testing.assert_frame_equal(dataset.read_run(out), reference)
    m = dataset.read_manifest(out)
    assert [s["status"] for s in m["sessions"]] == ["interrupted", "finished"]


SCRIPT = """
import signal, sys
sys.path.insert(0, {tests!r})
from fake_engine import FakeEngine
from sweep import config, runner
signal.signal(signal.SIGINT, signal.default_int_handler)
runner.run(config.load({cfg!r}), output={out!r}, engine=FakeEngine(delay_s=0.4))
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_killed_process_then_resume_gives_the_uninterrupted_rows(sig, tmp_path, reference):
    cfg_path = tmp_path / "small-chunks.yaml"
    cfg_path.write_text(CONFIG.format(chunk_size=2))  # 5 chunks of 0.4 s
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT.format(tests=str(TESTS), cfg=str(cfg_path), out=str(out))],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 120
    while len(dataset.finished_chunks(out)) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0, err.decode()[-2000:]
    written = dataset.finished_chunks(out)
    assert 2 <= len(written) < 5 and all(n == 2 for n in written.values())  # whole chunks only
    status = json.loads((out / dataset.MANIFEST_NAME).read_text())["status"]
    assert status == ("interrupted" if sig == signal.SIGINT else "running")
    cfg = config.load(cfg_path)
    engine = FakeEngine()
    runner.run(cfg, output=out, resume=True, engine=engine)
    assert len(engine.calls) == 5 - len(written)
    assert not [p for p in out.rglob(".*")]
    # chunk_size differs from the reference run's, so compare the rows without the chunk number.
    got = dataset.read_run(out)
    pd.testing.assert_frame_equal(got.drop(columns="chunk"), reference.drop(columns="chunk"))


def test_plain_progress_lines(cfg, tmp_path):
    stream = io.StringIO()
    runner.run(cfg, output=tmp_path / "run", engine=FakeEngine(), progress=progress.for_stream(stream))
    lines = stream.getvalue().splitlines()
    assert lines[0] == "variants 0/10"
    assert lines[1] == "variants 0/10: simulating the first chunk"  # a real engine says "compiling"
    assert lines[-1].startswith("variants 10/10, ") and "variants/s, ETA" in lines[-1]
    assert len(lines) == 5


def test_plain_progress_repeats_the_phase_with_its_elapsed_time():
    stream = io.StringIO()
    p = progress.PlainProgress(stream, tick_s=0.05)
    p.start(8, 0)
    p.phase("compiling")
    time.sleep(0.3)
    p.advance(4)
    p.stop()
    lines = stream.getvalue().splitlines()
    assert lines[:2] == ["variants 0/8", "variants 0/8: compiling"]
    ticks = [line for line in lines if line.startswith("variants 0/8: compiling (")]
    assert ticks and all(line.endswith(" s)") for line in ticks)
    assert lines[-1].startswith("variants 4/8, ")  # the ticks stop when the chunk finishes


def test_leftover_temporary_file_is_ignored_by_pandas_and_removed_on_resume(cfg, tmp_path, reference):
    out = tmp_path / "run"
    runner.run(cfg, output=out, engine=FakeEngine())
    dataset.chunk_path(out, 2).unlink()
    junk = out / "data" / ".chunk-00002.parquet.abc123.tmp"  # as a SIGKILL mid-write leaves it
    junk.write_bytes(b"half a parquet file")
    assert len(pd.read_parquet(out)) == 8  # the manifest and the temporary file are skipped
    runner.run(cfg, output=out, resume=True, engine=FakeEngine())
    assert not junk.exists()
    pd.testing.assert_frame_equal(dataset.read_run(out), reference)
