"""``sim_node``: the simulator as a ROS 2 node (a thin adapter over :class:`BatchWorld`).

One robot, built from the parameters ``morphology``, ``sensors``, ``terrain`` and ``seed`` with
the same builders as ``vsr simulate``. Topics (namespace ``namespace``, default ``/vsr``; layouts
of :mod:`vsr_sim_pkg.ros_messages`, every ``Float64MultiArray`` carries the exact float64 sim time
in ``data[0]`` with ``layout.data_offset = 1``):

* publishes ``/clock``, ``/vsr/centre`` (``PointStamped``), ``/vsr/readings`` (all readings, for a
  central controller), ``/vsr/voxel_X_Y/sensors`` (per voxel, ``dim[0].label`` = sensor labels),
  ``/vsr/events`` (``std_msgs/String``: ``started``, ``held t=…``, ``done``, ``failed: …``);
* subscribes ``/vsr/actuation`` (``Float64MultiArray``, one value per voxel, ``data[0]`` = the
  sim time of the state it answers);
* services ``/vsr/start``, ``/vsr/reset``, ``/vsr/resume``, ``/vsr/status`` (``std_srvs/Trigger``;
  status answers a JSON object in ``message``).

Lockstep (``mode = lockstep``, the default): after ``start`` the node publishes the placement
(t = 0: centre and clock, no readings: the in-process loop calls no controller there), steps
once under zero actuation, then for each step k publishes its state and waits for the actuation
stamped with t_k before stepping under it, until t >= ``duration``. The step is
identified by its exact float64 sim time, so late or duplicated answers are ignored.

Rejected actuation: a message of the wrong length or with NaN/inf values is dropped with a warning
log line and the node keeps waiting for a valid actuation of that step; if none comes within
``actuation_timeout_s`` (wall time) the episode fails (``failed: …`` on ``/vsr/events``, an error
log line, ``status`` says ``failed``); the node keeps running and can be reset.

``hold_at_s`` (>= 0) makes the node stop before publishing the state of the first step with
t >= hold_at_s (``held`` on ``/vsr/events``) until ``resume`` is called: an orchestrator uses it to
call a controller's prune service exactly at t_p, as ``vsr simulate`` prunes.

``start`` only succeeds once the node's ``readings`` publisher and ``actuation`` subscription are
matched (so no state is lost to discovery); callers retry until then.
"""

from __future__ import annotations

import json
import time

import numpy as np
from geometry_msgs.msg import Point, PointStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.ros_runtime import spin_node
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld, SimOptions

#: Slack on time comparisons (the controllers' pruning schedule uses the same).
T_SLACK_S = 1e-9
#: Depth of the lockstep topics: one message per step is in flight, the rest is headroom for
#: slow observers (the orchestrator records every centre).
QOS_DEPTH = 1000


def parse_array_cdr(raw: bytes) -> tuple[np.ndarray, int]:
    """``(data, data_offset)`` of a little-endian CDR ``std_msgs/Float64MultiArray``.

    Lockstep subscriptions take the raw bytes (``raw=True``): building the Python message costs
    more than the rest of a step. Raises ValueError on anything malformed.
    """
    mv = memoryview(raw)
    if len(mv) < 4 or mv[1] != 1:  # encapsulation CDR_LE
        raise ValueError("not little-endian CDR")
    body = mv[4:]
    pos = 0

    def u32() -> int:
        nonlocal pos
        pos = (pos + 3) & ~3
        if pos + 4 > len(body):
            raise ValueError("truncated")
        value = int.from_bytes(body[pos:pos + 4], "little")
        pos += 4
        return value

    for _ in range(u32()):  # dims: label, size, stride
        length = u32()
        pos += length
        u32()
        u32()
    offset = u32()
    n = u32()
    pos = (pos + 7) & ~7
    if pos + 8 * n > len(body):
        raise ValueError("truncated data")
    return np.frombuffer(body[pos:pos + 8 * n], dtype="<f8"), offset


