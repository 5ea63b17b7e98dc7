"""Soft springs (``SimOptions(springs="soft")``): dyn4j's soft distance joints at 2D-VSR-Sim's
step, against 2D-VSR-Sim's reference ensembles (docs/simulator.md, "Reference ensembles"), and
the guarantees every spring model keeps (batch independence, compiled = stepped, reset).

The flat reference values (§9) and the rest test run under both models in
``test_physics_reference.py`` and ``test_physics_stability.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vsr_controller_pkg.open_loop import parse_open_loop
from vsr_evolution_pkg.evolution.ensembles import run_ensemble
from vsr_evolution_pkg.evolution.episodes import EpisodeSpec
from vsr_sim_pkg.episode import run_episode
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import SPRING_MODELS
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import SPRINGS, BatchWorld, SimOptions

SOFT = SimOptions(springs="soft")

# 2D-VSR-Sim v1.9.2's ensembles of 30 perturbed starts: (mean, sd) of the measured quantity
WORM_2HZ_VX = (1.113, 0.188)
WORM_1HZ_VX = (0.122, 0.220)
WORM_2HZ_X10 = (28.863, 1.597)
STEPPY_Y10 = (4.993, 0.008)


def test_each_model_has_its_step_and_bad_values_are_refused() -> None:
    assert SimOptions().substeps == 2 and SimOptions().springs == "explicit"
    assert SOFT.substeps == 1  # 2D-VSR-Sim's dt = 1/60 s
    assert SimOptions(springs="soft", substeps=4).substeps == 4
    with pytest.raises(VsrInputError, match=r"bad substeps 1: allowed is an integer 2\.\.64.*soft"):
        SimOptions(substeps=1)
    with pytest.raises(
        VsrInputError, match=r"unknown springs 'implicit': allowed are explicit, soft"
    ):
        SimOptions(springs="implicit")
    with pytest.raises(VsrInputError, match=r"bad substeps 0: allowed is an integer 1\.\.64"):
        SimOptions(springs="soft", substeps=0)
    assert tuple(SPRINGS) == SPRING_MODELS  # the CLI names them without loading the simulator


N_RUNS = 30


def _ensemble(shape: str, controller: str, terrain: str, duration: float, at: list,
              springs: str = "soft", bodies: str = "vertices") -> dict:  # fmt: skip
    spec = EpisodeSpec(morphology=shape, terrain=terrain, duration_s=duration,
                       controller=controller, t_start_s=5.0, springs=springs,
                       bodies=bodies)  # fmt: skip
    return run_ensemble(spec, N_RUNS, perturb_m=1e-7, at_s=at, threads=1)


def _matches(stat: dict, reference: tuple[float, float]) -> bool:
    """The ensemble mean within one 2D-VSR-Sim sd of its mean, give or take the sampling error
    of the two means of 30 (two standard errors): a chaotic gait's mean moves by about one
    standard error with any change in the last bits of the arithmetic."""
    mean, sd = reference
    error = 2.0 * math.sqrt((sd**2 + stat["sd"] ** 2) / N_RUNS)
    return abs(stat["mean"] - mean) <= sd + error


@pytest.mark.slow
@pytest.mark.parametrize("springs", ["soft", "explicit"])
def test_the_worms_travelling_waves_go_as_in_2d_vsr_sim_on_soft_springs(springs: str) -> None:
    """Soft springs match both gaits (v_x 1.30 and -0.03 against 1.113 ± 0.188 and
    0.122 ± 0.220); the explicit springs match neither (1.41 and 0.71): the test tells them
    apart."""
    fast = _ensemble("worm-5x2", f"sinusoid:2:{math.pi / 2}", "flat", 20.0, [10.0], springs)
    slow = _ensemble("worm-5x2", f"sinusoid:1:{math.pi / 4}", "flat", 20.0, [10.0], springs)
    assert fast["springs"] == springs and fast["substeps"] == (1 if springs == "soft" else 2)
    matched = _matches(fast["vx"], WORM_2HZ_VX), _matches(slow["vx"], WORM_1HZ_VX)
    assert matched == ((True, True) if springs == "soft" else (False, False)), (fast, slow)
    if springs == "soft":
        assert _matches(fast["centre_at"]["10"]["x"], WORM_2HZ_X10), fast["centre_at"]
        assert fast["vx"]["sd"] > WORM_2HZ_VX[1] / 3  # a spread of the same order


@pytest.mark.slow
def test_the_passive_biped_settles_on_the_steps_as_in_2d_vsr_sim() -> None:
    """y at 10 s 4.987 against 4.993 ± 0.008 (the explicit springs settle at 4.899)."""
    out = _ensemble("biped-4x3", "constant:0", "steppy-1-10-0", 10.0, [10.0])
    assert _matches(out["centre_at"]["10"]["y"], STEPPY_Y10), out["centre_at"]


def _worlds(terrains: list[str]) -> tuple:
    morphology = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", morphology)
    batch = BatchWorld(morphology, sensors, [build_terrain(t) for t in terrains], SOFT)
    alone = [BatchWorld(morphology, sensors, [build_terrain(t)], SOFT) for t in terrains]
    return morphology, batch, alone


def test_a_batch_is_its_robots_alone_bit_for_bit() -> None:
    """Each robot's joints keep their own warm start: a batch of three is each robot alone."""
    terrains = ["flat", "hilly-1-10-0", "steppy-1-10-0"]
    morphology, batch, alone = _worlds(terrains)
    controller = parse_open_loop("sinusoid:1.5:0.7", morphology)
    together = run_episode(batch, controller, 4.0)
    for b, world in enumerate(alone):
        single = run_episode(world, controller, 4.0)
        np.testing.assert_array_equal(together.centre[:, b], single.centre[:, 0], terrains[b])


def test_the_compiled_and_the_stepped_loop_agree_and_reset_forgets_the_impulses() -> None:
    morphology, batch, _ = _worlds(["hilly-1-10-0", "flat"])
    controller = parse_open_loop("sinusoid:2:1.2", morphology)
    compiled = run_episode(batch, controller, 3.0)
    state, readings = batch.state.copy(), batch.observations().copy()
    stepped = run_episode(batch, controller, 3.0, compiled=False)
    np.testing.assert_array_equal(compiled.centre, stepped.centre)
    np.testing.assert_array_equal(batch.state, state)
    np.testing.assert_array_equal(batch.observations(), readings)
    assert np.abs(batch._impulse).max() > 0  # the joints carry load at the end
    again = run_episode(batch, controller, 3.0)  # a new episode starts from reset()
    np.testing.assert_array_equal(again.centre, compiled.centre)


def test_the_cli_runs_soft_springs_and_says_so(capsys) -> None:
    import json

    from vsr_evolution_pkg.cli import main

    code = main(["simulate", "--springs", "soft", "--duration", "1", "--t-start", "0", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["springs"] == "soft"
    assert main(["simulate", "--fidelity", "2d-vsr-sim", "--duration", "1", "--t-start", "0"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("(2d-vsr-sim, soft springs)")


def test_the_simulator_benchmark_measures_either_model() -> None:
    from vsr_evolution_pkg.workflows.benchmarks import simulator_throughput

    for springs, substeps in (("explicit", 2), ("soft", 1)):
        result = simulator_throughput(batch=2, repeats=1, duration_s=1.0, springs=springs)
        assert (result.springs, result.substeps) == (springs, substeps)
        assert result.as_dict()["springs"] == springs and result.robot_steps_per_s > 0
