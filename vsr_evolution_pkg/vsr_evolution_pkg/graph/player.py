"""``vsr bag play``: publish a bag's messages on the live graph again (PyPI has no rosbag2).

Each topic of the bag gets a publisher of its recorded type (reliable, deep enough for the whole
topic, so a matched subscriber misses nothing; transient local where the bag recorded its
publishers so, e.g. the run description on ``/vsr/metadata``); the raw CDR is published as
stored, no deserialising (the middleware pads it to a multiple of 4 bytes: what a recorder then
gets). The pace is the bag's log time (sim time in every vsr bag) from its first message,
divided by ``rate``, against the wall clock from the start (a late message does not delay the
next ones), or as fast as the middleware takes them (``rate`` None).

A message written before its reader has matched is lost (volatile topics keep nothing for late
joiners), so before the first message the player waits for discovery (:meth:`_Player.discover`):
by default (``wait_s`` None) at least :data:`DISCOVERY_S`, then until the subscriptions have not
changed for :data:`~vsr_evolution_pkg.graph.tools.SETTLE_S`: long enough for the subscribers
already on the graph to match, and for a running ``vsr bag record`` to see the new publishers
and subscribe (it looks every 0.5 s); at most :data:`DISCOVERY_LIMIT_S`. ``ros2 bag play`` does
not wait, and is usually started well after its recorder has been discovered; here a recorder
started a few seconds before got half of a played bag, silently. With ``wait_s`` > 0 the player
first waits up to that long until every topic has a subscriber (subscribers still to come);
``wait_s`` 0 does not wait at all (as ``ros2 bag play``). The topics nobody subscribed to by then
are in ``unmatched``, and ``warn`` (the CLI's ``vsr: warning:`` line) says so before the first
message. What ``ros2 bag play`` offers besides, with its flags' meaning:

* ``clock_hz`` (``--clock [HZ]``): ``rosgraph_msgs/Clock`` on ``/clock`` at HZ (wall time; best
  effort, depth 1, as rosbag2's ``ClockQoS``) giving the playback time, so ``use_sim_time``
  nodes follow the bag. The playback time runs with the wall clock times ``rate`` but never
  passes the next message not yet published (a node never sees a time whose messages are still
  to come); the clock is also sent at each pass's start and at its last message. The bag's own
  ``/clock`` is then *not* played: two clocks would fight (every vsr bag records one).
* ``loop`` (``--loop``): play again from the start (the start offset) until ``stop()``; the
  latched topics are sent in the first pass only (their transient-local publishers keep them for
  late joiners); ``loops`` counts the passes completed. The clock jumps back at each pass.
* ``start_offset_s`` (``--start-offset``): start that many seconds after the bag's first
  message; earlier messages are skipped, except the last one of each latched topic before the
  offset (its state: the run description, the terrain), sent at once before the first paced
  one, so a late joiner still gets them.
* ``regex`` / ``exclude`` / ``exclude_regex`` (``-e/--regex``, ``--exclude-topics``,
  ``-x/--exclude-regex``): a topic is played when it matches a pattern or the regular
  expression (matched against the whole name) and neither an excluded topic (or fnmatch
  pattern) nor the exclusion expression.
* ``remap`` (``-m/--remap FROM:=TO``): publish a recorded topic under another name (its type,
  QoS and latching as recorded).
* ``delay_s`` (``-d/--delay``): wait that long before each pass (after the latched state the
  first pass sends at once; the clock, if any, starts with the pass, after the wait).
"""

from __future__ import annotations

import fnmatch
import math
import re
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsr_sim_pkg.errors import VsrInputError

