"""``vsr bag record``: record the live ROS 2 graph into a rosbag2 MCAP bag (PyPI has no rosbag2).

Subscriptions take the raw CDR bytes (``raw=True``: no deserialising on the hot path, ~2,300
messages/s measured in docs/ros2-wheels.md) and :class:`~vsr_sim_pkg.bag_writer.BagWriter` stores
them as they came, with each topic's real type. Topics are discovered while recording (a node that
starts later is still recorded), and each subscription copies the QoS its publishers offer (so
latched ``/vsr/metadata`` is replayed to us and best-effort publishers are heard).

Timestamps are **sim time** (as in bags of in-process runs): every stamped message (the
``vsr_interfaces`` types, ``Clock``, ``PointStamped``, ``MarkerArray``) carries it in its header
stamp, turned into the simulator's exact float time of that control step
(:func:`~vsr_sim_pkg.world.step_time`); other messages (``/vsr/events``) and state sent again
(the latched topics, ``/vsr/metadata`` and ``/vsr/terrain``, and the terrain's markers, all
stamped when they were made) get the latest sim time seen, and those that come before any
stamped message the first one's, so a recording that joins a running episode at t = 80 s spans
80 s onwards, not 0-80 s. The reported ``duration_s`` is that span of the stamps. The run
description on ``/vsr/metadata`` also goes into the bag's ``custom_data`` (so ``vsr bag info``
shows it), with ``vsr.source: live``: ``/vsr/actuation`` then holds the controller's *commands*
(answering a step, acting during the next one), while the applied actuation is in
``/vsr/state``, as in every bag.

Nothing is lost silently: every ``vsr_interfaces`` message names its control ``step`` (every
other stamped one names it by its stamp), so a step skipped on a topic (the subscription's queue
of :data:`QUEUE_DEPTH` overflowed because the recorder fell behind) is counted
(:class:`StepGaps`), reported in ``lost`` and stored in the bag's ``vsr.lost``. Only streams
that promise every step are counted so: a reliable publisher's (a best-effort one, e.g. the 40 Hz
``ClockQoS`` clock of ``vsr bag play --clock``, may drop or overwrite a message itself, and DDS
never resends it), and for messages without a ``step`` field only a topic whose every stamp is a
control step's exact time (a clock ticking at its own rate, between the steps, is no stream of
steps: counting its jumps as gaps gave false losses). A recording that began after the episode
did (it subscribed when the sim was already publishing: the first step heard on a topic is past
the episode's first) says so too: ``missed_start``, the messages per topic sent before its first
one, a warning and ``vsr.missed_start`` in the bag (``vsr.complete`` is then "false"). A
realtime episode at 60 Hz is ~1,000 messages/s on ~20 topics: recorded whole (60 s measured
with no gap, also beside two busy loops on a 2-core machine; the recorder kept up with the sim
at up to ~4x realtime). A lockstep simulator does not wait for observers:
at ~1,600-3,000 steps/s it publishes far more than a Python recorder takes in, so a long live
recording of a lockstep episode misses messages (reported as lost). For a complete bag of a
graph episode use the simulator node's ``record`` parameter (``vsr episode --backend ros
--record``), which writes every step itself; ``vsr bag record`` is for realtime graphs, short
episodes, played bags and topics of your own.

The bag is closed on every exit: duration reached, the episode's ``done``/``failed`` event
(``until_done``), SIGINT/SIGTERM or an error. At the episode's end and on a signal, what was sent
before the stop is taken first (:meth:`LiveRecorder.drain`, at most :data:`DRAIN_MAX_S`): until
the topics go quiet *and* every stamped topic has caught up with the latest stamp heard and no
step is missing. A reliable sample the recorder's side of DDS dropped under load is sent again
only after the publisher's next heartbeat (Fast DDS: every 3 s), so quiet alone is not the end;
a topic that stays behind for :data:`REPAIR_WAIT_S` without a message is given up on.
"""

from __future__ import annotations

import fnmatch
import json
import math
import struct
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.bag_writer import BagWriter
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.world import control_step, control_time, step_time

#: Topics recorded when none are named: everything of the vsr namespace, and /clock.
DEFAULT_PATTERNS = ("/vsr/*", "/clock")
#: Graph topics that are ROS's own bookkeeping, never recorded by pattern.
_NEVER = ("/rosout", "/parameter_events")
#: Messages each subscription holds for the recorder (~16 s of a 60 Hz topic it may lag by).
QUEUE_DEPTH = 1000
#: Seconds without a message after which the queues count as taken (at a stop).
DRAIN_QUIET_S = 0.3
#: Seconds without a message after which a topic still behind is given up on (at a stop): longer
#: than Fast DDS's heartbeat period (3 s), after which a publisher resends what a reader missed.
REPAIR_WAIT_S = 4.0
#: Longest the recorder goes on taking queued messages after the episode's end or a signal.
DRAIN_MAX_S = {"event": 10.0, "signal": 2.0}
#: Messages without a stamp held until the first stamped one gives their time (at most).
MAX_PENDING = 1000


