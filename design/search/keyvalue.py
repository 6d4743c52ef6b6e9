"""`KEY=VALUE` design values from the command line (`hopsweep mjcf --set`, `hopsweep simulate --design`):
one parser, so both options take the same text and refuse bad text with the same messages."""

from __future__ import annotations

from collections.abc import Iterable

from mjx_model import catalogue
from mjx_model.params import Design


class KeyValueError(ValueError):
    """A `KEY=VALUE` argument that does not set design values (the message names it and what is allowed)."""


def design_values(args: Iterable[str], option: str) -> dict[str, float | str]:
    """Parse command-line values, each `KEY=VALUE` or a comma list `KEY=VALUE,KEY=VALUE`.

    Args:
      args: the option's values (all of them merged into one design).
      option: the option's name, for messages (`--set`, `--design`).

    Returns:
      {field: float, or actuator: catalogue name}, in the order given.

    Raises:
      KeyValueError: an item without `=`, a key that is neither `actuator` nor a Design field, a key given
        twice, an actuator not in the catalogue, or a field value that is not a number.
    """
    fields = Design.field_names()
    out: dict[str, float | str] = {}
    for item in (p.strip() for arg in args for p in arg.split(",") if p.strip()):
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep:
            raise KeyValueError(f"{option} {item!r} is not KEY=VALUE; allowed: KEY=VALUE[,KEY=VALUE...]")
        if key in out:
            raise KeyValueError(f"{option} {item}: {key} is given twice; give each key once")
        if key == "actuator":
            if value not in catalogue.CATALOGUE:
                raise KeyValueError(
                    f"{option} actuator={value!r} is not allowed: one of {', '.join(catalogue.CATALOGUE)}"
                )
            out[key] = value
        elif key in fields:
            try:
                out[key] = float(value)
            except ValueError:
                raise KeyValueError(f"{option} {key}={value!r} is not allowed: a number") from None
        else:
            raise KeyValueError(
                f"{option} {key!r} is not a design field; allowed: actuator, {', '.join(fields)}"
            )
    return out
