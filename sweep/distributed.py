"""A run's chunks as Dask tasks: a LocalCluster (`--workers N`), an existing scheduler (`--scheduler`), or a
dask-jobqueue cluster (`cluster: {kind: slurm, ...}`); a search's batches split over the workers
(DaskRows). Dask is imported only here, and only when used.

Who does what:
- a worker simulates one chunk per task and writes its parquet file into the run folder itself, atomically
  (results.dataset writes a temporary name, then os.replace onto the chunk's own name), so a worker
  killed mid-chunk leaves at most a dot-named temporary file (removed at the end of the run and by any
  resume), never a half chunk. Dask reruns a lost worker's task elsewhere; if the lost worker had in fact
  finished the file, the rerun replaces it with the same bytes' content (the same rows from the same
  designs), so the folder never holds a chunk twice or half.
- the client (the `hopsweep run` process) holds the folder's lock, asks the searcher for chunks, submits
  them, and as futures complete (distributed.as_completed, in batches: one manifest write for all the
  chunks finished since the last, as a 1000-chunk manifest takes ~0.2 s to write) enters them in the
  manifest and advances the one progress bar (the cluster's variants/s and ETA).
- each worker process configures JAX once (runtime.configure: float64, one XLA host device per Dask
  thread of the worker, the persistent compilation cache of the client unless cluster.cache_dir says
  another) and runs one chunk at a time; the engine's compiled function stays cached in the worker
  process (the engines' lru_cache and jit cache), so it compiles once per worker per run, and a worker
  whose cache directory already holds it (a second worker, a second run) loads it instead of compiling.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import shutil
import threading
import uuid
from collections.abc import Iterator
from concurrent.futures import CancelledError
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from design.search.searchers import Ask
from mjx_model import timestep
from mjx_model.contract import Engine, EngineOptions, SimResult, gather
from mjx_model.controller import Controller
from mjx_model.params import Design
from results import dataset
from sweep import signals
from sweep.chunk import ChunkRun, Job, LoopEnd, replay, simulate_chunk
from sweep.cluster import JOBQUEUE_CLASSES, ClusterError, ClusterLost, ClusterPlan, scheduler_lost

IN_FLIGHT_PER_THREAD = 2
"""Chunks submitted ahead per worker thread (at least MIN_IN_FLIGHT): enough that no worker waits for the
client, few enough that a million-variant plan is not all in memory at once."""
MIN_IN_FLIGHT = 8


@dataclass(frozen=True)
class ChunkTask:
    """One chunk for a worker: its designs, where it goes in the run, and the run folder it is written to."""

    index: int
    start: int
    ask: Ask
    out: str
    config_hash: str
    cache_dir: str | None
    cores: int | None = None
    """A LocalCluster worker's share of the cores (_pin); None elsewhere."""


# ---- on the worker ------------------------------------------------------------------------------

_one_chunk_at_a_time = threading.Lock()
_worker_runtime: Any = None


def _configure_worker(cache_dir: str | None, cores: int | None = None) -> Any:
    """runtime.configure once per worker process, with the worker's Dask threads as XLA host devices
    (HOPSWEEP_HOST_DEVICES overrides) and the run's compilation cache; `cores`: a LocalCluster worker
    first pins itself to its own share of this machine's cores (_pin)."""
    global _worker_runtime
    if _worker_runtime is None:
        from distributed import get_worker

        from mjx_model import runtime

        if cores is not None:
            _pin(int(get_worker().name), cores)
        if cache_dir is not None and not os.environ.get(runtime.CACHE_DIR_ENV):
            os.environ[runtime.CACHE_DIR_ENV] = cache_dir
        devices = None
        if not os.environ.get(runtime.HOST_DEVICES_ENV):
            devices = get_worker().state.nthreads
        _worker_runtime = runtime.configure(devices, quiet=True)
    return _worker_runtime


def _pin(index: int, cores: int) -> None:
    """Pin every thread of this process to cores index x cores ... (index + 1) x cores - 1 of those it may
    use, before JAX starts XLA's thread pools (they size themselves to the cores they see): the local
    workers then split the cores as one process's host devices do, instead of each running XLA's
    threads on every core."""
    allowed = sorted(os.sched_getaffinity(0))
    mine = {allowed[(index * cores + j) % len(allowed)] for j in range(cores)}
    for tid in os.listdir("/proc/self/task"):
        with contextlib.suppress(OSError):  # a thread that ended meanwhile
            os.sched_setaffinity(int(tid), mine)


