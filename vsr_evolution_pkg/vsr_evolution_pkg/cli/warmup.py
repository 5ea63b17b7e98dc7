"""``vsr warmup``: compile and cache the numba kernels (run by the set-up script)."""

from __future__ import annotations

import argparse
import time
from itertools import product


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "warmup", help="compile the simulator kernels into numba's cache",
        description="Run a tiny episode so that the compiled kernels land in numba's on-disk "
        "cache; later commands then start in well under a second.",
    )  # fmt: skip
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from vsr_controller_pkg.controllers import build_controller, controller_params
    from vsr_sim_pkg.episode import run_episode
    from vsr_sim_pkg.fidelity import FIDELITIES, fidelity
    from vsr_sim_pkg.morphology import parse_morphology
    from vsr_sim_pkg.sensors import parse_sensor_config
    from vsr_sim_pkg.terrain import build_terrain
    from vsr_sim_pkg.world import BatchWorld

    start = time.perf_counter()
    morphology = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", morphology)
    build_terrain("hilly-1-10-0")  # the terrains' generator (java_random's kernels)
    world = BatchWorld(morphology, sensors, [build_terrain("flat")])
    for _ in range(3):
        world.step(np.zeros((1, morphology.n_voxels)))
    world.penetration_depth()
    # the controllers' kernels, stepped from Python and inside the compiled loops: open loop,
    # centralized with signal statistics and a pruning between two calls, and the voxel
    # networks of the distributed controllers (one group of networks: homo, or hetero with
    # uniform sensors; several: hetero with the default sensors)
    from vsr_controller_pkg.open_loop import parse_open_loop

    run_episode(world, parse_open_loop("sinusoid:1:0.5", morphology), 0.1)
    uniform = parse_sensor_config("uniform", morphology)
    for architecture, layout in (("centralized", sensors), ("homo-distributed", uniform),
                                 ("hetero-distributed", sensors)):  # fmt: skip
        theta = np.zeros((1, controller_params(architecture, morphology, layout, 1)))
        net_world = BatchWorld(morphology, layout, [build_terrain("flat")])
        for compiled, profile in product((False, True), FIDELITIES):  # 2d-vsr-sim: re-pruning
            controller = build_controller(architecture, morphology, layout, 1, 2, theta,
                                          prune="abs-signal-mean:0.5", t_prune_s=0.05,
                                          **fidelity(profile).network_options())  # fmt: skip
            run_episode(net_world, controller, 0.1, compiled=compiled)
    print(f"vsr: kernels ready in {time.perf_counter() - start:.1f} s")
    return 0
