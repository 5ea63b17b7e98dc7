"""``vsr bag``: rosbag2 tooling for installs without ros2cli (PyPI has no ``ros2 bag``).

``vsr bag info BAG`` summarises a bag (topics, message counts, time span, size, the run
description stored in it). ``vsr bag record`` (recording the live ROS graph) comes with the nodes.
"""

from __future__ import annotations

import argparse

from vsr_evolution_pkg.cli.common import add_json_argument, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "bag",
        help="rosbag2 bags: summarise them (info)",
        description="rosbag2 tooling (MCAP bags as written by `vsr simulate --record BAGDIR`).",
    )
    sub = parser.add_subparsers(dest="bag_command", metavar="SUBCOMMAND", title="subcommands")
    info = sub.add_parser(
        "info",
        help="topics, message counts, duration and run metadata of a bag",
        description="Summarise a rosbag2 bag: its topics with types and message counts, the "
        "time span, storage, size and the run description (morphology, sensors, terrain, "
        "controller, genome, pruning) the vsr recorder stored in it.",
    )
    info.add_argument("bag", metavar="BAG", help="a bag directory (or its .mcap file)")
    add_json_argument(info)
    info.set_defaults(func=run)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Dispatch ``vsr bag SUBCOMMAND`` (only ``info`` so far)."""
    if getattr(args, "bag_command", None) == "info":
        return run_info(args)
    from vsr_sim_pkg.errors import VsrInputError

    raise VsrInputError("'bag' needs a subcommand: info (see: vsr bag --help)")


def run_info(args: argparse.Namespace) -> int:
    """``vsr bag info``: print the :func:`~vsr_evolution_pkg.bags.bag_info` summary."""
    from vsr_evolution_pkg.bags import bag_info, iter_topics

    info = bag_info(args.bag)
    if args.json:
        print_json(info)
        return 0
    meta = info["metadata"]
    print(f"bag:       {info['path']}")
    print(f"storage:   {info['storage']} ({info['compression']}), {info['size_bytes']} bytes")
    print(f"duration:  {info['duration_s']:.3f} s, {info['message_count']} messages")
    for key in ("morphology_name", "sensors", "terrain", "controller", "genome", "prune",
                "t_prune", "complete", "steps"):  # fmt: skip
        if meta.get(key) is not None:
            print(f"{key + ':':<10} {meta[key]}")
    print("topics:")
    for line in iter_topics(info):
        print(line)
    return 0
