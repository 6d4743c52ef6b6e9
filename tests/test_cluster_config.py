"""The `cluster:` section and the --workers / --scheduler flags (issue 13): bad input exits 2 naming the key
and its line, the flag wins over the file, the section is outside the config hash (so a run resumes on
another cluster), a Slurm section becomes the job script dask-jobqueue would submit, and an unreachable
scheduler is reported within its stated timeout instead of hanging."""

from __future__ import annotations

import dataclasses
import re
import socket
import time

import pytest
from fake_engine import FakeEngine
from tiny_run import invoke

from sweep import cluster, config, runner

BASE = """\
name: fake
duration_s: 0.3
chunk_size: 2
design:
  actuator: CARE33H
  body_mass_kg: {values: [4.0, 5.5]}
"""
BAD = {
    "zero_workers": ("workers: 0", "cluster.workers: Input should be greater than or equal to 1"),
    "both": ("workers: 2\n  scheduler: tcp://127.0.0.1:8786", "workers and scheduler both given"),
    "unknown_key": ("nodes: 4", "cluster.nodes: unknown key"),
    "kind": ("kind: kubernetes", "cluster.kind: Input should be 'local', 'slurm'"),
    "slurm_without_memory": ("kind: slurm\n  cores: 4", "kind: slurm needs memory"),
    "memory": ("kind: slurm\n  cores: 4\n  memory: lots", "cluster.memory: 'lots' is not an amount"),
    "walltime": (
        "kind: slurm\n  cores: 4\n  memory: 8GB\n  walltime: 2h",
        "cluster.walltime: '2h' is not a time",
    ),
    "address": (
        "scheduler: not an address",
        "cluster.scheduler: 'not an address' is not a scheduler address",
    ),
    "batch_key_on_local": ("workers: 2\n  cores: 4", "cores is for a batch queue"),
    "workers_on_slurm": ("kind: slurm\n  cores: 4\n  memory: 8GB\n  workers: 2", "workers with kind: slurm"),
    "timeout": ("connect_timeout_s: 0", "cluster.connect_timeout_s: Input should be greater than 0"),
}
"""Case -> (the cluster: section's lines, what the message must say)."""


def _config(tmp_path, section: str | None = None):
    path = tmp_path / "cfg.yaml"
    path.write_text(BASE + (f"cluster:\n  {section}\n" if section else ""))
    return path


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_cluster_section_exits_2_naming_the_key_and_line(tmp_path, case):
    section, phrase = BAD[case]
    result = invoke("check", _config(tmp_path, section))
    assert result.exit_code == 2, result.output
    assert phrase in result.stderr
    where = re.search(r"cfg\.yaml:(\d+): cluster", result.stderr)
    assert where and 7 <= int(where[1]) <= 7 + section.count("\n") + 1, result.stderr  # a line of the section
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    ("flags", "phrase"),
    [
        (["--workers", "0"], "--workers"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "give one of them"),
        (
            ["--scheduler", "not an address"],
            "--scheduler not an address: 'not an address' is not a scheduler",
        ),
    ],
)
@pytest.mark.parametrize("command", ["run", "optimise"])
def test_bad_cluster_flags_exit_2(tmp_path, flags, phrase, command):
    result = invoke(command, _config(tmp_path), "--output", tmp_path / "run", *flags)
    assert result.exit_code == 2, result.output
    assert phrase in result.output
    assert not (tmp_path / "run").exists()


def test_the_flag_wins_over_the_file_and_the_file_over_nothing():
    spec = cluster.ClusterSpec(workers=4)
    assert cluster.plan(None) == cluster.ClusterPlan() and not cluster.plan(None).distributed
    assert cluster.plan(spec).workers == 4
    assert cluster.plan(spec, workers=2).workers == 2
    by_flag = cluster.plan(spec, scheduler="tcp://127.0.0.1:8786")
    assert (by_flag.workers, by_flag.scheduler) == (None, "tcp://127.0.0.1:8786")
    slurm = cluster.plan(cluster.ClusterSpec(kind="slurm", cores=8, memory="16GB", jobs=3))
    assert (slurm.kind, slurm.jobs, slurm.jobqueue) == ("slurm", 3, {"cores": 8, "memory": "16GB"})
    assert cluster.plan(cluster.ClusterSpec(kind="slurm", cores=8, memory="16GB"), workers=2).kind == "local"


