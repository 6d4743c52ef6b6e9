"""The Python API for notebooks and scripts: load a config, run it, read its rows, analyse, optimise, report.

A thin layer over the library, one call each, doing what the `hopsweep` commands do without the
printing; docs/guide/python-api.md shows it at work. Errors are the library's: ConfigError for a bad
config (naming key and line), RunFolderError for a folder that cannot be read or written.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from results.analyse import Analysis, Run
from results.dataset import RunFolderError
from sweep.config import ConfigError, SweepConfig

if TYPE_CHECKING:
    import optuna

    from design.search.optimise import Outcome
    from results.sensitivity import Sensitivity
    from sweep.runner import RunResult

__all__ = [
    "ConfigError",
    "RunFolderError",
    "load_config",
    "parse_config",
    "run",
    "read_rows",
    "load_run",
    "analyse",
    "optimise",
    "report",
    "sensitivity",
    "export_optuna",
]


def load_config(path: str | Path) -> SweepConfig:
    """Read and validate a YAML config file (sweep.config.load).

    Raises:
      ConfigError: every problem found, each as `file:line: key: what is wrong; what is allowed`.
    """
    from sweep import config

    return config.load(path)


def parse_config(text: str, source: str = "<config>") -> SweepConfig:
    """Validate a YAML config given as text (sweep.config.parse); `source` names it in messages.

    Raises:
      ConfigError: as load_config.
    """
    from sweep import config

    return config.parse(text, source)


def _config(config: SweepConfig | str | Path) -> SweepConfig:
    return config if isinstance(config, SweepConfig) else load_config(config)


def _configure_jax() -> None:
    """float64 and one XLA device per core, as the CLI sets them (before the first simulation)."""
    from mjx_model import runtime

    runtime.configure(quiet=True)


def run(
    config: SweepConfig | str | Path,
    *,
    output: str | Path | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
) -> RunResult:
    """Simulate every design of a config into its run folder, as `hopsweep run` (sweep.runner.run).

    Args:
      config: a config (load_config) or the path of its YAML file.
      output: the run folder (default: the config's `output`, else `runs/<name>`).
      resume: finish a run already in the folder, skipping its written chunks.
      overwrite: replace a run already in the folder.
      progress: show progress on stderr.

    Returns:
      The runner's RunResult: `output` (the folder), chunks run and skipped, the manifest.

    Raises:
      ConfigError: a design of the space is not physical.
      RunFolderError: the folder holds another run (or this one, without resume or overwrite).
    """
    cfg = _config(config)
    _configure_jax()
    from sweep import progress as bars
    from sweep import runner

    shown = bars.for_stream(sys.stderr) if progress else None
    return runner.run(cfg, output=output, resume=resume, overwrite=overwrite, progress=shown)


def read_rows(run_dir: str | Path, columns: list[str] | None = None) -> pd.DataFrame:
    """A run's rows as a DataFrame, one per design in variant order (results.dataset.read_run).

    The columns are those of the results reference (docs/reference/columns.md); `columns` reads only
    those.

    Raises:
      RunFolderError: no run there, or no finished chunk.
    """
    from results import dataset

    return dataset.read_run(run_dir, columns)


def load_run(run_dir: str | Path) -> Run:
    """A run folder read into memory: manifest, config as run and rows (results.analyse.load_run).

    Raises:
      RunFolderError: the folder cannot be read as a run.
    """
    from results import analyse as an

    return an.load_run(run_dir)


def analyse(run: Run | str | Path, where: str | None = None) -> Analysis:
    """What `hopsweep analyse` shows, as DataFrames: counts, best designs, constraints, sensitivities.

    Args:
      run: a loaded run (load_run) or its folder.
      where: a pandas query over the columns (e.g. `"spring_k_n_per_m > 3000"`), or None for every row.

    Raises:
      RunFolderError: the folder cannot be read as a run.
    """
    from results import analyse as an

    return an.analyse(run if isinstance(run, Run) else load_run(run), where)


def optimise(
    config: SweepConfig | str | Path,
    *,
    output: str | Path | None = None,
    resume: bool = False,
    progress: bool = False,
) -> Outcome:
    """Search a config's `optimise:` parameters and re-check the answers, as `hopsweep optimise`
    (sweep.runner.optimise); writes `<output>/_optimise/`.

    Returns:
      The Outcome: the search history and the re-checked designs (DataFrames) and their summary.

    Raises:
      ConfigError: no `optimise:` section, or one the search engine cannot serve.
      RunFolderError: resume on a search of another config, or another process holds the folder.
    """
    cfg = _config(config)
    _configure_jax()
    from sweep import progress as bars
    from sweep import runner

    shown = bars.for_stream(sys.stderr) if progress else None
    return runner.optimise(cfg, output=output, resume=resume, progress=shown)


def report(run_dir: str | Path, output: str | Path | None = None) -> dict[str, Path]:
    """Write a run's report (report.html, report.md, figures/), as `hopsweep report` (design.report.build).

    Args:
      run_dir: the run folder.
      output: where to write it (default: `<run_dir>/_report`).

    Returns:
      The paths written: "html", "markdown", "figures".

    Raises:
      RunFolderError: the run cannot be read, or its stored config is not valid here.
    """
    _configure_jax()
    from design.report import report as rep
    from sweep import assemble, sensitivity

    run = load_run(run_dir)
    settings = assemble.report_settings(
        assemble.stored_config(run.manifest, Path(run_dir)), sensitivity.of_sampled_run(run)
    )
    return rep.build(run, settings, output)


def sensitivity(run: Run | str | Path, method: str = "sobol") -> Sensitivity:
    """Sobol (a run with `sampling: saltelli`) or Morris (`sampling: morris`) indices of every objective,
    constrained column and of failure itself, as `hopsweep analyse --sensitivity` (sweep.sensitivity).

    Returns:
      The Sensitivity: `.outputs[column][parameter]` holds S1, S1_conf, ST, ST_conf (Morris: mu_star,
      mu_star_conf, sigma); `.table()` is the same as one DataFrame.

    Raises:
      SensitivityError: the run was not sampled for the method, or is not finished.
    """
    from sweep import sensitivity as sens

    return sens.analyse(run if isinstance(run, Run) else load_run(run), method)


def export_optuna(run: Run | str | Path, storage: str, study: str | None = None) -> optuna.Study:
    """Write a run into an Optuna storage (a database URL or a journal file path), one trial per row, as
    `hopsweep export --optuna` (sweep.export); `study` defaults to the config's name.

    Raises:
      ExportError: the study exists already in the storage, or the run varies nothing.
    """
    from sweep import export

    loaded = run if isinstance(run, Run) else load_run(run)
    return export.to_optuna(loaded, storage, study or loaded.config.get("name") or loaded.path.name)
