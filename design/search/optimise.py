"""`hopsweep optimise`: projected Adam on the Gaussian-smoothed, penalised objective, many starts at once.

Why smoothing, and this one: hop metrics are rugged at design scale. Events (touchdown, lift-off, apex)
land on whole timesteps, so a stance time is piecewise constant in the design (its jvp is exactly 0)
and per-hop energies are sawtooths whose local slope is unrelated to the trend. Measured on the pitch
design (thesis model, 3 s, CARE33H, M = 5.1 kg, k = 3500 N/m): d energy_margin_j / d body_mass_kg is
4.6 by jvp, 0.35 by a +-0.001 kg difference, but 0.053 / 0.040 by central differences over +-5% /
+-10% and 0.041 by a straight-line fit over +-20%; for spring_k_n_per_m the jvp (-3.7e-3) even has the
opposite sign to the trend (+5e-5). Averaging jvps over perturbed designs (pathwise smoothing) does not
help (6.4 and -3.8e-3): the trend is made of the jumps, which a derivative never sees. The slope of
the Gaussian-smoothed objective E[J(t + sigma eps)] does see them. It is estimated from antithetic
pairs of design-scale perturbations, the same (common random numbers) for every start: the
least-squares slope of J(t + d) - J(t - d) on 2 d, exact for any quadratic J, and 0.040 to 0.044
for the case above (three seeds of 64 pairs; the fit over +-20% in log mass gives 0.043). sigma is
`optimise.smoothing` (default 5% of each parameter, in log space), the scale at which the trend above
is stable. `gradient: jvp` keeps the forward-mode derivative for smooth problems; on a stance-time
constraint it sees a zero slope and cannot steer a start into the feasible set.

Adam runs in the unit box of the bounds (log-mapped, see design/search/problem.py) and each step is projected
back into the box, so a bound optimum is reached exactly. Starts are independent (Adam is elementwise),
so the (starts, parameters) array is optimised at once and each step is one batch of starts x (2 pairs
+ 1) designs on the thesis model. L-BFGS is not offered: its line search assumes the exact, repeatable
gradient that a smoothed estimate is not.

The search is an `AdamSearcher` (design.search.searchers' init / ask / tell): the runner simulates every batch
it asks for as one chunk of the run folder `<output>/_optimise/`, so an optimise killed at any point
resumes to the same answer. Its last ask is the re-check: every candidate (each start's best iterate,
the reference design, and the best one with every catalogue actuator) is re-simulated by the config's
engine and re-checked by results.constraints before it is reported. History and re-checked designs go
to `<output>/_optimise/` (outside the sweep rows that `pandas.read_parquet(<output>)` reads).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from design.search import problem as prob
from design.search.searchers import Ask
from design.settings import OptimiseSpec
from mjx_model import catalogue
from mjx_model.hopstate import STATUS_OK
from mjx_model.params import CATALOGUE_FIELDS, Design
from mjx_model.runtime import float64
from results import constraints as cons
from results.layout import OPTIMISE_DIR

FOLDER = OPTIMISE_DIR
"""Subfolder of the output for the optimiser's run folder and files (pyarrow's discovery skips it)."""
START_MARGIN = 0.05
"""Starts are drawn in [0.05, 0.95] of the unit box: a start on a bound has no room on one side."""
REFERENCE_COLUMNS = (
    "stance_time_s",
    "stroke_used_m",
    "actuator_work_per_stance_j",
    "energy_loss_per_hop_j",
    "energy_margin_j",
    "thesis_energy_estimate_j",
    "apex_first_m",
    "apex_last_m",
    "n_hops",
)
"""What the report shows of the reference design: its energy balance against the thesis's estimate."""
MAX_SIGMA = 0.25
"""Cap on the smoothing scale in the unit box (a parameter with a narrow log range)."""


@dataclass
class Outcome:
    """What an optimisation did: its history, the re-checked designs and their summary."""

    history: pd.DataFrame
    designs: pd.DataFrame
    summary: cons.Summary
    n_search_variants: int
    n_check_variants: int
    timings_s: dict[str, float] = field(default_factory=dict)
    output: Any = None
    search_engine: str = prob.SEARCH_ENGINE
    method: str = "adam"


