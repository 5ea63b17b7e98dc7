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
        "10 s, the number of steps and the wall time. Neural controllers (centralized, "
        "homo-distributed, hetero-distributed) also report their parameters and their active "
        "connections and multiply-adds per step against the dense network; with --prune, "
        "v_x before pruning (over [5 s, t_p], or [0, t_p] when t_p <= 5 s) and after (over "
        "[t_p, t_f]).",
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
    from vsr_evolution_pkg.cli.common import episode_from_args
    from vsr_evolution_pkg.evolution.episodes import run_single_episode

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
        if "params" in summary:
            print(
                f"{summary['params']} parameters ({summary['genome']}); connections "
                f"{summary['active_connections']}/{summary['total_connections']} active, "
                f"{summary['multiply_adds']}/{summary['dense_multiply_adds']} multiply-adds "
                "per step (pruned/dense)"
            )
        if "prune" in summary:
            pre, post = summary["vx_pre"], summary["vx_post"]
            print(
                f"pruning {summary['prune']} at t_p = {summary['t_prune']:g} s: "
                f"v_x before = {'n/a' if pre is None else f'{pre:.4f}'} m/s over "
                f"[{summary['vx_pre_window'][0]:g}, {summary['vx_pre_window'][1]:g}] s, after = "
                f"{'n/a' if post is None else f'{post:.4f}'} m/s"
            )
    return 0
