"""The designs `hopsweep simulate` is asked for: `--design FIELD=VALUE,...` over a config's fixed values,
or `--row N` of its design space (the config's fixed design when neither is given)."""

from __future__ import annotations

import dataclasses

import numpy as np

from design.search import keyvalue
from design.search.space import DesignSpace
from mjx_model.params import Design


class ChoiceError(ValueError):
    """A --design or --row argument that does not name a design of the config."""


def parse_design(text: str) -> dict[str, float | str]:
    """Parse one --design argument (`FIELD=VALUE[,FIELD=VALUE...]`, design.search.keyvalue) into
    {field: float, or actuator: catalogue name}.

    Raises:
      ChoiceError: naming the bad item and what is allowed.
    """
    try:
        out = keyvalue.design_values([text], "--design")
    except keyvalue.KeyValueError as e:
        raise ChoiceError(str(e)) from None
    if not out:
        raise ChoiceError(f"--design {text!r} sets no field: give FIELD=VALUE[,FIELD=VALUE...]")
    return out


def design_from(space: DesignSpace, values: dict[str, float | str]) -> Design:
    """The config's fixed values (on its catalogue actuator), then `values`.

    Args:
      space: the config's design space.
      values: field values (every field the config varies must be here), and maybe `actuator`.

    Returns:
      The (validated) scalar design.

    Raises:
      ChoiceError: a varied field left unset.
      DesignError: a non-physical value.
    """
    varied = [name for name, _ in space.axes] + list(space.sampled)
    unset = [f for f in varied if f not in values]
    if unset:
        raise ChoiceError(
            f"{unset[0]} varies in the config; give its value with --design {unset[0]}=VALUE, or pick "
            f"a row of the design space with --row N (0 <= N < {space.n_variants})"
        )
    actuator = values.get("actuator", space.fixed_actuator)
    base = Design.from_catalogue(actuator) if actuator is not None else Design()
    numbers = {k: v for k, v in values.items() if k != "actuator"}
    return dataclasses.replace(base, **{**space.fixed, **numbers}).validated()


def choose(space: DesignSpace, designs: list[str], rows: list[int]) -> list[Design]:
    """The designs named by --design strings, then by --row numbers; the config's fixed design if none.

    Args:
      space: the config's design space (its fixed values, and the rows --row picks from).
      designs: `FIELD=VALUE[,...]` strings, one design each.
      rows: row numbers of the config's design space, one design each.

    Returns:
      The (validated) scalar designs, in that order.

    Raises:
      ChoiceError, DesignError: bad arguments.
    """
    chosen = [design_from(space, parse_design(t)) for t in designs]
    for r in rows:
        if not 0 <= r < space.n_variants:
            raise ChoiceError(f"--row {r} is not allowed: 0 <= N < {space.n_variants}")
        cols, _ = space.rows(np.asarray([r]))
        chosen.append(Design.from_columns(cols, 1).row(0))
    return chosen or [design_from(space, {})]
