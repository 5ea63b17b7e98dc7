"""Fitness of a whole ES population as one batch episode of the simulator.

A generation is one :class:`~vsr_sim_pkg.world.BatchWorld` with B = n_pop robots, each on its
own terrain (a fresh ``hilly-1-10-rnd`` per evaluation in the paper), because the batched
kernels make B robots cost far less than B episodes. The controller is the one ``vsr simulate``
builds for the same flags (:func:`.episodes.controller_config`), with one θ
row per robot and one fresh seed per evaluation that, as ``--seed`` does in ``vsr simulate``,
seeds both the random terrain and the random pruning criterion: so an evaluation replays with
``vsr simulate --genome best.json --terrain hilly-1-10-rnd --seed <its seed>``.

Fitness is v_x over [t_i, t_f] (§5.2); with pruning, v_x before ([5 s, t_p]) and after
([t_p, t_f]) pruning are recorded too (NaN without pruning), as ``vsr simulate`` reports them.

Both cores: ``threads`` splits the batch into that many contiguous slices, each its own world
and controller, run at once on threads (:func:`vsr_sim_pkg.episode.run_sliced`). A robot's
episode does not depend on the batch it runs in, so any number of threads gives the same bits.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from vsr_controller_pkg.genome import ControllerConfig
from vsr_evolution_pkg.evolution.episodes import (
    EpisodeSpec,
    controller_config,
    pruning_windows,
    spec_controller,
)
from vsr_sim_pkg.episode import EpisodeResult, run_episode, run_sliced
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain, is_random_terrain
from vsr_sim_pkg.world import BatchWorld, SimOptions

__all__ = [
    "SEED_BOUND",
    "Evaluator",
    "PopulationEvaluation",
    "PopulationEvaluator",
    "available_cores",
    "check_threads",
    "draw_seeds",
    "window_velocity",
]

#: Evaluation seeds are drawn from [0, SEED_BOUND): valid Java longs and SeedSequence entropy.
SEED_BOUND = 2**31


@dataclass(frozen=True)
class PopulationEvaluation:
    """One batch of evaluations: per robot fitness, pre/post-pruning v_x, and its terrain."""

    fitness: np.ndarray  # [B] v_x over [t_i, t_f], m/s
    vx_pre: np.ndarray  # [B] v_x over [5 s (0 if t_p <= 5 s), t_p]; NaN without pruning
    vx_post: np.ndarray  # [B] v_x over [t_p, t_f]; NaN without pruning
    terrains: tuple[str, ...]  # resolved names, e.g. hilly-1-10-12345
    seeds: tuple[int, ...]  # the evaluation seed of each robot (terrain and random pruning)
    wall_s: float


def available_cores() -> int:
    """The cores this process may run on (its affinity mask, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_threads(threads: int | None) -> int:
    """``threads`` as a count of threads (None: every available core); bad values refused."""
    if threads is None:
        return available_cores()
    if (
        isinstance(threads, bool)
        or not isinstance(threads, int | np.integer)
        or not (1 <= threads <= 256)
    ):
        raise VsrInputError(f"bad threads {threads!r}: allowed is an integer 1..256")
    return int(threads)


def draw_seeds(rng: np.random.Generator, n: int) -> list[int]:
    """``n`` fresh evaluation seeds from ``rng``."""
    return [int(s) for s in rng.integers(0, SEED_BOUND, size=n)]


class Evaluator(Protocol):
    """What an evolutionary run needs from whatever evaluates its populations."""

    #: Where the episodes run, for the run's summary (``in-process``, ``ros``).
    backend: str
    #: The controller configuration every genome of the run has.
    config: ControllerConfig
    #: Length of θ.
    n_params: int

    def evaluate(self, thetas: np.ndarray, seeds: list[int]) -> PopulationEvaluation:
        """Fitness and report of every row of ``thetas`` (robot b with seed ``seeds[b]``)."""
        ...


class PopulationEvaluator:
    """Evaluates θ batches under one episode configuration (parsed once, reused every generation).

    ``spec`` must name a neural controller; its ``genome``/``record`` fields are not used.
    ``threads``: how many slices of the batch run at once (None: one per available core).
    """

    backend = "in-process"

    def __init__(
        self, spec: EpisodeSpec, options: SimOptions | None = None, threads: int | None = None
    ) -> None:
        if not spec.neural:
            raise VsrInputError(
                f"evolution needs a neural controller (centralized, homo-distributed, "
                f"hetero-distributed): got {spec.controller!r}"
            )
        self.spec = spec
        self.options = options or spec.sim_options()
        self.morphology = parse_morphology(spec.morphology)
        self.sensors = parse_sensor_config(spec.sensors, self.morphology)
        self.config: ControllerConfig = controller_config(spec, self.morphology, self.sensors)
        self.n_params = self.config.n_params
        self.random_terrain = is_random_terrain(spec.terrain)
        build_terrain(spec.terrain, seed=0)  # a bad name fails now, not after a generation
        self.threads = check_threads(threads)

    def _episode(self, thetas: np.ndarray, seeds: list[int], terrains: list) -> EpisodeResult:
        """One batch episode of the rows ``thetas`` (robot b: ``seeds[b]``, ``terrains[b]``)."""
        controller = spec_controller(self.spec, self.morphology, self.sensors, thetas, seeds)
        world = BatchWorld(self.morphology, self.sensors, terrains, self.options)
        return run_episode(world, controller, self.spec.duration_s)

    def evaluate(self, thetas: np.ndarray, seeds: list[int]) -> PopulationEvaluation:
        """Run every row of ``thetas`` [B, p] in one batch episode; robot b with evaluation seed
        ``seeds[b]`` (its random terrain, ignored by a fixed one, and its random pruning)."""
        thetas = np.asarray(thetas, dtype=np.float64)
        if thetas.ndim != 2 or thetas.shape[1] != self.n_params:  # whole, before any slicing
            raise VsrInputError(
                f"θ must be [robots, {self.n_params}] (one row of {self.n_params} parameters per "
                f"robot: {self.config.describe()}): got shape {list(thetas.shape)}"
            )
        if thetas.shape[0] != len(seeds):
            raise VsrInputError(
                f"need one seed per θ row: got {len(seeds)} seeds for {thetas.shape[0]} rows"
            )
        spec = self.spec
        terrains = [build_terrain(spec.terrain, seed=s) for s in seeds]
        result = run_sliced(
            len(seeds),
            self.threads,
            lambda rows: self._episode(
                thetas[rows], [seeds[i] for i in rows], [terrains[i] for i in rows]
            ),
        )
        fitness = result.velocity_x(spec.t_start_s)
        nan = np.full(len(terrains), np.nan)
        vx_pre, vx_post = nan, nan.copy()
        if self.config.prune is not None:
            pre, post = pruning_windows(spec.t_prune_s, float(result.t[-1]))
            vx_pre, vx_post = window_velocity(result, pre), window_velocity(result, post)
        return PopulationEvaluation(
            fitness=fitness,
            vx_pre=vx_pre,
            vx_post=vx_post,
            terrains=tuple(t.name for t in terrains),
            seeds=tuple(seeds),
            wall_s=result.wall_s,
        )


def window_velocity(result: EpisodeResult, window: list[float]) -> np.ndarray:
    """v_x per robot over ``window``, NaN where it is empty (pruning at or after the end)."""
    t0, t1 = window
    if t1 - t0 < 1e-9:
        return np.full(result.centre.shape[1], np.nan)
    return result.velocity_x(t0, t1)
