"""Engines by name. Adding an engine is one module with a `simulate` of the `contract.Engine` shape and
one line here; each is imported on first use, so naming engines loads none of them."""

from __future__ import annotations

import importlib

from mjx_model.contract import Engine

REGISTRY: dict[str, str] = {
    "mjx": "mjx_model.engine",
    "native": "mjx_model.native",
    "thesis": "mjx_model.thesis.engine",
}
"""Engine name -> the module whose `simulate` it is."""
ENGINE_NAMES: tuple[str, ...] = tuple(REGISTRY)


def get_engine(name: str) -> Engine:
    """The engine called `name` (its module imported on first use)."""
    if name not in REGISTRY:
        raise ValueError(f"engine = {name!r} is not allowed: one of {', '.join(ENGINE_NAMES)}")
    return importlib.import_module(REGISTRY[name]).simulate
