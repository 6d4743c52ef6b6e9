"""From a validated config to the design layer's objects: its design space, optimisation problem, report
settings. A setting the design layer refuses (design.search.spec.SettingError) becomes a ConfigError naming
the key and its line."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from design.search import problem as prob
from design.search import scenarios as scen
from design.search.space import DesignSpace
from design.search.spec import SettingError
from mjx_model.params import DesignError
from results.dataset import RunFolderError
from sweep import ranges
from sweep.config import ConfigError, SweepConfig, parse

if TYPE_CHECKING:  # the report (matplotlib, 0.3 s to import) loads only when one is built
    from design.report.report import Settings
    from results.sensitivity import Sensitivity


def design_space(cfg: SweepConfig, sc: scen.Scenarios | None = None) -> DesignSpace:
    """The config's design space, every row checked (under every scenario of `sc`, default the config's).

    Raises:
      ConfigError: naming the key (and line) that makes the space too big or sets a non-physical value.
    """
    sc = scenarios(cfg) if sc is None else sc
    chunk_size = cfg.chunk_size if sc is None else sc.designs_per_chunk(cfg.chunk_size)
    try:
        space = DesignSpace(cfg.design_spec(), cfg.designs, cfg.samples, cfg.seed, chunk_size, cfg.sampling)
        ranges.check(cfg, space, sc)  # at the ends of every range first: the same verdict at any seed
        space.validate()
        for i in range(space.n_chunks if sc is not None else 0):
            sc.check(space.chunk(i).designs)
    except SettingError as e:
        raise ConfigError([f"{cfg.where(e.path)}: {e.message}"]) from None
    return space


def scenarios(cfg: SweepConfig, objectives: list | None = None) -> scen.Scenarios | None:
    """The config's scenarios (None without a `scenarios:` section), judged by its constraints and
    `objectives` (default the config's)."""
    if cfg.scenarios is None:
        return None
    objectives = cfg.objective_list() if objectives is None else objectives
    return scen.Scenarios.build(cfg.scenarios, cfg.seed, cfg.constraint_list(), objectives)


def optimise_problem(cfg: SweepConfig) -> prob.Problem:
    """The optimisation problem of the config's `optimise:` section (see optimise_setup)."""
    return optimise_setup(cfg)[0]


def optimise_setup(cfg: SweepConfig) -> tuple[prob.Problem, scen.Scenarios | None]:
    """The optimisation problem of the config's `optimise:` section, and its scenarios (judged by the
    problem's objectives: the config's, or the one it searches), checked on the box's corners and centre.

    Raises:
      ConfigError: no `optimise:` section, or one the search engine cannot serve.
    """
    if cfg.optimise is None:
        raise ConfigError(
            [f"{cfg.source}: no `optimise:` section; hopsweep optimise needs one (parameters, bounds, ...)"]
        )
    try:
        problem = prob.build(
            cfg.optimise,
            cfg.design_spec(),
            cfg.constraint_list(),
            cfg.objective_list(),
            cfg.controller.build(),
            cfg.engine_options(),
        )
        sc = scenarios(cfg, list(problem.objectives))
        if sc is not None:
            sc.check(problem.designs(np.array([[0.0], [0.5], [1.0]]) * np.ones(len(problem.axes))))
        return problem, sc
    except SettingError as e:
        raise ConfigError([f"{cfg.where(e.path)}: {e.message}"]) from None
    except DesignError as e:  # the reference design (the first start) is not physical
        given = cfg.optimise.reference
        path = ("optimise", "reference", e.field_name) if e.field_name in given else ("optimise", "reference")
        path = path if given else ("design", e.field_name)
        raise ConfigError([f"{cfg.where(path)}: the reference design (the first start): {e}"]) from None


def stored_config(manifest: dict[str, Any], folder: Path) -> SweepConfig:
    """The config a run folder's manifest recorded, parsed again by the config parser.

    Raises:
      RunFolderError: the manifest holds no config text, or one this hopsweep refuses.
    """
    text = manifest.get("config_yaml")
    if not isinstance(text, str):
        raise RunFolderError(f"{folder}: the manifest records no config (config_yaml)")
    try:
        return parse(text, f"{folder}/_manifest.json:config_yaml")
    except ConfigError as e:
        raise RunFolderError(f"{folder}: the run's stored config is not valid here:\n{e}") from None


def report_settings(cfg: SweepConfig, indices: Sensitivity | None = None) -> Settings:
    """What the report takes of a run's config, and the run's global sensitivity where it has one."""
    from design.report.report import Settings

    return Settings(
        report=cfg.report,
        options=cfg.engine_options(),
        controller=cfg.controller.build(),
        sensitivity=indices,
    )
