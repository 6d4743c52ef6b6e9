"""Design spaces: a config's grids, draws or explicit list as numbered rows of designs, served in chunks.

Row r of a grid-and-draws space is grid point r // samples (first design field slowest, in Design's
field order, the actuator first) crossed with draw r % samples; every grid point sees the same draws.
A row's design is the catalogue actuator's (if any), then the config's values on top. The raibert
controller's gains (params.CONTROLLER_FIELDS, written under `controller:`) are design fields, the last
ones, so they are axes and draws like any other (`SweepConfig.design_spec` merges them into the spec).
Rows are computed on demand, so chunk i (rows [i * chunk_size, (i + 1) * chunk_size)) is independent
of every other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from design.search import sampling as smp
from design.search.spec import (
    ActuatorValues,
    DesignRow,
    DesignSpec,
    Lhs,
    Linspace,
    Logspace,
    Loguniform,
    SettingError,
    Uniform,
    Values,
)
from mjx_model.params import CONTROLLER_FIELDS, Design, DesignError
from results.sensitivity import Parameter

FIELDS = Design.field_names()
MAX_VARIANTS = 100_000_000
"""The largest space hopsweep builds (about 60 days of simulation on a 2-core CPU): a bigger one is
refused before anything is allocated."""


@dataclass(frozen=True)
class Chunk:
    """Rows [start, stop) of a space; `designs` is padded to the space's chunk size (last row repeated)."""

    index: int
    start: int
    stop: int
    designs: Design
    actuator: np.ndarray  # (n_rows,) catalogue name per real row, None where no catalogue actuator

    @property
    def n_rows(self) -> int:
        """Real (unpadded) rows in this chunk."""
        return self.stop - self.start


def _base_row(actuator: str | None) -> np.ndarray:
    """Every field of the catalogue actuator's design (or of the default design), in FIELDS order."""
    d = Design.from_catalogue(actuator) if actuator is not None else Design()
    return np.array([getattr(d, f) for f in FIELDS], dtype=np.float64)


def _grid_size(spec) -> int:
    """Points of a grid, without building it."""
    if isinstance(spec, Values):
        return len(spec.values)
    return (spec.linspace if isinstance(spec, Linspace) else spec.logspace)[2]


def _grid_points(spec) -> np.ndarray:
    if isinstance(spec, Values):
        return np.asarray(spec.values, dtype=np.float64)
    if isinstance(spec, Linspace):
        return np.linspace(*spec.linspace)
    if isinstance(spec, Logspace):
        return np.geomspace(*spec.logspace)
    raise TypeError(spec)


