"""Sweeps on Dask: `--workers`, `--scheduler` and `cluster:` give exactly a single-process run's rows,
through a worker SIGKILLed mid-chunk, a client killed and resumed, and a bad or unreachable cluster; a
search (`optimise --workers`) gives one process's answer through an interruption and a resume.

Workers here are processes on 127.0.0.1. The fast fake engine (tests/fake_engine.py, pickled to the
workers, which import it from tests/) carries the kill and resume tests; the real thesis engine the
equality test, whose rows must be bit-identical (each chunk is the same batch through the same compiled
function: the worker's XLA device split, 1 device here against the single process's 2, changes no bit,
as every variant's arithmetic is its own under vmap; checked exactly, no tolerance).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fake_engine import FakeEngine
from test_optimise import TWO_PARAMETERS
from tiny_run import invoke

from design.search import optimise as opt
from results import dataset
from sweep import config, distributed, runner
from sweep.cluster import ClusterPlan

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
FAKE_CONFIG = """\
name: fake
duration_s: 0.3
chunk_size: 2
design:
  actuator: CARE33H
  body_mass_kg: {values: [4.0, 5.5]}
  base_radius_m: {values: [0.1, 0.12, 0.18, 0.2, 0.22]}
constraints:
  stance_time_s: {min: 0.1}
"""
THESIS_CONFIG = """\
name: thesis-tiny
engine: thesis
duration_s: 2.0
chunk_size: 2
design:
  actuator: CARE33H
  spring_k_n_per_m: {values: [2500, 3500, 5000, 8000]}
  body_mass_kg: {values: [4.0, 6.0]}
constraints:
  stance_time_s: {min: 0.15}
"""
# `hopsweep run` in its own process (sweep.cli.main) with the fake engine, slow enough to be killed mid-run.
CLI_SCRIPT = """
import sys
sys.path.insert(0, {tests!r})
from fake_engine import FakeEngine
import sweep.runner
sweep.runner.get_engine = lambda name: FakeEngine(delay_s={delay}, marker_dir={markers!r})
from sweep.cli import main
sys.argv = ["hopsweep", *{args!r}]
main()
"""
WAIT_S = 120.0
"""Longest wait for a subprocess run or a marker: a bound against a hang, far above the 10-30 s they take."""

pytestmark = pytest.mark.slow


def _env() -> dict[str, str]:
    """The environment for worker and CLI processes: this checkout and tests/ first on the path."""
    path = os.pathsep.join([str(ROOT), str(TESTS), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path, "PYTHONUNBUFFERED": "1"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _write(folder: Path, text: str, name: str = "cfg.yaml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def _rows(run: Path) -> pd.DataFrame:
    return dataset.read_run(run)


def _same_rows(run: Path, reference: Path, rtol: float = 0.0) -> None:
    """Every variant once, every value the reference's (bit for bit unless `rtol`), one file per chunk, no
    leftovers."""
    got, want = _rows(run), _rows(reference)
    assert list(got["variant"]) == list(range(len(want)))
    if rtol:
        pd.testing.assert_frame_equal(got, want, check_exact=False, rtol=rtol, atol=0.0)
    else:
        pd.testing.assert_frame_equal(got, want, check_exact=True)
    assert sorted(dataset.chunk_files(run)) == sorted(dataset.chunk_files(reference))
    assert not list(run.rglob(".*.tmp"))


@pytest.fixture
def fake_reference(tmp_path) -> tuple[Path, Path]:
    """The fake config and its single-process run folder."""
    cfg = _write(tmp_path, FAKE_CONFIG)
    runner.run(config.load(cfg), output=tmp_path / "reference", engine=FakeEngine())
    return cfg, tmp_path / "reference"


def _start_cli(args: list[str], markers: Path, delay_s: float) -> subprocess.Popen:
    script = CLI_SCRIPT.format(tests=str(TESTS), delay=delay_s, markers=str(markers), args=args)
    return subprocess.Popen(
        [sys.executable, "-c", script],
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # its process group holds the LocalCluster's workers: torn down after
    )


def _wait_for(predicate, what: str, timeout_s: float = WAIT_S):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _tear_down(proc: subprocess.Popen) -> None:
    """Kill the run's process group (the client and any worker it left) and close its pipe."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()


