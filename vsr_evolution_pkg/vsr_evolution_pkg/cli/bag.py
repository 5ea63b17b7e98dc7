"""``vsr bag``: rosbag2 tooling for installs without ros2cli (PyPI has no ``ros2 bag``).

``vsr bag info BAG`` summarises a bag (topics, message counts, time span, size, the run
description stored in it). ``vsr bag record -o BAGDIR`` records the live ROS 2 graph
(:mod:`vsr_evolution_pkg.graph.recorder`) into a bag that ``vsr render`` / ``vsr analyze`` read
like the bags of in-process runs. ``vsr bag play BAG`` publishes a bag's messages on the live
graph again (:mod:`vsr_evolution_pkg.graph.player`), at the recorded pace or faster, with ros2
bag play's ``--clock``, ``--topics``, ``--loop`` and ``--start-offset``; unlike ros2 bag play
it waits for discovery before the first message (a recorder started just before it would miss the
start) and warns about topics nobody subscribed to.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator, Sized

from vsr_evolution_pkg.cli.common import (
    add_json_argument,
    non_negative_float,
    positive_float,
    print_json,
)
from vsr_evolution_pkg.graph.player import DEFAULT_CLOCK_HZ


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "bag",
        help="rosbag2 bags: record the live graph, replay a bag onto it, summarise a bag",
        description="rosbag2 tooling (MCAP bags as written by `vsr simulate --record BAGDIR`).",
    )
    sub = parser.add_subparsers(dest="bag_command", metavar="SUBCOMMAND", title="subcommands")
    info = sub.add_parser(
        "info",
        help="topics, message counts, duration and run metadata of a bag",
        description="Summarise a rosbag2 bag: its topics with types and message counts, the "
        "time span, storage, size and the run description (morphology, sensors, terrain, "
        "controller, genome, pruning) the vsr recorder stored in it. Every CRC of the bag is "
        "checked: exit status 1 (and the damage, located, on stderr and in `integrity`) "
        "when any fails.",
    )
    info.add_argument("bag", metavar="BAG", help="a bag directory (or its .mcap file)")
    add_json_argument(info)
    info.set_defaults(func=run)
    rec = sub.add_parser(
        "record",
        help="record the live ROS 2 graph into a bag",
        description="Record topics of the live graph (this ROS_DOMAIN_ID) into a new rosbag2 "
        "MCAP+zstd bag, timestamped with sim time. By default every /vsr/* topic and /clock "
        "(topics appearing later are picked up too). Stops after --duration seconds of wall "
        "time, when the episode ends (--until-done: `done`/`failed` on /vsr/events), or on "
        "Ctrl-C / SIGTERM; at the episode's end and on a signal what was sent before is "
        "taken first (until every stamped topic has caught up with the latest stamp, or 4 s "
        "without a message: DDS resends what a subscriber missed after the publisher's next "
        "heartbeat), and the bag is closed and readable in every case. The duration reported "
        "is the span of the recorded stamps (sim time). Messages the recorder could not take "
        "in time (a step missing on a topic, told by the step or the stamp its messages name) "
        "are counted: a warning on stderr, `lost` in --json and vsr.lost in the bag's metadata "
        "(only on reliable topics whose messages name every step: a best-effort or off-step "
        "clock, e.g. `vsr bag play --clock`'s, is not counted). A recording that began after "
        "the episode did (its first step heard is past the episode's first) says how many "
        "messages it missed: a warning, `missed_start` in --json and vsr.missed_start.",
        epilog="example: vsr bag record -o out/live --until-done (a realtime episode at 60 Hz, "
        "about 1,000 messages/s, is recorded whole)",
    )
    rec.add_argument(
        "topics",
        nargs="*",
        metavar="TOPIC",
        help="topics or fnmatch patterns (default: '/vsr/*' '/clock')",
    )
    rec.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="BAGDIR",
        help="the new bag directory (must not exist)",
    )
    rec.add_argument(
        "--duration", type=positive_float, metavar="SECONDS", help="stop after this much wall time"
    )
    rec.add_argument(
        "--until-done",
        action="store_true",
        help="stop when the episode ends (/vsr/events says done or failed)",
    )
    add_json_argument(rec)
    rec.set_defaults(func=run)
    play = sub.add_parser(
        "play",
        help="publish a bag's messages on the live graph again",
        description="Publish the messages of BAG (all topics, or those matching TOPIC "
        "patterns or --topics) on the live graph (this ROS_DOMAIN_ID) as ros2 bag play does, "
        "each topic with its recorded type and QoS (latched topics re-latched), the raw bytes "
        "as stored: at the bag's pace (its sim-time log times) times --rate, or as fast as "
        "possible (--fast). --clock publishes /clock from the playback time for use_sim_time "
        "nodes, instead of the bag's own /clock (never two clocks). Ctrl-C / SIGTERM stops.",
        epilog="examples: vsr bag play out/demo/episode_bag /vsr/state /vsr/markers --rate 2; "
        "vsr bag play BAG --clock --loop --start-offset 20",
    )
    play.add_argument("bag", metavar="BAG", help="a bag directory (or its .mcap file)")
    play.add_argument("topics", nargs="*", metavar="TOPIC",
                      help="topics or fnmatch patterns (default: every topic)")  # fmt: skip
    play.add_argument("--topics", nargs="+", dest="topic_list", default=[], metavar="T",
                      help="topics to play, as ros2 bag play's flag (with TOPIC: either "
                      "matches)")  # fmt: skip
    play.add_argument("-e", "--regex", default=None, metavar="REGEX",
                      help="also play the topics whose whole name matches this Python regular "
                      "expression (alone: only those)")  # fmt: skip
    play.add_argument("--exclude-topics", nargs="+", default=[], metavar="T",
                      help="topics (or fnmatch patterns) not to play")  # fmt: skip
    play.add_argument("-x", "--exclude-regex", default=None, metavar="REGEX",
                      help="do not play the topics whose whole name matches this "
                      "expression")  # fmt: skip
    play.add_argument("-m", "--remap", nargs="+", default=[], metavar="FROM:=TO",
                      help="publish recorded topic FROM as TO (absolute names), e.g. "
                      "/vsr/state:=/replay/state")  # fmt: skip
    play.add_argument("-d", "--delay", type=float, default=0.0, metavar="S",
                      help="wait S seconds before playing (before each pass with "
                      "--loop)")  # fmt: skip
    pace = play.add_mutually_exclusive_group()
    pace.add_argument("-r", "--rate", type=positive_float, default=1.0,
                      help="pace relative to the recording (default: %(default)s)")  # fmt: skip
    pace.add_argument("--fast", action="store_true", help="no pacing: publish at once")
    play.add_argument("--clock", nargs="?", type=positive_float, const=DEFAULT_CLOCK_HZ,
                      default=None, metavar="HZ", help="publish rosgraph_msgs/Clock on /clock "
                      "at HZ (wall time; default %(const)g, as ros2 bag play) from the bag's "
                      "stamps; the bag's recorded /clock is then not played")  # fmt: skip
    play.add_argument("-l", "--loop", action="store_true", help="play again from the start (the "
                      "start offset) until Ctrl-C / SIGTERM; latched topics are sent in the "
                      "first pass only")  # fmt: skip
    play.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                      help="start S seconds after the bag's first message (0 to the bag's "
                      "span); earlier messages are skipped, except the last one of each "
                      "latched topic (the run description, the terrain), sent at once "
                      "first")  # fmt: skip
    play.add_argument("--wait-for-subscribers", type=non_negative_float, default=None,
                      metavar="SECONDS", help="before the first message, wait up to this long "
                      "until every topic (/clock too with --clock) has a subscriber (a message "
                      "sent before its reader matched is lost); without it the player waits "
                      "for discovery only (1-5 s: subscribers already on the graph, and a "
                      "running `vsr bag record`, match) and warns about topics nobody "
                      "subscribed to; 0: no wait at all, as ros2 bag play")  # fmt: skip
    add_json_argument(play)
    play.set_defaults(func=run)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Dispatch ``vsr bag SUBCOMMAND``."""
    command = getattr(args, "bag_command", None)
    if command == "info":
        return run_info(args)
    if command == "record":
        return run_record(args)
    if command == "play":
        return run_play(args)
    from vsr_sim_pkg.errors import VsrInputError

    raise VsrInputError("'bag' needs a subcommand: record, play, info (see: vsr bag --help)")


