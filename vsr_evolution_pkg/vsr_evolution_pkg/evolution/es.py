"""The evolutionary strategy of Algorithm 2 (Nadizar et al., §5.2; JGEA BasicEvolutionaryStrategy).

One algorithm, evosax-style: hyper-parameters (:class:`ESParams`) and state (:class:`ESState`)
are immutable dataclasses, and :class:`EvolutionStrategy` is stateless with ``init`` / ``ask`` /
``tell``. The state carries the numpy ``Generator``'s ``bit_generator.state``, so the state *is*
the checkpoint: restoring it and asking again draws exactly the same offspring.

How Algorithm 2 is read here (the paper's pseudo-code plus its §5.2 text):

* Generation 0: ``n_pop`` genotypes θ ~ U(−1, 1)^p, all evaluated (``n_pop`` evaluations).
* Every later generation, from the evaluated population P: parents = the best ⌊n_pop/4⌋ of P
  (line 7), μ = their element-wise mean (line 8), and the next population is
  ``[best(P, 1)] + n_pop − 1`` offspring μ + N(0, σ)^p (lines 9–12). The carried-over best is
  *re-evaluated* on a fresh terrain ("to avoid propagating VSRs that were fortunate in the
  random generation of the terrain"), and its fitness in the new population is the re-evaluated
  one, which replaces the old value (JGEA's ``remap``). So every generation costs exactly
  ``n_pop`` evaluations, the re-evaluation included, and the elite's genotype is never lost,
  although its fitness may drop and another individual become the best.
* "Best" (line 15, history, ``best.json``) is the fittest individual of the latest evaluated
  population, with the fitness it got there; ties go to the lowest index (the elite sits at
  index 0). NaN fitness (a diverged simulation) ranks below every number.
* Darwinian w.r.t. pruning: θ is what the ES stores and recombines; pruning only acts inside the
  controller during an evaluation.
* Budget (:meth:`ESParams.generations_for`): ``--evals N`` stops at the first generation boundary
  with ``evaluations >= N``, JGEA's stop condition; for n_pop = 48 and 20 000 evaluations that is
  416 generations after generation 0 (20 016 evaluations), the paper's n_gen = 416.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from vsr_sim_pkg.errors import VsrInputError

__all__ = ["ESParams", "ESState", "EvolutionStrategy", "rank"]

#: The smallest population with at least one parent (⌊n_pop/4⌋ ≥ 1).
MIN_POP = 4


@dataclass(frozen=True)
class ESParams:
    """Hyper-parameters: population size n_pop, mutation σ, the U(low, high) initialisation."""

    n_pop: int = 48
    sigma: float = 0.35
    init_low: float = -1.0
    init_high: float = 1.0

    def __post_init__(self) -> None:
        """Reject values Algorithm 2 cannot run with (no parents, no spread)."""
        if isinstance(self.n_pop, bool) or not isinstance(self.n_pop, int | np.integer):
            raise VsrInputError(f"population size must be an integer: got {self.n_pop!r}")
        if self.n_pop < MIN_POP:
            raise VsrInputError(
                f"bad population size {self.n_pop}: allowed is >= {MIN_POP} (the parents are "
                "the best quarter, which must hold at least one individual)"
            )
        if not (math.isfinite(self.sigma) and self.sigma > 0):
            raise VsrInputError(f"bad sigma {self.sigma!r}: allowed is a finite number > 0")
        if not self.init_low < self.init_high:
            raise VsrInputError("the initial interval must have init_low < init_high")

    @property
    def n_parents(self) -> int:
        """⌊n_pop / 4⌋ (Algorithm 2, line 7)."""
        return self.n_pop // 4

    def generations_for(self, evaluations: int) -> int:
        """Generations after generation 0 until ``evaluations`` is reached (JGEA's stop rule)."""
        return max(0, math.ceil(evaluations / self.n_pop) - 1)


@dataclass(frozen=True)
class ESState:
    """Everything the ES knows between generations; serializable as is (see :meth:`to_dict`).

    ``population`` [n_pop, p] and ``fitness`` [n_pop] are the latest *evaluated* population
    (``fitness`` is all-NaN and ``generation`` is -1 before generation 0 is told).
    ``rng_state`` is ``Generator.bit_generator.state`` after the latest ``ask``.
    """

    population: np.ndarray
    fitness: np.ndarray
    rng_state: dict[str, Any]
    generation: int = -1
    evaluations: int = 0

    @property
    def best_index(self) -> int:
        """Index of the fittest individual (ties: lowest index)."""
        return int(rank(self.fitness)[0])

    @property
    def best_theta(self) -> np.ndarray:
        """Genotype of the fittest individual of the latest evaluated population."""
        return self.population[self.best_index]

    @property
    def best_fitness(self) -> float:
        """Its fitness (NaN before generation 0 is told)."""
        return float(self.fitness[self.best_index])

    def to_arrays(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Arrays and JSON-able scalars, for a checkpoint (float64 arrays round-trip exactly)."""
        arrays = {"population": self.population, "fitness": self.fitness}
        meta = {
            "rng_state": self.rng_state,
            "generation": self.generation,
            "evaluations": self.evaluations,
        }
        return arrays, meta

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> ESState:
        """Inverse of :meth:`to_arrays`."""
        return cls(
            _frozen(arrays["population"]),
            _frozen(arrays["fitness"]),
            meta["rng_state"],
            int(meta["generation"]),
            int(meta["evaluations"]),
        )


def _frozen(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


def rank(fitness: np.ndarray) -> np.ndarray:
    """Indices from fittest to least fit (maximisation; stable, so ties keep index order; NaN
    last)."""
    key = np.where(np.isnan(fitness), -np.inf, np.asarray(fitness, dtype=np.float64))
    return np.argsort(-key, kind="stable")


@dataclass(frozen=True)
class EvolutionStrategy:
    """Algorithm 2 over θ ∈ R^p: ``init`` → (``ask`` → evaluate → ``tell``)*."""

    n_params: int
    params: ESParams = field(default_factory=ESParams)

    def init(self, seed: int | np.random.SeedSequence) -> ESState:
        """The state before generation 0: an empty population and the seeded RNG."""
        rng = np.random.default_rng(seed)
        empty = _frozen(np.full((self.params.n_pop, self.n_params), np.nan))
        return ESState(empty, _frozen(np.full(self.params.n_pop, np.nan)), rng.bit_generator.state)

    def ask(self, state: ESState) -> tuple[np.ndarray, ESState]:
        """The next population to evaluate (all ``n_pop`` rows cost one evaluation each), and the
        state with the RNG advanced.

        Generation 0: U(low, high)^p. Later: row 0 is the best of ``state`` (to be re-evaluated),
        rows 1.. are μ + N(0, σ)^p with μ the mean of the best ⌊n_pop/4⌋.
        """
        p, n = self.params, self.params.n_pop
        rng = np.random.default_rng()
        rng.bit_generator.state = state.rng_state
        if state.generation < 0:
            population = rng.uniform(p.init_low, p.init_high, size=(n, self.n_params))
        else:
            order = rank(state.fitness)
            mu = state.population[order[: p.n_parents]].mean(axis=0)
            offspring = mu + rng.normal(0.0, p.sigma, size=(n - 1, self.n_params))
            population = np.vstack([state.population[order[0]][None, :], offspring])
        return _frozen(population), replace(state, rng_state=rng.bit_generator.state)

    def tell(self, state: ESState, population: np.ndarray, fitness: np.ndarray) -> ESState:
        """The state after ``population`` (from :meth:`ask`) was evaluated with ``fitness``."""
        population = _frozen(population)
        fitness = _frozen(np.asarray(fitness, dtype=np.float64).reshape(-1))
        if population.shape != (self.params.n_pop, self.n_params):
            raise ValueError(
                f"population must be {(self.params.n_pop, self.n_params)}: got {population.shape}"
            )
        if fitness.shape != (self.params.n_pop,):
            raise ValueError(f"need {self.params.n_pop} fitness values: got {fitness.shape}")
        return replace(
            state,
            population=population,
            fitness=fitness,
            generation=state.generation + 1,
            evaluations=state.evaluations + self.params.n_pop,
        )
