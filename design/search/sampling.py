"""How a space's distributions are drawn (`sampling:`): on the unit cube, one column per parameter.

`random` (the default) draws each parameter alone, as spaces always have (their `lhs` ones jointly);
`lhs` puts every distribution in one Latin hypercube; `sobol` is a scrambled Sobol' sequence (space
filling); `saltelli` and `morris` lay the rows out for variance-based and elementary-effects sensitivity
(results.sensitivity reads them back in the same order). `samples` is the draw count for the first three
and the base sample (Saltelli: N blocks of D + 2 rows) or the trajectory count (Morris: N x (D + 1)) for
the last two.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from results.sensitivity import MORRIS_LEVELS, block_size, unit_problem

Sampling = Literal["random", "lhs", "sobol", "saltelli", "morris"]
SAMPLINGS: tuple[str, ...] = ("random", "lhs", "sobol", "saltelli", "morris")
FOR_SENSITIVITY = {"saltelli": "sobol", "morris": "morris"}
"""Samplings laid out for a sensitivity method: sampling -> `analyse --sensitivity` method."""


def n_rows(sampling: Sampling, samples: int, n_parameters: int) -> int:
    """Rows the sampling writes for `samples` and D parameters."""
    if sampling in FOR_SENSITIVITY:
        return samples * block_size(FOR_SENSITIVITY[sampling], n_parameters)
    return samples


def needs_power_of_two(sampling: Sampling) -> bool:
    """Sobol' sequences keep their balance only at powers of two (SALib and scipy warn otherwise)."""
    return sampling in ("sobol", "saltelli")


def unit_sample(sampling: Sampling, samples: int, n_parameters: int, seed: int) -> np.ndarray:
    """(n_rows, n_parameters) points in [0, 1) laid out as the sampling lays them out.

    `random` is not drawn here: the space keeps drawing it per parameter, as its rows always were.
    """
    d = n_parameters
    if sampling == "lhs":
        from scipy.stats import qmc

        return qmc.LatinHypercube(d, seed=np.random.default_rng(seed)).random(samples)
    if sampling == "sobol":
        from scipy.stats import qmc

        return qmc.Sobol(d, scramble=True, seed=np.random.default_rng(seed)).random(samples)
    problem = unit_problem([f"x{j}" for j in range(d)])
    if sampling == "saltelli":
        from SALib.sample import sobol

        return sobol.sample(problem, samples, calc_second_order=False, scramble=True, seed=seed)
    if sampling == "morris":
        from SALib.sample import morris

        return morris.sample(problem, samples, num_levels=MORRIS_LEVELS, seed=seed)
    raise ValueError(f"sampling {sampling!r} is drawn per parameter, not on the unit cube")
