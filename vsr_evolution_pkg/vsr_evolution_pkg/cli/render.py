"""``vsr render``: pictures of a run, from a recording or from an in-process episode."""

from __future__ import annotations

import argparse

from vsr_evolution_pkg.cli.common import add_episode_arguments, add_json_argument, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render",
        help="draw a run as PNG (film strip), GIF or MP4 (animation)",
        description="Draw a run: voxels coloured by area ratio (red contracted, yellow at rest, "
        "green expanded) over the terrain, with the time and the pruning moment marked. The run "
        "is SOURCE (a rosbag2 bag directory or a .npz recording from `vsr simulate --record`; a "
        "truncated bag is drawn from its readable part, with a warning) or, without SOURCE, an "
        "in-process episode described by the episode flags. Headless.",
    )
    parser.add_argument(
        "source",
        nargs="?",
        metavar="SOURCE",
        help="a bag directory (BAGDIR) or a recording (FILE.npz); default: "
        "simulate the episode flags",
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="FILE.png|gif|mp4",
        help="output file; the suffix picks the format",
    )
    parser.add_argument(
        "--fps",
        type=float,
        default=20.0,
        help="animation frames per second of video (default: %(default)s)",
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="simulated seconds per second of video (default: %(default)s)",
    )
    add_episode_arguments(parser)
    parser.set_defaults(controller="sinusoid:1.0:0.5", duration=10.0)
    add_json_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.analysis.bags import load_source
    from vsr_evolution_pkg.cli.common import episode_from_args
    from vsr_evolution_pkg.evolution.episodes import simulate_recorded
    from vsr_sim_pkg.render import render

    if args.source is not None:
        recording = load_source(args.source, salvage=True)
    else:
        _, recording = simulate_recorded(episode_from_args(args))
    path = render(recording, args.out, fps=args.fps, speed=args.speed)
    if args.json:
        print_json({"out": str(path), "steps": recording.n_steps - 1})
    else:
        print(path)
    return 0
