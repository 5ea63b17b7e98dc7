"""``vsr bag record``: record the live ROS 2 graph into a rosbag2 MCAP bag (PyPI has no rosbag2).

Subscriptions take the raw CDR bytes (``raw=True``: no deserialising on the hot path, ~2,300
messages/s measured in docs/ros2-wheels.md) and :class:`~vsr_sim_pkg.bag_writer.BagWriter` stores
them as they came, with each topic's real type. Topics are discovered while recording (a node that
starts later is still recorded), and each subscription copies the QoS its publishers offer (so
latched ``/vsr/metadata`` is replayed to us and best-effort publishers are heard).

Timestamps are **sim time** (as in bags of in-process runs): every stamped message (the
``vsr_interfaces`` types, ``Clock``, ``PointStamped``, ``MarkerArray``) carries it in its header
stamp, turned into the simulator's exact float time of that control step
(:func:`~vsr_sim_pkg.world.step_time`); other messages (``/vsr/events``, ``/vsr/metadata``) get
the latest sim time seen. The run description on ``/vsr/metadata`` also goes into the bag's
``custom_data`` (so ``vsr bag info`` shows it), with ``vsr.source: live``: ``/vsr/actuation``
then holds the controller's *commands* (answering a step, acting during the next one), while
the applied actuation is in ``/vsr/state``, as in every bag.

A lockstep simulator does not wait for observers: at ~1,600-3,000 steps/s and ~20 topics per
step it publishes far more than a Python recorder takes in, so a long live recording of a
lockstep episode misses messages (each topic's queue keeps the last 1,000). For a complete bag
of a graph episode use the simulator node's ``record`` parameter (``vsr episode --backend ros
--record``), which writes every step itself; ``vsr bag record`` is for realtime graphs, short
episodes and topics of your own.

The bag is closed on every exit: duration reached, the episode's ``done``/``failed`` event
(``until_done``), SIGINT/SIGTERM (rclpy's handlers end the spin) or an error.
"""

from __future__ import annotations

import fnmatch
import json
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.bag_writer import BagWriter
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.world import control_step, step_time

#: Topics recorded when none are named: everything of the vsr namespace, and /clock.
DEFAULT_PATTERNS = ("/vsr/*", "/clock")
#: Graph topics that are ROS's own bookkeeping, never recorded by pattern.
_NEVER = ("/rosout", "/parameter_events")


#: Types whose CDR starts with a ``builtin_interfaces/Time`` (a header's or Clock's stamp).
STAMPED_FIRST = (rm.CLOCK, rm.POINT_STAMPED, rm.ROBOT_STATE, rm.SENSOR_READINGS, rm.VOXEL_SENSORS,
                 rm.ACTUATION, rm.CHANNEL_MESSAGE)  # fmt: skip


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


@dataclass
class RecordStats:
    """What a recording got (``vsr bag record --json`` prints it)."""

    path: str
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    stopped_by: str = ""
    metadata: bool = False


class LiveRecorder:
    """Subscribes to the matching topics of a :class:`GraphSession` and writes them to a bag."""

    def __init__(self, session: Any, out: str | Path, patterns: tuple[str, ...] = DEFAULT_PATTERNS,
                 *, events_topic: str = "/vsr/events") -> None:  # fmt: skip
        self.session = session
        self.patterns = patterns
        self.events_topic = events_topic
        self.bag = BagWriter(out)
        self.stats = RecordStats(path=str(out))
        self._subs: dict[str, Any] = {}
        self._t = 0.0
        self._finished: str | None = None

    def _wanted(self, topic: str) -> bool:
        return topic not in _NEVER and any(fnmatch.fnmatchcase(topic, p) for p in self.patterns)

    def discover(self) -> None:
        """Subscribe to every new matching topic that has a publisher."""
        from vsr_evolution_pkg.graph.tools import message_class, offered_qos, publishers_qos

        node = self.session.node
        for topic, types in node.get_topic_names_and_types():
            if topic in self._subs or not types or not self._wanted(topic):
                continue
            if node.count_publishers(topic) == 0:
                continue
            msgtype = types[0]
            cls = message_class(msgtype)
            callback = self._callback(topic, msgtype, publishers_qos(node, topic) or None)
            self._subs[topic] = node.create_subscription(
                cls, topic, callback, offered_qos(node, topic, depth=1000), raw=True
            )

    def _callback(self, topic: str, msgtype: str, qos: list[Any] | None):
        def on_message(raw: bytes) -> None:
            t = message_time(msgtype, raw)
            if t is not None:
                self._t = max(self._t, t)
            self.bag.write_raw(topic, msgtype, raw, self._t if t is None else t, qos)
            self.stats.messages += 1
            self.stats.topics[topic] = self.stats.topics.get(topic, 0) + 1
            if msgtype == rm.STRING:
                self._on_text(topic, raw)

        return on_message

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
            while True:
                now = time.monotonic()
                if stop() or not self.session.context.ok():
                    self.stats.stopped_by = "signal"
                    break
                if duration_s is not None and now - start >= duration_s:
                    self.stats.stopped_by = "duration"
                    break
                if until_done and self._finished is not None:
                    self.stats.stopped_by = f"event: {self._finished}"
                    # what is still queued for us belongs to the episode: take it
                    self.session.spin_for(0.3)
                    break
                if now >= next_discovery:
                    self.discover()
                    next_discovery = now + 0.5
                self.session.executor.spin_once(timeout_sec=0.05)
        except (KeyboardInterrupt, ExternalShutdownException):
            self.stats.stopped_by = "signal"
        finally:
            steps = self.stats.topics.get(rm.topic("state"), 0)
            complete = self._finished == "done"
            self.bag.set_custom_data({"complete": "true" if complete else "false",
                                      "steps": str(steps)})  # fmt: skip
            self.bag.close()
        self.stats.sim_time_s = self._t
        self.stats.wall_s = time.monotonic() - start
        if self.stats.messages == 0:
            raise VsrInputError(
                f"recorded no message on {', '.join(self.patterns)} (is a graph running in "
                "this ROS_DOMAIN_ID? see `vsr ros topic list`); the empty bag is at "
                f"{self.stats.path!r}"
            )
        return self.stats
