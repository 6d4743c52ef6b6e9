"""Distributions judged by the ends of their ranges, not by what one seed draws.

A design field's own bounds are checked on each range's ends by sweep.config. The checks across fields
(actuator_stroke_m <= actuator_max_stroke_m, actuator_attach_depth_m < leg_rest_length_m) are checked
here: the design space with every distribution replaced by its two ends, and each scenario tolerance at
both ends of its band, must hold only physical designs. Both checks are monotone in each field, so the
ends are the worst cases, and a config passes or fails whatever the seed draws.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from design.search import scenarios as scen
from design.search.space import DesignSpace
from design.search.spec import DISTRIBUTIONS, SettingError, Values

MAX_END_ROWS = 1_000_000
"""The most rows the ends' space may have to be checked (grid x 2^distributions); beyond it only the
drawn rows are checked (design.search.space), as before."""
MAX_TOLERANCES = 12
"""The most toleranced fields whose 2^k band corners are checked."""


PAIRS = {"actuator_stroke_m": "actuator_max_stroke_m", "actuator_attach_depth_m": "leg_rest_length_m"}
"""The checks across fields of mjx_model.params.Design.validated: the field it names -> the other one."""


def check(cfg, space: DesignSpace, sc: scen.Scenarios | None) -> None:
    """Raise SettingError naming the key whose range (not only its draws) reaches a non-physical design.

    Run before the drawn rows are checked (design.search.space), so the message is the same at every seed.

    Args:
      cfg: the validated SweepConfig.
      space: its design space.
      sc: its scenarios, or None.
    """
    drawn = {f for f, v in cfg.design_spec() if isinstance(v, tuple(DISTRIBUTIONS.values()))}
    ends = _ends_space(cfg, space.chunk_size)
    corners = _band_corners(cfg, sc)
    if ends is None and corners is None:
        return  # nothing drawn: the rows themselves are checked next (design.search.space)
    base = ends if ends is not None else space
    try:
        base.validate()
    except SettingError as e:
        field = e.path[-1] if e.path else None
        if field not in drawn and PAIRS.get(field) not in drawn:
            raise  # a fixed value or a grid point: as the drawn space says it
        path = e.path if field in drawn else (*e.path[:-1], PAIRS[field])
        raise SettingError(path, f"at an end of a range (whatever the seed draws): {e.message}") from None
    for i in range(base.n_chunks if corners is not None else 0):
        try:
            corners.check(base.chunk(i).designs)
        except SettingError as e:
            message = e.message.removeprefix("under a scenario, ")
            raise SettingError(
                e.path, f"at an end of its band (whatever the seed draws): {message}"
            ) from None


def _ends_space(cfg, chunk_size: int) -> DesignSpace | None:
    """The design space with each distribution as the grid of its two ends (None: no distribution, or too
    many rows to check)."""
    spec = cfg.design_spec()
    ends = {
        f: Values(values=list(next(iter(v.model_dump().values()))))
        for f, v in spec
        if isinstance(v, tuple(DISTRIBUTIONS.values()))
    }
    if not ends or cfg.designs is not None:
        return None
    try:
        space = DesignSpace(spec.model_copy(update=ends), None, None, cfg.seed, chunk_size)
    except SettingError:  # more rows than any space may have: too many to check
        return None
    return space if space.n_variants <= MAX_END_ROWS else None


def _band_corners(cfg, sc: scen.Scenarios | None) -> scen.Scenarios | None:
    """Scenarios at every corner of the tolerance bands (each factor 1 - t or 1 + t), conditions left out
    (no check across fields involves them); None without tolerances or with too many."""
    if sc is None or not sc.factors or len(sc.factors) > MAX_TOLERANCES:
        return None
    spreads = [cfg.scenarios.tolerance[f] for f in sc.factors]
    corners = np.array(list(itertools.product(*[(1.0 - t, 1.0 + t) for t in spreads])))
    factors = {f: corners[:, k] for k, f in enumerate(sc.factors)}
    return dataclasses.replace(sc, values={}, factors=factors, n=len(corners))
