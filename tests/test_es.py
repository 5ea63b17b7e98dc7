"""The ES of Algorithm 2 on known functions: initialisation, parents, offspring, elitism, budget."""

import numpy as np
import pytest

from vsr_evolution_pkg.evolution.es import ESParams, ESState, EvolutionStrategy, rank
from vsr_sim_pkg.errors import VsrInputError


def sphere(pop: np.ndarray, centre: float = 0.5) -> np.ndarray:
    """A maximisation problem with its optimum (0) at θ = centre."""
    return -np.sum((pop - centre) ** 2, axis=1)


def test_generation_zero_is_uniform_and_costs_n_pop() -> None:
    es = EvolutionStrategy(7, ESParams(n_pop=12, sigma=0.35))
    state = es.init(3)
    assert state.generation == -1 and state.evaluations == 0
    pop, state = es.ask(state)
    assert pop.shape == (12, 7)
    assert np.all(pop >= -1) and np.all(pop < 1) and pop.std() > 0.4
    state = es.tell(state, pop, sphere(pop))
    assert state.generation == 0 and state.evaluations == 12
    assert np.array_equal(state.best_theta, pop[np.argmax(sphere(pop))])


def test_offspring_are_mean_of_best_quarter_plus_gaussian() -> None:
    params = ESParams(n_pop=10, sigma=0.2)  # ⌊10/4⌋ = 2 parents
    es = EvolutionStrategy(5, params)
    pop, state = es.ask(es.init(0))
    fit = sphere(pop)
    state = es.tell(state, pop, fit)
    rng = np.random.default_rng()
    rng.bit_generator.state = state.rng_state
    noise = rng.normal(0.0, 0.2, size=(9, 5))  # exactly what ask must draw
    nxt, _ = es.ask(state)
    order = np.argsort(-fit)
    mu = pop[order[:2]].mean(axis=0)
    assert nxt.shape == (10, 5)
    assert np.array_equal(nxt[0], pop[order[0]])  # the best, carried over (to re-evaluate)
    assert np.array_equal(nxt[1:], mu + noise)  # n_pop − 1 offspring around μ


def test_elitism_on_a_deterministic_function() -> None:
    es = EvolutionStrategy(4, ESParams(n_pop=8, sigma=0.3))
    pop, state = es.ask(es.init(1))
    state = es.tell(state, pop, sphere(pop))
    best = [state.best_fitness]
    for _ in range(60):
        elite = state.best_theta.copy()
        pop, state = es.ask(state)
        assert np.array_equal(pop[0], elite)
        state = es.tell(state, pop, sphere(pop))
        best.append(state.best_fitness)
    assert np.all(np.diff(best) >= 0)  # the best is never lost
    assert best[-1] > -0.05 > best[0]  # and the ES does optimise


def test_reevaluated_fitness_replaces_the_old_one() -> None:
    """On a noisy fitness the elite keeps its genotype but gets its new, re-evaluated value."""
    es = EvolutionStrategy(3, ESParams(n_pop=4, sigma=0.1))
    pop, state = es.ask(es.init(2))
    state = es.tell(state, pop, np.array([0.0, 5.0, 1.0, 2.0]))  # index 1 "lucky"
    pop2, state = es.ask(state)
    assert np.array_equal(pop2[0], pop[1])
    state = es.tell(state, pop2, np.array([0.5, 1.0, 3.0, 0.0]))
    assert state.best_index == 2 and state.best_fitness == 3.0
    assert 5.0 not in state.fitness


def test_budget_counts_every_evaluation() -> None:
    params = ESParams(n_pop=48)
    assert params.generations_for(20000) == 416  # the paper's n_gen
    assert (params.generations_for(20000) + 1) * 48 == 20016 >= 20000
    assert ESParams(n_pop=8).generations_for(20) == 2  # 24 evaluations
    assert ESParams(n_pop=8).generations_for(8) == 0
    es = EvolutionStrategy(2, ESParams(n_pop=8))
    state = es.init(0)
    for g in range(5):
        pop, state = es.ask(state)
        state = es.tell(state, pop, sphere(pop))
        assert state.evaluations == 8 * (g + 1)  # offspring + the re-evaluated best


def test_state_round_trip_gives_identical_future() -> None:
    es = EvolutionStrategy(6, ESParams(n_pop=8, sigma=0.35))
    pop, state = es.ask(es.init(9))
    state = es.tell(state, pop, sphere(pop))
    arrays, meta = state.to_arrays()
    restored = ESState.from_arrays({k: v.copy() for k, v in arrays.items()}, dict(meta))
    a, _ = es.ask(state)
    b, _ = es.ask(restored)
    assert np.array_equal(a, b)
    # and ask is pure: asking the same state twice draws the same population
    assert np.array_equal(a, es.ask(state)[0])


def test_nan_ranks_last_and_ties_keep_index_order() -> None:
    assert list(rank(np.array([1.0, np.nan, 3.0, 3.0, -1.0]))) == [2, 3, 0, 4, 1]


@pytest.mark.parametrize(
    "kwargs",
    [{"n_pop": 3}, {"sigma": 0.0}, {"sigma": -1.0}, {"sigma": float("nan")}, {"n_pop": 1.5}],
)
def test_bad_parameters(kwargs: dict) -> None:
    with pytest.raises(VsrInputError):
        ESParams(**kwargs)