#: Types whose CDR starts with a ``builtin_interfaces/Time`` (a header's or Clock's stamp).
STAMPED_FIRST = (rm.CLOCK, rm.POINT_STAMPED, rm.ROBOT_STATE, rm.SENSOR_READINGS, rm.VOXEL_SENSORS,
                 rm.ACTUATION, rm.CHANNEL_MESSAGE)  # fmt: skip
#: The ``vsr_interfaces`` types with a ``uint32 step``: bytes between their header and it.
STEP_AFTER_HEADER = {rm.ROBOT_STATE: 0, rm.SENSOR_READINGS: 0, rm.ACTUATION: 0,
                     rm.VOXEL_SENSORS: 8, rm.CHANNEL_MESSAGE: 8}  # fmt: skip


def _stamp_seconds(raw: bytes, offset: int = 4) -> float:
    """Sim time of a CDR message that starts with a ``builtin_interfaces/Time`` (after 4 B): the
    simulator's exact float time of the control step the stamp names."""
    sec, nanosec = struct.unpack_from("<iI", raw, offset)
    ns = sec * 1_000_000_000 + nanosec
    return step_time(control_step(ns / 1e9), ns)


def message_time(msgtype: str, raw: bytes) -> float | None:
    """The sim time carried by a vsr message, or None for messages without one."""
    try:
        if msgtype in STAMPED_FIRST:
            return _stamp_seconds(raw)
        if msgtype == rm.MARKER_ARRAY:  # u32 count, then the first marker's header stamp
            (count,) = struct.unpack_from("<I", raw, 4)
            return _stamp_seconds(raw, 8) if count else None
    except (ValueError, struct.error):
        return None
    return None


def _cdr_string_end(raw: bytes, at: int) -> tuple[str, int]:
    """The CDR string whose length is at body offset ``at``, and the body offset after it."""
    (length,) = struct.unpack_from("<I", raw, 4 + at)
    text = raw[4 + at + 4 : 4 + at + 4 + max(length - 1, 0)].decode("utf-8", "replace")
    return text, at + 4 + length


def resent_state(msgtype: str, raw: bytes) -> bool:
    """Whether ``raw`` is the terrain's ``MarkerArray`` (namespace ``terrain``): made once at
    t = 0 and sent again to every new viewer, so its stamp is not when it was sent."""
    if msgtype != rm.MARKER_ARRAY:
        return False
    try:
        (count,) = struct.unpack_from("<I", raw, 4)
        _, after_frame = _cdr_string_end(raw, 12)  # count, stamp; then the frame_id
        ns, _ = _cdr_string_end(raw, (after_frame + 3) & ~3)
    except struct.error:
        return False
    return count > 0 and ns == rm.MARKER_NS_TERRAIN


def message_step(msgtype: str, raw: bytes) -> int | None:
    """The ``step`` field of a ``vsr_interfaces`` message (None for other types or a message
    too short): after the header (stamp, then ``frame_id``, a CDR string padded to 4 bytes)."""
    skip = STEP_AFTER_HEADER.get(msgtype)
    if skip is None:
        return None
    try:
        _, at = _cdr_string_end(raw, 8)  # after the stamp: the frame_id
        at = (at + 3) & ~3  # CDR aligns relative to the body, after 4 B of encapsulation
        return struct.unpack_from("<I", raw, 4 + at + skip)[0]
    except struct.error:
        return None


#: The ``vsr_interfaces`` types whose first message of an episode names step 1, not 0: the
#: readings and what answers them (the placement, step 0, has no readings: only the state,
#: centre, clock and markers are sent there).
FROM_STEP_1 = (rm.SENSOR_READINGS, rm.VOXEL_SENSORS, rm.ACTUATION, rm.CHANNEL_MESSAGE)


