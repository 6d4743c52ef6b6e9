"""nsga2 on a 2-objective problem (issue 14): no grid row dominates its front by more than FRONT_MARGIN.

The problem is test_optimise's two-parameter one (thesis engine, stance >= 0.16 s) with a second
objective: the lightest hopper against the largest energy margin per hop, a trade-off along the softest
springs that keep the stance (the heavier the body, the more the screw puts in). The reference is a 21 x
21 log grid over the same bounds (441 designs, the same engine); nsga2 gets 16 trials x 12 generations
(192 trials), and its front is the re-checked feasible trial designs.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_optimise import TWO_PARAMETERS

from results.analyse import pareto_mask
from sweep import config, runner

OBJECTIVES = [("total_mass_kg", "minimise"), ("energy_margin_j", "maximise")]
PROBLEM = TWO_PARAMETERS.replace(
    "  - minimise: total_mass_kg\n", "  - minimise: total_mass_kg\n  - maximise: energy_margin_j\n"
)
GRID = PROBLEM.replace(
    "design: {actuator: CARE33H,",
    "design: {body_mass_kg: {logspace: [1.0, 10.0, 21]}, spring_k_n_per_m: {logspace: [1000, 8000, 21]}, "
    "actuator: CARE33H,",
).replace("name: two", "name: two\nchunk_size: 441")
NSGA2 = PROBLEM.replace("starts: 4", "starts: 16\n  method: nsga2").replace("steps: 40", "steps: 12")
FRONT_MARGIN = 0.03
"""How far a grid row may beat a front point in every objective at once, as a share of each objective's
range over the grid's feasible designs (8.2 kg of mass, 2.2 J of margin). A 21-point log grid steps 12%
in body mass (7% of the mass range at 5 kg), so 3% is under half a grid step: a front point the grid
beats by less is as good as the grid can tell. Measured on the DC motor (the configs' default) with
Optuna's default mutation: 2.4% at 16 trials x 12 and x 14 generations, 3.7% at x 10. With the ideal
servo (`actuator_model: ideal`, before issue 12): 2.0% at x 10 (1.3% against a 31 x 31 grid), 6.7% at
x 12 and x 14, 5.1% at 12 x 8: the measure is the worst front point, so one trial left short of the
front by the search's end is enough to miss. With nsga2's polynomial mutation of every coordinate at a
fixed index of 10: 2.6% at x 12 (seed 0); over seeds 0-23, median 1.8%, worst 4.2%, 23 of 24 within 3%
(Optuna's default mutation, seeds 0-11: median 2.8%, worst 4.9%, 7 of 12). With the present setting
(design/search/optuna_search.NSGA2_*: crossover share 0.5, index rising 2 -> 80): 0.2% at seed 0; over seeds
0-23 median 1.55%, worst 7.9%, 20 of 24 within 3% (the late generations move less, so a front left with
a gap fills it less often; two fronts of 24 stop short of 9 kg)."""


def dominance(front: pd.DataFrame, grid: pd.DataFrame) -> float:
    """The most any grid row beats any front point in its least-beaten objective, in shares of each
    objective's range over `grid` (<= 0: no grid row dominates any front point)."""
    cols = [c for c, _ in OBJECTIVES]
    sign = np.array([1.0 if s == "minimise" else -1.0 for _, s in OBJECTIVES])
    g, f = grid[cols].to_numpy() * sign, front[cols].to_numpy() * sign
    span = g.max(axis=0) - g.min(axis=0)
    return float(np.min((f[:, None, :] - g[None, :, :]) / span, axis=2).max())


@pytest.mark.slow
def test_nsga2_front_is_not_dominated_by_the_grid(tmp_path):
    rows = pd.read_parquet(runner.run(config.parse(GRID), output=tmp_path / "grid").output)
    grid = rows[rows["feasible"]]
    assert len(rows) == 441 and 50 < len(grid) < 441  # the constraint cuts the box
    out = runner.optimise(config.parse(NSGA2), output=tmp_path / "nsga2")
    d = out.designs
    front = d[d["feasible"] & d["source"].str.startswith("trial")]
    assert len(front) >= 8  # a front, not a point
    assert pareto_mask(front, OBJECTIVES).sum() >= 8
    assert dominance(front, grid) <= FRONT_MARGIN
    # The front spans the trade-off: from under 3.5 kg to over 9 kg, as the grid's front does.
    assert front["total_mass_kg"].min() < 3.5 and front["total_mass_kg"].max() > 9.0
