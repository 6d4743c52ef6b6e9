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

Adam runs in the unit box of the bounds (log-mapped, see design/problem.py) and each step is projected
back into the box, so a bound optimum is reached exactly. Starts are independent (Adam is elementwise),
so the (starts, parameters) array is optimised at once and each step is one jitted, vmapped call of
starts x (2 pairs + 1) designs on the thesis model. L-BFGS is not offered: its line search assumes the
exact, repeatable gradient that a smoothed estimate is not.

Every candidate (each start's best iterate, the reference design, and the best one with every catalogue
actuator) is re-simulated by the config's engine and re-checked by design/constraints.py before it is
reported; the history and the re-checked designs go to `<output>/_optimise/` (outside the sweep rows
that `pandas.read_parquet(<output>)` reads).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pandas as pd
import pyarrow as pa

from design import constraints as cons
from design import problem as prob
from mjx_model import catalogue
from mjx_model.engines import Engine, get_engine
from mjx_model.params import Design
from results import dataset
from sweep import rows
from sweep.config import OptimiseSpec, SweepConfig
from sweep.space import Chunk

FOLDER = "_optimise"
"""Subfolder of the output for the optimiser's files (a leading '_': pyarrow's discovery skips it)."""
START_MARGIN = 0.05
"""Starts are drawn in [0.05, 0.95] of the unit box: a start on a bound has no room on one side."""
REFERENCE_COLUMNS = (
    "stance_time_s", "stroke_used_m", "actuator_work_per_stance_j", "energy_loss_per_hop_j",
    "energy_margin_j", "thesis_energy_estimate_j", "apex_first_m", "apex_last_m", "n_hops",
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
    output: Path | None = None


class Evaluator:
    """The penalised objective on the thesis model, jitted once per problem; counts simulated variants."""

    def __init__(self, problem: prob.Problem):
        self.problem = problem
        self._cols = jax.jit(lambda t: prob.columns(problem, t))
        self._parts = jax.jit(lambda t, scales: prob.penalised(problem, prob.columns(problem, t), scales))
        self.n_variants = 0

    def columns(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Every column at coordinates t (m, P), as numpy."""
        self.n_variants += len(t)
        return {k: np.asarray(v) for k, v in self._cols(jnp.asarray(t)).items()}

    def parts(self, t, scales: dict) -> dict:
        """J, objective, penalty and margins at coordinates t (m, P) (jax arrays)."""
        self.n_variants += int(t.shape[0])
        return self._parts(jnp.asarray(t), scales)

    def jvp_gradient(self, t: jax.Array, scales: dict) -> tuple[jax.Array, dict]:
        """dJ/dt by forward mode, one jvp per parameter (each start's J depends on its own t only)."""
        n, p = t.shape
        grads, parts = [], None
        for i in range(p):
            tangent = jnp.zeros_like(t).at[:, i].set(1.0)
            parts, dparts = jax.jvp(lambda x: self._parts(x, scales), (t,), (tangent,))
            grads.append(dparts["J"])
            self.n_variants += n
        return jnp.stack(grads, axis=-1), parts


def smoothing_scales(problem: prob.Problem, smoothing: float) -> np.ndarray:
    """Per-parameter sigma in the unit box: `smoothing` of the value in log space (a share of the range
    for linearly mapped parameters), capped at MAX_SIGMA."""
    out = [smoothing / np.log(a.high / a.low) if a.log else smoothing for a in problem.axes]
    return np.minimum(np.asarray(out), MAX_SIGMA)


def smoothed_gradient(
    ev: Evaluator, t: jax.Array, eps: np.ndarray, sigma: np.ndarray, scales: dict
) -> tuple[jax.Array, dict]:
    """Slope of the Gaussian-smoothed J at each start from antithetic pairs (see the module docstring).

    Args:
      ev: the evaluator.
      t: (S, P) coordinates of the starts.
      eps: (K, P) standard normal directions, common to every start.
      sigma: (P,) smoothing scales in the unit box.
      scales: normalisation scales (prob.calibrate).

    Returns:
      ((S, P) gradient estimate, the centre points' parts).
    """
    s, p = t.shape
    k = eps.shape[0]
    step = jnp.asarray(eps * sigma)
    plus = jnp.clip(t[:, None, :] + step, 0.0, 1.0)
    minus = jnp.clip(t[:, None, :] - step, 0.0, 1.0)
    pts = jnp.concatenate([t, plus.reshape(s * k, p), minus.reshape(s * k, p)])
    parts = ev.parts(pts, scales)
    j = parts["J"]
    dj = (j[s : s + s * k] - j[s + s * k :]).reshape(s, k)
    dx = plus - minus  # the perturbation actually taken (clipped at the bounds)
    # Least squares per start: dj ~ dx . g; a small ridge keeps a start pinned on a bound solvable.
    a = jnp.einsum("skp,skq->spq", dx, dx) + 1e-12 * jnp.eye(p)
    b = jnp.einsum("skp,sk->sp", dx, jnp.where(jnp.isfinite(dj), dj, 0.0))
    g = jnp.linalg.solve(a, b[..., None])[..., 0]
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


def run_search(
    problem: prob.Problem, spec: OptimiseSpec, seed: int, ev: Evaluator | None = None
) -> tuple[pd.DataFrame, np.ndarray, Evaluator]:
    """The optimisation itself, on the search engine.

    Args:
      problem: the problem.
      spec: the config's `optimise:` settings.
      seed: the run's seed (starts and perturbations).
      ev: an evaluator to reuse (tests share one), or None.

    Returns:
      (history: one row per start and step, step 0 the starts and step `steps` the end points,
      final coordinates (S, P), the evaluator).
    """
    ev = ev if ev is not None else Evaluator(problem)
    t = jnp.asarray(start_points(problem, spec.starts, seed, spec.reference))
    scales = prob.calibrate(problem, ev.columns(np.asarray(t)))
    sigma = smoothing_scales(problem, spec.smoothing)
    rng = np.random.default_rng(seed + 1)
    schedule = optax.cosine_decay_schedule(spec.learning_rate, spec.steps, alpha=0.1)
    opt = optax.adam(schedule)
    state = opt.init(t)
    records = []
    for step in range(spec.steps + 1):
        if step == spec.steps:
            g, parts = None, ev.parts(t, scales)
        elif spec.gradient == "jvp":
            g, parts = ev.jvp_gradient(t, scales)
        else:
            g, parts = smoothed_gradient(ev, t, rng.standard_normal((spec.pairs, len(problem.axes))), sigma,
                                         scales)
        records.append(_record(problem, step, np.asarray(t), parts))
        if g is None:
            break
        # Each start follows the direction of its gradient only: the penalised objective's slope drops by
        # orders of magnitude once a start enters the feasible set, and Adam's moments, fed raw
        # gradients, would remember the large early ones for tens of steps and stall it there.
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        g = g / (jnp.linalg.norm(g, axis=-1, keepdims=True) + 1e-30)
        updates, state = opt.update(g, state, t)
        t = jnp.clip(optax.apply_updates(t, updates), 0.0, 1.0)
    return pd.concat(records, ignore_index=True), np.asarray(t), ev


def _record(problem: prob.Problem, step: int, t: np.ndarray, parts: dict) -> pd.DataFrame:
    cols = {"start": np.arange(len(t)), "step": np.full(len(t), step)}
    cols.update({k: np.asarray(v) for k, v in problem.values(t).items()})
    cols.update({f"t_{name}": t[:, i] for i, name in enumerate(problem.names)})
    cols[problem.objective.column] = np.asarray(parts["objective"])
    cols["penalised_objective"] = np.asarray(parts["J"])
    cols["penalty"] = np.asarray(parts["penalty"])
    for c in problem.constraints:
        cols[cons.margin_name(c.key)] = np.asarray(parts[cons.margin_name(c.key)])
    return pd.DataFrame(cols)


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


def recheck(
    problem: prob.Problem, designs: Design, actuator: list[str | None], source: list[str], engine: Engine
) -> pd.DataFrame:
    """Re-simulate designs with the forward engine; rows as a sweep writes them (margins, feasible)."""
    chunk = Chunk(0, 0, len(designs), designs, np.asarray(actuator, dtype=object))
    result = engine(designs, problem.controller, problem.options)
    df = rows.chunk_table(chunk, result, list(problem.constraints), problem.options.timestep_s).to_pandas()
    df.insert(1, "source", source)
    return df.drop(columns=["chunk"])


def candidates(problem: prob.Problem, best: pd.DataFrame) -> tuple[Design, list, list]:
    """The reference design, each start's best iterate (duplicates dropped) and, around the best of
    them, the same design with every catalogue actuator (its lead, torque, push load, stroke and mass)."""
    t = best[[f"t_{n}" for n in problem.names]].to_numpy()
    _, first = np.unique(np.round(t, 6), axis=0, return_index=True)
    order = sorted(first)
    designs = [problem.base] + [problem.designs(t[i : i + 1]).row(0) for i in order]
    names = [problem.actuator] + [problem.actuator_name()] * len(order)
    source = ["reference"] + [f"start {int(best['start'].iloc[i])}" for i in order]
    top = best.iloc[int(np.argmin(best["penalised_objective"].to_numpy()))]
    top_design = problem.designs(top[[f"t_{n}" for n in problem.names]].to_numpy()[None].astype(float)).row(0)
    keep = {
        k: v for k, v in vars(top_design).items()
        if k not in prob.ACTUATOR_FIELDS or (k in problem.fixed_fields and k not in prob.SCREW_FIELDS)
    }
    for name in catalogue.CATALOGUE:
        designs.append(Design.from_catalogue(name, **keep))
        names.append(name)
        source.append(f"catalogue {name} at start {int(top['start'])}")
    return Design.stack(designs), names, source


def optimise(
    cfg: SweepConfig, *, output: str | Path | None = None, engine: Engine | None = None,
    evaluator: Evaluator | None = None,
) -> Outcome:
    """Optimise a config's `optimise.parameters`, re-check the results and write them.

    Args:
      cfg: a validated config with an `optimise:` section.
      output: the output folder (default cfg.output_dir()); files go under its `_optimise/`.
      engine: the forward engine for the re-check (default the config's).
      evaluator: a search evaluator to reuse (tests), or None.

    Returns:
      Outcome.

    Raises:
      ConfigError: the config has no `optimise:` section or a mode the search engine cannot run.
    """
    problem = prob.from_config(cfg)
    spec = cfg.optimise
    t0 = time.perf_counter()
    history, _, ev = run_search(problem, spec, cfg.seed, evaluator)
    t1 = time.perf_counter()
    best = best_iterates(problem, history)
    designs, names, source = candidates(problem, best)
    forward = engine if engine is not None else get_engine(cfg.engine)
    checked = recheck(problem, designs, names, source, forward)
    t2 = time.perf_counter()
    summary = cons.summarise(checked, list(problem.constraints), cfg.objective_list() or [problem.objective])
    outcome = Outcome(
        history=history, designs=checked, summary=summary, n_search_variants=ev.n_variants,
        n_check_variants=len(designs), timings_s={"search_s": t1 - t0, "recheck_s": t2 - t1},
    )
    out = Path(output) if output is not None else cfg.output_dir()
    write(outcome, out, cfg)
    outcome.output = out
    return outcome


def write(outcome: Outcome, out: Path, cfg: SweepConfig) -> None:
    """history.parquet, designs.parquet and optimise.json under <out>/_optimise/, each atomically."""
    folder = out / FOLDER
    for name, df in (("history", outcome.history), ("designs", outcome.designs)):
        dataset.write_table(folder / f"{name}.parquet", pa.Table.from_pandas(df, preserve_index=False))
    dataset.write_json(folder / "optimise.json", {
        "name": cfg.name, "config": cfg.as_dict(), "config_hash": cfg.config_hash(),
        "search_engine": prob.SEARCH_ENGINE, "check_engine": cfg.engine,
        "n_search_variants": outcome.n_search_variants, "n_check_variants": outcome.n_check_variants,
        "timings_s": outcome.timings_s,
    })


def format_outcome(o: Outcome) -> str:
    """The re-checked designs by source, then the same summary as `hopsweep run`."""
    lines = [
        f"searched {o.n_search_variants} variants on the {prob.SEARCH_ENGINE} model in "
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