class StepGaps:
    """Messages missing on each topic, told by the steps the messages name.

    A topic's steps go up by its stride (1, or e.g. ``marker_every``: the greatest common
    divisor of its jumps); a jump of k strides lost k - 1 messages. A repeated step (a lockstep
    resend) loses nothing; a smaller one starts a new episode. Gaps are counted from the first
    message heard on the topic: what was published before the subscription matched never was
    ours, and is told apart as a late start (:meth:`missed_start`). A topic found not to be a
    stream of steps (:meth:`ignore`) is not counted at all.
    """

    def __init__(self) -> None:
        self._last: dict[str, int] = {}
        self._jumps: dict[str, Counter[int]] = {}
        self._first: dict[str, tuple[int, int]] = {}  # topic: (first step heard, its origin)
        self._ignored: set[str] = set()

    def see(self, topic: str, step: int, origin: int = 0) -> None:
        """Note that a message of ``step`` came on ``topic``, whose episode starts at step
        ``origin`` (1 for the readings and their answers: :data:`FROM_STEP_1`)."""
        if topic in self._ignored:
            return
        last = self._last.get(topic)
        if last is not None and step > last:
            self._jumps.setdefault(topic, Counter())[step - last] += 1
        self._last[topic] = step
        self._first.setdefault(topic, (step, origin))

    def ignore(self, topic: str) -> None:
        """Stop counting ``topic`` (and forget what it had): it is no stream of steps (a clock
        ticking between them) or may drop messages itself (a best-effort publisher)."""
        self._ignored.add(topic)
        for table in (self._last, self._jumps, self._first):
            table.pop(topic, None)

    def counted(self, topic: str) -> bool:
        """Whether ``topic``'s steps are counted (:meth:`ignore` was not called for it)."""
        return topic not in self._ignored

    def _stride(self, topic: str) -> int:
        jumps = self._jumps.get(topic)
        return math.gcd(*jumps) if jumps else 1

    def lost(self) -> dict[str, int]:
        """Messages missed so far, per topic that missed any."""
        out = {}
        for topic, jumps in self._jumps.items():
            stride = self._stride(topic)
            missing = sum(n * (jump // stride - 1) for jump, n in jumps.items())
            if missing:
                out[topic] = missing
        return dict(sorted(out.items()))

    def missed_start(self) -> dict[str, int]:
        """Messages sent before the first one heard, per topic whose first step heard is past
        its episode's first (at the topic's stride; a topic heard once counts every step): what
        a recording that began after the episode did never got."""
        out = {}
        for topic, (first, origin) in self._first.items():
            missing = max(first - origin, 0) // self._stride(topic)
            if missing:
                out[topic] = missing
        return dict(sorted(out.items()))


@dataclass
class RecordStats:
    """What a recording got (``vsr bag record --json`` prints it): ``start_s``/``end_s``, the sim
    times of the first and last stamps, and ``duration_s`` their span; ``lost``: messages the
    recorder could not take in time, per topic (see :class:`StepGaps`)."""

    path: str
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    start_s: float | None = None
    end_s: float | None = None
    duration_s: float = 0.0
    lost: dict[str, int] = field(default_factory=dict)
    missed_start: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0
    stopped_by: str = ""
    metadata: bool = False

    @property
    def lost_total(self) -> int:
        return sum(self.lost.values())

    def lost_warning(self) -> str:
        """The line ``vsr bag record`` warns with when messages were lost ("" when none)."""
        if not self.lost:
            return ""
        where = ", ".join(f"{topic}: {n}" for topic, n in self.lost.items())
        return (f"lost {self.lost_total} messages the recorder could not take in time "
                f"({where}); the bag holds the rest")  # fmt: skip

    def missed_start_warning(self) -> str:
        """The line ``vsr bag record`` warns with when it began after the episode did ("" when
        it heard the start): a late subscription loses the first steps without any gap."""
        if not self.missed_start:
            return ""
        total = sum(self.missed_start.values())
        where = ", ".join(f"{topic}: {n}" for topic, n in self.missed_start.items())
        first = "" if self.start_s is None else f" (its first stamp: sim time {self.start_s:.3f} s)"
        return (f"the recording began after the episode did{first}: {total} earlier messages "
                f"were sent before the recorder subscribed ({where}); start the recorder and "
                "wait for it before the sim is activated, or play the bag with "
                "--wait-for-subscribers")  # fmt: skip


class LiveRecorder:
    """Subscribes to the matching topics of a :class:`GraphSession` and writes them to a bag."""

    def __init__(self, session: Any, out: str | Path, patterns: tuple[str, ...] = DEFAULT_PATTERNS,
                 *, events_topic: str = "/vsr/events",
                 depth: int = QUEUE_DEPTH) -> None:  # fmt: skip
        """``depth``: the messages each subscription holds while the recorder is busy (more are
        lost, and counted)."""
        self.session = session
        self.patterns = patterns
        self.events_topic = events_topic
        self.depth = depth
        self.bag = BagWriter(out)
        self.stats = RecordStats(path=str(out))
        self.gaps = StepGaps()
        self._subs: dict[str, Any] = {}
        self._t: float | None = None  # the latest sim time stamped on a message
        self._pending: list[tuple[str, str, bytes, list[Any] | None]] = []
        self._finished: str | None = None
        self._last_t: dict[str, float] = {}  # per stamped topic: its latest stamp
        self._stride_t: dict[str, float] = {}  # ... and the smallest step between its stamps

    def _wanted(self, topic: str) -> bool:
        return topic not in _NEVER and any(fnmatch.fnmatchcase(topic, p) for p in self.patterns)

    def discover(self) -> None:
        """Subscribe to every new matching topic that has a publisher."""
        from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

        from vsr_evolution_pkg.graph.tools import message_class, offered_qos, publishers_qos

        node = self.session.node
        for topic, types in node.get_topic_names_and_types():
            if topic in self._subs or not types or not self._wanted(topic):
                continue
            if node.count_publishers(topic) == 0:
                continue
            msgtype = types[0]
            qos = offered_qos(node, topic, depth=self.depth)
            latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
            if qos.reliability != ReliabilityPolicy.RELIABLE:
                self.gaps.ignore(topic)  # a best-effort publisher promises no step: not counted
            callback = self._callback(topic, msgtype, publishers_qos(node, topic) or None, latched)
            self._subs[topic] = node.create_subscription(
                message_class(msgtype), topic, callback, qos, raw=True
            )

    def _callback(self, topic: str, msgtype: str, qos: list[Any] | None, latched: bool):
        def on_message(raw: bytes) -> None:
            self.take(topic, msgtype, raw, qos, latched=latched)

        return on_message

    def take(self, topic: str, msgtype: str, raw: bytes, qos: list[Any] | None = None, *,
             latched: bool = False) -> None:  # fmt: skip
        """Write one message that came on ``topic`` (what each subscription calls).

        Its log time is its stamp, except for state sent again (a ``latched`` topic's, the
        terrain's markers): their stamp says when they were made, so they are logged at the
        latest sim time heard, like messages without a stamp.
        """
        resent = latched or resent_state(msgtype, raw)
        t = None if resent else message_time(msgtype, raw)
        step = message_step(msgtype, raw)
        if step is None and t is not None:
            step = control_step(t)  # a stamp names its step as well (exactly: step_time)
            if t != control_time(step):  # between two steps: no stream of steps (a clock)
                self.gaps.ignore(topic)
                self._last_t.pop(topic, None)
                self._stride_t.pop(topic, None)
        if step is not None:
            self.gaps.see(topic, step, 1 if msgtype in FROM_STEP_1 else 0)
        if t is None:
            if self._t is None and len(self._pending) < MAX_PENDING:
                self._pending.append((topic, msgtype, raw, qos))  # its time is not known yet
            else:
                self._write(topic, msgtype, raw, self._t or 0.0, qos)
        else:
            self._stamped(t)
            self._follow(topic, t)
            self._write(topic, msgtype, raw, t, qos)
        if msgtype == rm.STRING:
            self._on_text(topic, raw)

    def _stamped(self, t: float) -> None:
        """Note a stamp's sim time; the first one is the time of the messages held before it."""
        s = self.stats
        s.start_s = t if s.start_s is None else min(s.start_s, t)
        s.end_s = t if s.end_s is None else max(s.end_s, t)
        self._t = s.end_s
        if self._pending:
            self._flush_pending(s.start_s)

    def _follow(self, topic: str, t: float) -> None:
        """Note a stamped topic's latest stamp and its stride (what :meth:`behind` compares);
        a topic whose steps are not counted is never waited for (nothing to catch up with)."""
        if not self.gaps.counted(topic):
            return
        last = self._last_t.get(topic)
        if last is not None and t > last:
            self._stride_t[topic] = min(self._stride_t.get(topic, math.inf), t - last)
        if last is None or t > last:
            self._last_t[topic] = t

    def behind(self) -> list[str]:
        """Topics that may still get messages sent before now: a stamped topic whose latest
        stamp is a whole stride (the smallest step between its stamps) or more before the latest
        stamp heard on any topic, and a topic missing steps (:class:`StepGaps`). DDS may still
        resend those; a topic heard once has no stride and is never behind."""
        latest = self.stats.end_s
        strides = self._stride_t
        late = {topic for topic, t in self._last_t.items()
                if topic in strides and t + strides[topic] <= latest + 1e-9}  # fmt: skip
        return sorted(late | set(self.gaps.lost()))

    def _flush_pending(self, t: float) -> None:
        pending, self._pending = self._pending, []
        for topic, msgtype, raw, qos in pending:
            self._write(topic, msgtype, raw, t, qos)

    def _write(self, topic: str, msgtype: str, raw: bytes, t: float, qos: list[Any] | None) -> None:
        self.bag.write_raw(topic, msgtype, raw, t, qos)
        self.stats.messages += 1
        self.stats.topics[topic] = self.stats.topics.get(topic, 0) + 1

    def _on_text(self, topic: str, raw: bytes) -> None:
        text = str(rm.deserialize(raw, rm.STRING).data)
        if topic == rm.topic("metadata"):
            try:
                meta = json.loads(text)
            except json.JSONDecodeError:
                return
            self.bag.set_custom_data(meta | {"source": "live"})
            self.stats.metadata = True
        elif topic == self.events_topic and (text == "done" or text.startswith("failed")):
            self._finished = text

    def drain(self, max_s: float) -> None:
        """Take what was sent before the stop: spin until no message came for
        :data:`DRAIN_QUIET_S` and no topic is :meth:`behind`, or for :data:`REPAIR_WAIT_S`
        whatever is behind (DDS would have resent it by then), or ``max_s`` passed (a graph
        that keeps publishing)."""
        deadline = time.monotonic() + max_s
        quiet_since, seen = time.monotonic(), self.stats.messages + len(self._pending)
        while time.monotonic() < deadline:
            self.session.executor.spin_once(timeout_sec=0.05)
            now = self.stats.messages + len(self._pending)
            if now != seen:
                quiet_since, seen = time.monotonic(), now
            quiet = time.monotonic() - quiet_since
            if quiet >= REPAIR_WAIT_S or (quiet >= DRAIN_QUIET_S and not self.behind()):
                return

    def _stop_reason(self, start: float, duration_s: float | None, until_done: bool,
                     stop: Callable[[], bool]) -> str | None:  # fmt: skip
        if stop() or not self.session.context.ok():
            return "signal"
        if duration_s is not None and time.monotonic() - start >= duration_s:
            return "duration"
        if until_done and self._finished is not None:
            return f"event: {self._finished}"
        return None

    def record(self, duration_s: float | None, until_done: bool,
               stop: Callable[[], bool] = lambda: False) -> RecordStats:  # fmt: skip
        """Record until ``duration_s`` of wall time, the episode's end event, ``stop()`` (the
        CLI's SIGINT/SIGTERM flag) or the context's shutdown."""
        from rclpy.executors import ExternalShutdownException

        start = time.monotonic()
        next_discovery = 0.0
        self.bag.open()
        try:
            self.bag.set_custom_data({"source": "live", "complete": "false"})
            while (reason := self._stop_reason(start, duration_s, until_done, stop)) is None:
                if time.monotonic() >= next_discovery:
                    self.discover()
                    next_discovery = time.monotonic() + 0.5
                self.session.executor.spin_once(timeout_sec=0.05)
            self.stats.stopped_by = reason
            if reason != "duration" and self.session.context.ok():
                self.drain(DRAIN_MAX_S[reason.split(":")[0]])
        except (KeyboardInterrupt, ExternalShutdownException):
            self.stats.stopped_by = "signal"
        finally:
            self.close()
        self.stats.wall_s = time.monotonic() - start
        if self.stats.messages == 0:
            raise VsrInputError(
                f"recorded no message on {', '.join(self.patterns)} (is a graph running in "
                "this ROS_DOMAIN_ID? see `vsr ros topic list`); the empty bag is at "
                f"{self.stats.path!r}"
            )
        return self.stats

    def close(self) -> None:
        """Write the messages still held, the span, the losses and the custom_data; close the
        bag (what :meth:`record` does at its end; for a recorder fed by :meth:`take`)."""
        s = self.stats
        self._flush_pending(0.0)  # no stamped message came: the time is unknown
        if s.start_s is not None and s.end_s is not None:
            s.duration_s = s.end_s - s.start_s
        s.lost = self.gaps.lost()
        s.missed_start = self.gaps.missed_start()
        # complete: the whole episode, its end heard and its start too
        whole = self._finished == "done" and not s.missed_start
        self.bag.set_custom_data({"complete": "true" if whole else "false",
                                  "steps": str(s.topics.get(rm.topic("state"), 0)),
                                  "lost": s.lost, "missed_start": s.missed_start})  # fmt: skip
        self.bag.close()
