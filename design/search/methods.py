"""`optimise.method` -> its searcher: the smoothed-gradient Adam search, or one of Optuna's samplers."""

from __future__ import annotations

from design.search import problem as prob
from design.search.optimise import AdamSearcher, Evaluator
from design.search.searchers import Searcher
from design.settings import OptimiseSpec


def searcher(
    problem: prob.Problem, spec: OptimiseSpec, seed: int, evaluator: Evaluator | None = None
) -> Searcher:
    """The searcher of `spec.method` (imported on first use: Optuna loads only when asked for)."""
    if spec.method == "adam":
        return AdamSearcher(problem, spec, seed, evaluator=evaluator)
    from design.search.optuna_search import OptunaSearcher

    return OptunaSearcher(problem, spec, seed)
