"""``vsr simulate``: one episode in-process, printed as a summary or as JSON."""

from __future__ import annotations

import argparse

from vsr_evolution_pkg.cli.common import add_episode_arguments, add_json_argument, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="run one episode in-process and report v_x and the trajectory",
        description="Run one episode of one robot in-process (the batched simulator with a "
        "batch of one) and report the velocity v_x over [t_i, t_f], the centre at 1, 2, 5 and "
        "10 s, the number of steps and the wall time.",
    )
    add_episode_arguments(parser)
    parser.set_defaults(controller="sinusoid:1.0:0.5")
    parser.add_argument(
        "--substeps", type=int, default=None, metavar="N",
        help="physics substeps per 1/60 s control step (default: the simulator's, 2)",
    )  # fmt: skip
    add_json_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.episodes import episode_from_args, run_single_episode

    spec = episode_from_args(args)
    summary = run_single_episode(spec)
    if args.json:
        print_json(summary)
    else:
        print(
            f"{summary['morphology']} on {summary['terrain']} with {summary['controller']}: "
            f"v_x = {summary['vx']:.4f} m/s over [{summary['vx_window'][0]:g}, "
            f"{summary['vx_window'][1]:g}] s; final centre ({summary['centre'][0]:.4f}, "
            f"{summary['centre'][1]:.4f}); {summary['steps']} steps in {summary['wall_s']:.2f} s"
        )
    return 0
