"""Run folders under attack (issue 10, B12-B17, B19): the lock, chunk provenance, broken folders, OS errors
and signals, through the runner and the `hopsweep` CLI with the fast fake engine."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from fake_engine import FakeEngine
from typer.testing import CliRunner

from results import analyse, dataset, lock
from results.dataset import RunFolderError
from sweep import config, runner
from sweep.cli import app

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
objectives:
  - minimise: total_mass_kg
"""
cli = CliRunner()

# `hopsweep run` itself (sweep.cli.main, its signal handling and exit statuses) with the fake engine.
CLI_SCRIPT = """
import sys
sys.path.insert(0, {tests!r})
from fake_engine import FakeEngine
import sweep.runner
sweep.runner.get_engine = lambda name: FakeEngine(delay_s={delay})
from sweep.cli import main
sys.argv = ["hopsweep", *{args!r}]
main()
"""


@pytest.fixture(autouse=True)
def fake_engine(monkeypatch):
    """Every in-process CLI run uses the fake engine."""
    monkeypatch.setattr(runner, "get_engine", lambda name: FakeEngine())


def write_config(folder: Path, chunk_size: int = 2, name: str = "fake.yaml", text: str = CONFIG) -> Path:
    p = folder / name
    p.write_text(text.format(chunk_size=chunk_size))
    return p


@pytest.fixture
def cfg_path(tmp_path) -> Path:
    return write_config(tmp_path)


@pytest.fixture
def reference(cfg_path, tmp_path) -> pd.DataFrame:
    runner.run(config.load(cfg_path), output=tmp_path / "reference", engine=FakeEngine())
    return dataset.read_run(tmp_path / "reference")


def start_cli(args: list[str], delay: float = 0.5) -> subprocess.Popen:
    code = CLI_SCRIPT.format(tests=str(TESTS), delay=delay, args=[str(a) for a in args])
    return subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def wait_for_chunks(out: Path, n: int, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if len(dataset.finished_chunks(out)) >= n:
                return
        except RunFolderError:
            pass
        if proc.poll() is not None:
            raise AssertionError(f"the run ended early ({proc.returncode}): {proc.communicate()[1][-2000:]}")
        time.sleep(0.02)
    raise AssertionError("the run wrote no chunks in time")


# ---- B12: the lock ---------------------------------------------------------------------------------


def test_a_held_folder_refuses_run_resume_and_overwrite_naming_the_holder(cfg_path, tmp_path):
    out = tmp_path / "run"
    runner.run(config.load(cfg_path), output=out, engine=FakeEngine())
    before = dataset.read_run(out)
    with lock.acquire(out, "hopsweep run other.yaml") as held:
        for flags in ([], ["--resume"], ["--overwrite"]):
            r = cli.invoke(app, ["run", str(cfg_path), "--output", str(out), *flags])
            assert r.exit_code == 2, (flags, r.stderr)
            assert f"{out} is in use by pid {os.getpid()} on host " in r.stderr
            assert "`hopsweep run other.yaml`" in r.stderr and held.holder["started_utc"] in r.stderr
            assert "Traceback" not in r.stderr
        checked = write_config(tmp_path, text=CONFIG + f"output: {out}\n", name="here.yaml")
        r = cli.invoke(app, ["check", str(checked)])  # check only reports it
        assert r.exit_code == 0 and f"output: {out} (in use by pid {os.getpid()} on host " in r.stdout
    pd.testing.assert_frame_equal(dataset.read_run(out), before)  # the overwrite deleted nothing
    assert not (out / lock.LOCK_NAME).exists()  # released and removed


def test_concurrent_overwrite_and_resume_are_refused_while_a_run_holds_the_folder(tmp_path, reference):
    cfg_path = write_config(tmp_path, chunk_size=1, name="slow.yaml")  # 10 chunks of 0.5 s
    out = tmp_path / "busy"
    proc = start_cli(["run", cfg_path, "--output", out])
    try:
        wait_for_chunks(out, 1, proc)
        other = write_config(tmp_path, text=CONFIG.replace("4.0, 5.5", "3.0, 6.0"), name="other.yaml")
        for args in (
            ["run", other, "--output", out, "--overwrite"],
            ["run", cfg_path, "--output", out, "--resume"],
            ["run", cfg_path, "--output", out],
        ):
            r = cli.invoke(app, [str(a) for a in args])
            assert r.exit_code == 2, (args, r.stderr)
            assert f"is in use by pid {proc.pid} on host " in r.stderr, r.stderr
            assert f"(`hopsweep run {cfg_path} --output {out}`)" in r.stderr
        assert proc.poll() is None, "the run must still be going for the test to mean anything"
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-2000:]
    got = dataset.read_run(out)  # the running sweep's rows are whole and its own
    pd.testing.assert_frame_equal(got.drop(columns="chunk"), reference.drop(columns="chunk"))
    m = dataset.read_manifest(out)
    assert m["status"] == "finished" and len(m["sessions"]) == 1


