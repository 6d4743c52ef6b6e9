"""The searcher interface: `init / ask / tell`, pure functions over a state (evosax's shape).

A searcher asks for a batch of designs, the runner (sweep.runner.drive) simulates it as one chunk, writes
it to the run folder, and tells the searcher the chunk's rows. Because `ask` depends only on the state
and `tell` only on the state and the rows, a search interrupted at any point replays exactly from its
chunk files: the runner re-asks, reads the finished chunk instead of simulating it, and tells it again.
The grid is the simplest searcher: it asks for the design space's chunks in order and needs no rows back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pandas as pd

from design.search.space import DesignSpace
from mjx_model.params import Design


@dataclass(frozen=True)
class Ask:
    """One batch to simulate: the designs (padded batch), their catalogue names and extra columns.

    designs: the batch the engine runs (may be padded beyond the real rows, as a chunk is).
    actuator: (n,) catalogue name per real row (None where none); n = the chunk's rows.
    tags: extra columns of the chunk's rows (each (n,)), e.g. the start and step of a gradient search.
    engine: the engine to run it on; None for the run's engine (the config's).
    needs_rows: whether `tell` reads the rows (the grid does not, so a resume reads no finished chunk).
    """

    designs: Design
    actuator: np.ndarray
    tags: dict[str, np.ndarray] = field(default_factory=dict)
    engine: str | None = None
    needs_rows: bool = True

    @property
    def n_rows(self) -> int:
        """Real (unpadded) rows."""
        return len(self.actuator)


class Searcher(Protocol):
    """Anything the runner can drive: a state, the next batch it wants, and what it learns from rows."""

    def init(self) -> Any:
        """The state before the first ask."""
        ...

    def ask(self, state: Any) -> Ask | None:
        """The next batch (a pure function of the state), or None when the search is over."""
        ...

    def tell(self, state: Any, ask: Ask, rows: pd.DataFrame | None) -> Any:
        """The state after `ask` was simulated into `rows` (None when ask.needs_rows is False)."""
        ...

    def total_rows(self) -> int | None:
        """How many rows the whole search will simulate, for progress (None if unknown)."""
        ...


@dataclass(frozen=True)
class GridSearcher:
    """Every design of a space, chunk by chunk, in row order: `hopsweep run`."""

    space: DesignSpace

    def init(self) -> int:
        return 0

    def ask(self, state: int) -> Ask | None:
        if state >= self.space.n_chunks:
            return None
        chunk = self.space.chunk(state)
        return Ask(designs=chunk.designs, actuator=chunk.actuator, needs_rows=False)

    def tell(self, state: int, ask: Ask, rows: pd.DataFrame | None) -> int:
        return state + 1

    def total_rows(self) -> int:
        return self.space.n_variants
