"""Optuna's samplers as searchers: each method runs through the runner, re-checks, and replays on resume."""

from __future__ import annotations

import pandas as pd
import pytest
from test_optimise import TWO_PARAMETERS

from design.search import optimise as opt
from results import dataset
from sweep import config, runner

CONFIG = (
    TWO_PARAMETERS.replace(
        "  - minimise: total_mass_kg\n", "  - minimise: total_mass_kg\n  - maximise: energy_margin_j\n"
    )
    .replace("starts: 4", "starts: 6")
    .replace("steps: 40", "steps: 4\n  method: METHOD")
)
"""test_optimise's two-parameter problem with a second objective, 6 trials x 4 batches per method."""


@pytest.mark.parametrize("method", ["cmaes", "tpe", "nsga2"])
def test_method_searches_rechecks_and_resumes_to_the_same_answer(method, tmp_path):
    cfg = config.parse(CONFIG.replace("METHOD", method))
    first = runner.optimise(cfg, output=tmp_path)
    assert first.method == method and first.search_engine == "thesis"
    assert len(first.history) == 6 * 4 and sorted(set(first.history["step"])) == [0, 1, 2, 3]
    d = first.designs
    assert d["source"].iloc[0] == "reference" and (d["source"].str.startswith("trial")).any()
    assert (d["feasible"] == (d["margin_stance_time_s"] >= 0) & (d["status"] == "ok")).all()
    assert first.summary.n_feasible >= 1
    # Drop the last two batches' chunks (as a kill would leave it) and resume: the seeded sampler is
    # told the same rows, asks for the same trials, and the answer is the uninterrupted one.
    folder = tmp_path / opt.FOLDER
    for i in sorted(dataset.finished_chunks(folder))[-3:]:
        dataset.chunk_path(folder, i).unlink()
    again = runner.optimise(cfg, output=tmp_path, resume=True)
    pd.testing.assert_frame_equal(again.history, first.history)
    pd.testing.assert_frame_equal(again.designs, first.designs)
    assert dataset.read_manifest(folder)["sessions"][-1]["chunks_run"] == 3


def test_nsga2_returns_a_front():
    cfg = config.parse(CONFIG.replace("METHOD", "nsga2").replace("steps: 4", "steps: 3"))
    from sweep import assemble

    problem = assemble.optimise_problem(cfg)
    assert [o.column for o in problem.objectives] == ["total_mass_kg", "energy_margin_j"]


def test_nsga2_children_move_every_coordinate(tmp_path):
    """nsga2's mutation (optuna_search.NSGA2_MUTATION_PROB = 1, polynomial): every child after the first
    generation is new in every coordinate. Optuna's default (each coordinate mutated with probability
    1 / parameters, by a uniform redraw) leaves about half of them copies of a parent's value."""
    cfg = config.parse(CONFIG.replace("METHOD", "nsga2"))
    h = runner.optimise(cfg, output=tmp_path).history
    for name in ("t_body_mass_kg", "t_spring_k_n_per_m"):
        seen = set(h.loc[h["step"] == 0, name])
        for step in range(1, 4):
            values = set(h.loc[h["step"] == step, name])
            assert len(values) == 6 and not values & seen, (name, step)
            seen |= values


def test_tpe_sampler_keeps_the_measured_setting():
    """tpe's sampler is the one bench_methods measured (optuna_search.TPE_N_EI_CANDIDATES, multivariate,
    constant liar). At bench_methods' 2 x 81 on the thesis engine, seeds 10-29: 100 candidates median +0.23%,
    worst +1.53%, 20 of 20 within 2%; Optuna's 24 median +0.74%, worst +2.29%, 19 of 20; without the
    constant liar at 16 x 9 worst +11.6%. Read from the sampler's (private) attributes: no run cheap enough
    for a test tells 24 candidates from 100 apart reliably."""
    from design.search import optuna_search
    from sweep import assemble

    cfg = config.parse(CONFIG.replace("METHOD", "tpe"))
    searcher = optuna_search.OptunaSearcher(assemble.optimise_problem(cfg), cfg.optimise, seed=0)
    sampler = searcher._sampler()
    assert sampler._n_ei_candidates == optuna_search.TPE_N_EI_CANDIDATES == 100
    assert sampler._multivariate is True and sampler._constant_liar is True
    # The refining quarter (TPE_REFINE) in a box of 0.1: thesis engine, seeds 100-119, against the engine's
    # own optimum, 20 of 20 within 2% (worst +1.35%) where without it 18 of 20 (worst +2.60%).
    assert optuna_search.TPE_REFINE == 0.25 and cfg.optimise.refine_width == 0.1
    assert searcher.refine_batches == 1  # a quarter of 4 batches


