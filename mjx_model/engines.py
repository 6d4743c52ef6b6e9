"""Engines by name: every engine maps (designs, controller, options) to the same SimResult."""

from __future__ import annotations

from collections.abc import Callable

from mjx_model.controller import Controller
from mjx_model.engine import EngineOptions, SimResult
from mjx_model.params import Design

Engine = Callable[[Design, Controller, EngineOptions], SimResult]
ENGINE_NAMES: tuple[str, ...] = ("mjx", "native", "thesis")


def get_engine(name: str) -> Engine:
    """The engine called `name` (imported on first use)."""
    if name == "mjx":
        from mjx_model.engine import simulate
    elif name == "native":
        from mjx_model.native import simulate
    elif name == "thesis":
        from mjx_model.thesis.engine import simulate
    else:
        raise ValueError(f"engine = {name!r} is not allowed: one of {', '.join(ENGINE_NAMES)}")
    return simulate
