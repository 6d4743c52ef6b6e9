"""Where a run's chunks are simulated: the `cluster:` section of a config, `--workers` / `--scheduler`, and
the plan they resolve to. Pure data (no Dask import): sweep.distributed turns a plan into a Dask client.

    cluster:
      workers: 4                  # a LocalCluster of 4 worker processes on this machine, or
      scheduler: tcp://head:8786  # an existing Dask scheduler, or
      kind: slurm                 # a dask-jobqueue cluster submitted to a batch queue
      cores: 16                   # per job (its worker's threads = XLA host devices)
      memory: 32GB                # per job
      walltime: "02:00:00"
      jobs: 8

The section is outside the config hash (it decides where rows are computed, not what they are), so a run
started on one machine resumes on a cluster and back.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field
from pydantic_core import PydanticCustomError

from design.settings import Count, Positive, Strict
from results import dataset


class ClusterError(ValueError):
    """A cluster that cannot be reached or started, or a chunk it could not finish (the CLI exits 2)."""


class ClusterLost(ClusterError):
    """The cluster failed mid-run (its scheduler went away, or a chunk's workers died too often): the
    finished chunks are kept, and a resume here or on another cluster finishes the run (the CLI exits 1)."""


JOBQUEUE_CLASSES = {
    "slurm": "SLURMCluster",
    "pbs": "PBSCluster",
    "sge": "SGECluster",
    "lsf": "LSFCluster",
    "htcondor": "HTCondorCluster",
}
"""`cluster.kind` -> the dask_jobqueue class that submits its workers."""
KINDS = ("local", *JOBQUEUE_CLASSES)
CONNECT_TIMEOUT_S = 10.0
"""How long a client waits for a scheduler (`cluster.connect_timeout_s`): then it stops with a message."""
_BATCH_KEYS = ("cores", "memory", "walltime", "jobs", "queue", "account", "interface", "job_extra_directives")
_PORT = r"(6553[0-5]|655[0-2]\d|65[0-4]\d\d|6[0-4]\d{3}|[1-5]\d{4}|[1-9]\d{0,3})"
"""A TCP port, 1-65535, without leading zeros."""
_ADDRESS_RE = re.compile(rf"((tcp|tls|ws|wss|ucx|inproc)://)?[^\s:/]+(:{_PORT})?")
_MEMORY_RE = re.compile(r"\d+(\.\d+)?\s*([kKMGTP]i?B|B)")
_WALLTIME_RE = re.compile(r"(\d{1,4}:|\d+-([01]\d|2[0-3]):)[0-5]\d:[0-5]\d")
"""HH:MM:SS (hours up to 9999) or D-HH:MM:SS (hours < 24), minutes and seconds < 60."""


def _matching(pattern: re.Pattern, what: str, allowed: str) -> Any:
    """A string key that must match `pattern` (checked per key, so the message names its line)."""

    def check(value: str) -> str:
        if not pattern.fullmatch(value.strip()):
            raise PydanticCustomError(
                "cluster_value",
                "'{v}' is not {what}; allowed: {allowed}",
                {"v": value, "what": what, "allowed": allowed},
            )
        return value.strip()

    return Annotated[str, AfterValidator(check)]


Address = _matching(_ADDRESS_RE, "a scheduler address", "tcp://HOST:PORT (or HOST:PORT), PORT 1-65535")
Memory = _matching(_MEMORY_RE, "an amount of memory", "e.g. 32GB, 500MB, 64GiB")
Walltime = _matching(
    _WALLTIME_RE,
    "a time",
    "HH:MM:SS or D-HH:MM:SS (HH < 24 after days), minutes and seconds < 60 (quoted in YAML)",
)


class ClusterSpec(Strict):
    """`cluster:` where the chunks run (default: this process, as without the section)."""

    kind: Literal[KINDS] = "local"
    """local: this process, a local Dask cluster (`workers`) or a running one (`scheduler`); slurm, pbs, sge,
    lsf, htcondor: a dask-jobqueue cluster submitted to that batch queue."""
    workers: Count | None = None
    """kind local: start a local Dask cluster of this many worker processes."""
    scheduler: Address | None = None
    """kind local: join the Dask scheduler at this address (tcp://HOST:PORT)."""
    connect_timeout_s: Positive = Field(CONNECT_TIMEOUT_S, le=600)
    """How long to wait for the scheduler before stopping with a message."""
    cache_dir: str | None = None
    """JAX's compilation cache for the workers (default: the client's, runtime.cache_dir())."""
    # kind: slurm | pbs | sge | lsf | htcondor (dask_jobqueue's arguments of the same names)
    cores: Count | None = None
    """Batch queue: cores per job (its worker's threads, the XLA host devices)."""
    memory: Memory | None = None
    """Batch queue: memory per job, e.g. 32GB."""
    walltime: Walltime | None = None
    """Batch queue: the time limit per job, HH:MM:SS or D-HH:MM:SS (quoted in YAML)."""
    jobs: Count | None = None
    """Batch queue: how many jobs to submit."""
    queue: str | None = None
    """Batch queue: the queue (partition) to submit to."""
    account: str | None = None
    """Batch queue: the account to charge."""
    interface: str | None = None
    """The network interface workers and scheduler talk over (e.g. ib0), where the default is not it."""
    job_extra_directives: list[str] | None = None
    """Batch queue: extra scheduler directives per job, e.g. ['--gres=gpu:1']."""

    def problems(self) -> list[tuple[str, str]]:
        """(key, message) for each key that does not fit the others: checked after the keys themselves,
        so that each message names the key's own line (sweep.config) rather than the section's."""
        if self.workers is not None and self.scheduler is not None:
            return [
                (
                    "scheduler",
                    "workers and scheduler both given; allowed: one of them (workers: N starts a local "
                    "cluster, scheduler: ADDRESS joins one)",
                )
            ]
        if self.kind == "local":
            kinds = " | ".join(JOBQUEUE_CLASSES)
            return [
                (k, f"{k} is for a batch queue; allowed: kind: {kinds} with it (kind is local)")
                for k in _BATCH_KEYS
                if getattr(self, k) is not None
            ]
        out = [
            (k, f"{k} with kind: {self.kind}; allowed: jobs: N (how many batch jobs to submit)")
            for k in ("workers", "scheduler")
            if getattr(self, k) is not None
        ]
        missing = [k for k in ("cores", "memory") if getattr(self, k) is None]
        if missing:
            out.append(
                (
                    "kind",
                    f"kind: {self.kind} needs {' and '.join(missing)} (per job, e.g. cores: 16, "
                    "memory: 32GB)",
                )
            )
        return out


@dataclass(frozen=True)
class ClusterPlan:
    """Where the chunks of one run are simulated: `local` with `workers`, a `scheduler`, or a batch queue
    (`kind` with the jobqueue arguments and `jobs`)."""

    kind: str = "local"
    workers: int | None = None
    scheduler: Address | None = None
    connect_timeout_s: float = CONNECT_TIMEOUT_S
    cache_dir: str | None = None
    jobqueue: dict[str, Any] = field(default_factory=dict)
    jobs: int = 1

    @property
    def distributed(self) -> bool:
        """Whether the chunks go to Dask workers (False: this process, as a run always did)."""
        return self.kind != "local" or self.workers is not None or self.scheduler is not None

    def describe(self) -> str:
        """A line for the progress display and the manifest."""
        if self.scheduler is not None:
            return f"the Dask scheduler at {self.scheduler}"
        if self.kind != "local":
            jobs = f"{self.jobs} {self.kind} job{'s' if self.jobs != 1 else ''}"
            return f"{jobs} ({JOBQUEUE_CLASSES[self.kind]})"
        if self.workers is not None:
            return f"a local Dask cluster of {self.workers} worker process{'es' * (self.workers != 1)}"
        return "this process"


def plan(spec: ClusterSpec | None, workers: int | None = None, scheduler: str | None = None) -> ClusterPlan:
    """The plan for a run: `--workers` or `--scheduler` when given (the flag wins over the file), else the
    config's `cluster:` section, else this process."""
    spec = spec or ClusterSpec()
    if spec.problems():
        raise ClusterError(f"cluster.{spec.problems()[0][0]}: {spec.problems()[0][1]}")
    common = dict(connect_timeout_s=spec.connect_timeout_s, cache_dir=spec.cache_dir)
    if workers is not None:
        return ClusterPlan(workers=workers, **common)
    if scheduler is not None:
        return ClusterPlan(scheduler=scheduler, **common)
    if spec.kind == "local":
        return ClusterPlan(workers=spec.workers, scheduler=spec.scheduler, **common)
    args = {k: getattr(spec, k) for k in _BATCH_KEYS if k != "jobs" and getattr(spec, k) is not None}
    return ClusterPlan(kind=spec.kind, jobqueue=args, jobs=spec.jobs or 1, **common)


def scheduler_lost(plan: ClusterPlan, in_flight: list[int], out: Path) -> str:
    """What a scheduler lost mid-run took: the chunks in flight whose files are not written in `out`."""
    lost = sorted(j for j in in_flight if not dataset.chunk_path(out, j).exists())
    s = "s" if len(lost) != 1 else ""
    what = f"chunk{s} {spans(lost)} {'were' if s else 'was'} not finished" if lost else "no chunk lost"
    return f"the cluster's scheduler went away mid-run ({plan.describe()}): {what}"


def spans(indices: list[int]) -> str:
    """Chunk numbers as ranges: [0, 1, 2, 5] -> '0-2, 5'."""
    runs: list[list[int]] = []
    for i in indices:
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)
