"""The simulator against 2D-VSR-Sim's measured reference values (docs/simulator.md §9).

biped-4x3, spined-touch-sighted, flat, the same constant actuation on every voxel, under both
spring models (explicit forces; dyn4j's soft joints, as 2D-VSR-Sim solves them) and in the
squares model (every corner square its own body, on soft springs). Heights are
matched tightly (y within 0.15); x is chaotic in 2D-VSR-Sim (a 1e-12 m shift of the start moves
it by 0.17 m at 10 s, and its solver drifts forward on landing), so x is matched within 0.3.
"""

import numpy as np
import pytest

from vsr_controller_pkg.open_loop import ConstantController
from vsr_sim_pkg.episode import run_episode
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld, SimOptions

# f -> {t: (x, y)} measured with 2D-VSR-Sim
REFERENCE = {
    0.0: {5.0: (17.2381, 10.0194), 10.0: (17.2418, 10.0197)},
    1.0: {5.0: (16.9968, 9.4174), 10.0: (17.0038, 9.4174)},
    -1.0: {5.0: (17.2164, 10.6011), 10.0: (17.2183, 10.6010)},
}
FIRST_STEP_CENTRE = (17.00000, 11.09728)


def _biped_world(vision: str = "paper", springs: str = "explicit",
                 bodies: str = "vertices") -> BatchWorld:  # fmt: skip
    morphology = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", morphology)
    options = SimOptions(vision_angles=vision, springs=springs, bodies=bodies)
    return BatchWorld(morphology, sensors, [build_terrain("flat")], options)


@pytest.fixture(
    scope="module",
    params=[
        ("explicit", "vertices"),
        ("soft", "vertices"),
        ("soft", "squares"),
        ("dyn4j", "vertices"),
    ],
    ids=["explicit", "soft", "soft-squares", "dyn4j"],
)
def episodes(request) -> dict:
    """One 10 s episode per constant actuation, under each spring model, and in the squares
    model (on soft springs)."""
    springs, bodies = request.param
    out = {}
    for f in REFERENCE:
        world = _biped_world("2d-vsr-sim", springs, bodies)
        result = run_episode(world, ConstantController(f, 10), 10.0)
        out[f] = (world, result)
    return out


def test_episode_step_counts() -> None:
    world = _biped_world()
    assert run_episode(world, ConstantController(0.0, 10), 10.0).steps == 600
    assert run_episode(world, ConstantController(0.0, 10), 60.0).steps == 3601


@pytest.mark.parametrize("f", sorted(REFERENCE))
@pytest.mark.parametrize("t", [5.0, 10.0])
def test_centre_matches_reference(episodes: dict, f: float, t: float) -> None:
    _, result = episodes[f]
    x, y = result.centre_at(t)[0]
    ref_x, ref_y = REFERENCE[f][t]
    assert abs(y - ref_y) < 0.15, f"f={f} t={t}: y {y:.4f} vs {ref_y}"
    assert abs(x - ref_x) < 0.3, f"f={f} t={t}: x {x:.4f} vs {ref_x}"


def test_first_step_is_a_free_fall_from_the_placement(episodes: dict) -> None:
    _, result = episodes[0.0]
    x, y = result.centre[1, 0]
    assert x == pytest.approx(FIRST_STEP_CENTRE[0], abs=1e-9)
    assert y == pytest.approx(FIRST_STEP_CENTRE[1], abs=2e-3)


def test_passive_rest_state(episodes: dict) -> None:
    world, _ = episodes[0.0]
    morphology = world.morphology
    rows = {0: (6.47, 6.47), 1: (9.40, 9.43), 2: (12.39, 12.41)}
    for v, (x, y) in enumerate(morphology.voxels):
        lo, hi = rows[y]
        assert lo - 0.15 < world.voxel_centre[0, v, 1] < hi + 0.15, (x, y)
    readings = world.observations()[0]
    sensors = world.sensors
    for v, (_, y) in enumerate(morphology.voxels):
        if y == 0:  # the feet: area reading and touch
            assert readings[sensors.offset_of(v, "area")] == pytest.approx(0.468, abs=0.02)
            assert readings[sensors.offset_of(v, "touch")] == 1.0
        if y == 2:  # top row at rest: velocity readings (0.5, 0.5)
            off = sensors.offset_of(v, "velocity")
            assert readings[off : off + 2] == pytest.approx([0.5, 0.5], abs=0.01)
    front_foot = morphology.index_of(3, 0)
    off = sensors.offset_of(front_foot, "vision")
    expected = [0.2532, 0.4874, 1.0, 1.0, 1.0]
    assert readings[off : off + 5] == pytest.approx(expected, abs=0.03)


@pytest.mark.parametrize(("f", "lo", "hi"), [(1.0, 0.74, 0.79), (-1.0, 1.19, 1.235)])
def test_actuated_area_ratio(episodes: dict, f: float, lo: float, hi: float) -> None:
    world, _ = episodes[f]
    ratios = world.area_ratios()[0]
    # the upper voxels carry little load: they sit at the steady states 2D-VSR-Sim reports
    upper = [v for v, (_, y) in enumerate(world.morphology.voxels) if y == 2]
    assert np.all((ratios[upper] > lo) & (ratios[upper] < hi)), ratios[upper]
