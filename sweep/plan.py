"""A config translated once into what a run needs: the plan of a `run` (design space, scenarios, engine and
its options, controller, constraints and objectives, output folder) or of an `optimise` (its problem and
searcher settings in place of the space), each with the provenance the run folder records.

Built once per command, in one place (here, through sweep.assemble); the runner, the chunk loops and the
end-of-run summary take the plan whole and read no config.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from design.search import problem as prob
from design.search import scenarios as scen
from design.search.space import DesignSpace
from design.settings import OptimiseSpec, StepCheckSpec
from mjx_model.contract import EngineOptions
from mjx_model.controller import Controller
from results import constraints as cons
from sweep import assemble
from sweep.config import HASH_EXCLUDES, SweepConfig


@dataclass(frozen=True)
class Provenance:
    """The config a folder's rows come from, as its manifest records it, and the hash that decides them."""

    name: str
    config: dict[str, Any]
    """The config as run (defaults filled in), JSON-ready."""
    config_hash: str
    source: str
    """The file the config was read from."""
    text: str
    """The YAML text as read."""
    hash_excludes: tuple[str, ...]
    """The top-level keys the hash leaves out."""

    def changed_keys(self, stored: dict[str, Any]) -> list[str]:
        """The top-level keys (among those hashed) whose values differ between `stored` and this config."""
        current, skip = self.config, self.hash_excludes
        keys = set(stored) | set(current)
        return sorted(k for k in keys if k not in skip and stored.get(k) != current.get(k))


@dataclass(frozen=True)
class RunPlan:
    """What `hopsweep run` simulates and where it writes it."""

    space: DesignSpace
    scenarios: scen.Scenarios | None
    """Every design under every scenario (None without a `scenarios:` section)."""
    engine: str
    """The engine's name (mjx_model.engines)."""
    options: EngineOptions
    controller: Controller
    constraints: tuple[cons.Constraint, ...]
    objectives: tuple[cons.Objective, ...]
    chunk_size: int
    """The config's chunk_size: with scenarios, the most variants (design x scenario) per engine call."""
    output: Path
    """The run folder the config names (a run's `output=` overrides it)."""
    provenance: Provenance
    step_check: StepCheckSpec | None = None
    """How many designs the end of the run re-simulates at half their step (None: none)."""
    seed: int = 0
    """The config's seed (the step check's sample)."""


@dataclass(frozen=True)
class OptimisePlan:
    """What `hopsweep optimise` searches, how, and where it writes the search."""

    problem: prob.Problem
    spec: OptimiseSpec
    seed: int
    check_engine: str
    """The engine that re-checks the answers (the config's)."""
    scenarios: scen.Scenarios | None
    """Every design under every scenario, judged by the problem's objectives."""
    chunk_size: int
    output: Path
    """The folder that holds `_optimise/` (an optimise's `output=` overrides it)."""
    provenance: Provenance


def _provenance(cfg: SweepConfig, include_optimise: bool) -> Provenance:
    return Provenance(
        name=cfg.name,
        config=cfg.as_dict(),
        config_hash=cfg.config_hash(include_optimise=include_optimise),
        source=cfg.source,
        text=cfg.text,
        hash_excludes=HASH_EXCLUDES[include_optimise],
    )


def build(cfg: SweepConfig) -> RunPlan:
    """The plan of a sweep of `cfg`.

    Raises:
      ConfigError: a design of the space is not physical, or the space is too big (naming key and line).
    """
    sc = assemble.scenarios(cfg)
    return RunPlan(
        space=assemble.design_space(cfg, sc),
        scenarios=sc,
        engine=cfg.engine,
        options=cfg.engine_options(),
        controller=cfg.controller.build(),
        constraints=tuple(cfg.constraint_list()),
        objectives=tuple(cfg.objective_list()),
        chunk_size=cfg.chunk_size,
        output=cfg.output_dir(),
        provenance=_provenance(cfg, include_optimise=False),
        step_check=cfg.step_check_spec(),
        seed=cfg.seed,
    )


def build_optimise(cfg: SweepConfig) -> OptimisePlan:
    """The plan of an optimise of `cfg`.

    Raises:
      ConfigError: no `optimise:` section, or one the search engine cannot serve.
    """
    problem, sc = assemble.optimise_setup(cfg)
    return OptimisePlan(
        problem=problem,
        spec=cfg.optimise,  # type: ignore[arg-type]  (optimise_setup refused a config without one)
        seed=cfg.seed,
        check_engine=cfg.engine,
        scenarios=sc,
        chunk_size=cfg.chunk_size,
        output=cfg.output_dir(),
        provenance=_provenance(cfg, include_optimise=True),
    )
