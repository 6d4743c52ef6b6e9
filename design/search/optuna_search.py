"""Derivative-free searchers from Optuna (CMA-ES, constrained NSGA-II, constrained TPE) as init/ask/tell.

Each of `optimise.steps` batches asks Optuna for `optimise.starts` trials (Optuna's batched ask-tell),
which the runner simulates as one chunk; the rows' objectives and constraint margins are then told back.
Parameters are the problem's unit-box coordinates (log-mapped where the bounds are positive), so every
sampler works on the same scale as the gradient search.

- cmaes (Optuna's CmaEsSampler, on the `cmaes` package): one objective, the penalised J of
  design/search/problem.py (CMA-ES has no constraint handling of its own).
- tpe, nsga2: Optuna's constraint support (`Trial.set_constraint`: a trial is feasible when every value
  is <= 0): each constraint's margin, normalised as the penalty normalises it, with a sign flip; a design
  that diverged, fell or never reached a metric violates by one whole scale. tpe minimises the first
  objective; nsga2 searches every objective of the config and returns its feasible Pareto set. nsga2's
  child is Optuna's uniform crossover of two parents (NSGA2_CROSSOVER_PROB of the children; the others
  copy one), then polynomial mutation of every coordinate with a distribution index rising over the
  generations (NSGA2_MUTATION_PROB, NSGA2_MUTATION_ETA). tpe models the coordinates jointly
  (multivariate), lies about the batch's pending trials (constant liar) and picks each ask from
  TPE_N_EI_CANDIDATES draws; its last `optimise.refine` batches (TPE_REFINE) ask from a new TPE study over
  a box of side `optimise.refine_width` around the best trial so far, told the trials already inside it.

Optuna's study is the mutable part of the state: `tell` tells the batch and asks the next one, so `ask`
only reads the state (as the runner's replay needs). Seeded samplers replay the same trials when a
resumed search tells them the same rows, which is what makes `--resume` reach the same answer.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import optuna
import pandas as pd

from design.search import problem as prob
from design.search.optimise import _numeric, candidates, checked_designs, recheck_ask
from design.search.searchers import Ask
from design.settings import OptimiseSpec
from mjx_model import catalogue
from results import constraints as cons
from results.analyse import pareto_mask

NSGA2_MUTATION_PROB = 1.0
"""nsga2 mutates every coordinate of every child. Optuna's default, 1 / parameters, mutates each of two
coordinates half the time and both together a quarter of the time; but the optima here lie on constraint
ridges across the axes (stance ~ sqrt(M / k)), which a child follows only by moving in every coordinate
at once. Measured against the default in bench_methods.BUDGETS."""
NSGA2_MUTATION_ETA = (2.0, 80.0)
"""Distribution index of Deb's polynomial mutation (Optuna's PolynomialMutation) in the first and the last
generation, rising geometrically between: a coordinate moves by 1 / (eta + 2) of its range on average, a
quarter at first (the population travels along the ridge) and an 82nd at the end (it settles on the
corner). On bench_methods' problem (6 x 25, thesis engine, seeds 100-119, against that engine's own
optimum), with NSGA2_CROSSOVER_PROB: median +0.58%, worst +11.7%, 18 of 20 within 2%; a fixed index of 10
(with Optuna's crossover share 0.9) +1.38%, worst +17%, 15 of 20 (bench_methods.BUDGETS has the rest).
Optuna's default mutation redraws the coordinate uniformly over its bounds instead."""
NSGA2_CROSSOVER_PROB = 0.5
"""Share of nsga2's children made by Optuna's uniform crossover of two parents (the rest copy one parent);
the mutation follows either way. Optuna's default 0.9 swaps coordinates between parents on the ridge more
often, and such a child lands off it (one parent's mass with the other's spring). 0.3 / 0.5 / 0.9 with the
index rising from 5 to 40: 12 / 17 / 15 of 20 within 2% (seeds 100-119, as NSGA2_MUTATION_ETA)."""
TPE_N_EI_CANDIDATES = 100
"""tpe picks each trial as the best of this many draws from its model of the good trials (by the ratio of
the good to the bad density); Optuna's default is 24. More draws exploit harder, which the optima here
need: they lie at a corner of the box on a constraint ridge (stance ~ sqrt(M / k) at the softest spring),
a target a few hundredths of the box wide. tpe is also multivariate (the coordinates modelled jointly, as
the ridge needs) and uses Optuna's constant liar (a batch's pending trials counted as bad, so one batch's
asks spread out). On bench_methods' 2-parameter problem at 2 trials x 81 batches, thesis engine, the
lightest feasible answer against the grid's over seeds 10-29: 100 draws median +0.23%, worst +1.53%, 20 of
20 within 2% (seeds 0-9 and 30-49, run after the choice: 29 of 30); 24 draws +0.74%, worst +2.29%, 19 of
20. Small batches matter more (24 draws at 16 x 9: 8 of 20); bench_methods.BUDGETS has the rest."""
TPE_REFINE = 0.25
"""tpe's default `optimise.refine`: its last quarter of batches ask in a box around the best trial so far
(side `optimise.refine_width`, default a tenth of the unit box). TPE's kernels are never narrower than a
share of the range they model (Optuna's magic clip: 1 / (good trials + 2), about a twentieth here), too
coarse for a target 1% of the box wide; over the box the same share is a tenth as wide. On bench_methods'
problem (2 x 81, thesis engine, seeds 100-119, against that engine's own optimum, 1.953 kg at the softest
spring): median +0.68%, worst +1.35%, 20 of 20 within 2%, against +1.36%, +2.60%, 18 of 20 without; a box
of 0.05 +0.38%, worst +0.72%, 20 of 20. bench_methods.BUDGETS has the rest and the MJX seeds."""
MAX_FRONT = 24
"""At most this many Pareto-set designs (evenly along the first objective) go to the re-check."""
BAD_VALUE = 1e30
"""What a trial whose objective is NaN (never reached, or the design failed) is told: the worst value."""


class RisingPolynomialMutation(optuna.samplers.nsgaii.BaseMutation):
    """Optuna's polynomial mutation with a distribution index rising geometrically from `eta[0]` in the
    first generation to `eta[1]` in the last (`generations` of `population` trials, told in batches)."""

    def __init__(self, eta: tuple[float, float], population: int, generations: int) -> None:
        self.eta, self.population, self.generations = eta, population, generations

    def mutation(
        self, param: float, rng: np.random.RandomState, study: Any, search_space_bounds: np.ndarray
    ) -> float:
        told = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
        f = min(1.0, told // self.population / max(1, self.generations - 1))
        eta = self.eta[0] * (self.eta[1] / self.eta[0]) ** f
        with warnings.catch_warnings():  # Optuna marks its mutations experimental
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            mutation = optuna.samplers.nsgaii.PolynomialMutation(eta=eta)
        return mutation.mutation(param, rng, study, search_space_bounds)


@dataclass(frozen=True)
class OptunaState:
    """phase search (batch 0..steps-1) -> recheck -> done; the study holds the trials told so far.

    box: the (low, high) unit-box corners the refining batches ask in (None before them)."""

    phase: str
    batch: int
    study: Any
    pending: tuple
    scales: dict | None
    records: tuple[pd.DataFrame, ...]
    candidates: tuple | None = None
    designs: pd.DataFrame | None = None
    box: tuple[np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class OptunaSearcher:
    """Optuna's `method` sampler over the problem's unit box, `spec.starts` trials per batch."""

    problem: prob.Problem
    spec: OptimiseSpec
    seed: int

    @property
    def multi(self) -> bool:
        return self.spec.method == "nsga2" and len(self.problem.objectives) > 1

    def _sampler(self, seed: int | None = None):
        seed = self.seed if seed is None else seed
        with warnings.catch_warnings():  # Optuna marks multivariate TPE experimental
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            if self.spec.method == "cmaes":
                return optuna.samplers.CmaEsSampler(seed=seed, popsize=self.spec.starts)
            if self.spec.method == "tpe":
                return optuna.samplers.TPESampler(
                    seed=seed,
                    multivariate=True,
                    constant_liar=True,
                    n_ei_candidates=TPE_N_EI_CANDIDATES,
                )
            return optuna.samplers.NSGAIISampler(
                seed=seed,
                population_size=self.spec.starts,
                mutation=RisingPolynomialMutation(NSGA2_MUTATION_ETA, self.spec.starts, self.spec.steps),
                mutation_prob=NSGA2_MUTATION_PROB,
                crossover_prob=NSGA2_CROSSOVER_PROB,
            )

    def _directions(self) -> list[str]:
        objectives = self.problem.objectives if self.multi else (self.problem.objective,)
        if self.spec.method == "cmaes":
            return ["minimize"]  # the penalised J
        return ["minimize" if o.sense == "minimise" else "maximize" for o in objectives]

    def init(self) -> OptunaState:
        optuna.logging.set_verbosity(optuna.logging.WARNING)  # no line per trial on stderr
        study = optuna.create_study(sampler=self._sampler(), directions=self._directions())
        return OptunaState("search", 0, study, self._ask_batch(study), None, ())

    def _distributions(self, box: tuple[np.ndarray, np.ndarray] | None) -> dict:
        low, high = (
            box if box is not None else (np.zeros(len(self.problem.names)), np.ones(len(self.problem.names)))
        )
        return {
            f"t_{n}": optuna.distributions.FloatDistribution(float(lo), float(hi))
            for n, lo, hi in zip(self.problem.names, low, high, strict=True)
        }

    def _ask_batch(self, study, box: tuple[np.ndarray, np.ndarray] | None = None) -> tuple:
        dist = self._distributions(box)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return tuple(study.ask(dist) for _ in range(self.spec.starts))

    @property
    def refine_batches(self) -> int:
        """How many of the last batches ask in the box around the best trial (`optimise.refine` of the
        batches, rounded; at least the first batch searches the whole box)."""
        share = (
            self.spec.refine
            if self.spec.refine is not None
            else (TPE_REFINE if self.spec.method == "tpe" else 0.0)
        )
        return min(int(round(share * self.spec.steps)), self.spec.steps - 1)

    def _refined(self, state: OptunaState, history: pd.DataFrame) -> tuple[Any, tuple]:
        """A new study of the same sampler over the box of side `optimise.refine_width` around the best trial
        so far (shifted inside the unit box), told every trial already inside it (enqueue, ask and tell)."""
        best = self.picks(history).iloc[0]
        t = best[[f"t_{n}" for n in self.problem.names]].to_numpy(dtype=float)
        w = self.spec.refine_width
        low = np.clip(t - w / 2, 0.0, 1.0 - w)
        box = (low, low + w)
        study = optuna.create_study(sampler=self._sampler(seed=self.seed + 1), directions=self._directions())
        dist = self._distributions(box)
        for trial in state.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
            x = np.array([trial.params[f"t_{n}"] for n in self.problem.names])
            if np.all((x >= box[0]) & (x <= box[1])):
                study.enqueue_trial(trial.params)
                copy = study.ask(dist)
                for key, value in trial.constraints.items():
                    copy.set_constraint(key, value)
                study.tell(copy, trial.values)
        return study, box

    def total_rows(self) -> int:
        return self.spec.starts * self.spec.steps + MAX_FRONT + 1 + len(catalogue.CATALOGUE)

    def ask(self, state: OptunaState) -> Ask | None:
        if state.phase == "search":
            t = np.array([[tr.params[f"t_{n}"] for n in self.problem.names] for tr in state.pending])
            return Ask(
                designs=self.problem.designs(t),
                actuator=np.full(len(t), self.problem.actuator_name(), dtype=object),
                engine=self.problem.engine,
                tags={
                    "trial": state.batch * self.spec.starts + np.arange(len(t)),  # the main study's numbers
                    "step": np.full(len(t), state.batch),
                    **{f"t_{n}": t[:, i] for i, n in enumerate(self.problem.names)},
                },
            )
        if state.phase == "recheck":
            return recheck_ask(state.candidates)
        return None

    def tell(self, state: OptunaState, ask: Ask, rows: pd.DataFrame | None) -> OptunaState:
        if state.phase == "recheck":
            return replace(state, phase="done", designs=checked_designs(rows))
        cols = _numeric(rows)
        scales = state.scales or prob.calibrate(self.problem, cols)
        ok = (rows["status"] == cons.RowStatus.OK).to_numpy()
        parts = prob.penalised(self.problem, cols, ok, scales)
        violation = self._violations(cols, ok, scales)
        for k, trial in enumerate(state.pending):
            if self.spec.method != "cmaes":  # CMA-ES takes the penalised J, its sampler no constraints
                for c, v in zip(self.problem.constraints, violation[k], strict=True):
                    trial.set_constraint(c.key, float(v))  # Optuna's constraint support: <= 0 is met
            state.study.tell(trial, self._values(cols, parts, k))
        records = (*state.records, self._record(state, rows, parts))
        history = pd.concat(records, ignore_index=True)
        batch = state.batch + 1
        if batch < self.spec.steps:
            study, box = state.study, state.box
            if box is None and batch == self.spec.steps - self.refine_batches:
                study, box = self._refined(state, history)
            return replace(
                state,
                batch=batch,
                study=study,
                pending=self._ask_batch(study, box),
                scales=scales,
                records=records,
                box=box,
            )
        return replace(
            state,
            phase="recheck",
            pending=(),
            scales=scales,
            records=records,
            candidates=candidates(self.problem, self.picks(history), key="trial"),
        )

    def _values(self, cols: dict, parts: dict, k: int) -> list[float]:
        if self.spec.method == "cmaes":
            return [_finite(parts["J"][k], "minimise")]
        objectives = self.problem.objectives if self.multi else (self.problem.objective,)
        return [_finite(cols[o.column][k], o.sense) for o in objectives]

    def _violations(self, cols: dict, ok: np.ndarray, scales: dict) -> np.ndarray:
        """Per trial and constraint: -margin / scale (<= 0 met), 1 where not computed or not ok."""
        out = np.zeros((len(ok), len(self.problem.constraints)))
        for j, c in enumerate(self.problem.constraints):
            _, r = prob.normalised_margin(c, cols, scales, np)
            out[:, j] = np.where(ok, -r, np.maximum(-r, 1.0))
        return out

    def _record(self, state: OptunaState, rows: pd.DataFrame, parts: dict) -> pd.DataFrame:
        keep = ["trial", "step", *self.problem.names, *(f"t_{n}" for n in self.problem.names)]
        keep += [o.column for o in self.problem.objectives if o.column not in keep]
        out = rows[keep].copy()
        out["penalised_objective"] = parts["J"]
        out["penalty"] = parts["penalty"]
        for c in self.problem.constraints:
            out[cons.margin_name(c.key)] = parts[cons.margin_name(c.key)]
        out["feasible_on_search_engine"] = rows["feasible"].to_numpy()
        return out.reset_index(drop=True)

    def picks(self, history: pd.DataFrame) -> pd.DataFrame:
        """What goes to the re-check: the feasible Pareto set (nsga2, several objectives), else the best
        `starts` feasible trials by the objective (the least penalised ones when none is feasible)."""
        feasible = history[history["feasible_on_search_engine"]]
        if self.multi and len(feasible):
            front = feasible[pareto_mask(feasible, [(o.column, o.sense) for o in self.problem.objectives])]
            first = self.problem.objectives[0]
            front = front.sort_values(first.column, ascending=first.sense == "minimise")
            idx = np.unique(np.linspace(0, len(front) - 1, min(len(front), MAX_FRONT)).round().astype(int))
            return front.iloc[idx]
        if len(feasible):
            o = self.problem.objective
            return feasible.sort_values(o.column, ascending=o.sense == "minimise").head(self.spec.starts)
        return history.sort_values("penalised_objective").head(self.spec.starts)


def _finite(v: float, sense: str) -> float:
    """A value Optuna can rank: NaN (not reached) becomes the worst value for its direction."""
    v = float(v)
    return v if np.isfinite(v) else (BAD_VALUE if sense == "minimise" else -BAD_VALUE)
