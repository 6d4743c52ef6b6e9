"""Every refusal `run` and `optimise` make before they simulate, made without simulating: what `check` runs.

The schema and the checks across keys (sweep.config) come first; then what needs the design layer: every
row of the design space and its scenarios, the optimisation problem (its search engine, its reference
design), the cluster plan (without connecting: the packages and the batch queue's submit command), and
the output folder (created and removed again, so a folder that cannot be made is found before a run).
Each problem is one `file:line: key: message` line, and every one of them is reported at once.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from results.lock import folder_problem
from sweep import assemble
from sweep.cluster import ClusterError, plan
from sweep.config import ConfigError, SweepConfig


def problems(cfg: SweepConfig, output: Path | None = None) -> list[str]:
    """Each problem `run` or `optimise` would refuse `cfg` with, as a message naming key and line.

    Args:
      cfg: a config that parsed (sweep.config.parse).
      output: the run folder, if another than the config's.
    """
    found = [*_space(cfg), *_optimise(cfg), *_cluster(cfg), *_folder(cfg, output or cfg.output_dir())]
    return list(dict.fromkeys(found))  # the space's problems may come back through the optimise problem


def check(cfg: SweepConfig, output: Path | None = None) -> None:
    """Raise ConfigError with every problem of `problems` (nothing when there are none)."""
    found = problems(cfg, output)
    if found:
        raise ConfigError(found)


def _space(cfg: SweepConfig) -> list[str]:
    try:
        assemble.design_space(cfg)
    except ConfigError as e:
        return e.problems
    return []


def _optimise(cfg: SweepConfig) -> list[str]:
    """The optimise problem as `hopsweep optimise` builds it (search engine, gradient, reference design)."""
    if cfg.optimise is None:
        return []
    try:
        assemble.optimise_problem(cfg)
    except ConfigError as e:
        return e.problems
    return []


def _cluster(cfg: SweepConfig) -> list[str]:
    """The plan of `cluster:` and what starting it needs on this machine (no scheduler is contacted)."""
    where = cfg.where(("cluster",))
    try:
        p = plan(cfg.cluster)
    except ClusterError as e:
        return [f"{where}: {e}"]
    from sweep import distributed  # Dask itself loads only when a plan uses it

    problem = distributed.start_problem(p)
    return [f"{where}: {problem}"] if problem else []


def _folder(cfg: SweepConfig, out: Path) -> list[str]:
    """The run folder: a folder there, or one that can be made (tried: made and removed again)."""
    where = cfg.where(("output",)) if cfg.output else cfg.source
    problem = folder_problem(out)
    if problem is None:
        problem = _writable(out)
    return [f"{where}: {problem}"] if problem else []


def _writable(out: Path) -> str | None:
    """Make a file in `out` (or a folder in its nearest existing parent) and remove it; why not, if not."""
    base = out
    while not base.exists() and base != base.parent:
        base = base.parent
    try:
        if base == out:
            fd, name = tempfile.mkstemp(dir=out, prefix=".hopsweep-check-")
            os.close(fd)
            os.unlink(name)
        else:
            os.rmdir(tempfile.mkdtemp(dir=base, prefix=".hopsweep-check-"))
    except OSError as e:
        verb = "is not writable" if base == out else f"cannot be created in {base}"
        return f"output {out} {verb}: {e.strerror or e}"
    return None
