"""Derivative-free searchers from Optuna (CMA-ES, constrained NSGA-II, constrained TPE) as init/ask/tell.

Each of `optimise.steps` batches asks Optuna for `optimise.starts` trials (Optuna's batched ask-tell),
which the runner simulates as one chunk; the rows' objectives and constraint margins are then told back.
Parameters are the problem's unit-box coordinates (log-mapped where the bounds are positive), so every
sampler works on the same scale as the gradient search.

- cmaes (Optuna's CmaEsSampler, on the `cmaes` package): one objective, the penalised J of
  design/problem.py (CMA-ES has no constraint handling of its own).
- tpe, nsga2: Optuna's constraint support (`Trial.set_constraint`: a trial is feasible when every value
  is <= 0): each constraint's margin, normalised as the penalty normalises it, with a sign flip; a design
  that diverged, fell or never reached a metric violates by one whole scale. tpe minimises the first
  objective; nsga2 searches every objective of the config and returns its feasible Pareto set. nsga2's
  child is Optuna's uniform crossover of two parents, then polynomial mutation of every coordinate
  (NSGA2_MUTATION_PROB, NSGA2_MUTATION_ETA). tpe models the coordinates jointly (multivariate), lies
  about the batch's pending trials (constant liar) and picks each ask from TPE_N_EI_CANDIDATES draws.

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

from design import problem as prob
from design.optimise import _numeric, candidates, checked_designs, recheck_ask
from design.searchers import Ask
from design.settings import OptimiseSpec
from mjx_model import catalogue
from results import constraints as cons
from results.analyse import pareto_mask

NSGA2_MUTATION_PROB = 1.0
"""nsga2 mutates every coordinate of every child. Optuna's default, 1 / parameters, mutates each of two
coordinates half the time and both together a quarter of the time; but the optima here lie on constraint
ridges across the axes (stance ~ sqrt(M / k)), which a child follows only by moving in every coordinate
at once. Measured against the default in bench_methods.BUDGETS."""
NSGA2_MUTATION_ETA = 10.0
"""Distribution index of Deb's polynomial mutation (Optuna's PolynomialMutation), which moves a coordinate
by 1 / (eta + 2) of its range on average (a twelfth here; under a sixteenth half the time); Optuna's
default mutation redraws the coordinate uniformly over its bounds instead. 5 and 20: bench_methods.BUDGETS."""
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
MAX_FRONT = 24
"""At most this many Pareto-set designs (evenly along the first objective) go to the re-check."""
BAD_VALUE = 1e30
"""What a trial whose objective is NaN (never reached, or the design failed) is told: the worst value."""


@dataclass(frozen=True)
class OptunaState:
    """phase search (batch 0..steps-1) -> recheck -> done; the study holds the trials told so far."""

    phase: str
    batch: int
    study: Any
    pending: tuple
    scales: dict | None
    records: tuple[pd.DataFrame, ...]
    candidates: tuple | None = None
    designs: pd.DataFrame | None = None


@dataclass(frozen=True)
class OptunaSearcher:
    """Optuna's `method` sampler over the problem's unit box, `spec.starts` trials per batch."""

    problem: prob.Problem
    spec: OptimiseSpec
    seed: int

    @property
    def multi(self) -> bool:
        return self.spec.method == "nsga2" and len(self.problem.objectives) > 1

    def _sampler(self):
        with warnings.catch_warnings():  # Optuna marks multivariate TPE experimental
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            if self.spec.method == "cmaes":
                return optuna.samplers.CmaEsSampler(seed=self.seed, popsize=self.spec.starts)
            if self.spec.method == "tpe":
                return optuna.samplers.TPESampler(
                    seed=self.seed,
                    multivariate=True,
                    constant_liar=True,
                    n_ei_candidates=TPE_N_EI_CANDIDATES,
                )
            return optuna.samplers.NSGAIISampler(
                seed=self.seed,
                population_size=self.spec.starts,
                mutation=optuna.samplers.nsgaii.PolynomialMutation(eta=NSGA2_MUTATION_ETA),
                mutation_prob=NSGA2_MUTATION_PROB,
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

    def _ask_batch(self, study) -> tuple:
        dist = optuna.distributions.FloatDistribution(0.0, 1.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return tuple(
                study.ask({f"t_{n}": dist for n in self.problem.names}) for _ in range(self.spec.starts)
            )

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
                    "trial": np.array([tr.number for tr in state.pending]),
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
        ok = (rows["status"] == "ok").to_numpy()
        parts = prob.penalised(self.problem, cols, ok, scales)
        violation = self._violations(cols, ok, scales)
        for k, trial in enumerate(state.pending):
            if self.spec.method != "cmaes":  # CMA-ES takes the penalised J, its sampler no constraints
                for c, v in zip(self.problem.constraints, violation[k], strict=True):
                    trial.set_constraint(c.key, float(v))  # Optuna's constraint support: <= 0 is met
            state.study.tell(trial, self._values(cols, parts, k))
        records = (*state.records, self._record(state, rows, parts))
        if state.batch + 1 < self.spec.steps:
            return replace(
                state,
                batch=state.batch + 1,
                pending=self._ask_batch(state.study),
                scales=scales,
                records=records,
            )
        history = pd.concat(records, ignore_index=True)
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
