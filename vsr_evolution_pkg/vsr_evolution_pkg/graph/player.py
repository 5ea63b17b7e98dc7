"""``vsr bag play``: publish a bag's messages on the live graph again (PyPI has no rosbag2).

Each topic of the bag gets a publisher of its recorded type (reliable, deep enough for the whole
topic, so a matched subscriber misses nothing; transient local where the bag recorded its
publishers so, e.g. the run description on ``/vsr/metadata``); the raw CDR is published as
stored, no deserialising. The pace is the bag's log time (sim time in every vsr bag) divided by
``rate``, or as fast as the middleware takes them (``rate`` None). Before the first message the
player can wait for subscribers (``wait_s``): a message written before its reader has matched is
lost.
"""

from __future__ import annotations

import fnmatch
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.ros_runtime import latched_qos

#: Seconds to wait, after the last message, for the subscribers to acknowledge them all.
ACK_WAIT_S = 5.0


@dataclass
class PlayStats:
    """What a play published: messages per topic, the bag's span and the wall time taken."""

    path: str
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    bag_time_s: float = 0.0
    wall_s: float = 0.0
    stopped_by: str = "end"  # end | signal
    unmatched: list[str] = field(default_factory=list)  # topics nobody subscribed to in time


def play(session: Any, bag: str | Path, patterns: tuple[str, ...] = ("*",), *,
         rate: float | None = 1.0, wait_s: float = 0.0,
         stop: Callable[[], bool] = lambda: False) -> PlayStats:  # fmt: skip
    """Publish the messages of ``bag`` whose topic matches one of ``patterns``."""
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from vsr_evolution_pkg.analysis.bags import bag_messages, bag_topic_qos
    from vsr_evolution_pkg.graph.tools import message_class

    if rate is not None and rate <= 0:
        raise VsrInputError(f"bad rate {rate!r}: allowed is a number > 0")
    messages = [m for m in bag_messages(bag)
                if any(fnmatch.fnmatchcase(m[0], p) for p in patterns)]  # fmt: skip
    if not messages:
        raise VsrInputError(f"no message of {bag} is on a topic matching {' '.join(patterns)}")
    counts = Counter(topic for topic, _, _, _ in messages)
    recorded = bag_topic_qos(bag)
    publishers = {}
    for topic, msgtype, _, _ in messages:
        if topic not in publishers:
            depth = counts[topic]
            offered = recorded.get(topic) or []
            # latched as recorded (bags from before QoS was stored: the run description)
            if any(q.latched for q in offered) or (not offered and topic.endswith("/metadata")):
                qos = latched_qos(depth)
            else:
                qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
            publishers[topic] = session.node.create_publisher(message_class(msgtype), topic, qos)
    stats = PlayStats(path=str(bag))

    def subscribed() -> bool:
        return all(pub.get_subscription_count() > 0 for pub in publishers.values())

    if wait_s > 0:
        session.spin_for(wait_s, lambda: subscribed() or stop())
    stats.unmatched = sorted(
        t for t, pub in publishers.items() if pub.get_subscription_count() == 0
    )
    first = messages[0][2]
    started = time.monotonic()
    for topic, _, stamp, raw in messages:
        if stop():
            stats.stopped_by = "signal"
            break
        if rate is not None:
            due = started + (stamp - first) / 1e9 / rate
            while time.monotonic() < due and not stop():
                session.executor.spin_once(timeout_sec=min(0.05, max(due - time.monotonic(), 0)))
        publishers[topic].publish(raw)
        stats.messages += 1
        stats.topics[topic] = stats.topics.get(topic, 0) + 1
        stats.bag_time_s = (stamp - first) / 1e9
    # let the middleware hand the last reliable messages over before the publishers go
    now = Duration(seconds=0)
    session.spin_for(
        ACK_WAIT_S, lambda: all(p.wait_for_all_acked(now) for p in publishers.values())
    )
    stats.wall_s = time.monotonic() - started
    return stats