def run_task(job: Job, task: ChunkTask) -> dict[str, Any]:
    """Simulate and write one chunk on a Dask worker; its manifest entry (with the worker that ran it)."""
    with _one_chunk_at_a_time:  # one batch uses all the worker's devices
        rt = _configure_worker(task.cache_dir, task.cores)
        entry, _ = simulate_chunk(job, task.ask, task.index, task.start, Path(task.out), task.config_hash)
    from distributed import get_worker

    return {
        **entry,
        "worker": get_worker().address,
        "worker_pid": os.getpid(),
        "host_devices": rt.host_devices,
        "worker_cores": sorted(os.sched_getaffinity(0)),
    }


@dataclass(frozen=True)
class EngineTask:
    """One engine call for a worker: a part of a search's batch (sweep.distributed.DaskEngine)."""

    engine: Engine
    designs: Design
    controller: Controller
    options: EngineOptions
    cache_dir: str | None
    cores: int | None = None
    """A LocalCluster worker's share of the cores (_pin); None elsewhere."""


def engine_task(task: EngineTask) -> SimResult:
    """Run one part of a batch through the engine on a Dask worker."""
    with _one_chunk_at_a_time:
        _configure_worker(task.cache_dir, task.cores)
        return task.engine(task.designs, task.controller, task.options)


# ---- on the client ------------------------------------------------------------------------------