class DesignSpace:
    """The numbered designs of a config (see the module docstring for the row order).

    Args:
      spec: `design:` (values, grids, distributions and the actuator).
      designs: `designs:`, an explicit list, or None.
      samples: draws for the distributions (None: no distributions).
      seed: the draws' seed.
      chunk_size: variants per chunk (the last chunk may hold fewer, padded to this size).

    Raises:
      SettingError: the space would exceed MAX_VARIANTS.
    """

    def __init__(
        self,
        spec: DesignSpec,
        designs: list[DesignRow] | None = None,
        samples: int | None = None,
        seed: int = 0,
        chunk_size: int = 1024,
        sampling: smp.Sampling = "random",
    ):
        self.spec, self.designs, self.samples, self.seed = spec, designs, samples, seed
        self.sampling = sampling
        set_fields = {f: getattr(spec, f) for f in FIELDS if getattr(spec, f) is not None}
        self.distributions = {
            f: v for f, v in set_fields.items() if isinstance(v, Uniform | Loguniform | Lhs)
        }
        self.fixed = {f: v for f, v in set_fields.items() if isinstance(v, float)}
        grids = {f: v for f, v in set_fields.items() if isinstance(v, Values | Linspace | Logspace)}
        self.fixed_actuator = spec.actuator if isinstance(spec.actuator, str) else None
        self.n_samples = smp.n_rows(sampling, samples, len(self.distributions)) if self.distributions else 1
        self.n_variants = self._count(spec, grids, designs)
        self.axes: list[tuple[str, np.ndarray]] = []
        if isinstance(spec.actuator, ActuatorValues):
            self.axes.append(("actuator", np.asarray(spec.actuator.values, dtype=object)))
        self.axes += [(f, _grid_points(v)) for f, v in grids.items()]
        self.sampled = self._draws(set_fields)
        self._explicit = self._explicit_table() if designs is not None else None
        self.chunk_size = min(chunk_size, self.n_variants)
        self.n_chunks = -(-self.n_variants // self.chunk_size)
        names = {a for name, v in self.axes if name == "actuator" for a in v} | {self.fixed_actuator}
        self._base = {a: _base_row(a) for a in names}

    def _count(self, spec: DesignSpec, grids: dict, designs: list | None) -> int:
        """Variants of the space, counted before any is built; SettingError above MAX_VARIANTS."""
        if designs is not None:
            return len(designs)
        sizes = {f: _grid_size(v) for f, v in grids.items()}
        if isinstance(spec.actuator, ActuatorValues):
            sizes["actuator"] = len(spec.actuator.values)
        n = math.prod(sizes.values()) * self.n_samples
        if n > MAX_VARIANTS:
            biggest = max(sizes, key=sizes.get, default=None)
            section = "controller" if biggest in CONTROLLER_FIELDS else "design"
            key = ("samples",) if biggest is None or self.n_samples > sizes[biggest] else (section, biggest)
            raise SettingError(
                key, f"the design space has {n:.3g} variants; allowed: at most {MAX_VARIANTS:.0e} (split it)"
            )
        return n

    def size_note(self) -> str:
        """How the variant count comes about (for `check`): grid points x draws, or the sampler's layout."""
        if self.n_samples <= 1:
            return ""
        grid = self.n_variants // self.n_samples
        d = len(self.distributions)
        if self.sampling in smp.FOR_SENSITIVITY:
            block = self.n_samples // self.samples
            what = "Saltelli blocks" if self.sampling == "saltelli" else "Morris trajectories"
            return f" ({self.samples} {what} x {block} designs, for {d} distributions)"
        return f" ({grid} grid points x {self.n_samples} {self.sampling} samples)"

    def parameters(self) -> list[Parameter]:
        """The distributions as the sensitivity analysis reads them, in the sampler's column order."""
        out = []
        for f, v in self.distributions.items():
            log = isinstance(v, Loguniform)
            out.append(
                Parameter(f, *(v.loguniform if log else v.uniform if isinstance(v, Uniform) else v.lhs), log)
            )
        return out

    def _draws(self, set_fields: dict) -> dict[str, np.ndarray]:
        """Every distribution's draws, seeded: under `random` uniform/loguniform each alone and lhs jointly;
        otherwise all of them from one unit-cube sample (design.search.sampling), mapped to their bounds."""
        if self.sampling != "random" and self.distributions:
            params = self.parameters()
            u = smp.unit_sample(self.sampling, self.samples, len(params), self.seed)
            out = {}
            for j, p in enumerate(params):
                lo, hi = (np.log(p.low), np.log(p.high)) if p.log else (p.low, p.high)
                v = lo + (hi - lo) * u[:, j]
                out[p.name] = np.exp(v) if p.log else v
            return out
        rng = np.random.default_rng(self.seed)
        n = self.samples or 0
        out: dict[str, np.ndarray] = {}
        lhs = []
        for f, v in set_fields.items():
            if isinstance(v, Uniform):
                out[f] = rng.uniform(*v.uniform, size=n)
            elif isinstance(v, Loguniform):
                lo, hi = np.log(v.loguniform)
                out[f] = np.exp(rng.uniform(lo, hi, size=n))
            elif isinstance(v, Lhs):
                lhs.append((f, v.lhs))
        for f, (lo, hi) in lhs:
            # Latin hypercube: each parameter's range cut into n strata, one draw in each, strata shuffled
            # independently per parameter.
            u = (rng.permutation(n) + rng.uniform(size=n)) / n
            out[f] = lo + (hi - lo) * u
        return out

    def _explicit_table(self) -> tuple[np.ndarray, np.ndarray]:
        rows, names = [], []
        for row in self.designs:
            act = row.actuator if row.actuator is not None else self.fixed_actuator
            base = _base_row(act)
            for f, v in {
                **self.fixed,
                **{f: getattr(row, f) for f in FIELDS if getattr(row, f) is not None},
            }.items():
                base[FIELDS.index(f)] = v
            rows.append(base)
            names.append(act)
        return np.stack(rows), np.asarray(names, dtype=object)

    # ---- rows ---------------------------------------------------------------------------------
    def rows(self, idx: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Design columns and actuator names of rows `idx` (global row numbers).

        Args:
          idx: (m,) integer row numbers in [0, n_variants).

        Returns:
          (columns, actuator): field name -> (m,) float64, and (m,) catalogue names (None = none).
        """
        idx = np.asarray(idx, dtype=np.int64)
        if self._explicit is not None:
            table, names = self._explicit
            return {f: table[idx, j] for j, f in enumerate(FIELDS)}, names[idx]
        grid, draw = np.divmod(idx, self.n_samples)
        picks = np.unravel_index(grid, [len(v) for _, v in self.axes]) if self.axes else ()
        axis_values = {name: values[p] for (name, values), p in zip(self.axes, picks, strict=True)}
        actuator = axis_values.pop("actuator", np.full(len(idx), self.fixed_actuator, dtype=object))
        base = np.stack([self._base[a] for a in actuator]) if len(idx) else np.empty((0, len(FIELDS)))
        cols = {f: base[:, j].copy() for j, f in enumerate(FIELDS)}
        for f, v in self.fixed.items():
            cols[f][:] = v
        for f, v in axis_values.items():
            cols[f] = v.astype(np.float64)
        for f, v in self.sampled.items():
            cols[f] = v[draw]
        return cols, actuator

    def chunk(self, i: int) -> Chunk:
        """Chunk i: its rows, and its designs padded to chunk_size by repeating the last row.

        Raises:
          IndexError: i outside [0, n_chunks).
        """
        if not 0 <= i < self.n_chunks:
            raise IndexError(f"chunk {i} is not in [0, {self.n_chunks})")
        start, stop = i * self.chunk_size, min((i + 1) * self.chunk_size, self.n_variants)
        idx = np.minimum(np.arange(start, start + self.chunk_size), stop - 1)
        cols, actuator = self.rows(idx)
        return Chunk(i, start, stop, Design.from_columns(cols, self.chunk_size), actuator[: stop - start])

    def validate(self) -> None:
        """Check every row's design, chunk by chunk.

        Raises:
          SettingError: naming the config key that set the first non-physical value.
        """
        for start in range(0, self.n_variants, self.chunk_size):
            idx = np.arange(start, min(start + self.chunk_size, self.n_variants))
            cols, actuator = self.rows(idx)
            try:
                Design.from_columns(cols, len(idx))
            except DesignError:
                self._raise_first_bad(cols, actuator, idx)

    def _raise_first_bad(self, cols: dict, actuator: np.ndarray, idx: np.ndarray) -> None:
        """Find the first bad row of a batch that failed validation and raise its ConfigError."""
        for k in range(len(idx)):
            try:
                Design.from_columns({f: v[k : k + 1] for f, v in cols.items()}, 1)
            except DesignError as e:
                raise SettingError(self._origin(e.field_name, actuator[k], int(idx[k])), str(e)) from None

    def _origin(self, f: str, actuator: str | None, row_number: int) -> tuple:
        """The config key that set field `f` of row `row_number`."""
        if self._explicit is not None:
            row = self.designs[row_number]
            if getattr(row, f) is not None:
                return ("designs", row_number, f)
            if f in self.fixed:
                return ("design", f)
            if row.actuator is not None:
                return ("designs", row_number, "actuator")
            return ("design", "actuator") if actuator is not None else ("designs", row_number)
        if getattr(self.spec, f) is not None:
            return ("design", f)
        return ("design", "actuator") if actuator is not None else ("design",)
