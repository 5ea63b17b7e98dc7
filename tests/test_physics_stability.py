"""Stability of the physics under abuse: 544 robots, 60 s each, on all 17 re-assessment terrains.

Random actuation (white noise, random square waves, random sinusoids) and constant ±1 on every
terrain; throughout the run: no NaN/inf, readings in [0, 1], no voxel turned inside out or
crushed, no corner mass sunk into the terrain, kinetic energy bounded by what actuation and the
descent can supply.

White-noise actuation re-targets every spring by up to ±0.35 m every 1/60 s, far beyond what any
controller does; under it a corner-mass disc (radius 0.6 m) may transiently sink up to ~0.4 m
before the contact impulses push it out. Constant actuation must stay within a few centimetres.
"""

import numpy as np
import pytest

from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import REASSESSMENT_TERRAINS, build_terrain
from vsr_sim_pkg.world import BatchWorld, SimOptions

PER_TERRAIN = 30  # random sequences per terrain (17 x 30 = 510), plus constant +1 and -1
DURATION_S = 60.0


def _actuation_program(n_robots: int, n_voxels: int, rng: np.random.Generator):
    """A function step -> actuation[B, V]: white noise, random square waves or random sines."""
    kind = np.arange(n_robots) % 3
    period = rng.integers(2, 90, size=(n_robots, n_voxels))
    phase = rng.uniform(0, 2 * np.pi, size=(n_robots, n_voxels))
    freq = rng.uniform(0.1, 5.0, size=(n_robots, 1))
    levels = rng.uniform(-1, 1, size=(n_robots, n_voxels, 64))

    def actuation(step: int) -> np.ndarray:
        noise = rng.uniform(-1.0, 1.0, size=(n_robots, n_voxels))
        square = np.take_along_axis(levels, ((step // period) % 64)[..., None], axis=2)[..., 0]
        sine = np.sin(2 * np.pi * freq * step / 60.0 + phase)
        return np.where(kind[:, None] == 0, noise, np.where(kind[:, None] == 1, square, sine))

    return actuation


@pytest.mark.slow
@pytest.mark.parametrize("springs", ["explicit", "soft", "dyn4j"])
@pytest.mark.parametrize("shape", ["biped-4x3"])
def test_random_actuation_is_stable_on_all_terrains(shape: str, springs: str) -> None:
    morphology = parse_morphology(shape)
    sensors = parse_sensor_config("spined-touch-sighted", morphology)
    terrains = [build_terrain(name) for name in REASSESSMENT_TERRAINS]
    robot_terrains = [t for t in terrains for _ in range(PER_TERRAIN + 2)]
    world = BatchWorld(morphology, sensors, robot_terrains, SimOptions(springs=springs))
    n, nv = world.n_robots, morphology.n_voxels
    program = _actuation_program(n, nv, np.random.default_rng(0))
    constant = np.zeros(n, dtype=bool)
    constant_value = np.zeros(n)
    for t in range(len(terrains)):
        base = t * (PER_TERRAIN + 2) + PER_TERRAIN
        constant[base : base + 2] = True
        constant_value[base : base + 2] = (1.0, -1.0)
    mass = world.model.body_mass
    start_height = world.centre[:, 1].copy()
    step = 0
    worst_energy = -np.inf
    min_area = np.inf
    sink = np.zeros(n)
    while world.t < DURATION_S:
        act = program(step)
        act[constant] = constant_value[constant, None]
        obs = world.step(act)
        step += 1
        if step % 15 == 0 or world.t >= DURATION_S:
            assert np.all(np.isfinite(world.state)), f"non-finite state at step {step}"
            assert np.all((obs >= 0.0) & (obs <= 1.0)), f"reading outside [0, 1] at step {step}"
            v2 = world.state[2] ** 2 + world.state[3] ** 2
            kinetic = (0.5 * mass[:, None] * v2).sum(axis=0)
            descent = np.maximum(start_height - world.centre[:, 1], 0.0) * mass.sum() * 9.8
            # actuation can pump at most ~3 kJ into a 14 kg robot's springs (100 springs x 28 J)
            worst_energy = max(worst_energy, float((kinetic - descent).max()))
            min_area = min(min_area, float(world.area_ratios().min()))
            sink = np.maximum(sink, world.penetration_depth().max(axis=1))
    assert worst_energy < 3000.0, f"kinetic energy exceeded the supply by {worst_energy:.0f} J"
    assert min_area > 0.3, f"a voxel's area ratio fell to {min_area:.3f} (inside out or crushed)"
    assert sink[constant].max() < 0.05, f"constant actuation: sank {sink[constant].max():.3f} m"
    assert sink.max() < 0.45, f"a corner mass sank {sink.max():.3f} m into the terrain"


@pytest.mark.parametrize("springs", ["explicit", "soft", "dyn4j"])
@pytest.mark.parametrize("shape", ["biped-4x3", "worm-5x2"])
def test_a_resting_robot_comes_to_rest(shape: str, springs: str) -> None:
    """No phantom velocity: a passive robot on flat ground settles to zero velocity.

    A foot corner carries a quarter of the robot, so within one substep the explicit spring
    forces make it approach the ground at more than the 1 m/s restitution threshold; taken for an
    impact, that made it bounce every other substep forever (stored vy ±0.14 m/s, 0.0066 J of
    kinetic energy at 60 s, velocity readings off by 0.03) while nothing moved.
    """
    from vsr_sim_pkg import physics

    m = parse_morphology(shape)
    layout = parse_sensor_config("uniform", m)
    world = BatchWorld(m, layout, [build_terrain("flat")], SimOptions(springs=springs))
    world.reset()
    rest = np.zeros((1, m.n_voxels))
    while world.t < 60.0:
        world.step(rest)
    st = world.state[:, :, 0]
    params = world.model.params
    inertia = world.model.body_inv_inertia
    mass = 1.0 / world.model.body_inv_mass
    kinetic = 0.5 * (mass * (st[physics.S_VX] ** 2 + st[physics.S_VY] ** 2)).sum()
    kinetic += 0.5 * ((1.0 / inertia) * st[physics.S_OMEGA] ** 2).sum()
    assert kinetic < 1e-9, (kinetic, params)
    velocity = [i for i, label in enumerate(layout.labels) if "velocity" in label]
    assert velocity, layout.labels
    np.testing.assert_allclose(world.observations()[0, velocity], 0.5, atol=1e-6)