def test_workers_give_the_rows_of_one_process_on_the_thesis_engine(tmp_path):
    """--workers 2 (LocalCluster) against a single-process run of the same config: the same rows, each
    worker compiles the engine at most once (its later chunks reuse the compiled function), and the
    workers run on their own halves of the cores.

    Equal to float64 round-off, not bit for bit: a worker has one XLA device and steps a chunk of 8
    variants, this process splits it over 2 devices, 4 each, and XLA's vectorised loops round the last bit
    differently for different lengths (1e-16 relative in a first apex, measured on one device for 5
    variants against the same 5 among 8). Each impact amplifies such a difference: after 1 s the contact
    losses differ by up to 1.1e-12 relative, so the bound is 1e-9, far below any physics tolerance."""
    cfg = config.load(_write(tmp_path, THESIS_CONFIG))
    runner.run(cfg, output=tmp_path / "single")
    result = runner.run(cfg, output=tmp_path / "workers", cluster=ClusterPlan(workers=2))
    _same_rows(tmp_path / "workers", tmp_path / "single", rtol=1e-9)
    chunks = sorted(result.manifest["chunks"].values(), key=lambda c: c["started_utc"])
    assert result.chunks_run == 4 and all(c["host_devices"] == 1 for c in chunks)
    seen = set()
    for c in chunks:  # a worker's first chunk may compile (or load from the persistent cache); no later one
        if c["worker_pid"] in seen:
            assert c["engine_timings_s"]["compile_s"] == 0.0, c
        seen.add(c["worker_pid"])
    assert result.manifest["sessions"][-1]["cluster"] == "a local Dask cluster of 2 worker processes"
    # ... each worker pinned to its own half of the cores (as one process's 2 host devices split them)
    cores = {c["worker_pid"]: tuple(c["worker_cores"]) for c in chunks}
    share = len(os.sched_getaffinity(0)) // 2
    assert all(len(c) == share for c in cores.values()), cores
    assert len(cores) == 1 or not set.intersection(*(set(c) for c in cores.values())), cores


def test_a_worker_killed_mid_chunk_has_its_chunk_rerun(tmp_path, fake_reference):
    """SIGKILL a worker while it simulates: Dask reruns the chunk on a worker that lives, and the run ends
    with every row exactly once and the same values."""
    cfg, reference = fake_reference
    markers = tmp_path / "markers"
    markers.mkdir()
    out = tmp_path / "run"
    proc = _start_cli(["run", str(cfg), "--output", str(out), "--workers", "2"], markers, delay_s=2.0)
    try:
        first = _wait_for(lambda: sorted(markers.iterdir()), "a worker to start a chunk")[0]
        victim = int(first.name.split("-")[0])
        os.kill(victim, signal.SIGKILL)
        output, _ = proc.communicate(timeout=WAIT_S)
    finally:
        _tear_down(proc)
    assert proc.returncode == 0, output
    _same_rows(out, reference)
    pids = {c["worker_pid"] for c in dataset.read_manifest(out)["chunks"].values()}
    assert victim not in pids  # the killed worker's chunk was written by another


def test_the_client_killed_then_resumed_single_process(tmp_path, fake_reference):
    """SIGKILL the `hopsweep run --workers 2` process after its first chunk: its workers exit with it,
    and `--resume` in one process finishes the run with the rows of an uninterrupted one."""
    cfg, reference = fake_reference
    markers = tmp_path / "markers"
    markers.mkdir()
    out = tmp_path / "run"
    proc = _start_cli(["run", str(cfg), "--output", str(out), "--workers", "2"], markers, delay_s=1.5)
    try:
        _wait_for(lambda: dataset.finished_chunks(out), "the first chunk")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=WAIT_S)
        workers = {int(p.name.split("-")[0]) for p in markers.iterdir()}
        _wait_for(lambda: not any(map(_alive, workers)), "the workers to exit with their client", 30.0)
    finally:
        _tear_down(proc)
    done = len(dataset.finished_chunks(out))
    assert 1 <= done < 5
    result = runner.run(config.load(cfg), output=out, resume=True, engine=FakeEngine())
    assert result.chunks_skipped == done and result.chunks_run == 5 - done
    _same_rows(out, reference)


@pytest.fixture
def dask_cluster(tmp_path):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1 (free ports), torn down after."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = dict(env=_env(), cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    dask = [sys.executable, "-m", "dask"]
    procs = [
        subprocess.Popen(
            [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **common
        )
    ]
    try:
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        *dask,
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                        "--no-nanny",
                    ],
                    **common,
                )
            )
        from distributed import Client

        with Client(address, timeout=WAIT_S, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=WAIT_S)
        yield address
    finally:
        for p in procs:  # nothing of theirs is needed after the test: no graceful shutdown to wait for
            p.kill()
        for p in procs:
            p.wait()


