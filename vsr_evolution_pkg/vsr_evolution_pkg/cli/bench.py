"""``vsr bench``: throughput figures (the performance contract is measured here, not in tests)."""

from __future__ import annotations

import argparse
import os

from vsr_evolution_pkg.cli.common import add_json_argument, positive_int, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "bench", help="measure throughput (sim)",
        description="Measure throughput on one core. sim: robot-steps per second of a batch of "
        "robots stepped together for a 60 s episode, sensing and controller included, and the "
        "wall time of one robot's episode alone.",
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


def run(args: argparse.Namespace) -> int:
    """Dispatch on the benchmark target."""
    return {"sim": run_sim}[args.target](args)


def run_sim(args: argparse.Namespace) -> int:
    # one core, as the contract says (must be set before numba/numpy start their pools)
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    from vsr_evolution_pkg.benchmarks import simulator_throughput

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