class Evaluator:
    """The penalised objective on the thesis model as one jitted function of unit-box coordinates.

    The searcher evaluates designs through the runner (result rows); this direct path serves the
    forward-mode gradient (`gradient: jvp`), whose tangents cannot be rows, and the gradient tests.
    """

    def __init__(self, problem: prob.Problem):
        self.problem = problem
        self._cols = jax.jit(lambda t: prob.columns(problem, t))
        self._parts = jax.jit(lambda t, scales: _traced_parts(problem, t, scales))
        self.n_variants = 0

    @float64
    def columns(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Every column at coordinates t (m, P), as numpy."""
        self.n_variants += len(t)
        return {k: np.asarray(v) for k, v in self._cols(jnp.asarray(t)).items()}

    @float64
    def parts(self, t, scales: dict) -> dict:
        """J, objective, penalty and margins at coordinates t (m, P) (jax arrays)."""
        self.n_variants += int(t.shape[0])
        return self._parts(jnp.asarray(t), scales)

    @float64
    def jvp_gradient(self, t, scales: dict) -> tuple[jax.Array, dict]:
        """dJ/dt by forward mode, one jvp per parameter (each start's J depends on its own t only)."""
        t = jnp.asarray(t)
        n, p = t.shape
        grads, parts = [], None
        for i in range(p):
            tangent = jnp.zeros_like(t).at[:, i].set(1.0)
            parts, dparts = jax.jvp(lambda x: self._parts(x, scales), (t,), (tangent,))
            grads.append(dparts["J"])
            self.n_variants += n
        return jnp.stack(grads, axis=-1), parts


def _traced_parts(problem: prob.Problem, t, scales: dict) -> dict:
    cols = prob.columns(problem, t)
    return prob.penalised(problem, cols, cols["status"] == STATUS_OK, scales)


def smoothing_scales(problem: prob.Problem, smoothing: float) -> np.ndarray:
    """Per-parameter sigma in the unit box: `smoothing` of the value in log space (a share of the range
    for linearly mapped parameters), capped at MAX_SIGMA."""
    out = [smoothing / np.log(a.high / a.low) if a.log else smoothing for a in problem.axes]
    return np.minimum(np.asarray(out), MAX_SIGMA)


def perturbations(t: np.ndarray, eps: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The antithetic points t +- sigma eps of every start (S, K, P), clipped into the unit box."""
    step = eps * sigma
    return np.clip(t[:, None, :] + step, 0.0, 1.0), np.clip(t[:, None, :] - step, 0.0, 1.0)


def smoothed_slope(
    plus: np.ndarray, minus: np.ndarray, j_plus: np.ndarray, j_minus: np.ndarray
) -> np.ndarray:
    """Slope of the Gaussian-smoothed J at each start from its antithetic pairs (module docstring).

    Args:
      plus, minus: (S, K, P) the perturbed points actually taken (clipped at the bounds).
      j_plus, j_minus: (S, K) J at them.

    Returns:
      (S, P): the least-squares slope of J(t + d) - J(t - d) on 2 d; a small ridge keeps a start pinned
      on a bound solvable.
    """
    p = plus.shape[-1]
    dj = j_plus - j_minus
    dx = plus - minus
    a = np.einsum("skp,skq->spq", dx, dx) + 1e-12 * np.eye(p)
    b = np.einsum("skp,sk->sp", dx, np.where(np.isfinite(dj), dj, 0.0))
    return np.linalg.solve(a, b[..., None])[..., 0]


def smoothed_gradient(
    ev: Evaluator, t: jax.Array, eps: np.ndarray, sigma: np.ndarray, scales: dict
) -> tuple[np.ndarray, dict]:
    """The smoothed slope at each start, evaluated directly on the thesis model (tests, benchmarks).

    Returns:
      ((S, P) gradient estimate, the centre points' parts).
    """
    t = np.asarray(t)
    s, p = t.shape
    k = eps.shape[0]
    plus, minus = perturbations(t, eps, sigma)
    pts = np.concatenate([t, plus.reshape(s * k, p), minus.reshape(s * k, p)])
    parts = ev.parts(pts, scales)
    j = np.asarray(parts["J"])
    g = smoothed_slope(plus, minus, j[s : s + s * k].reshape(s, k), j[s + s * k :].reshape(s, k))
    return g, jax.tree.map(lambda x: x[:s], parts)


def start_points(problem: prob.Problem, n: int, seed: int, reference: dict[str, float]) -> np.ndarray:
    """n Latin-hypercube starts in the unit box (seeded); the first is the reference design when it sets
    every optimised parameter."""
    rng = np.random.default_rng(seed)
    p = len(problem.axes)
    u = (np.stack([rng.permutation(n) for _ in range(p)], axis=1) + rng.uniform(size=(n, p))) / n
    t = START_MARGIN + (1.0 - 2.0 * START_MARGIN) * u
    if all(name in reference for name in problem.names):
        t[0] = np.clip(problem.coordinates(reference), 0.0, 1.0)
    return t


def directions(seed: int, step: int, pairs: int, n_parameters: int) -> np.ndarray:
    """Step `step`'s standard normal perturbation directions, common to every start; a pure function of
    (seed, step), so a resumed search draws the same ones."""
    return np.random.default_rng([seed, 1, step]).standard_normal((pairs, n_parameters))


# ---- the searcher ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class AdamState:
    """Where the search is: `phase` calibrate -> step (0..steps-1) -> final -> recheck -> done."""

    phase: str
    step: int
    t: np.ndarray
    opt_state: Any
    scales: dict | None
    records: tuple[pd.DataFrame, ...]
    candidates: tuple | None = None
    designs: pd.DataFrame | None = None


@dataclass(frozen=True)
class AdamSearcher:
    """Projected Adam on the smoothed, penalised objective, every start at once (module docstring)."""

    problem: prob.Problem
    spec: OptimiseSpec
    seed: int
    evaluator: Evaluator | None = None
    """Only for `gradient: jvp` (forward-mode tangents are not rows); built on first use."""

    def _adam(self):
        import optax  # here, not at the top: `run` and the other searchers never load it

        schedule = optax.cosine_decay_schedule(self.spec.learning_rate, self.spec.steps, alpha=0.1)
        return optax.adam(schedule)

    def init(self) -> AdamState:
        t = start_points(self.problem, self.spec.starts, self.seed, self.spec.reference)
        return AdamState("calibrate", 0, t, self._adam().init(jnp.asarray(t)), None, ())

    def total_rows(self) -> int:
        per_step = 1 if self.spec.gradient == "jvp" else 1 + 2 * self.spec.pairs
        return (
            self.spec.starts * (2 + self.spec.steps * per_step)
            + self.spec.starts
            + 1
            + len(catalogue.CATALOGUE)
        )

    # ---- ask --------------------------------------------------------------------------------------
    def ask(self, state: AdamState) -> Ask | None:
        s = len(state.t)
        if state.phase in ("calibrate", "final"):
            return self._points(state.t, step=state.step, point=np.zeros(s, dtype=np.int64))
        if state.phase == "step":
            if self.spec.gradient == "jvp":
                return self._points(state.t, step=state.step, point=np.zeros(s, dtype=np.int64))
            k = self.spec.pairs
            plus, minus = self._perturbed(state)
            pts = np.concatenate([state.t, plus.reshape(s * k, -1), minus.reshape(s * k, -1)])
            point = np.concatenate(
                [np.zeros(s), np.tile(np.arange(1, k + 1), s), -np.tile(np.arange(1, k + 1), s)]
            )
            start = np.concatenate([np.arange(s), np.repeat(np.arange(s), k), np.repeat(np.arange(s), k)])
            return self._points(pts, step=state.step, point=point.astype(np.int64), start=start)
        if state.phase == "recheck":
            return recheck_ask(state.candidates)
        return None

    def _perturbed(self, state: AdamState) -> tuple[np.ndarray, np.ndarray]:
        eps = directions(self.seed, state.step, self.spec.pairs, len(self.problem.axes))
        return perturbations(state.t, eps, smoothing_scales(self.problem, self.spec.smoothing))

    def _points(self, t: np.ndarray, step: int, point: np.ndarray, start: np.ndarray | None = None) -> Ask:
        start = np.arange(len(t)) if start is None else start
        names = np.full(len(t), self.problem.actuator_name(), dtype=object)
        return Ask(
            designs=self.problem.designs(t),
            actuator=names,
            engine=self.problem.engine,
            tags={
                "start": start,
                "step": np.full(len(t), step),
                "point": point,
                **{f"t_{n}": t[:, i] for i, n in enumerate(self.problem.names)},
            },
        )

    # ---- tell -------------------------------------------------------------------------------------
    def tell(self, state: AdamState, ask: Ask, rows: pd.DataFrame | None) -> AdamState:
        if state.phase == "calibrate":
            scales = prob.calibrate(self.problem, _numeric(rows))
            return replace(state, phase="step" if self.spec.steps else "final", scales=scales)
        if state.phase == "recheck":
            return replace(state, phase="done", designs=checked_designs(rows))
        parts = self._parts(rows, state.scales)
        s = len(state.t)
        centre = {k: v[:s] for k, v in parts.items()}
        records = (*state.records, self._record(state.step, state.t, centre))
        if state.phase == "final":
            history = pd.concat(records, ignore_index=True)
            best = best_iterates(self.problem, history)
            return replace(state, phase="recheck", records=records, candidates=candidates(self.problem, best))
        g = self._gradient(state, parts)
        # Each start follows the direction of its gradient only: the penalised objective's slope drops by
        # orders of magnitude once a start enters the feasible set, and Adam's moments, fed raw
        # gradients, would remember the large early ones for tens of steps and stall it there.
        g = np.where(np.isfinite(g), g, 0.0)
        g = g / (np.linalg.norm(g, axis=-1, keepdims=True) + 1e-30)
        t = jnp.asarray(state.t)
        updates, opt_state = self._adam().update(jnp.asarray(g), state.opt_state, t)
        t_new = np.asarray(jnp.clip(t + updates, 0.0, 1.0))
        nxt = state.step + 1
        return replace(
            state,
            phase="step" if nxt < self.spec.steps else "final",
            step=nxt,
            t=t_new,
            opt_state=opt_state,
            records=records,
        )

    def _parts(self, rows: pd.DataFrame, scales: dict) -> dict:
        ok = (rows["status"] == cons.RowStatus.OK).to_numpy()
        return prob.penalised(self.problem, _numeric(rows), ok, scales)

    def _gradient(self, state: AdamState, parts: dict) -> np.ndarray:
        if self.spec.gradient == "jvp":
            ev = self.evaluator or Evaluator(self.problem)
            g, _ = ev.jvp_gradient(state.t, state.scales)
            return np.asarray(g)
        s, k = len(state.t), self.spec.pairs
        plus, minus = self._perturbed(state)
        j = parts["J"]
        return smoothed_slope(plus, minus, j[s : s + s * k].reshape(s, k), j[s + s * k :].reshape(s, k))

    def _record(self, step: int, t: np.ndarray, parts: dict) -> pd.DataFrame:
        cols = {"start": np.arange(len(t)), "step": np.full(len(t), step)}
        cols.update({k: np.asarray(v) for k, v in self.problem.values(t).items()})
        cols.update({f"t_{name}": t[:, i] for i, name in enumerate(self.problem.names)})
        cols[self.problem.objective.column] = np.asarray(parts["objective"])
        cols["penalised_objective"] = np.asarray(parts["J"])
        cols["penalty"] = np.asarray(parts["penalty"])
        for c in self.problem.constraints:
            cols[cons.margin_name(c.key)] = np.asarray(parts[cons.margin_name(c.key)])
        return pd.DataFrame(cols)


def recheck_ask(candidates: tuple[Design, list, list]) -> Ask:
    """Every searcher's last ask: the candidates (`candidates`) on the config's own engine."""
    designs, names, source = candidates
    return Ask(designs=designs, actuator=np.asarray(names, dtype=object), tags={"source": np.asarray(source)})


def checked_designs(rows: pd.DataFrame) -> pd.DataFrame:
    """The re-check's rows as a sweep writes them: candidates numbered from 0 (`variant`), source beside."""
    designs = rows.drop(columns=["chunk", "source"]).assign(variant=np.arange(len(rows)))
    designs.insert(1, "source", rows["source"].to_numpy())
    return designs


def _numeric(rows: pd.DataFrame) -> dict[str, np.ndarray]:
    """The numeric columns of result rows as float arrays (what the penalised objective reads)."""
    return {
        c: rows[c].to_numpy(dtype=float)
        for c in rows.columns
        if pd.api.types.is_numeric_dtype(rows[c]) or pd.api.types.is_bool_dtype(rows[c])
    }


def best_iterates(problem: prob.Problem, history: pd.DataFrame) -> pd.DataFrame:
    """Each start's best iterate: the best objective among its iterates that meet every constraint on
    the search engine, else its least penalised one."""
    margins = [cons.margin_name(c.key) for c in problem.constraints]
    met = history[margins].ge(0.0).all(axis=1) if margins else pd.Series(True, index=history.index)
    obj = history[problem.objective.column] * (1.0 if problem.objective.sense == "minimise" else -1.0)
    key = np.where(met & np.isfinite(obj), obj, np.inf)
    picks = []
    for _, g in history.assign(_key=key, _met=met).groupby("start"):
        picks.append(g["_key"].idxmin() if g["_met"].any() else g["penalised_objective"].idxmin())
    return history.loc[picks]


def candidates(problem: prob.Problem, best: pd.DataFrame, key: str = "start") -> tuple[Design, list, list]:
    """The reference design, the chosen iterates `best` (duplicates dropped; named by their `key`
    column: each start's best, or a searcher's best trials) and, around the best of them, the same
    design with every catalogue actuator (its lead, torque, push load, stroke and mass)."""
    t = best[[f"t_{n}" for n in problem.names]].to_numpy()
    _, first = np.unique(np.round(t, 6), axis=0, return_index=True)
    order = sorted(first)
    designs = [problem.base] + [problem.designs(t[i : i + 1]).row(0) for i in order]
    names = [problem.actuator] + [problem.actuator_name()] * len(order)
    source = ["reference"] + [f"{key} {int(best[key].iloc[i])}" for i in order]
    top = best.iloc[int(np.argmin(best["penalised_objective"].to_numpy()))]
    top_design = problem.designs(top[[f"t_{n}" for n in problem.names]].to_numpy()[None].astype(float)).row(0)
    keep = {
        k: v
        for k, v in vars(top_design).items()
        if k not in CATALOGUE_FIELDS or (k in problem.fixed_fields and k not in prob.SCREW_FIELDS)
    }
    for name in catalogue.CATALOGUE:
        designs.append(Design.from_catalogue(name, **keep))
        names.append(name)
        source.append(f"catalogue {name} at {key} {int(top[key])}")
    return Design.stack(designs), names, source


def format_outcome(o: Outcome) -> str:
    """The re-checked designs by source, then the same summary as `hopsweep run`."""
    lines = [
        f"{o.method}: searched {o.n_search_variants} variants on the {o.search_engine} engine in "
        f"{o.timings_s.get('search_s', float('nan')):.1f} s; re-checked {o.n_check_variants} with the "
        f"forward engine in {o.timings_s.get('recheck_s', float('nan')):.1f} s"
    ]
    for _, r in o.designs.iterrows():
        verdict = "feasible" if r["feasible"] else "infeasible"
        lines.append(f"  variant {int(r['variant'])}: {r['source']}: {verdict}")
    ref = o.designs[o.designs["source"] == "reference"]
    if len(ref):
        r = ref.iloc[0]
        balance = ", ".join(f"{c} = {r[c]:.4g}" for c in REFERENCE_COLUMNS if c in r)
        margins = ", ".join(f"{c} = {r[c]:.4g}" for c in r.index if c.startswith("margin_"))
        lines.append(f"reference design ({'feasible' if r['feasible'] else 'infeasible'}): {balance}")
        lines.append(f"  margins (positive = met): {margins}")
    lines.append(cons.format_summary(o.summary))
    return "\n".join(lines)
