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
    from vsr_evolution_pkg.cli.common import episode_from_args, explicit_flags, recorded_line
    from vsr_evolution_pkg.evolution.episodes import recorded_episode
    from vsr_evolution_pkg.evolution.settings import as_flag
    from vsr_sim_pkg.errors import VsrInputError
    from vsr_sim_pkg.render import render

    summary: dict = {}
    if args.source is not None:
        given = sorted(explicit_flags(args))
        if given:  # a recording is drawn as it was run: an episode flag would change nothing
            flags = ", ".join(as_flag(name) for name in given)
            raise VsrInputError(
                f"vsr render {args.source} draws that recording as it was run: {flags} "
                "(episode flags) apply only without SOURCE, to the episode simulated"
            )
        recording = load_source(args.source, salvage=True)
    else:
        summary, recording = recorded_episode(episode_from_args(args))
    assert recording is not None
    path = render(recording, args.out, fps=args.fps, speed=args.speed)
    if args.json:
        record = {"record": summary["record"]} if "record" in summary else {}
        print_json({"out": str(path), "steps": recording.n_steps - 1} | record)
    else:
        print(path)
        line = recorded_line(summary)
        if line is not None:
            print(line)
    return 0
