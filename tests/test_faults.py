"""Faults injected into real runs: a file-size limit (EFBIG, as a full disk would be) while a chunk or the
summary's `_search/feasible.parquet` is written, and an OS error while a report is written. Each ends in
one message naming the file and exit 1, loses no finished chunk, and the command it names completes the
work with the rows of a run that met no fault."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from fake_engine import FakeEngine
from typer.testing import CliRunner

from results import dataset
from sweep import config, runner
from sweep.cli import app

TESTS = Path(__file__).resolve().parent
CONFIG = """\
name: fake
engine: native
duration_s: 0.3
chunk_size: 1
step_check: false  # the reference's _search/ files are written without one (tests/test_step_check.py)
design:
  actuator: CARE33H
  body_mass_kg: {values: [4.0, 5.5]}
  base_radius_m: {values: [0.1, 0.12, 0.18, 0.2, 0.22]}
constraints:
  stance_time_s: {min: 0.1}
  energy_margin_j: {min: 0.0}
objectives:
  - minimise: total_mass_kg
"""
# `hopsweep run` itself (sweep.cli.main) on the fake engine, in a process of its own whose files may not
# grow past {limit} bytes: past it a write fails with EFBIG (SIGXFSZ ignored, as Python does by default, so
# the write fails instead of the process dying).
CLI_SCRIPT = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
sys.path.insert(0, {tests!r})
from fake_engine import FakeEngine
import sweep.runner
sweep.runner.get_engine = lambda name: FakeEngine()
from sweep.cli import main
sys.argv = ["hopsweep", *{args!r}]
main()
"""


@pytest.fixture(autouse=True)
def fake_engine(monkeypatch):
    """Every in-process CLI run uses the fake engine."""
    monkeypatch.setattr(runner, "get_engine", lambda name: FakeEngine())


@pytest.fixture
def cfg_path(tmp_path) -> Path:
    p = tmp_path / "fake.yaml"
    p.write_text(CONFIG)
    return p


@pytest.fixture
def reference(cfg_path, tmp_path) -> Path:
    """The run without a fault: its rows and `_search/` files are what every resumed run must match."""
    from results import constraints as cons
    from results import search_files

    out = tmp_path / "reference"
    cfg = config.load(cfg_path)
    runner.run(cfg, output=out, engine=FakeEngine())
    df = dataset.read_run(out)
    search_files.write(
        out, df, cfg.objective_list(), cons.summarise(df, cfg.constraint_list(), cfg.objective_list())
    )
    return out


@pytest.mark.parametrize(
    ("limit_bytes", "failing", "kept"),
    [
        # A chunk of one row is 34-35 kB and the manifest of ten chunks 8 kB, so at 50 kB every chunk is
        # written; the feasible set (8 of the 10 rows) is 68 kB and is the first file past the limit.
        (50_000, "_search/feasible.parquet", 10),
        # At 20 kB the manifest (2 kB at the start) is written and the first chunk is not.
        (20_000, "data/chunk-00000.parquet", 0),
    ],
    ids=["summary", "first_chunk"],
)
def test_a_file_size_limit_is_one_message_exit_1_and_resume_completes(
    cfg_path, tmp_path, reference, limit_bytes, failing, kept
):
    out = tmp_path / "limited"
    args = ["run", str(cfg_path), "--output", str(out)]
    code = CLI_SCRIPT.format(tests=str(TESTS), args=args, limit=limit_bytes)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    message = proc.stderr[proc.stderr.index("error: ") :]  # after the progress lines
    efbig = f"{os.strerror(errno.EFBIG)} ({out / failing}) [OSError, errno {errno.EFBIG}]"
    assert message.startswith(f"error: the run stopped: {efbig}\n"), message
    assert f"\n  {kept} finished chunk{' is' if kept == 1 else 's are'} kept in {out}\n" in message
    assert f"`hopsweep run {cfg_path} --resume --output {out}` finishes the run" in message
    assert sorted(dataset.finished_chunks(out)) == list(range(kept))
    assert not list(out.rglob(".*.tmp"))  # no temporary file of the failed write is left
    r = CliRunner().invoke(app, [*args, "--resume"])
    assert r.exit_code == 0, r.output
    pd.testing.assert_frame_equal(dataset.read_run(out), dataset.read_run(reference))
    for name in ("feasible", "pareto", "best"):
        pd.testing.assert_frame_equal(
            pd.read_parquet(out / "_search" / f"{name}.parquet"),
            pd.read_parquet(reference / "_search" / f"{name}.parquet"),
        )