def lockstep_qos() -> QoSProfile:
    """The QoS of every lockstep topic: reliable, keep last :data:`QOS_DEPTH`."""
    return QoSProfile(depth=QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def _stamp(t: float):
    from builtin_interfaces.msg import Time

    sec, nanosec = divmod(rm.time_ns(t), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


class SimNode(Node):
    """The simulator node; its world is rebuilt by ``reset``."""

    def __init__(self) -> None:
        super().__init__("sim_node", namespace="/vsr")
        dyn = ParameterDescriptor(dynamic_typing=True)  # accept 3 as well as 3.0
        self.declare_parameter("morphology", "biped-4x3")
        self.declare_parameter("sensors", "spined-touch-sighted")
        self.declare_parameter("terrain", "flat")
        self.declare_parameter("duration", 60.0, dyn)
        self.declare_parameter("seed", 0, dyn)
        self.declare_parameter("substeps", 0, dyn)  # 0: the simulator's default
        self.declare_parameter("mode", "lockstep")
        self.declare_parameter("actuation_timeout_s", 5.0, dyn)
        self.declare_parameter("hold_at_s", -1.0, dyn)
        self.declare_parameter("autostart", False)
        self.declare_parameter("publish_voxel_topics", True)
        p = self.get_parameter
        self.mode = p("mode").value
        if self.mode != "lockstep":  # realtime is not implemented yet
            raise ValueError(f"unsupported mode {self.mode!r}: allowed is lockstep")
        morphology = parse_morphology(p("morphology").value)
        self.layout = parse_sensor_config(p("sensors").value, morphology)
        terrain = build_terrain(p("terrain").value, seed=int(p("seed").value))
        substeps = int(p("substeps").value)
        options = SimOptions() if substeps <= 0 else SimOptions(substeps=substeps)
        self.world = BatchWorld(morphology, self.layout, [terrain], options)
        self.n_voxels = morphology.n_voxels
        self.duration_s = float(p("duration").value)
        self.timeout_s = float(p("actuation_timeout_s").value)
        self.hold_at_s = float(p("hold_at_s").value)

        qos = lockstep_qos()
        ns = self.get_namespace()
        self.pub_clock = self.create_publisher(Clock, "/clock", qos)
        self.pub_centre = self.create_publisher(PointStamped, rm.topic("centre", ns), qos)
        self.pub_readings = self.create_publisher(Float64MultiArray, rm.topic("readings", ns), qos)
        self.pub_events = self.create_publisher(String, rm.topic("events", ns), qos)
        self.voxel_pubs = []
        if p("publish_voxel_topics").value:
            for i, (x, y) in enumerate(self.layout.voxels):
                o, n = self.layout.offsets[i], self.layout.readings_per_voxel[i]
                pub = self.create_publisher(Float64MultiArray, rm.voxel_sensor_topic(x, y, ns), qos)
                labels = (",".join(self.layout.voxel_labels(i)),)
                self.voxel_pubs.append((pub, slice(o, o + n), labels))
        self.create_subscription(Float64MultiArray, rm.topic("actuation", ns), self._on_actuation,
                                 qos, raw=True)  # fmt: skip
        self.create_service(Trigger, rm.topic("start", ns), self._on_start)
        self.create_service(Trigger, rm.topic("reset", ns), self._on_reset)
        self.create_service(Trigger, rm.topic("resume", ns), self._on_resume)
        self.create_service(Trigger, rm.topic("status", ns), self._on_status)
        self.create_timer(0.1, self._watchdog)
        self._reset_state()
        self._autostart = bool(p("autostart").value)

    # ------------------------------------------------------------------ episode state
    def _reset_state(self) -> None:
        self.state = "idle"  # idle | running | held | done | failed
        self.reason = ""
        self.readings = self.world.reset()
        self.actuation = np.zeros((1, self.n_voxels))
        self.waiting_t: float | None = None
        self.last_progress = time.monotonic()
        self.rejected = 0
        self.wall_start = 0.0
        self.wall_s = 0.0

    def _event(self, text: str) -> None:
        self.pub_events.publish(String(data=text))

    def _publish_state(self, readings: bool = True) -> None:
        # Observers' topics are skipped while nobody listens: each publish costs ~0.1 ms, a
        # large part of a lockstep step.
        t, w = self.world.t, self.world
        if self.pub_clock.get_subscription_count():
            self.pub_clock.publish(Clock(clock=_stamp(t)))
        if self.pub_centre.get_subscription_count():
            c = w.centre[0]
            self.pub_centre.publish(PointStamped(
                header=rm_header(t), point=Point(x=float(c[0]), y=float(c[1]), z=0.0)))
        if not readings:
            return
        r = self.readings[0]
        for pub, sl, labels in self.voxel_pubs:
            if pub.get_subscription_count():
                pub.publish(rm.array_cdr(t, r[sl], labels))
        self.pub_readings.publish(rm.array_cdr(t, r, ("reading",)))

    def _begin(self) -> None:
        self.state = "running"
        self.wall_start = time.perf_counter()
        self._event("started")
        # Placement (t = 0): centre and clock only. Readings would make a controller act (and
        # collect pruning statistics) on a step that the in-process loop never shows it.
        self._publish_state(readings=False)
        self._advance()  # the first, passive step under zero actuation

    def _advance(self) -> None:
        """Step under the current actuation, then publish (or hold) the new state."""
        self.readings = self.world.step(self.actuation)
        self.last_progress = time.monotonic()
        if self.hold_at_s >= 0 and self.world.t + T_SLACK_S >= self.hold_at_s:
            self.hold_at_s = -1.0  # once
            self.state = "held"
            self._event(f"held t={self.world.t!r}")
            return
        self._release()

    def _release(self) -> None:
        self._publish_state()
        if self.world.t < self.duration_s:
            self.waiting_t = self.world.t
        else:
            self.waiting_t = None
            self.state = "done"
            self.wall_s = time.perf_counter() - self.wall_start
            self._event("done")
            self.get_logger().info(
                f"episode done: {self.world.steps} steps in {self.wall_s:.3f} s")

    def _fail(self, reason: str) -> None:
        self.state, self.reason, self.waiting_t = "failed", reason, None
        self.get_logger().error(f"episode failed: {reason}")
        self._event(f"failed: {reason}")

    # ------------------------------------------------------------------ callbacks
    def _on_actuation(self, raw: bytes) -> None:
        try:
            data, offset = parse_array_cdr(raw)
        except ValueError as exc:
            self.get_logger().warning(f"rejected malformed actuation message: {exc}")
            return
        if self.state != "running" or self.waiting_t is None or data.size < 1:
            return
        if data[0] != self.waiting_t:  # a late answer to an earlier step (or a future one)
            return
        values = data[max(offset, 1):]
        if values.size != self.n_voxels or not np.all(np.isfinite(values)):
            self.rejected += 1
            what = (f"{values.size} values (allowed: {self.n_voxels})"
                    if values.size != self.n_voxels else "NaN or infinite values")
            self.get_logger().warning(
                f"rejected actuation for t={self.waiting_t:.4f} s: {what}; still waiting for a "
                "valid one")  # fmt: skip
            return
        self.actuation = values.reshape(1, self.n_voxels).copy()
        self.waiting_t = None
        self._advance()

    def _watchdog(self) -> None:
        if self._autostart and self.state == "idle" and self._matched():
            self._autostart = False
            self._begin()
        stalled = time.monotonic() - self.last_progress > self.timeout_s
        if self.state == "running" and self.waiting_t is not None and stalled:
            self._fail(
                f"no valid actuation for t={self.waiting_t:.4f} s (step {self.world.steps}) "
                f"within actuation_timeout_s={self.timeout_s:g} s: is the controller alive?"
            )

    def _matched(self) -> bool:
        return (self.pub_readings.get_subscription_count() >= 1
                and self.count_publishers(rm.topic("actuation", self.get_namespace())) >= 1)

    def _on_start(self, request, response):
        if self.state != "idle":
            response.success = False
            response.message = f"not idle (state {self.state}): reset first"
        elif not self._matched():
            response.success = False
            response.message = "no controller matched yet (readings / actuation)"
        else:
            self._begin()
            response.success, response.message = True, "started"
        return response

    def _on_reset(self, request, response):
        self._reset_state()
        self.hold_at_s = float(self.get_parameter("hold_at_s").value)
        response.success, response.message = True, "reset to t = 0"
        return response

    def _on_resume(self, request, response):
        if self.state != "held":
            response.success, response.message = False, f"not held (state {self.state})"
            return response
        self.state = "running"
        self.last_progress = time.monotonic()
        self._release()
        response.success, response.message = True, f"resumed at t={self.world.t!r}"
        return response

    def _on_status(self, request, response):
        response.success = True
        response.message = json.dumps({
            "state": self.state, "reason": self.reason, "t": self.world.t,
            "steps": self.world.steps, "duration": self.duration_s, "mode": self.mode,
            "rejected_actuations": self.rejected, "wall_s": self.wall_s,
            "n_voxels": self.n_voxels, "n_readings": self.layout.n_readings,
        })  # fmt: skip
        return response


def rm_header(t: float):
    from std_msgs.msg import Header

    return Header(stamp=_stamp(t), frame_id=rm.FRAME_ID)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run vsr_sim_pkg sim_node``."""
    spin_node(SimNode, args)


if __name__ == "__main__":
    main()