#: Seconds to wait, after the last message, for the subscribers to acknowledge them all.
ACK_WAIT_S = 5.0
#: ``ros2 bag play --clock``'s rate when HZ is not given.
DEFAULT_CLOCK_HZ = 40.0
#: Where the clock goes (global, as every ROS time source reads it); the bag's own is not played.
CLOCK_TOPIC = "/clock"
#: Longest single spin while waiting for a message's time (signals are seen this often).
SPIN_S = 0.05
#: Seconds the default discovery wait spins at least before the first message: a subscriber
#: already on the graph matches in a fraction of that, and ``vsr bag record`` (which subscribes
#: to the publishers it sees, looking every 0.5 s) within it on an idle machine.
DISCOVERY_S = 1.0
#: Seconds the subscriptions must stay unchanged, at the end of a discovery wait, while a
#: subscription is known to the graph but not matched to its publisher yet (an incompatible
#: QoS never matches: this bounds the wait for it).
PENDING_SETTLE_S = 2.0
#: Longest a discovery wait goes on (after a ``wait_s`` wait, if any).
DISCOVERY_LIMIT_S = 5.0

Message = tuple[str, str, int, bytes]  # topic, type, log time (ns), raw CDR


@dataclass
class PlayStats:
    """What a play published: messages per topic (all passes), the span of the bag played (in
    the last pass), the wall time the publishing took (not the wait for acknowledgements), the
    passes completed (``loops``) and the clock messages sent."""

    path: str
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    bag_time_s: float = 0.0
    wall_s: float = 0.0
    stopped_by: str = "end"  # end | signal
    unmatched: list[str] = field(default_factory=list)  # topics nobody subscribed to in time
    loops: int = 0
    start_offset_s: float = 0.0
    clock_hz: float | None = None
    clock_messages: int = 0


def _check_options(rate: float | None, clock_hz: float | None) -> None:
    if rate is not None and not (rate > 0 and math.isfinite(rate)):
        raise VsrInputError(f"bad rate {rate!r}: allowed is a number > 0")
    if clock_hz is not None and not (clock_hz > 0 and math.isfinite(clock_hz)):
        raise VsrInputError(f"bad clock rate {clock_hz!r} Hz: allowed is a number > 0")


def start_time_ns(messages: list[Message], offset_s: float, bag: str | Path) -> int:
    """The log time ``offset_s`` after the bag's first message, or a one-line error naming the
    offset and the range allowed (0 to the bag's span)."""
    first, last = messages[0][2], messages[-1][2]
    span = (last - first) / 1e9
    if not (math.isfinite(offset_s) and 0.0 <= offset_s <= span):
        raise VsrInputError(f"bad start offset {offset_s!r} s: allowed is 0 <= S <= {span:.9g} "
                            f"(the span of {bag}, in seconds)")  # fmt: skip
    return min(first + round(offset_s * 1e9), last)


def latched_topics(bag: str | Path, topics: set[str]) -> set[str]:
    """Which of ``topics`` the bag recorded as latched (transient local): for bags from before
    the QoS was stored, those the sim node latches (the run description, the terrain)."""
    from vsr_evolution_pkg.analysis.bags import bag_topic_qos
    from vsr_sim_pkg.ros_messages import LATCHED_TOPICS

    recorded = bag_topic_qos(bag)
    return {t for t in topics if any(q.latched for q in recorded.get(t) or [])
            or (not recorded.get(t) and t.rsplit("/", 1)[-1] in LATCHED_TOPICS)}  # fmt: skip


class _Clock:
    """``/clock`` from the playback time, every 1/``hz`` s of wall time (``--clock``)."""

    def __init__(self, session: Any, hz: float) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # rclcpp ClockQoS
        self._msg = Clock()
        self.publisher = session.node.create_publisher(Clock, CLOCK_TOPIC, qos)
        self.period_s = 1.0 / hz
        self.due = 0.0  # monotonic time of the next tick
        self.sent = 0

    def send(self, ns: int) -> None:
        self._msg.clock.sec, self._msg.clock.nanosec = divmod(int(ns), 1_000_000_000)
        self.publisher.publish(self._msg)
        self.sent += 1
        self.due = time.monotonic() + self.period_s


class _Pass:
    """One pass through the messages: when each is due, and the playback time (for the clock)."""

    def __init__(self, start_ns: int, rate: float | None) -> None:
        self.start_ns = start_ns
        self.rate = rate
        self.wall0 = time.monotonic()
        self.played_ns = start_ns  # log time of the last message published

    def due(self, ns: int) -> float:
        """Monotonic time at which the message logged at ``ns`` is due (now: ``rate`` None)."""
        if self.rate is None:
            return 0.0
        return self.wall0 + (ns - self.start_ns) / 1e9 / self.rate

    def now_ns(self, next_ns: int) -> int:
        """The playback time: the wall clock's times ``rate``, never past ``next_ns`` (the next
        message not yet published) nor behind the last one published."""
        if self.rate is None:
            return self.played_ns
        ran = self.start_ns + round((time.monotonic() - self.wall0) * self.rate * 1e9)
        return max(self.played_ns, min(ran, next_ns))