@pytest.mark.slow
def test_an_os_error_while_the_report_is_written_is_one_message_exit_1(tmp_path, reference, monkeypatch):
    write_bytes = dataset.write_bytes

    def full(path, data):
        if Path(path).name == "report.md":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return write_bytes(path, data)

    monkeypatch.setattr(dataset, "write_bytes", full)
    r = CliRunner().invoke(app, ["report", str(reference)])
    assert r.exit_code == 1, r.output
    assert "Traceback" not in r.output
    lines = r.stderr.strip().splitlines()
    assert lines[0] == (
        f"error: the report stopped: {os.strerror(errno.ENOSPC)} ({reference / '_report' / 'report.md'}) "
        f"[OSError, errno {errno.ENOSPC}]"
    )
    assert lines[-1].endswith(f"`hopsweep report {reference}` writes it again")
    assert not (reference / "_report" / "report.md").exists()
    assert not list((reference / "_report").rglob(".*.tmp"))
    monkeypatch.setattr(dataset, "write_bytes", write_bytes)
    r = CliRunner().invoke(app, ["report", str(reference)])
    assert r.exit_code == 0, r.output
    assert (reference / "_report" / "report.md").exists()


@pytest.mark.slow
def test_the_scheduler_killed_mid_run_is_one_message_and_a_local_resume_gives_the_same_rows(tmp_path):
    """SIGKILL the `dask scheduler` of `hopsweep run --scheduler` after its first chunk: the client exits 1
    with one message naming the chunks in flight that were lost, the finished chunks kept and the resume
    command; `--resume` in one process then gives exactly the rows of a run that met no fault."""
    from test_distributed import FAKE_CONFIG, WAIT_S, _env, _free_port, _same_rows, _start_cli, _tear_down

    from sweep.cluster import spans

    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(FAKE_CONFIG)
    runner.run(config.load(cfg), output=tmp_path / "reference", engine=FakeEngine())
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = dict(env=_env(), cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    dask = [sys.executable, "-m", "dask"]
    scheduler = subprocess.Popen(
        [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **common
    )
    worker = subprocess.Popen(
        [*dask, "worker", address, "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"], **common
    )
    markers, out = tmp_path / "markers", tmp_path / "run"
    markers.mkdir()
    proc = None
    try:
        args = ["run", str(cfg), "--output", str(out), "--scheduler", address]
        proc = _start_cli(args, markers, delay_s=1.5)
        deadline = time.monotonic() + WAIT_S
        while not dataset.finished_chunks(out) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert dataset.finished_chunks(out), "no chunk was written"
        worker.kill()  # the whole cluster dies: first its worker (so no chunk is written after), then
        worker.wait()  # its scheduler
        scheduler.kill()
        output, _ = proc.communicate(timeout=WAIT_S)
    finally:
        for p in (scheduler, worker):
            p.kill()
            p.wait()
        if proc is not None:
            _tear_down(proc)
    assert proc.returncode == 1, output
    assert "Traceback" not in output
    message = output[output.index("error: ") :]
    lines = message.strip().splitlines()
    assert lines[0].startswith(
        "error: the run stopped: the cluster's scheduler went away mid-run "
        f"(the Dask scheduler at {address}): "
    ), message
    done = len(dataset.finished_chunks(out))
    lost = sorted(set(range(5)) - set(dataset.finished_chunks(out)))
    were = "s " + spans(lost) + " were" if len(lost) > 1 else f" {lost[0]} was"
    assert lines[0].endswith(f"chunk{were} not finished"), lines[0]
    assert 1 <= done < 5
    assert f"  {done} finished chunk{' is' if done == 1 else 's are'} kept in {out}" in lines
    assert lines[-1] == (
        f"  `hopsweep run {cfg} --resume --output {out}` finishes the run here (or add --scheduler ADDRESS "
        "or --workers N for a new cluster)"
    )
    assert dataset.read_manifest(out)["status"] == "failed"
    result = runner.run(config.load(cfg), output=out, resume=True, engine=FakeEngine())
    assert result.chunks_skipped == done and result.chunks_run == 5 - done
    _same_rows(out, tmp_path / "reference")