@contextlib.contextmanager
def _stop_flag() -> Iterator[list[int]]:
    """A list that SIGINT/SIGTERM append to while the block runs (our own handlers, not rclpy's:
    a signal only sets the flag, which the loop sees between two spins before it closes the bag
    or stops publishing; rclpy's handler shuts the context down mid-callback)."""
    import signal

    stopping: list[int] = []
    previous = {s: signal.signal(s, lambda signum, _frame: stopping.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}  # fmt: skip
    try:
        yield stopping
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def run_record(args: argparse.Namespace) -> int:
    """``vsr bag record``: a :class:`~vsr_evolution_pkg.graph.recorder.LiveRecorder` session."""
    from dataclasses import asdict

    from vsr_evolution_pkg.graph.recorder import DEFAULT_PATTERNS, LiveRecorder
    from vsr_evolution_pkg.graph.tools import GraphSession

    patterns = tuple(args.topics) or DEFAULT_PATTERNS
    with (
        _stop_flag() as stopping,
        GraphSession("vsr_bag_recorder", signal_handlers=False) as session,
    ):
        recorder = LiveRecorder(session, args.output, patterns)
        print(f"vsr: recording {' '.join(patterns)} to {args.output} (Ctrl-C stops)",
              file=sys.stderr)  # fmt: skip
        stats = recorder.record(args.duration, args.until_done, stop=lambda: bool(stopping))
    if stats.missed_start:
        print(f"vsr: warning: {stats.missed_start_warning()}", file=sys.stderr)
    if stats.lost:
        print(f"vsr: warning: {stats.lost_warning()}", file=sys.stderr)
    if args.json:
        print_json(asdict(stats))
    else:
        span = (
            "no stamps"
            if stats.start_s is None
            else f"sim time {stats.start_s:.3f}-{stats.end_s:.3f} s ({stats.duration_s:.3f} s)"
        )
        print(f"bag: {stats.path}: {stats.messages} messages on {_topics(stats.topics)}, "
              f"{span}, {stats.wall_s:.1f} s wall (stopped by {stats.stopped_by})")  # fmt: skip
    return 0


def run_play(args: argparse.Namespace) -> int:
    """``vsr bag play``: :func:`~vsr_evolution_pkg.graph.player.play` in a graph session."""
    from dataclasses import asdict

    from vsr_evolution_pkg.graph.player import TopicFilter, parse_remap, play
    from vsr_evolution_pkg.graph.tools import GraphSession

    patterns = (*args.topics, *args.topic_list) or (() if args.regex is not None else ("*",))
    topics = TopicFilter(patterns, args.regex, tuple(args.exclude_topics), args.exclude_regex)
    remap = parse_remap(args.remap)
    with _stop_flag() as stopping, GraphSession("vsr_bag_player", signal_handlers=False) as session:
        stats = play(session, args.bag, topics, rate=None if args.fast else args.rate,
                     wait_s=args.wait_for_subscribers, clock_hz=args.clock,
                     loop=args.loop, start_offset_s=args.start_offset, remap=remap,
                     delay_s=args.delay, stop=lambda: bool(stopping),
                     warn=lambda line: print(f"vsr: warning: {line}", file=sys.stderr,
                                             flush=True))  # fmt: skip
    if args.json:
        print_json(asdict(stats))
    else:
        loops = f", {stats.loops} loops" if args.loop else ""
        clock = f", {stats.clock_messages} /clock messages" if args.clock else ""
        print(f"played {stats.messages} messages on {_topics(stats.topics)} from "
              f"{stats.path}: {stats.bag_time_s:.3f} s of the bag in {stats.wall_s:.1f} s"
              f"{loops}{clock} (stopped by {stats.stopped_by})")  # fmt: skip
    return 0


def run_info(args: argparse.Namespace) -> int:
    """``vsr bag info``: print the :func:`~vsr_evolution_pkg.analysis.bags.bag_info` summary."""
    from vsr_evolution_pkg.analysis.bags import bag_info, ros2_bag_info_lines

    info = bag_info(args.bag)
    damaged = info["integrity"] != "intact"
    if damaged:
        print(f"vsr: warning: {info['integrity']}", file=sys.stderr)
    if args.json:
        print_json(info)
        return 1 if damaged else 0
    for line in ros2_bag_info_lines(info):  # what `ros2 bag info` prints, line for line
        print(line)
    print(f"{'Compression:':<19}{info['compression']}")
    print(f"{'Integrity:':<19}{info['integrity']}")
    meta = info["metadata"]
    run = [(key, meta[key]) for key in ("morphology_name", "sensors", "terrain", "controller",
                                        "genome", "prune", "t_prune", "complete", "steps")
           if meta.get(key) is not None]  # fmt: skip
    # the run as the recorder wrote it; a damaged bag says beside it what can be read now
    readable = info["readable_steps"]
    for i, (key, value) in enumerate(run):
        if key == "steps" and meta.get("complete") and not meta.get("missed_start"):
            # rows, not control steps: "steps: 3602" for a 60 s episode read as one too many
            value = f"{value} recorded (the placement at t = 0, then {value - 1} control steps)"
        if key == "steps" and damaged:
            value = f"{value}; {readable} readable (the bag is damaged)"
        if key == "complete" and damaged:
            value = f"{value} (when it was recorded)"
        print(f"{'vsr run:' if i == 0 else '':<19}{key}: {value}")
    return 1 if damaged else 0


def _topics(topics: Sized) -> str:
    """How many topics, in words: 1 topic, 3 topics."""
    from vsr_sim_pkg.typed_values import counted

    return counted(len(topics), "topic")