def test_a_stale_lock_of_a_killed_process_is_taken_over_and_reported(cfg_path, tmp_path, reference):
    out = tmp_path / "run"
    out.mkdir()
    dead = {"pid": 999999, "host": "here", "started_utc": "2026-01-01T00:00:00Z", "command": "hopsweep run x"}
    (out / lock.LOCK_NAME).write_text(json.dumps(dead))  # left by a SIGKILL: no process holds its flock
    assert lock.holder(out) is None
    notes = []

    class Notes:
        def start(self, total, done): ...
        def phase(self, text): ...
        def advance(self, rows): ...
        def note(self, text):
            notes.append(text)

        def stop(self): ...

    runner.run(config.load(cfg_path), output=out, engine=FakeEngine(), progress=Notes())
    assert notes == [f"note: took over a stale lock of {lock.describe(dead)}: that process is gone"]
    assert dataset.read_manifest(out)["sessions"][0]["stale_lock"] == dead
    assert not (out / lock.LOCK_NAME).exists()
    pd.testing.assert_frame_equal(dataset.read_run(out), reference)


# ---- B12: chunk provenance ------------------------------------------------------------------------


@pytest.fixture
def finished(cfg_path, tmp_path) -> Path:
    out = tmp_path / "run"
    runner.run(config.load(cfg_path), output=out, engine=FakeEngine())
    return out


def test_every_chunk_carries_its_config_hash_index_and_rows(finished, cfg_path):
    h = config.load(cfg_path).config_hash()
    for i, c in dataset.chunk_files(finished).items():
        assert c.meta == {"config_hash": h, "chunk": i, "start": 2 * i, "stop": 2 * i + 2}
    assert len(pd.read_parquet(finished)) == 10  # pandas reads the folder as before


def _other_config_chunk(tmp_path: Path, index: int) -> Path:
    other = write_config(tmp_path, text=CONFIG.replace("4.0, 5.5", "3.0, 6.0"), name="other.yaml")
    runner.run(config.load(other), output=tmp_path / "other", engine=FakeEngine())
    return dataset.chunk_path(tmp_path / "other", index)


def _foreign_parquet(path: Path) -> None:
    pq.write_table(pa.table({"x": [1.0, 2.0]}), path)  # another program's parquet file, 2 rows


@pytest.mark.parametrize("case", ["another_config", "foreign_parquet", "copied", "extra"])
def test_resume_and_analyse_refuse_a_chunk_that_is_not_the_runs(finished, cfg_path, tmp_path, case):
    if case == "another_config":
        bad = dataset.chunk_path(finished, 0)
        shutil.copy(_other_config_chunk(tmp_path, 0), bad)
        phrase = "it was written for another config"
    elif case == "foreign_parquet":
        bad = dataset.chunk_path(finished, 0)
        _foreign_parquet(bad)
        phrase = "it carries no hopsweep chunk record"
    elif case == "copied":
        bad = dataset.chunk_path(finished, 1)
        shutil.copy(dataset.chunk_path(finished, 2), bad)
        phrase = "it was written as chunk 2"
    else:
        bad = dataset.chunk_path(finished, 7)
        shutil.copy(dataset.chunk_path(finished, 2), bad)
        phrase = "it was written as chunk 2"
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(finished), "--resume"])
    assert r.exit_code == 2 and f"error: {bad} is not a chunk of this run: {phrase}" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    with pytest.raises(RunFolderError, match=f"{bad}.*{phrase}"):
        analyse.load_run(finished)
    with pytest.raises(RunFolderError, match=phrase):
        dataset.read_run(finished)
    r = cli.invoke(app, ["analyse", str(finished)])
    assert r.exit_code == 2 and str(bad) in r.stderr and "Traceback" not in r.stderr


