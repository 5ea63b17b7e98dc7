"""Re-assessments of a campaign run's best individual (after its evolution, in the same worker).

Each takes (run, scale, run_dir) and returns JSON-able values stored in the run's
``result.json`` under ``reassess[kind]``. Why their seeds are hashes of (run id, kind): a
re-assessment must be repeatable whatever the executor, and independent of the evolution's own
terrains (the paper re-assesses on terrains the robot has never seen).
"""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from vsr_evolution_pkg.evolution.episodes import EpisodeSpec
from vsr_evolution_pkg.experiments.specs import RunSpec, Scale, phase_windows, variants

__all__ = ["BEHAVIOUR_BAG", "REASSESSMENTS", "behaviour_windows"]

#: The flat-terrain recording of the behaviour campaign, inside the run directory.
BEHAVIOUR_BAG = "behaviour-flat"


def _seed_of(*parts: object) -> int:
    text = "/".join(str(p) for p in parts)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") % 2**31


def _episode(spec: EpisodeSpec, theta: np.ndarray, seed: int) -> Any:
    """The :class:`~vsr_sim_pkg.episode.EpisodeResult` of one robot (θ, seed) under ``spec``:
    the same controller and world a fitness evaluation builds, kept whole for custom windows."""
    from vsr_evolution_pkg.evolution.episodes import spec_controller
    from vsr_evolution_pkg.evolution.evaluation import PopulationEvaluator
    from vsr_sim_pkg.episode import run_episode
    from vsr_sim_pkg.terrain import build_terrain
    from vsr_sim_pkg.world import BatchWorld

    ev = PopulationEvaluator(spec)
    controller = spec_controller(spec, ev.morphology, ev.sensors, theta[None, :], [seed])
    world = BatchWorld(
        ev.morphology, ev.sensors, [build_terrain(spec.terrain, seed=seed)], ev.options
    )
    return run_episode(world, controller, spec.duration_s)


def _evaluate(spec: EpisodeSpec, theta: np.ndarray, seed: int) -> float:
    from vsr_evolution_pkg.evolution.evaluation import PopulationEvaluator

    evaluation = PopulationEvaluator(spec).evaluate(theta[None, :], [seed])
    return float(evaluation.fitness[0])


def _best_theta(run_dir: Path) -> np.ndarray:
    from vsr_controller_pkg.genome import load_genome

    return np.asarray(load_genome(str(run_dir / "best.json")).theta, dtype=float)


def reassess_post_pruning(run: RunSpec, scale: Scale, run_dir: Path) -> list[dict[str, Any]]:
    """§5.2.3: the best on a new random hilly terrain, with its own pruning; a baseline best also
    unpruned and with every pruning variant of ``scale`` (at t_p)."""
    theta = _best_theta(run_dir)
    base = run.episode(scale)
    seed = _seed_of(run.run_id, "post-pruning")
    todo = [(run.criterion, run.rate)] if not run.baseline else variants(scale)
    rows = []
    for criterion, rate in todo:
        prune = None if criterion == "none" else f"{criterion}:{rate:g}"
        vx = _evaluate(replace(base, prune=prune), theta, seed)
        rows.append({"reassess_criterion": criterion, "reassess_rate": rate, "vx": vx})
    return rows


def reassess_terrains(run: RunSpec, scale: Scale, run_dir: Path) -> dict[str, float]:
    """§5.3: v_x of the best on each re-assessment terrain, with the pruning it evolved with."""
    from vsr_sim_pkg.terrain import REASSESSMENT_TERRAINS

    theta = _best_theta(run_dir)
    base = run.episode(scale)
    seed = _seed_of(run.run_id, "terrains")  # seeds the random pruning criterion only
    terrains = scale.terrains or REASSESSMENT_TERRAINS
    return {t: _evaluate(replace(base, terrain=t), theta, seed) for t in terrains}


#: §5.5 analyses the same two windows of life as §5.4.
behaviour_windows = phase_windows


def reassess_phases(run: RunSpec, scale: Scale, run_dir: Path) -> dict[str, float | None]:
    """§5.4, Figure 12: v_x of the best before and after pruning (:func:`phase_windows`), on a
    new random hilly terrain, with its own pruning (none for the baseline)."""
    result = _episode(run.episode(scale), _best_theta(run_dir), _seed_of(run.run_id, "phases"))
    (a0, a1), (b0, b1) = phase_windows(scale)
    return {
        "vx_pre": float(result.velocity_x(a0, a1)[0]),
        "vx_post": float(result.velocity_x(b0, b1)[0]),
    }


def reassess_behaviour(run: RunSpec, scale: Scale, run_dir: Path) -> dict[str, Any]:
    """§5.5: the best re-assessed on flat terrain with its own pruning, recorded into a rosbag2
    bag ``run_dir/behaviour-flat`` (what the behaviour analysis reads); its v_x too.

    A bag left by an interrupted attempt is replaced (a bag directory cannot be appended to).
    """
    from vsr_evolution_pkg.evolution.episodes import run_single_episode

    bag = run_dir / BEHAVIOUR_BAG
    if bag.exists():
        shutil.rmtree(bag)
    spec = replace(
        run.episode(scale),
        terrain="flat",
        genome=str(run_dir / "best.json"),
        seed=_seed_of(run.run_id, "behaviour"),
        record=str(bag),
    )
    summary = run_single_episode(spec)
    return {"bag": BEHAVIOUR_BAG, "vx_flat": summary["vx"]}


REASSESSMENTS: dict[str, Callable[[RunSpec, Scale, Path], Any]] = {
    "post-pruning": reassess_post_pruning,
    "terrains": reassess_terrains,
    "phases": reassess_phases,
    "behaviour": reassess_behaviour,
}