def test_nsga2_sampler_keeps_the_measured_setting():
    """nsga2's crossover share and rising mutation index are the ones bench_methods measured (thesis
    engine, seeds 100-119, against the engine's own optimum: 18 of 20 within 2%, where index 10 and
    Optuna's crossover share 0.9 reached 15 of 20). Read from the sampler's (private) attributes."""
    from design.search import optuna_search
    from sweep import assemble

    cfg = config.parse(CONFIG.replace("METHOD", "nsga2"))
    sampler = optuna_search.OptunaSearcher(assemble.optimise_problem(cfg), cfg.optimise, seed=0)._sampler()
    strategy = sampler._child_generation_strategy
    assert strategy._crossover_prob == optuna_search.NSGA2_CROSSOVER_PROB == 0.5
    assert strategy._mutation_prob == optuna_search.NSGA2_MUTATION_PROB == 1.0
    mutation = strategy._mutation
    assert mutation.eta == optuna_search.NSGA2_MUTATION_ETA == (2.0, 80.0)
    assert (mutation.population, mutation.generations) == (6, 4)


def test_tpe_refines_in_a_box_around_the_best_trial(tmp_path):
    """tpe's last batches (`optimise.refine`, default a quarter: here the last of 4) ask inside the box of
    side `refine_width` around the best feasible trial before them (shifted to stay in the unit box)."""
    import numpy as np

    cfg = config.parse(CONFIG.replace("METHOD", "tpe").replace("steps: 4", "steps: 4\n  refine_width: 0.2"))
    h = runner.optimise(cfg, output=tmp_path).history
    names = ["t_body_mass_kg", "t_spring_k_n_per_m"]
    before = h[(h["step"] < 3) & h["feasible_on_search_engine"]]
    best = before.sort_values("total_mass_kg").iloc[0][names].to_numpy(dtype=float)
    low = np.clip(best - 0.1, 0.0, 0.8)
    last = h.loc[h["step"] == 3, names].to_numpy(dtype=float)
    assert len(last) == 6 and len(np.unique(last, axis=0)) == 6
    assert ((last >= low) & (last <= low + 0.2)).all(), (low, last)
    outside = h.loc[h["step"] < 3, names].to_numpy(dtype=float)
    assert (~((outside >= low) & (outside <= low + 0.2)).all(axis=1)).any()  # the box is a real limit


def test_refine_is_tpe_only():
    with pytest.raises(config.ConfigError) as e:
        config.parse(
            CONFIG.replace("METHOD", "cmaes").replace("steps: 4", "steps: 4\n  refine: 0.25"), "m.yaml"
        )
    assert "optimise.refine: only method: tpe refines (method is 'cmaes')" in str(e.value)


def test_nsga2_mutation_index_rises_over_the_generations():
    """RisingPolynomialMutation moves a coordinate by about 1 / (eta + 2) of its range: a quarter in the
    first generation (eta 2), an 82nd in the last (eta 80). On 4,000 draws from the middle of the range
    measured 0.199 and 0.0124 (the bounded form shrinks the first from 0.25), a ratio of 16; 10 leaves room
    for the sampling error (about 2% each) and stays far above a fixed index's 1."""
    import numpy as np
    import optuna

    from design.search import optuna_search

    mutation = optuna_search.RisingPolynomialMutation((2.0, 80.0), population=6, generations=4)
    study = optuna.create_study()
    dist = optuna.distributions.FloatDistribution(0.0, 1.0)

    def mean_move() -> float:
        rng = np.random.RandomState(0)
        moves = [mutation.mutation(0.5, rng, study, np.array([0.0, 1.0])) - 0.5 for _ in range(4000)]
        return float(np.mean(np.abs(moves)))

    first = mean_move()
    for _ in range(18):  # three generations of 6 told: the next children are the last generation's
        study.add_trial(optuna.trial.create_trial(params={"x": 0.5}, distributions={"x": dist}, value=1.0))
    last = mean_move()
    assert 0.15 < first < 0.3 and first / last > 10, (first, last)
