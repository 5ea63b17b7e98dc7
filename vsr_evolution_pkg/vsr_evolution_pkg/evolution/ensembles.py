"""Ensembles of perturbed starts: how a chaotic episode is described and compared.

A VSR's trajectory is chaotic (docs/simulator.md §9): a start shifted by 1e-7 m ends metres
away after 20 s, so one run says little and two simulators cannot be compared run by run. An
ensemble runs the same episode N times with the robot's start shifted by k·δ (k = 1 … N) as one
batch (threads: :func:`vsr_sim_pkg.episode.run_sliced`) and reports the distribution of what
``vsr simulate`` reports: v_x over [t_i, t_f], with pruning v_x before and after, and the centre
at chosen times (x minus the shift), each as mean, sample sd, min and max. This is how
docs/simulator.md's reference ensembles of 2D-VSR-Sim were measured, so its tables and
``vsr simulate --ensemble`` compare directly.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from vsr_controller_pkg.genome import resolve_genome
from vsr_controller_pkg.open_loop import parse_open_loop
from vsr_evolution_pkg.evolution.episodes import (
    EpisodeSpec,
    controller_config,
    pruning_windows,
    spec_controller,
    summary_window,
)
from vsr_evolution_pkg.evolution.evaluation import check_threads, window_velocity
from vsr_sim_pkg.episode import REPORT_TIMES_S, EpisodeResult, run_episode, run_sliced
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld

__all__ = ["MAX_ENSEMBLE", "describe", "run_ensemble"]

#: Largest ensemble (robots of one batch); memory grows with it (centres at every step).
MAX_ENSEMBLE = 10_000


def describe(values: np.ndarray) -> dict[str, float | None]:
    """``{"mean", "sd", "min", "max"}`` of ``values`` (sample sd; None where undefined)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "sd": None, "min": None, "max": None}
    sd = float(np.std(v, ddof=1)) if v.size > 1 else None
    return {"mean": float(v.mean()), "sd": sd, "min": float(v.min()), "max": float(v.max())}


def _check(n: int, perturb_m: float, at_s: Sequence[float], duration_s: float) -> None:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= MAX_ENSEMBLE:
        raise VsrInputError(f"bad ensemble size {n!r}: allowed is an integer 1..{MAX_ENSEMBLE}")
    if not (math.isfinite(perturb_m) and 0.0 <= perturb_m <= 1.0):
        raise VsrInputError(f"bad --perturb {perturb_m!r}: allowed is a number of metres 0..1")
    for t in at_s:
        if not (math.isfinite(t) and 0.0 <= t <= duration_s):
            raise VsrInputError(
                f"bad --at time {t!r}: allowed are times in [0, {duration_s:g}] s (the episode)"
            )


def run_ensemble(
    spec: EpisodeSpec,
    n: int,
    *,
    perturb_m: float = 1e-7,
    at_s: Sequence[float] | None = None,
    threads: int | None = None,
) -> dict:
    """Run ``spec`` for ``n`` starts shifted by k·``perturb_m`` (k = 1 … n); the summary.

    Every run has the same terrain, genome and pruning seed (``spec.seed``); only the start
    differs. The result: ``{"n", "perturb", "vx", "vx_pre", "vx_post", "centre_at": {"<t>":
    {"x", "y"}}, ...}``, each statistic ``{"mean", "sd", "min", "max"}``. ``at_s`` defaults to
    the times ``vsr simulate`` reports (1, 2, 5, 10 s) within the episode, else its end.
    """
    if at_s is None:
        at_s = [t for t in REPORT_TIMES_S if t <= spec.duration_s + 1e-9] or [spec.duration_s]
    if spec.record is not None:
        raise VsrInputError("--ensemble records nothing: drop --record (record one run alone)")
    _check(n, perturb_m, at_s, spec.duration_s)
    spec.check_size(robots=n)
    threads = check_threads(threads)
    morphology = parse_morphology(spec.morphology)
    sensors = parse_sensor_config(spec.sensors, morphology)
    terrain = build_terrain(spec.terrain, seed=spec.seed)
    options = spec.sim_options()
    shifts = perturb_m * np.arange(1, n + 1, dtype=np.float64)
    config = controller_config(spec, morphology, sensors) if spec.neural else None
    genome = resolve_genome(spec.genome or f"random:{spec.seed}", config) if config else None

    def episode(rows: np.ndarray) -> EpisodeResult:
        if genome is not None and config is not None:
            thetas = np.repeat(genome.theta[None, :], rows.size, axis=0)
            controller = spec_controller(spec, morphology, sensors, thetas, spec.seed)
        else:
            controller = parse_open_loop(spec.controller, morphology)
        world = BatchWorld(morphology, sensors, [terrain] * rows.size, options,
                           start_shifts_m=shifts[rows])  # fmt: skip
        return run_episode(world, controller, spec.duration_s)

    start = time.perf_counter()
    result = run_sliced(n, threads, episode)
    t_end = float(result.t[-1])
    t0 = summary_window(spec, result)
    out: dict = {
        "n": int(n),
        "perturb": float(perturb_m),
        "morphology": morphology.name,
        "terrain": terrain.name,
        "controller": spec.controller,
        "duration": spec.duration_s,
        "springs": options.springs,
        "bodies": options.bodies,
        "substeps": options.substeps,
        "vx_window": [t0, t_end],
        "vx": describe(result.velocity_x(t0)),
    }
    if config is not None and config.prune is not None:
        pre, post = pruning_windows(spec.t_prune_s, t_end)
        out |= {
            "prune": str(config.prune),
            "vx_pre_window": pre,
            "vx_pre": describe(window_velocity(result, pre)),
            "vx_post_window": post,
            "vx_post": describe(window_velocity(result, post)),
        }
    out["centre_at"] = {
        f"{t:g}": {
            "x": describe(result.centre_at(t)[:, 0] - shifts),
            "y": describe(result.centre_at(t)[:, 1]),
        }
        for t in at_s
    }
    out["threads"] = threads
    out["wall_s"] = time.perf_counter() - start
    return out
