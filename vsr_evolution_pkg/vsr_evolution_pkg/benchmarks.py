"""Throughput measurements behind ``vsr bench`` (never run as timed tests).

``simulator_throughput`` times the hot path of evolution: B robots stepped together for a full
episode, sensing and controller included, on one core. It also splits the wall time into its
parts (physics, sensing, controller, the Python loop), which is the profile the README reports.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass

import numpy as np

from vsr_controller_pkg.controllers import build_controller, controller_params
from vsr_controller_pkg.open_loop import parse_open_loop
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld, SimOptions

CONTROLLERS = ("mlp", "sinusoid")


@dataclass(frozen=True)
class SimBenchmark:
    """What ``vsr bench sim --json`` prints."""

    robot_steps_per_s: float
    single_episode_s: float
    batch: int
    steps: int
    episode_wall_s: float
    controller: str
    morphology: str
    terrain: str
    substeps: int
    profile_s: dict[str, float]  # wall time of the batch episode by part
    threads: str

    def as_dict(self) -> dict:
        return asdict(self)


def _controller(name: str, morphology, sensors, batch: int, seed: int):
    """The controller under test: the real centralized controller (35-35-10, no pruning)."""
    if name == "mlp":
        p = controller_params("centralized", morphology, sensors, 1)
        theta = np.random.default_rng(seed).uniform(-1, 1, size=(batch, p))
        return build_controller("centralized", morphology, sensors, 1, 2, theta)
    return parse_open_loop("sinusoid:1.0:0.5", morphology)


def _episode(world: BatchWorld, controller, duration_s: float) -> tuple[int, dict[str, float]]:
    """One episode with the parts timed separately (same loop as ``run_episode``)."""
    parts = {"physics": 0.0, "sensing": 0.0, "controller": 0.0}
    clock = time.perf_counter
    world.reset()
    if hasattr(controller, "reset"):
        controller.reset()
    actuation = np.zeros((world.n_robots, world.model.n_voxels))
    steps = 0
    while world.t < duration_s:
        t0 = clock()
        world.advance(actuation)
        t1 = clock()
        readings = world.sense()
        t2 = clock()
        actuation = controller(world.t, readings)
        t3 = clock()
        parts["physics"] += t1 - t0
        parts["sensing"] += t2 - t1
        parts["controller"] += t3 - t2
        steps += 1
    return steps, parts


def simulator_throughput(
    *,
    batch: int = 48,
    controller: str = "mlp",
    morphology: str = "biped-4x3",
    terrain: str = "hilly-1-10-0",
    duration_s: float = 60.0,
    repeats: int = 3,
    seed: int = 0,
) -> SimBenchmark:
    """Best of ``repeats`` batch episodes, plus one robot alone (after a warm-up run)."""
    shape = parse_morphology(morphology)
    sensors = parse_sensor_config("spined-touch-sighted", shape)
    ground = build_terrain(terrain)
    options = SimOptions()

    def measure(n: int) -> tuple[float, int, dict[str, float]]:
        world = BatchWorld(shape, sensors, [ground] * n, options)
        ctrl = _controller(controller, shape, sensors, n, seed)
        best = (np.inf, 0, {})
        for _ in range(repeats):
            start = time.perf_counter()
            steps, parts = _episode(world, ctrl, duration_s)
            wall = time.perf_counter() - start
            if wall < best[0]:
                best = (wall, steps, parts)
        return best

    measure(1)  # compile / warm caches
    single_wall, _, _ = measure(1)
    wall, steps, parts = measure(batch)
    parts["loop"] = wall - sum(parts.values())
    return SimBenchmark(
        robot_steps_per_s=batch * steps / wall,
        single_episode_s=single_wall,
        batch=batch,
        steps=steps,
        episode_wall_s=wall,
        controller=controller,
        morphology=morphology,
        terrain=terrain,
        substeps=options.substeps,
        profile_s={k: round(v, 4) for k, v in parts.items()},
        threads=os.environ.get("NUMBA_NUM_THREADS", "unset"),
    )


@dataclass(frozen=True)
class EvolveBenchmark:
    """What ``vsr bench evolve --json`` prints."""

    generation_s: float  # one generation (n_pop evaluations as one batch, files written)
    projected_run_s: float  # the full run: (n_gen + 1) generations, generation 0 included
    n_pop: int
    n_gen: int
    generations_timed: int
    duration_s: float
    prune: str  # "none" without pruning
    layers: int
    threads: str

    def as_dict(self) -> dict:
        return asdict(self)


def evolution_throughput(
    *,
    n_pop: int = 48,
    n_gen: int = 416,
    generations: int = 3,
    duration_s: float = 60.0,
    layers: int = 1,
    prune: str | None = "weight:0.5",
    t_start_s: float = 20.0,
    t_prune_s: float = 20.0,
) -> EvolveBenchmark:
    """Time real ``vsr evolve`` generations at paper settings (centralized, hilly-1-10-rnd).

    It runs :func:`~vsr_evolution_pkg.evolution.run_evolution` itself into a temporary
    directory, so the figure includes terrain generation, checkpointing and the history: what a
    run costs, not only the simulator. Generation 0 (compilation, caches) is not timed.
    """
    import csv
    import tempfile

    from vsr_evolution_pkg.episodes import EpisodeSpec
    from vsr_evolution_pkg.es import ESParams
    from vsr_evolution_pkg.evolution import EvolutionConfig, run_evolution

    spec = EpisodeSpec(terrain="hilly-1-10-rnd", controller="centralized", duration_s=duration_s,
                       layers=layers, prune=prune, t_prune_s=t_prune_s, t_start_s=t_start_s)
    config = EvolutionConfig(spec, ESParams(n_pop=n_pop), generations)
    with tempfile.TemporaryDirectory() as tmp:
        run_evolution(config, tmp, progress=False)
        with open(os.path.join(tmp, "history.csv")) as fh:
            walls = [float(row["wall_s"]) for row in csv.DictReader(fh)]
    per_generation = float(np.median(np.diff(walls)))
    return EvolveBenchmark(
        generation_s=round(per_generation, 4),
        projected_run_s=round(per_generation * (n_gen + 1), 1),
        n_pop=n_pop, n_gen=n_gen, generations_timed=generations, duration_s=duration_s,
        prune=prune or "none", layers=layers, threads=os.environ.get("NUMBA_NUM_THREADS", "unset"),
    )