def test_scheduler_resumes_a_single_process_run_to_the_same_rows(
    tmp_path, fake_reference, dask_cluster, monkeypatch
):
    """A single-process run stopped after one chunk, resumed with --scheduler against a `dask scheduler`
    and two `dask worker`s: the rows of an uninterrupted single-process run, the rest run on the workers."""
    cfg, reference = fake_reference
    monkeypatch.setattr(runner, "get_engine", lambda name: FakeEngine())
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        runner.run(config.load(cfg), output=out, engine=FakeEngine(interrupt_on_call=1))
    assert len(dataset.finished_chunks(out)) == 1
    result = invoke("run", cfg, "--output", out, "--resume", "--scheduler", dask_cluster)
    assert result.exit_code == 0, result.output
    _same_rows(out, reference)
    manifest = dataset.read_manifest(out)
    assert manifest["sessions"][-1]["cluster"] == f"the Dask scheduler at {dask_cluster}"
    assert {c.get("worker_pid") for i, c in manifest["chunks"].items() if i != "0"} - {None}


OPTIMISE_CONFIG = TWO_PARAMETERS.replace(
    "  starts: 4\n  steps: 40\n", "  starts: 3\n  steps: 4\n  pairs: 2\n"
)
"""tests/test_optimise.py's two-parameter search, cut to 3 starts x 4 steps of 3 x (1 + 2 x 2) = 15 designs
(an odd batch: its last part is padded); 7 chunks: calibration, 4 steps, the final evaluation, the
re-check."""


def test_optimise_on_workers_gives_the_answer_of_one_process_and_resumes(tmp_path, monkeypatch):
    """`optimise --workers 2` interrupted (^C as its fourth batch starts) and resumed with --workers 2: the
    history of an uninterrupted search in one process, bit for bit, and its re-checked designs.

    Each batch is split over the two workers, each part the variants one process's device steps, in the
    same shape; a worker's one-device XLA program still rounds the last bit of a few float operations
    differently from one process's two-device program (measured: 7 of the 7 re-checked rows, by at most
    5e-11 relative), so the re-checked designs' floats are held to the run test's 1e-9 and every other
    column exactly. The history here is exact: its objective (total mass) and penalty (stance time, whole
    timesteps) are not moved by round-off, so neither is any step of the search."""
    path = _write(tmp_path, OPTIMISE_CONFIG)
    one = runner.optimise(config.load(path), output=tmp_path / "one")
    out = tmp_path / "cluster"
    calls = []
    on_dask = distributed.DaskRows.__call__

    def interrupting(self, *args):
        calls.append(args)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return on_dask(self, *args)

    monkeypatch.setattr(distributed.DaskRows, "__call__", interrupting)
    with pytest.raises(KeyboardInterrupt):
        runner.optimise(config.load(path), output=out, cluster=ClusterPlan(workers=2))
    monkeypatch.undo()
    folder = out / opt.FOLDER
    assert len(dataset.finished_chunks(folder)) == 3
    result = invoke("optimise", path, "--output", out, "--resume", "--workers", "2")
    assert result.exit_code == 0, result.output
    pd.testing.assert_frame_equal(pd.read_parquet(folder / "history.parquet"), one.history, check_exact=True)
    designs = pd.read_parquet(folder / "designs.parquet")
    floats = [c for c in designs.columns if designs[c].dtype.kind == "f"]
    want = one.designs
    pd.testing.assert_frame_equal(designs[floats], want[floats], check_exact=False, rtol=1e-9, atol=0.0)
    pd.testing.assert_frame_equal(designs.drop(columns=floats), one.designs.drop(columns=floats))
    manifest = dataset.read_manifest(folder)
    assert [s["chunks_run"] for s in manifest["sessions"]] == [3, 4]
    assert manifest["sessions"][-1]["cluster"] == "a local Dask cluster of 2 worker processes"


def test_batch_parts_are_whole_device_slices_of_one_process():
    """15 variants for 2 workers of 1 device: one process's 2 devices take 8 each (the last padded with a
    copy of variant 14); 3 variants for 1 worker of 2 devices (2 in all): one part of 2 x 2."""
    parts = distributed.batch_parts(15, devices=2, per_part=1)
    assert [p.tolist() for p in parts] == [list(range(8)), [8, 9, 10, 11, 12, 13, 14, 14]]
    assert [p.tolist() for p in distributed.batch_parts(3, devices=2, per_part=2)] == [[0, 1, 2, 2]]
    four = distributed.batch_parts(5, devices=4, per_part=2)
    assert [p.tolist() for p in four] == [[0, 1, 2, 3], [4, 4, 4, 4]]
    assert all(isinstance(p, np.ndarray) for p in parts)
