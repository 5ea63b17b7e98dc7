"""Evaluating a population through the ROS 2 graph (``vsr evolve --backend ros``, the evolution
node's ``backend: ros``): the embodied counterpart of
:class:`vsr_evolution_pkg.evolution.evaluation.PopulationEvaluator`.

Each robot is one lockstep episode of :func:`.episode.run_ros_episode` (simulator and
controller nodes as processes, the prune service called at t_p) with the robot's θ as a genome
file and its evaluation seed as the episode seed, which is exactly what the in-process batch gives
that robot (terrain and random pruning come from the same seed, and the batch is bit-identical to
robots run one at a time). So the two backends give the same fitness floats and the same run;
the graph is ~100× slower (process start-up per episode, then ~1,600-3,000 steps/s), which is why
in-process is the default and this is for demonstration and for checking the nodes.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from vsr_controller_pkg.genome import Genome, save_genome
from vsr_evolution_pkg.evolution.episodes import EpisodeSpec
from vsr_evolution_pkg.evolution.evaluation import PopulationEvaluation, PopulationEvaluator
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.terrain import build_terrain


class GraphEvaluator:
    """Same interface as :class:`PopulationEvaluator` (an
    :class:`~vsr_evolution_pkg.evolution.evaluation.Evaluator`)."""

    backend = "ros"

    def __init__(self, spec: EpisodeSpec, *, actuation_timeout_s: float = 10.0) -> None:
        self._in_process = PopulationEvaluator(spec)  # validation, θ size, controller config
        self.spec = spec
        self.config = self._in_process.config
        self.n_params = self._in_process.n_params
        self.actuation_timeout_s = actuation_timeout_s
        self.episodes = 0

    def evaluate(self, thetas: np.ndarray, seeds: list[int]) -> PopulationEvaluation:
        """One graph episode per row of ``thetas`` (robot b with evaluation seed ``seeds[b]``)."""
        from vsr_evolution_pkg.graph.episode import run_ros_episode

        started = time.perf_counter()
        n = len(seeds)
        fitness, vx_pre, vx_post = np.empty(n), np.full(n, np.nan), np.full(n, np.nan)
        with tempfile.TemporaryDirectory(prefix="vsr-graph-eval-") as tmp:
            for b, seed in enumerate(seeds):
                genome = save_genome(Genome(self.config, np.asarray(thetas[b], dtype=np.float64)),
                                     Path(tmp) / f"robot{b}.json")  # fmt: skip
                spec = dataclasses.replace(self.spec, genome=str(genome), seed=int(seed),
                                           record=None)  # fmt: skip
                summary = run_ros_episode(spec, actuation_timeout_s=self.actuation_timeout_s)
                self.episodes += 1
                fitness[b] = summary["vx"]
                if self.config.prune is not None:
                    vx_pre[b] = _number(summary.get("vx_pre"))
                    vx_post[b] = _number(summary.get("vx_post"))
        terrains = tuple(build_terrain(self.spec.terrain, seed=s).name for s in seeds)
        return PopulationEvaluation(fitness=fitness, vx_pre=vx_pre, vx_post=vx_post,
                                    terrains=terrains, seeds=tuple(seeds),
                                    wall_s=time.perf_counter() - started)  # fmt: skip


def _number(value: object) -> float:
    return float("nan") if value is None else float(value)  # type: ignore[arg-type]


#: Where the episodes of a run can be evaluated (the result is the same).
BACKENDS = ("in-process", "ros")


def backend_evaluator(
    backend: str, spec: EpisodeSpec, threads: int | None = None
) -> GraphEvaluator | PopulationEvaluator:
    """The evaluator ``run_evolution`` gets for ``backend`` (``threads``: in-process only)."""
    if backend not in BACKENDS:
        raise VsrInputError(f"bad backend {backend!r}: allowed are {', '.join(BACKENDS)}")
    if backend == "ros":
        if threads is not None:
            raise VsrInputError("--threads applies to --backend in-process only")
        return GraphEvaluator(spec)
    return PopulationEvaluator(spec, threads=threads)