class _Player:
    """The publishers of a play and its loop (:func:`play`)."""

    def __init__(self, session: Any, stats: PlayStats, topics: dict[str, str],
                 counts: Counter[str], latched: set[str], clock_hz: float | None,
                 stop: Callable[[], bool]) -> None:  # fmt: skip
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from vsr_evolution_pkg.graph.tools import message_class
        from vsr_sim_pkg.ros_runtime import latched_qos

        self.session, self.stats, self.stop = session, stats, stop
        self.publishers = {}
        for topic, msgtype in topics.items():
            depth = counts[topic]
            reliable = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
            qos = latched_qos(depth) if topic in latched else reliable
            self.publishers[topic] = session.node.create_publisher(
                message_class(msgtype), topic, qos
            )
        self.clock = _Clock(session, clock_hz) if clock_hz is not None else None

    def wait_for_subscribers(self, wait_s: float | None) -> None:
        """Wait for subscribers before the first message (module doc): with ``wait_s`` > 0 up
        to that long until every topic, ``/clock`` included with ``--clock``, has one (every
        ``use_sim_time`` node has one on ``/clock``: waiting for it keeps the pass-start tick
        from going out before anyone listens), then (``wait_s`` not 0) for discovery to settle;
        the topics without a subscriber then go in ``unmatched``."""
        pubs = dict(self.publishers)
        if self.clock is not None:
            pubs[CLOCK_TOPIC] = self.clock.publisher
        if wait_s is not None and wait_s > 0:
            self.session.spin_for(
                wait_s,
                lambda: all(p.get_subscription_count() > 0 for p in pubs.values()) or self.stop(),
            )
        if wait_s != 0:
            self.discover(pubs, DISCOVERY_S if wait_s is None else 0.0)
        self.stats.unmatched = sorted(t for t, p in pubs.items() if p.get_subscription_count() == 0)

    def discover(self, pubs: dict[str, Any], min_s: float) -> None:
        """Spin ``min_s``, then until the subscriptions (per topic: those matched to the
        publisher and those the graph knows) and the nodes have not changed for
        :data:`~vsr_evolution_pkg.graph.tools.SETTLE_S` (:data:`PENDING_SETTLE_S` while the
        graph knows a subscription not matched yet), at most :data:`DISCOVERY_LIMIT_S` in all.

        Without a daemon the player's participant hears the others one by one, and a recorder
        subscribes only once it has heard the player's publishers: a fixed window or a check of
        the first subscriber alone started before half the topics had matched."""
        from vsr_evolution_pkg.graph.tools import SETTLE_S

        node = self.session.node
        deadline = time.monotonic() + DISCOVERY_LIMIT_S

        def picture() -> tuple:
            counts = tuple((p.get_subscription_count(), node.count_subscribers(t))
                           for t, p in pubs.items())  # fmt: skip
            return counts, tuple(sorted(node.get_node_names_and_namespaces()))

        def quiet_s(last: tuple) -> float:
            pending = any(matched < known for matched, known in last[0])
            return PENDING_SETTLE_S if pending else SETTLE_S

        self.session.spin_for(min(min_s, DISCOVERY_LIMIT_S), self.stop)
        self.session.settle(picture, deadline, quiet_s, self.stop)

    def unmatched_warning(self) -> str:
        """The line warned with when topics have no subscriber at the first message ("" when
        every one has): their messages go to no one, and nothing else would say so."""
        topics = self.stats.unmatched
        if not topics:
            return ""
        return (f"nobody subscribed to {', '.join(topics)} before the first message (their "
                "messages go to no one); to wait for subscribers still to come, give "
                "--wait-for-subscribers SECONDS")  # fmt: skip

    def publish(self, message: Message) -> None:
        topic = message[0]
        self.publishers[topic].publish(message[3])
        self.stats.messages += 1
        self.stats.topics[topic] = self.stats.topics.get(topic, 0) + 1

    def _wait(self, run: _Pass, ns: int) -> bool:
        """Spin until the message logged at ``ns`` is due, ticking the clock meanwhile; False
        when stopped first."""
        due = run.due(ns)
        while not self.stop():
            now = time.monotonic()
            if self.clock is not None and now >= self.clock.due:
                self.clock.send(run.now_ns(ns))
            if now >= due:
                return True
            wake = due if self.clock is None else min(due, self.clock.due)
            self.session.executor.spin_once(timeout_sec=min(SPIN_S, max(wake - now, 0.0)))
        return False

    def play_pass(self, messages: list[Message], start_ns: int, rate: float | None,
                  delay_s: float = 0.0) -> bool:  # fmt: skip
        """After ``delay_s``, publish ``messages`` paced from ``start_ns``; whether all were (not
        stopped)."""
        if delay_s > 0.0 and self.session.spin_for(delay_s, self.stop):
            return False
        run = _Pass(start_ns, rate)
        if self.clock is not None:
            self.clock.send(start_ns)
        for message in messages:
            if not self._wait(run, message[2]):
                return False
            self.publish(message)
            run.played_ns = message[2]
            self.stats.bag_time_s = (message[2] - start_ns) / 1e9
        if self.clock is not None:
            self.clock.send(run.played_ns)
        return True

    def finish(self) -> None:
        """Let the middleware hand the last reliable messages over before the publishers go."""
        from rclpy.duration import Duration

        now = Duration(seconds=0)
        pubs = self.publishers.values()
        self.session.spin_for(ACK_WAIT_S, lambda: all(p.wait_for_all_acked(now) for p in pubs))