def batch_parts(n: int, devices: int, per_part: int) -> list[np.ndarray]:
    """A batch of n variants as the rows of each part, for workers of `per_part` XLA devices each and
    `devices` in all.

    One process with `devices` host devices gives each device ceil(n / devices) consecutive variants
    (mjx_model.sharded: the batch padded with copies of its last variant); each part here is `per_part`
    such slices, padded the same way, so every worker's device steps the very variants, in the same
    shape, that one process's device would (a program for another device count may still round a few
    last bits otherwise: docs/guide/cluster.md). Parts of padding only are left out."""
    size = -(-n // max(1, devices)) * max(1, per_part)
    return [np.minimum(np.arange(first, first + size), n - 1) for first in range(0, n, size)]


def local_cores(plan: ClusterPlan) -> int | None:
    """Each worker's share of the cores for a LocalCluster the plan starts (its workers pin themselves to
    it, _pin); None for a cluster started elsewhere."""
    if plan.kind == "local" and plan.workers is not None and plan.scheduler is None:
        return _local_threads(plan.workers)
    return None


def _local_threads(workers: int) -> int:
    """Each local worker's share of the cores this process may use (its Dask threads and XLA devices)."""
    return max(1, len(os.sched_getaffinity(0)) // workers)


def _start(plan: ClusterPlan):
    """(client, cluster or None) for the plan; ClusterError when it cannot be reached or started."""
    from distributed import Client, LocalCluster

    timeout = plan.connect_timeout_s
    if plan.scheduler is not None:
        try:
            return Client(plan.scheduler, timeout=timeout, set_as_default=False), None
        except (OSError, TimeoutError) as e:
            raise ClusterError(
                f"cannot reach the Dask scheduler at {plan.scheduler} within {timeout:g} s ({e}): is "
                f"`dask scheduler` running there, and the address right? (--scheduler or cluster.scheduler; "
                f"cluster.connect_timeout_s sets the wait)"
            ) from None
    if plan.kind == "local":
        cluster = LocalCluster(
            n_workers=plan.workers,
            threads_per_worker=_local_threads(plan.workers),
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    else:
        problem = start_problem(plan)
        if problem:
            raise ClusterError(problem)
        cluster = jobqueue_cluster(plan)
        try:
            cluster.scale(jobs=plan.jobs)
        except Exception as e:
            cluster.close()
            raise ClusterError(f"cluster.kind: {plan.kind}: could not submit the jobs ({e})") from None
    try:
        return Client(cluster, timeout=timeout, set_as_default=False), cluster
    except BaseException:
        cluster.close()
        raise


def start_problem(plan: ClusterPlan) -> str | None:
    """Why a batch-queue plan cannot submit from this machine (dask-jobqueue or its submit command
    missing), found without starting anything; None for any other plan."""
    if plan.kind == "local":
        return None
    try:
        submit = _jobqueue_class(plan).job_cls.submit_command
    except ClusterError as e:
        return str(e)
    if shutil.which(submit) is None:
        return (
            f"cluster.kind: {plan.kind} submits its workers with `{submit}`, which is not on this "
            f"machine's PATH: run hopsweep on the cluster's login node (or without cluster:)"
        )
    return None


def _jobqueue_class(plan: ClusterPlan) -> Any:
    try:
        import dask_jobqueue
    except ImportError:
        raise ClusterError(f"cluster.kind: {plan.kind} needs dask-jobqueue (pip install it)") from None
    return getattr(dask_jobqueue, JOBQUEUE_CLASSES[plan.kind])


def jobqueue_cluster(plan: ClusterPlan) -> Any:
    """The dask-jobqueue cluster of a batch-queue plan, before any job is submitted (`job_script()` shows
    what would be): one worker process per job, so its cores are its Dask threads and XLA devices."""
    cls = _jobqueue_class(plan)
    try:
        return cls(processes=1, **plan.jobqueue)
    except Exception as e:
        raise ClusterError(f"cluster.kind: {plan.kind}: could not set up the cluster ({e})") from None


@contextlib.contextmanager
def connect(plan: ClusterPlan) -> Iterator[DaskChunks]:
    """The chunk loop (sweep.chunk.ChunkLoop) on the plan's cluster; a cluster started here closes after."""
    client, cluster = _start(plan)
    try:
        yield DaskChunks(client, plan)
    finally:
        with signals.shielded(), _silent_if_lost(client):
            client.close()
            if cluster is not None:
                cluster.close()


@contextlib.contextmanager
def _silent_if_lost(client: Any) -> Iterator[None]:
    """Closing a client whose scheduler is gone cancels its reconnecting, which Dask logs as an error with a
    traceback: the run's own message (ClusterLost) says what happened, so Dask's is not shown."""
    if client.status == "running":
        yield
        return
    log = logging.getLogger("distributed.client")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


@contextlib.contextmanager
def connect_rows(plan: ClusterPlan) -> Iterator[DaskRows]:
    """A search's batches simulated on the plan's cluster (DaskRows); a cluster started here closes after."""
    with connect(plan) as chunks:
        yield DaskRows(chunks.client, plan)


class DaskRows:
    """Job.rows with its engine calls on Dask (sweep.chunk.RowsOf), for a search, whose every batch needs
    the rows of the last: the client builds the rows and writes the chunk (so the run folder, manifest
    and resume are one process's), each engine call of the batch is split over the workers (DaskEngine)."""

    def __init__(self, client: Any, plan: ClusterPlan):
        from mjx_model import runtime

        self.client = client
        self.plan = plan
        self.cache = plan.cache_dir or (str(runtime.cache_dir()) if runtime.cache_dir() else None)

    def session_info(self) -> dict[str, Any]:
        """What the manifest's session records of the cluster."""
        workers = len(self.client.scheduler_info()["workers"])
        return {"cluster": self.plan.describe(), "workers_at_start": workers}

    def __call__(self, job: Job, ask: Ask, index: int, start: int) -> tuple[pa.Table, pa.Table | None, dict]:
        on_dask = dataclasses.replace(
            job, engine=DaskEngine(self, job.engine_for(ask), index), call_designs=job.call_designs_of(ask)
        )
        return on_dask.rows(dataclasses.replace(ask, engine=None), index, start)


@dataclass(frozen=True)
class DaskEngine:
    """An engine (mjx_model.contract.Engine) whose every call is split over the workers (batch_parts)
    and joined in order, after the split the engine itself makes (mjx_model.timestep: one call per step
    and friction structure), so each part is a batch one process's device would run whole."""

    rows: DaskRows
    engine: Engine
    index: int
    """The chunk it simulates (the tasks' keys, and the message if the cluster is lost)."""

    def __call__(self, designs: Design, controller: Controller, options: EngineOptions) -> SimResult:
        from distributed.comm import CommClosedError
        from distributed.scheduler import KilledWorker

        designs = designs.validated()
        if timestep.split_needed(designs, options):
            return timestep.simulate_split(self, designs, controller, options)
        client = self.rows.client
        threads = [w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()]
        if not threads:
            client.wait_for_workers(1)
            return self(designs, controller, options)
        parts = batch_parts(len(designs), sum(threads), min(threads))
        columns = designs.columns()
        token = uuid.uuid4().hex[:8]
        futures = [
            client.submit(
                engine_task,
                EngineTask(
                    self.engine,
                    Design(**{k: v[take] for k, v in columns.items()}),
                    controller,
                    options,
                    self.rows.cache,
                    local_cores(self.rows.plan),
                ),
                key=f"hopsweep-batch-{self.index:05d}-{i:04d}-{token}",
                pure=False,
            )
            for i, take in enumerate(parts)
        ]
        try:
            results = client.gather(futures)
        except KilledWorker as e:
            raise ClusterLost(f"batch {self.index} was lost with its worker too often ({e})") from None
        except (CancelledError, CommClosedError):
            raise ClusterLost(
                f"the cluster's scheduler went away mid-search ({self.rows.plan.describe()}): batch "
                f"{self.index} was not finished"
            ) from None
        finally:
            if client.status == "running":
                with signals.shielded():
                    client.cancel([f for f in futures if not f.done()])
        rows = [np.unique(take) for take in parts]
        return gather(len(designs), list(zip(rows, results, strict=True)))


class DaskChunks:
    """sweep.chunk.ChunkLoop on Dask: every chunk a task, submitted ahead while the searcher needs no rows."""

    def __init__(self, client: Any, plan: ClusterPlan):
        self.client = client
        self.plan = plan

    def _threads(self) -> int:
        return sum(w.get("nthreads", 1) for w in self.client.scheduler_info()["workers"].values())

    def __call__(self, run: ChunkRun) -> LoopEnd:
        from distributed import as_completed
        from distributed.comm import CommClosedError
        from distributed.scheduler import KilledWorker

        from mjx_model import runtime

        searcher, job, out, progress = run.searcher, run.job, run.out, run.progress
        manifest, finished, session, config_hash = run.manifest, run.finished, run.session, run.config_hash
        cache = self.plan.cache_dir or (str(runtime.cache_dir()) if runtime.cache_dir() else None)
        workers = len(self.client.scheduler_info()["workers"])
        session.update(cluster=self.plan.describe(), workers_at_start=workers)
        token = uuid.uuid4().hex[:8]
        state, index, start, ran = searcher.init(), 0, 0, 0
        pending: dict[Any, tuple[int, Ask]] = {}
        done = as_completed(loop=self.client.loop)
        exhausted = False

        def submit_more() -> None:
            nonlocal state, index, start, exhausted
            limit = max(MIN_IN_FLIGHT, IN_FLIGHT_PER_THREAD * self._threads())
            while not exhausted and len(pending) < limit:
                signals.checkpoint()
                ask = searcher.ask(state)
                if ask is None:
                    exhausted = True
                    return
                if ask.needs_rows:
                    raise ClusterError(
                        "this search needs each batch's rows before it asks the next: it runs in one "
                        "process (without --workers, --scheduler or cluster:)"
                    )
                if index in finished:
                    replay(finished[index], ask, config_hash, start)
                else:
                    task = ChunkTask(index, start, ask, str(out), config_hash, cache, local_cores(self.plan))
                    key = f"hopsweep-chunk-{index:05d}-{token}"
                    future = self.client.submit(run_task, job, task, key=key, pure=False)
                    pending[future] = (index, ask)
                    done.add(future)
                state = searcher.tell(state, ask, None)
                index, start = index + 1, start + ask.n_rows

        try:
            submit_more()
            if progress is not None and pending:
                what = "compiling" if job.compiles else "simulating the first chunks"
                progress.phase(
                    f"{what} on {workers} worker{'s' if workers != 1 else ''}"
                    if workers
                    else "waiting for a worker to join the cluster"
                )
            for batch in done.batches():  # every future finished by now: one manifest write for them all
                entries = []
                for future in batch:
                    i, ask = pending.pop(future)
                    try:
                        entries.append((i, ask, future.result()))
                    except KilledWorker as e:
                        raise ClusterLost(f"chunk {i} was lost with its worker too often ({e})") from None
                    except (CancelledError, CommClosedError):  # the scheduler went (the client cancels
                        # every future then, or loses the one it was fetching)
                        in_flight = [i, *(j for j, _ in pending.values())]
                        raise ClusterLost(scheduler_lost(self.plan, in_flight, out)) from None
                with signals.shielded():
                    for i, _, entry in entries:
                        manifest["chunks"][str(i)] = entry
                    session["chunks_run"] += len(entries)
                    dataset.write_manifest(out, manifest)
                ran += len(entries)
                if progress is not None:
                    for _, ask, _ in entries:
                        progress.advance(ask.n_rows)
                submit_more()
        finally:
            if pending and self.client.status == "running":  # (a lost scheduler cancelled them already)
                with signals.shielded():
                    self.client.cancel(list(pending))
        dataset.remove_temporary(out)  # what workers killed mid-write left
        return LoopEnd(state, index, start, ran)