def test_an_extra_chunk_with_this_runs_hash_is_refused(finished, cfg_path):
    h = config.load(cfg_path).config_hash()
    extra = dataset.write_chunk(finished, 5, pq.read_table(dataset.chunk_path(finished, 4)), h, 10)
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(finished), "--resume"])
    assert r.exit_code == 2 and f"{extra} is not a chunk of this run" in r.stderr, r.stderr
    with pytest.raises(RunFolderError, match="the run has 5 chunks"):
        analyse.load_run(finished)


def test_resume_names_the_config_keys_that_changed(finished, cfg_path, tmp_path):
    changed = (
        cfg_path.read_text().replace("4.0, 5.5", "4.0, 6.0").replace("duration_s: 0.3", "duration_s: 0.4")
    )
    cfg_path.write_text(changed)
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(finished), "--resume"])
    assert r.exit_code == 2 and "holds a run of a different config: design, duration_s differ" in r.stderr
    # optimise: and report: are outside a sweep's hash: its rows do not depend on them
    cfg_path.write_text(CONFIG.format(chunk_size=2) + "report: {top_designs: 2}\n")
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(finished), "--resume"])
    assert r.exit_code == 0, r.stderr


# ---- B13: run folders that cannot be used ---------------------------------------------------------


def test_output_naming_a_file_or_an_impossible_path_exits_2_in_run_and_check(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    for output, phrase in (
        (afile, f"output {afile} is a file, not a folder"),
        (afile / "run", f"output {afile / 'run'} cannot be created: {afile} is a file"),
    ):
        cfg_path = write_config(tmp_path, text=CONFIG + f"output: {output}\n")
        for command in ("check", "run"):
            r = cli.invoke(app, [command, str(cfg_path)])
            assert r.exit_code == 2 and phrase in r.stderr, (command, r.stderr)
            assert "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "text, phrase",
    [
        ("garbage{", "is not valid JSON"),
        ('{"schema_version": 2, "config": ', "is not valid JSON"),  # truncated
        ("[1, 2, 3]", "is not a manifest (a JSON object)"),
        ('{"schema_version": 2}', "has no config_hash (str): the run folder is corrupt"),
        ("\xff\xfe", "is not valid JSON"),
    ],
    ids=["garbage", "truncated", "list", "empty_object", "binary"],
)
def test_a_broken_manifest_on_resume_exits_2(finished, cfg_path, text, phrase):
    (finished / dataset.MANIFEST_NAME).write_bytes(text.encode("latin-1"))
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(finished), "--resume"])
    assert r.exit_code == 2 and phrase in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_a_foreign_parquet_as_chunk_0_exits_2_naming_it(tmp_path, cfg_path):
    out = tmp_path / "run"
    runner.run(config.load(cfg_path), output=out, engine=FakeEngine())
    _foreign_parquet(dataset.chunk_path(out, 0))
    for args in (
        ["run", str(cfg_path), "--output", str(out), "--resume"],
        ["analyse", str(out)],
        ["report", str(out)],
    ):
        r = cli.invoke(app, args)
        assert r.exit_code == 2 and f"{dataset.chunk_path(out, 0)} is not a chunk" in r.stderr, (
            args,
            r.stderr,
        )


# ---- B16: OS errors mid-run -----------------------------------------------------------------------


