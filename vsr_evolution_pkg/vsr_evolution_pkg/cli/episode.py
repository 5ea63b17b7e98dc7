"""``vsr episode``: one episode through the ROS 2 graph (nodes as processes), or in-process."""

from __future__ import annotations

import argparse
import sys

from vsr_evolution_pkg.cli.common import (
    BACKENDS,
    add_episode_arguments,
    add_json_argument,
    add_step_arguments,
    backend_choice,
    episode_lines,
    positive_float,
    print_json,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "episode",
        help="run one episode through the ROS 2 graph (sim and controller nodes as processes)",
        description="Run one episode with --backend ros: start vsr_sim_pkg sim_node and the "
        "controller nodes as processes (resolved like ros2 run) in a private ROS domain: "
        "central_controller_node for centralized, one voxel_controller_node per voxel for "
        "homo-/hetero-distributed (see --voxel-nodes); run it in lockstep, call the prune "
        "services at t_p, stop the nodes, and print the same summary as vsr simulate (the same "
        "v_x for the same flags). --record BAGDIR makes the sim node write the bag. "
        "--backend in-process is vsr simulate.",
    )
    add_episode_arguments(parser)
    parser.add_argument(
        "--backend",
        type=backend_choice,
        choices=BACKENDS,
        default="ros",
        help="where the episode runs; default: %(default)s",
    )
    add_step_arguments(parser)
    parser.add_argument(
        "--actuation-timeout",
        type=positive_float,
        default=None,
        metavar="SECONDS",
        help="the episode fails when no actuation arrives within this wall "
        "time; default: half of --graph-timeout (at least 5 s)",
    )
    parser.add_argument(
        "--graph-timeout",
        type=positive_float,
        default=None,
        metavar="SECONDS",
        help="the longest wait for the graph: nodes appearing and matching, "
        "answers, the start; default: $VSR_ROS_WAIT_S, else 60 s",
    )
    parser.add_argument(
        "--namespace",
        default=None,
        metavar="NS",
        help="where the nodes live, e.g. /vsr to watch them with vsr ros topic "
        "echo (then no other graph may use it); default: the run's own "
        "/vsr/run_<id>, so concurrent runs never meet",
    )
    parser.add_argument(
        "--domain-id",
        type=int,
        default=None,
        metavar="N",
        help="ROS_DOMAIN_ID of the run (default: $ROS_DOMAIN_ID, else one "
        "derived from the process id)",
    )
    # ros_episode.VOXEL_HOSTING (spelled out: importing ros_episode costs 1.3 s; a test compares)
    parser.add_argument(
        "--voxel-nodes",
        choices=("host", "process"),
        default="host",
        help="distributed controllers: host = all voxel nodes in one process on "
        "one executor (faster), process = one process per voxel; default: "
        "%(default)s",
    )
    parser.add_argument(
        "--same-process",
        action="store_true",
        help="run the sim node inside the controller process (its with_sim "
        "parameter): the same topics and services, the fastest lockstep; not "
        "with --voxel-nodes process",
    )
    parser.add_argument(
        "--log-dir",
        default=None,
        metavar="DIR",
        help="ROS_LOG_DIR and node output of the run (default: a temporary dir)",
    )
    add_json_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.cli.common import episode_from_args
    from vsr_evolution_pkg.evolution.episodes import run_single_episode

    spec = episode_from_args(args)
    if args.backend == "in-process":
        summary = run_single_episode(spec)
    else:
        from vsr_evolution_pkg.graph.episode import RosEpisodeError, run_ros_episode

        try:
            summary = run_ros_episode(
                spec, actuation_timeout_s=args.actuation_timeout,
                graph_timeout_s=args.graph_timeout, domain_id=args.domain_id,
                log_dir=args.log_dir, voxel_hosting=args.voxel_nodes,
                same_process=args.same_process, namespace=args.namespace,
            )  # fmt: skip
        except RosEpisodeError as exc:
            print(f"vsr: error: episode through the ROS 2 graph failed: {exc}", file=sys.stderr)
            return 1
    if args.json:
        print_json(summary)
    else:  # vsr simulate's lines: the same summary (tested), the backend named
        print("\n".join(episode_lines(summary, args.backend)))
    return 0