def _regex(expression: str | None, flag: str) -> re.Pattern | None:
    """``expression`` compiled, or a one-line error naming it and why it is not one."""
    if expression is None:
        return None
    try:
        return re.compile(expression)
    except re.error as exc:
        raise VsrInputError(
            f"bad {flag} {expression!r}: not a regular expression ({exc})"
        ) from None


@dataclass(frozen=True)
class TopicFilter:
    """Which recorded topics a play publishes: those matching a pattern (fnmatch) or
    ``regex`` (the whole name), minus those matching an ``exclude`` pattern or
    ``exclude_regex``."""

    patterns: tuple[str, ...] = ("*",)
    regex: str | None = None
    exclude: tuple[str, ...] = ()
    exclude_regex: str | None = None

    def keeps(self) -> Callable[[str], bool]:
        """The test, with the expressions compiled (a bad one is a one-line error)."""
        include = _regex(self.regex, "--regex")
        drop = _regex(self.exclude_regex, "--exclude-regex")

        def keep(topic: str) -> bool:
            chosen = any(fnmatch.fnmatchcase(topic, p) for p in self.patterns) or bool(
                include and include.fullmatch(topic)
            )
            dropped = any(fnmatch.fnmatchcase(topic, p) for p in self.exclude) or bool(
                drop and drop.fullmatch(topic)
            )
            return chosen and not dropped

        return keep

    def describe(self) -> str:
        parts = [" ".join(self.patterns)] if self.patterns else []
        parts += [f"--regex {self.regex}"] if self.regex is not None else []
        parts += [f"--exclude-topics {' '.join(self.exclude)}"] if self.exclude else []
        parts += [f"--exclude-regex {self.exclude_regex}"] if self.exclude_regex is not None else []
        return ", ".join(parts)


def _selected(bag: str | Path, messages: list[Message], topics: TopicFilter,
              clock: bool) -> list[Message]:  # fmt: skip
    """The messages on the topics ``topics`` keeps (the bag's ``/clock`` left out when the
    player publishes the clock); none is a one-line error."""
    keep = topics.keeps()
    chosen = [m for m in messages if keep(m[0])]
    played = [m for m in chosen if not (clock and m[0] == CLOCK_TOPIC)]
    if not played:
        why = " (the recorded /clock is not played with --clock)" if chosen else ""
        raise VsrInputError(f"no message of {bag} is on a topic matching "
                            f"{topics.describe()}{why}")  # fmt: skip
    return played


