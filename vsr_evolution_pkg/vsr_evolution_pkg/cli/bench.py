"""``vsr bench``: throughput figures (the performance contract is measured here, not in tests)."""

from __future__ import annotations

import argparse
import os

from vsr_evolution_pkg.cli.common import add_json_argument, positive_int, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "bench", help="measure throughput (sim, ros, evolve)",
        description="Measure throughput on one core. sim: robot-steps per second of a batch of "
        "robots stepped together for a 60 s episode, sensing and controller included, and the "
        "wall time of one robot's episode alone. evolve: the wall time of one ES generation at "
        "the paper's settings and the projected wall time of a whole run.",
    )  # fmt: skip
    targets = parser.add_subparsers(dest="target", metavar="TARGET", required=True)
    sim = targets.add_parser(
        "sim", help="simulator throughput (biped-4x3, hilly-1-10-0, 60 s)",
        description="Batch of robots (the ES population) on hilly-1-10-0 for 60 s with a random "
        "centralized 35-35-10 MLP (or the sinusoid controller), one core.",
    )  # fmt: skip
    sim.add_argument("--batch", type=positive_int, default=48, help="robots (default: 48)")
    sim.add_argument(
        "--controller", choices=("mlp", "sinusoid"), default="mlp",
        help="mlp: random centralized 35-35-10 network (default); sinusoid: open loop",
    )  # fmt: skip
    sim.add_argument("--repeats", type=positive_int, default=3, help="best of N (default: 3)")
    sim.add_argument("--terrain", default="hilly-1-10-0", help="default: %(default)s")
    add_json_argument(sim)
    sim.set_defaults(func=run)
    evolve = targets.add_parser(
        "evolve", help="one ES generation at paper settings, and the projected run",
        description="Real vsr evolve generations (48 robots as one batch, 60 s episodes on fresh "
        "hilly-1-10-rnd terrains, centralized one hidden layer, weight:0.5 pruning at 20 s, "
        "checkpoints written), one core: generation_s (median over --generations, generation 0 "
        "untimed) and projected_run_s for the 416-generation run (417 generations of 48).",
    )  # fmt: skip
    evolve.add_argument(
        "--generations", type=positive_int, default=3, help="generations timed (default: 3)"
    )
    add_json_argument(evolve)
    evolve.set_defaults(func=run)
    ros = targets.add_parser(
        "ros", help="lockstep steps/s through the ROS 2 graph vs in-process",
        description="A 60 s biped-4x3 episode (random MLP, flat) through the ROS 2 graph in "
        "lockstep, best of --repeats: centralized (sim_node + central_controller_node, two "
        "processes), distributed (sim_node + 10 homo-distributed voxel controller nodes hosted "
        "in one process), each also *_same_process (the sim node inside the controller "
        "process: vsr episode --same-process), the centralized episode in-process, and "
        "transport: a raw two-process ping-pong of the same messages (the ceiling of lockstep "
        "on this machine now).",
    )  # fmt: skip
    ros.add_argument("--repeats", type=positive_int, default=2, help="best of N (default: 2)")
    ros.add_argument("--duration", type=float, default=60.0, help="default: %(default)s s")
    add_json_argument(ros)
    ros.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Dispatch on the benchmark target."""
    return {"sim": run_sim, "evolve": run_evolve, "ros": run_ros}[args.target](args)


def run_sim(args: argparse.Namespace) -> int:
    # one core, as the contract says (must be set before numba/numpy start their pools)
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    from vsr_evolution_pkg.workflows.benchmarks import simulator_throughput

    result = simulator_throughput(
        batch=args.batch, controller=args.controller, terrain=args.terrain, repeats=args.repeats
    )
    if args.json:
        print_json(result.as_dict())
    else:
        total = result.episode_wall_s
        print(
            f"{result.robot_steps_per_s:,.0f} robot-steps/s ({result.batch} robots x "
            f"{result.steps} steps in {total:.2f} s, {result.controller} controller, "
            f"{result.substeps} substeps); one robot alone: {result.single_episode_s:.3f} s"
        )
        for part, seconds in result.profile_s.items():
            print(f"  {part:10s} {seconds:7.3f} s  {100 * seconds / total:5.1f} %")
    return 0


def run_evolve(args: argparse.Namespace) -> int:
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    from vsr_evolution_pkg.workflows.benchmarks import evolution_throughput

    result = evolution_throughput(generations=args.generations)
    if args.json:
        print_json(result.as_dict())
    else:
        print(
            f"one generation ({result.n_pop} robots x {result.duration_s:g} s, centralized "
            f"{result.layers} hidden layer, {result.prune}): {result.generation_s:.2f} s; "
            f"projected {result.n_gen}-generation run: {result.projected_run_s / 60:.1f} min"
        )
    return 0


def run_ros(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.workflows.benchmarks import ros_throughput

    result = ros_throughput(duration_s=args.duration, repeats=args.repeats)
    if args.json:
        print_json(result)
    else:
        for name, r in result.items():
            print(
                f"{name:24s} "
                + (
                    "not available"
                    if r is None
                    else f"{r['steps_per_s']:9,.0f} steps/s ({r['steps']} steps in "
                    f"{r['wall_s']:.2f} s)"
                )
            )
    return 0
