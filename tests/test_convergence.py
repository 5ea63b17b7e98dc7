"""Convergence in the step size: the reference gaits' ensembles as the substeps double.

The criterion (README, "Physics model"): a statistic of the three reference ensembles
(docs/simulator.md, "Reference ensembles") is converged at N substeps when doubling them moves
its mean by less than its sd at N and at 2N; an ensemble that does not spread (the passive
biped settles the same way from every start) is given a floor of 0.01 m, the order of
2D-VSR-Sim's own spread (0.008 m). The explicit springs meet it first at 32 -> 64 substeps; the
default (2) does not meet it (2 -> 4 moves the 2 Hz worm by 1.6 of its sd), which is why the
README's table exists. These tests pin both statements.
"""

from __future__ import annotations

import math

import pytest

from vsr_evolution_pkg.evolution.ensembles import run_ensemble
from vsr_evolution_pkg.evolution.episodes import EpisodeSpec

N_RUNS = 30
#: The spread given to an ensemble that has none (metres or m/s).
SD_FLOOR = 0.01

GAITS = {  # name: (morphology, controller, terrain, duration, the statistic read)
    "worm 2 Hz": ("worm-5x2", f"sinusoid:2:{math.pi / 2}", "flat", 20.0, ("vx",)),
    "worm 1 Hz": ("worm-5x2", f"sinusoid:1:{math.pi / 4}", "flat", 20.0, ("vx",)),
    "biped steppy": ("biped-4x3", "constant:0", "steppy-1-10-0", 10.0, ("centre_at", "10", "y")),
}


def _statistic(gait: str, substeps: int) -> dict:
    shape, controller, terrain, duration, path = GAITS[gait]
    spec = EpisodeSpec(morphology=shape, terrain=terrain, duration_s=duration,
                       controller=controller, t_start_s=5.0, springs="explicit",
                       substeps=substeps)  # fmt: skip
    out = run_ensemble(spec, N_RUNS, perturb_m=1e-7, at_s=[10.0], threads=1)
    assert out["substeps"] == substeps
    for key in path:
        out = out[key]
    return out


def _moved_by(gait: str, substeps: int) -> tuple[float, float]:
    """(|change of the mean| from ``substeps`` to twice as many, the smaller sd of the two)."""
    one, two = _statistic(gait, substeps), _statistic(gait, 2 * substeps)
    return abs(two["mean"] - one["mean"]), max(min(one["sd"], two["sd"]), SD_FLOOR)


@pytest.mark.slow
@pytest.mark.parametrize("gait", list(GAITS))
def test_the_explicit_springs_are_converged_at_32_substeps(gait: str) -> None:
    """32 -> 64: the worms' v_x 1.392 ± 0.160 -> 1.377 ± 0.273 and 0.229 ± 0.228 -> 0.279 ±
    0.186; the biped's y at 10 s 4.891 -> 4.891 (no spread)."""
    change, sd = _moved_by(gait, 32)
    assert change < sd, (gait, change, sd)


@pytest.mark.slow
def test_the_default_step_is_not_converged() -> None:
    """2 -> 4 moves the 2 Hz worm's v_x from 1.410 ± 0.146 to 1.648 ± 0.118."""
    change, sd = _moved_by("worm 2 Hz", 2)
    assert change > sd, (change, sd)
