"""A run's global sensitivity (`hopsweep analyse RUN --sensitivity sobol|morris`), from its stored config.

The config says how the run was sampled and which distributions its parameters came from; the analysis
(results.sensitivity) needs both, and the rows in the sampler's order.
"""

from __future__ import annotations

from design.search.sampling import FOR_SENSITIVITY
from results import constraints as cons
from results import sensitivity as sens
from results.analyse import Run
from sweep import assemble


class SensitivityError(ValueError):
    """The run was not sampled for the method asked, or is not finished."""


def outputs(run: Run) -> list[str]:
    """The columns a designer asks about: every objective and constrained column of the run, and the margin
    of a constraint against a rated limit (elsewhere a margin is its column shifted: the same indices)."""
    names = [column for column, _ in run.objectives] + list(run.constraints)
    names += [cons.margin_name(k) for k, bounds in run.constraints.items() if "rated" in bounds.values()]
    return [n for n in dict.fromkeys(names) if n in run.rows]


def analyse(run: Run, method: sens.Method) -> sens.Sensitivity:
    """Sobol or Morris indices of every objective, constrained column, margin and of failure.

    Raises:
      SensitivityError: the run's sampling is not the method's (saltelli for sobol, morris for morris), or
        it holds fewer rows than its design space (an interrupted run: finish it with --resume).
    """
    cfg = assemble.stored_config(run.manifest, run.path)
    wanted = {m: s for s, m in FOR_SENSITIVITY.items()}[method]
    if cfg.sampling != wanted:
        raise SensitivityError(
            f"--sensitivity {method} needs a run sampled for it (`sampling: {wanted}` and `samples: N` in "
            f"the config); {run.path} was sampled with `sampling: {cfg.sampling}`"
        )
    space = assemble.design_space(cfg)
    if len(run.rows) != space.n_variants:
        raise SensitivityError(
            f"{run.path} holds {len(run.rows)} of its {space.n_variants} rows: finish it with "
            f"`hopsweep run CONFIG --resume` first"
        )
    rows = run.rows.sort_values("variant", kind="stable").reset_index(drop=True)
    return sens.analyse(rows, space.parameters(), outputs(run), method, seed=cfg.seed)


def of_sampled_run(run: Run) -> sens.Sensitivity | None:
    """The indices of a finished run sampled for them (saltelli or morris); None for any other run."""
    cfg = assemble.stored_config(run.manifest, run.path)
    if cfg.sampling not in FOR_SENSITIVITY:
        return None
    try:
        return analyse(run, FOR_SENSITIVITY[cfg.sampling])
    except SensitivityError:
        return None  # an unfinished run: its report shows what it has