def test_the_cluster_section_is_outside_the_config_hash(tmp_path):
    """Where rows are computed does not change them: a run started here resumes on a cluster and back."""
    plain = config.load(_config(tmp_path))
    on_cluster = config.load(_config(tmp_path, "workers: 3"))
    assert plain.config_hash() == on_cluster.config_hash()
    assert plain.config_hash(include_optimise=True) == on_cluster.config_hash(include_optimise=True)
    assert on_cluster.as_dict()["cluster"]["workers"] == 3  # recorded in the manifest's config


def test_a_slurm_section_becomes_the_job_script_dask_jobqueue_submits():
    """Validated and rendered, not run (no Slurm here): the job asks for the cores, memory and walltime,
    its worker gets every core as a thread (= XLA host devices), one worker process per job."""
    from sweep import distributed

    spec = cluster.ClusterSpec(
        kind="slurm", cores=16, memory="32GB", walltime="02:00:00", jobs=8, queue="compute", account="lab"
    )
    plan = cluster.plan(spec)
    local = {**plan.jobqueue, "scheduler_options": {"host": "127.0.0.1"}}  # no listener off this machine
    jobs = distributed.jobqueue_cluster(dataclasses.replace(plan, jobqueue=local))
    try:
        script = jobs.job_script()
    finally:
        jobs.close()
    for line in ("#SBATCH -p compute", "#SBATCH -A lab", "#SBATCH --cpus-per-task=16", "#SBATCH -t 02:00:00"):
        assert line in script
    assert "--nthreads 16" in script and "tcp://127.0.0.1:" in script
    assert plan.describe() == "8 slurm jobs (SLURMCluster)"


OPTIMISE = """\
objectives:
  - minimise: total_mass_kg
optimise:
  parameters: [body_mass_kg]
  bounds: {body_mass_kg: [3.0, 6.0]}
  starts: 2
  steps: 1
"""


@pytest.mark.parametrize("command", ["run", "optimise"])
def test_an_unreachable_scheduler_fails_within_its_timeout(tmp_path, monkeypatch, command):
    """Nothing listens on the port: exit 2 with what to check, after cluster.connect_timeout_s (2 s here),
    not a hang; nothing is written but the (released) lock (for optimise: before any search there is
    replaced)."""
    monkeypatch.setattr(runner, "get_engine", lambda name: FakeEngine())
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"  # closed again: nothing listens there
    path = _config(tmp_path, "connect_timeout_s: 2")
    if command == "optimise":
        path.write_text(path.read_text() + OPTIMISE)
    t0 = time.monotonic()
    result = invoke(command, path, "--output", tmp_path / "run", "--scheduler", address)
    elapsed = time.monotonic() - t0
    assert result.exit_code == 2, result.output
    assert f"cannot reach the Dask scheduler at {address} within 2 s" in result.stderr
    assert "Traceback" not in result.output
    assert elapsed < 60  # a bound against a hang (the wait itself is 2 s), not a speed check
    assert not list((tmp_path / "run").rglob("_manifest.json"))


def test_a_batch_queue_without_its_submit_command_says_so(tmp_path, monkeypatch):
    """kind: slurm where there is no `sbatch` (as here): exit 2 naming it, before any scheduler starts."""
    monkeypatch.setattr(runner, "get_engine", lambda name: FakeEngine())
    monkeypatch.setenv("PATH", str(tmp_path))  # no sbatch on it, wherever this test runs
    section = "kind: slurm\n  cores: 2\n  memory: 4GB"
    result = invoke("run", _config(tmp_path, section), "--output", tmp_path / "run")
    assert result.exit_code == 2, result.output
    assert "submits its workers with `sbatch`, which is not on this machine's PATH" in result.stderr