@pytest.mark.parametrize("manifest_fails", [False, True], ids=["disk_full", "manifest_too"])
def test_a_full_disk_mid_run_is_one_message_exit_1_and_keeps_the_chunks(
    finished, cfg_path, tmp_path, monkeypatch, manifest_fails
):
    out = tmp_path / "full"
    write_chunk, write_manifest = dataset.write_chunk, dataset.write_manifest
    full = {"on": False}

    def chunk(folder, index, *args):
        if index == 2:
            full["on"] = True
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return write_chunk(folder, index, *args)

    def manifest(folder, m):
        if manifest_fails and full["on"]:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(Path(folder) / dataset.MANIFEST_NAME))
        return write_manifest(folder, m)

    monkeypatch.setattr(dataset, "write_chunk", chunk)
    monkeypatch.setattr(dataset, "write_manifest", manifest)
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(out)])
    assert r.exit_code == 1, r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""
    message = r.stderr[r.stderr.index("error: ") :]  # after the progress lines
    assert message.startswith("error: the run stopped: No space left on device [OSError, errno 28]\n")
    assert "\n  2 finished chunks are kept in " in message
    assert f"`hopsweep run {cfg_path} --resume --output {out}` finishes the run" in message
    status = json.loads((out / dataset.MANIFEST_NAME).read_text())["status"]
    if manifest_fails:
        assert status == "running" and "could not be updated (No space left on device)" in r.stderr
    else:
        assert status == "failed" and "says status 'failed'" in r.stderr
    assert sorted(dataset.finished_chunks(out)) == [0, 1] and not list(out.rglob(".*.tmp"))
    monkeypatch.undo()
    monkeypatch.setattr(runner, "get_engine", lambda name: FakeEngine())
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(out), "--resume"])
    assert r.exit_code == 0, r.stderr
    pd.testing.assert_frame_equal(dataset.read_run(out), dataset.read_run(finished))


# ---- B17: signals ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "signals, status",
    [((signal.SIGTERM,), 143), ((signal.SIGINT, signal.SIGINT, signal.SIGINT), 130)],
    ids=["SIGTERM", "SIGINTx3"],
)
def test_a_signal_to_hopsweep_run_leaves_it_interrupted_and_resume_finishes_it(
    tmp_path, reference, signals, status
):
    cfg_path = write_config(tmp_path, chunk_size=1, name="slow.yaml")
    out = tmp_path / "signalled"
    proc = start_cli(["run", cfg_path, "--output", out], delay=0.4)
    try:
        wait_for_chunks(out, 2, proc)
        for s in signals:
            os.kill(proc.pid, s)
            time.sleep(0.05)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, err[-2000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert f"`hopsweep run {cfg_path} --resume --output {out}` finishes the run" in err
    m = json.loads((out / dataset.MANIFEST_NAME).read_text())
    assert m["status"] == "interrupted" and m["sessions"][-1]["status"] == "interrupted"
    assert not (out / lock.LOCK_NAME).exists()
    written = dataset.finished_chunks(out)
    assert 2 <= len(written) < 10
    r = cli.invoke(app, ["run", str(cfg_path), "--output", str(out), "--resume"])
    assert r.exit_code == 0, r.stderr
    assert f"({10 - len(written)} chunks run, {len(written)} already written)" in r.stdout
    got = dataset.read_run(out)
    pd.testing.assert_frame_equal(got.drop(columns="chunk"), reference.drop(columns="chunk"))


OPTIMISE = """
name: two
engine: thesis
duration_s: 1.5
design: {actuator: CARE33H, actuator_mass_kg: 0.0, leg_mass_kg: 0.0, drop_height_m: 0.05}
constraints:
  stance_time_s: {min: 0.16}
objectives:
  - minimise: total_mass_kg
optimise:
  parameters: [body_mass_kg, spring_k_n_per_m]
  bounds: {body_mass_kg: [1.0, 10.0], spring_k_n_per_m: [1000, 8000]}
  starts: 2
  steps: 2
"""


def test_optimise_is_refused_while_another_process_holds_its_search_folder(tmp_path):
    p = tmp_path / "two.yaml"
    p.write_text(OPTIMISE)
    out = tmp_path / "out"
    with lock.acquire(out / "_optimise", "hopsweep optimise two.yaml"):
        for flags in ([], ["--resume"]):
            r = cli.invoke(app, ["optimise", str(p), "--output", str(out), *flags])
            assert r.exit_code == 2, r.stderr
            assert f"{out / '_optimise'} is in use by pid {os.getpid()}" in r.stderr
            assert "(`hopsweep optimise two.yaml`)" in r.stderr and "Traceback" not in r.stderr
