"""Every column a constraint or objective may name, as traced functions of the design (for the optimiser).

The metrics are `mjx_model.metrics.summarise` itself, run on jax arrays inside jit.
"""

from __future__ import annotations

from mjx_model import hopstate, metrics, params
from mjx_model.params import Design


def columns(s: hopstate.HopState, d: Design) -> dict:
    """Design fields, derived quantities and metrics of the final carry `s` of designs `d`, traced."""
    fields = {k: getattr(d, k) for k in Design.field_names()}
    return {**fields, **params.derived(d), **metrics.summarise(s, d)}