def parse_remap(rules: list[str] | tuple[str, ...]) -> dict[str, str]:
    """``FROM:=TO`` rules as a mapping, or a one-line error naming the bad rule."""
    out: dict[str, str] = {}
    for rule in rules:
        old, sep, new = rule.partition(":=")
        if not sep or not old.startswith("/") or not new.startswith("/") or old in out:
            why = "a second rule for the same topic" if old in out else "not /FROM:=/TO"
            raise VsrInputError(f"bad remap {rule!r} ({why}): allowed is /FROM:=/TO, absolute "
                                "topic names, one rule per recorded topic")  # fmt: skip
        out[old] = new
    return out


def _remapped(messages: list[Message], remap: dict[str, str]) -> list[Message]:
    """The messages with their topics renamed; two topics onto one name is a one-line error."""
    if not remap:
        return messages
    names: dict[str, str] = {}
    for topic in dict.fromkeys(m[0] for m in messages):
        new = remap.get(topic, topic)
        if new in names:
            raise VsrInputError(f"bad remap: {names[new]} and {topic} would both be played on "
                                f"{new}: allowed is one recorded topic per name")  # fmt: skip
        names[new] = topic
    return [(remap.get(m[0], m[0]), m[1], m[2], m[3]) for m in messages]


def play(session: Any, bag: str | Path, topics: TopicFilter = TopicFilter(), *,
         rate: float | None = 1.0, wait_s: float | None = None, clock_hz: float | None = None,
         loop: bool = False, start_offset_s: float = 0.0, remap: dict[str, str] | None = None,
         delay_s: float = 0.0, stop: Callable[[], bool] = lambda: False,
         warn: Callable[[str], None] = lambda line: None) -> PlayStats:  # fmt: skip
    """Publish the messages of ``bag`` on the topics ``topics`` keeps (module doc); ``warn``
    gets the line saying which topics nobody subscribed to, before the first message."""
    from vsr_evolution_pkg.analysis.bags import bag_messages

    _check_options(rate, clock_hz)
    if wait_s is not None and not (math.isfinite(wait_s) and wait_s >= 0.0):
        raise VsrInputError(f"bad subscriber wait {wait_s!r} s: allowed is a number >= 0")
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise VsrInputError(f"bad delay {delay_s!r} s: allowed is a number >= 0")
    everything = bag_messages(bag)
    if not everything:
        raise VsrInputError(f"bag {bag} holds no message")
    start_ns = start_time_ns(everything, start_offset_s, bag)
    recorded = _selected(bag, everything, topics, clock_hz is not None)
    remap = remap or {}
    messages = _remapped(recorded, remap)
    latched = {remap.get(t, t) for t in latched_topics(bag, {m[0] for m in recorded})}
    counts = Counter(m[0] for m in messages)
    # before the offset: the last message of each latched topic (its state), at once; later
    # passes: none of them
    prelude = list({m[0]: m for m in messages if m[2] < start_ns and m[0] in latched}.values())
    first_pass = [m for m in messages if m[2] >= start_ns]
    again = [m for m in first_pass if m[0] not in latched]
    stats = PlayStats(path=str(bag), start_offset_s=start_offset_s, clock_hz=clock_hz)
    player = _Player(session, stats, {m[0]: m[1] for m in messages}, counts, latched, clock_hz,
                     stop)  # fmt: skip
    player.wait_for_subscribers(wait_s)
    if stats.unmatched and not stop() and wait_s != 0:  # 0: not waiting was the user's choice
        warn(player.unmatched_warning())
    started = time.monotonic()
    for message in prelude:
        player.publish(message)
    this_pass = first_pass
    while player.play_pass(this_pass, start_ns, rate, delay_s):
        stats.loops += 1
        if not loop or not again or stop():
            break
        this_pass = again
    stats.stopped_by = "signal" if stop() else "end"
    stats.wall_s = time.monotonic() - started
    stats.clock_messages = player.clock.sent if player.clock is not None else 0
    player.finish()
    return stats
