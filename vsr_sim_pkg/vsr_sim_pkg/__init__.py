"""2D voxel-based soft robot simulator (batched, numba) and its ROS 2 simulator node.

The researcher's API (imported lazily, on first use; nothing here imports ROS)::

    from vsr_sim_pkg import BatchWorld, build_terrain, parse_morphology, parse_sensor_config
    morphology = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", morphology)
    world = BatchWorld(morphology, sensors, [build_terrain("flat")] * 8)  # 8 robots, one batch
    readings = world.reset()                    # [8, n_readings]
    readings = world.step(actuation)            # actuation [8, n_voxels] in [-1, 1], 1/60 s

:func:`run_episode` runs a whole episode under a controller (any callable
``(t, readings) -> actuation``); :mod:`vsr_sim_pkg.envs` is the Gymnasium form
(``VsrLocomotion-v0``).
"""

from vsr_sim_pkg.lazy import lazy_exports

__all__ = [
    "BatchWorld",
    "EpisodeResult",
    "SimOptions",
    "VsrInputError",
    "build_terrain",
    "parse_morphology",
    "parse_sensor_config",
    "run_episode",
]
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "BatchWorld": "world",
        "SimOptions": "world",
        "EpisodeResult": "episode",
        "run_episode": "episode",
        "VsrInputError": "errors",
        "build_terrain": "terrain",
        "parse_morphology": "morphology",
        "parse_sensor_config": "sensors",
    },
)
