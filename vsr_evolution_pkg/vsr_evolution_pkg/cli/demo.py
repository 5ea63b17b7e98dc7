"""``vsr demo``: the whole story (evolution with pruning → ROS 2 graph episode with the prune
service → bag → behaviour analysis → pictures) into one report folder (:mod:`..demo`)."""

from __future__ import annotations

import argparse

from vsr_evolution_pkg.cli.common import (
    add_json_argument,
    non_negative_int,
    population_size,
    positive_float,
    print_json,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    from vsr_evolution_pkg.workflows.demo import DemoConfig

    d = DemoConfig()
    parser = subparsers.add_parser(
        "demo",
        help="the whole story in minutes: evolve, run through ROS 2, record, analyse, render",
        description="Evolve a centralized MLP for the biped with pruning (in-process ES), run the "
        "best through the ROS 2 graph (sim and controller nodes as processes, the prune service "
        "called at t_p) on flat terrain while the simulator node records a bag, check that the "
        "in-process episode gives the same v_x, analyse the bag's behaviour (§5.5) before and "
        "after pruning against an unpruned run, render a GIF and a film strip, and write "
        "OUT/summary.json and OUT/README.md. Prints the report folder.",
    )
    parser.add_argument(
        "--out",
        default="out/demo",
        metavar="DIR",
        help="report folder, new or empty (default: %(default)s)",
    )
    parser.add_argument(
        "--pop",
        type=population_size,
        default=d.pop,
        help="population size n_pop (>= 4); default: %(default)s",
    )
    parser.add_argument(
        "--gens",
        type=non_negative_int,
        default=d.gens,
        help="generations after the first (default: %(default)s)",
    )
    parser.add_argument(
        "--duration",
        type=positive_float,
        default=d.duration_s,
        metavar="S",
        help="episode length t_f (default: %(default)s s)",
    )
    parser.add_argument(
        "--t-prune",
        type=positive_float,
        default=d.t_prune_s,
        metavar="S",
        help="pruning time t_p, also the fitness start t_i; 5 < t_p < --duration (the "
        "behaviour windows are 5 s..t_p and t_p..the end); default: %(default)s s",
    )
    parser.add_argument(
        "--prune", default=d.prune, metavar="CRITERION:RATE[:SCOPE]", help="default: %(default)s"
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=d.seed, help="default: %(default)s"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    add_json_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from vsr_controller_pkg.pruning import parse_prune_spec
    from vsr_evolution_pkg.workflows.demo import DemoConfig, run_demo
    from vsr_sim_pkg.errors import VsrInputError

    if str(args.prune).strip().lower() == "none":  # simulate's "no pruning": not a demo
        raise VsrInputError(
            "--prune 'none': the demo compares a pruned run with an unpruned one, so it needs "
            "CRITERION:RATE[:SCOPE], e.g. weight:0.5 (for no pruning at all, use vsr simulate)"
        )
    parse_prune_spec(args.prune)  # a bad spec fails before the evolution, not after it
    config = DemoConfig(pop=args.pop, gens=args.gens, duration_s=args.duration,
                        t_prune_s=args.t_prune, prune=args.prune, seed=args.seed)  # fmt: skip
    summary = run_demo(config, args.out, progress=not args.quiet,
                       log=(lambda _: None) if args.quiet else None)  # fmt: skip
    if args.json:
        print_json(summary)
    else:
        if not summary["ros"].get("ok"):
            print(f"vsr: warning: the ROS 2 graph part failed: {summary['ros']['error']}",
                  file=sys.stderr)  # fmt: skip
        print(args.out)
    return 0
