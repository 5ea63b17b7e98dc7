"""``sim_node``: the simulator as a ROS 2 node (a thin adapter over :class:`BatchWorld`).

One robot, built from the parameters ``morphology``, ``sensors``, ``terrain`` and ``seed`` with
the same builders as ``vsr simulate``. Topics (namespace ``/vsr``; the types of
:mod:`vsr_sim_pkg.ros_messages`, the same as in bags; every ``vsr_interfaces`` message carries a
header stamped with the sim time and the integer control ``step``):

* publishes ``/clock``, ``/vsr/centre`` (``PointStamped``), ``/vsr/readings``
  (``vsr_interfaces/SensorReadings``: all readings, for a central controller),
  ``/vsr/voxel_X_Y/sensors`` (``vsr_interfaces/VoxelSensors``: one voxel's, labelled),
  ``/vsr/state`` (``vsr_interfaces/RobotState``: corners, area ratios, touch, actuation),
  ``/vsr/markers`` (``MarkerArray``: voxels coloured by area ratio every ``marker_every`` steps;
  the terrain at the start and again whenever a new subscriber appears), ``/vsr/metadata`` (the
  JSON run description, transient local), ``/vsr/events`` (``std_msgs/String``: ``started``,
  ``held t=…``, ``resumed t=…`` (after a hold), ``paused``, ``resumed`` (after a pause),
  ``done``, ``failed: …``, ``stopped t=…: …`` (an
  episode cleaned up or shut down before its end));
* subscribes ``/vsr/actuation`` (``vsr_interfaces/Actuation``; ``actuation_input = array``, the
  default: one value per voxel, for the central controller) or every
  ``/vsr/voxel_X_Y/actuation`` (``actuation_input = voxels``: one value each, from the voxel
  controller nodes);
* services ``/vsr/resume`` (``std_srvs/Trigger``: continue after the hold), ``/vsr/status``
  (``vsr_interfaces/srv/GetStatus``) and ``/vsr/trajectory``
  (``vsr_interfaces/srv/GetTrajectory``: ``t``, ``x``, ``y`` of every published state, exact
  floats: an orchestrator reads the episode's centres once at the end instead of subscribing to
  ``/vsr/centre`` in the hot loop).

Observer topics cost nothing while nobody listens: which publishers have subscribers is checked
every 0.1 s (not per step) and nothing is computed or serialised for the others. The lockstep
topics (``readings`` or the voxel sensors) are always published.

A lifecycle node (``rclpy.lifecycle``; ``/vsr/sim_node/change_state``, ``get_state``, …):

* **configure** builds the world from the parameters and opens the topics (a bad value fails the
  transition: an error log line, and ``status`` carries the reason in ``error``);
* **activate** starts the episode (lockstep: only once the lockstep topics are matched, else the
  transition fails and the caller retries), or continues a paused one;
* **deactivate** pauses the episode (no stepping, no timeouts) until the next activate;
* **cleanup** ends the episode (a bag being written is closed) and resets the world to t = 0;
  the next configure and activate run a new episode.

A transition the lifecycle does not allow from the current state is refused with the
lifecycle's own error (``success`` false, logged), and the node keeps running. ``autostart``
configures at once and activates as soon as the topics are matched (for launch files).

Lockstep (``mode = lockstep``, the default): after activation the node publishes the placement
(t = 0: centre and clock, no readings: the in-process loop calls no controller there), steps
once under zero actuation, then for each step k publishes its state and waits for the actuation
answering step k (its ``step`` field; with ``voxels``: one from every voxel) before stepping
under it, until t >= ``duration``. Late or duplicated answers are ignored. If no answer comes
within ``resend_after_s`` (wall time; a first message lost to discovery, a controller
descheduled on a busy machine), the step's readings are published again, every
``resend_after_s``; the controllers answer a repeated step with their cached answer (nothing
is computed twice). A message of the wrong length or with NaN/inf values is dropped with a
warning log line and the node keeps waiting; if no valid actuation comes within
``actuation_timeout_s`` (wall time) the episode fails (``failed: …``,
an error log line, ``status`` says ``failed``); the node keeps running and can be cleaned up.

Realtime (``mode = realtime``): a wall-clock timer steps the world every 1/60 s (divided by
``realtime_factor``, changeable while running) under the latest
valid actuation received (whatever its stamp; zeros before any, per voxel with ``voxels``),
publishing each state: for viewers and live controllers, not reproducible.

``hold_at_s`` (>= 0) makes the node stop before publishing the state of the first step with
t >= hold_at_s (``held`` on ``/vsr/events``) until ``resume`` is called: an orchestrator uses it to
call the controllers' prune services exactly at t_p, as ``vsr simulate`` prunes; at the resume a
recording gets the event ``hold_event`` (default ``pruning``) at that step's time.

``record`` (a new bag directory; empty: off) makes the node write the episode itself with
:class:`~vsr_sim_pkg.bag_writer.BagWriter` and :class:`~vsr_sim_pkg.bag_writer.StepWriter`,
exactly as ``vsr simulate --record`` does (``metadata_file``: a JSON object merged into the
run description, e.g. the controller and θ). The bag is opened at activation and closed when
the episode ends, at cleanup and on SIGINT/SIGTERM (then marked incomplete); after a cleanup the
next episode records to ``<record>-2``, ``<record>-3``, …
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, PointStamped
from rclpy.impl.implementation_singleton import rclpy_implementation as _impl
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from vsr_interfaces.msg import Actuation, RobotState, SensorReadings, VoxelSensors
from vsr_interfaces.srv import GetStatus, GetTrajectory
from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import BODY_MODELS, FIDELITIES, SPRING_MODELS, fidelity
from vsr_sim_pkg.fidelity import DEFAULT as DEFAULT_FIDELITY
from vsr_sim_pkg.limits import DURATION_S
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.ros_params import NodeParam, declare_params
from vsr_sim_pkg.ros_runtime import (
    UnlessEnding,
    end_process,
    latched_qos,
    lockstep_qos,
    node_clock_s,
    publish,
    spin_node,
    steady_clock,
)
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import CONTROL_DT_S, BatchWorld, control_time

#: Slack on time comparisons (the controllers' pruning schedule uses the same).
T_SLACK_S = 1e-9
MODES = ("lockstep", "realtime")
ACTUATION_INPUTS = ("array", "voxels")
#: Seconds between checks of which observer topics have subscribers.
OBSERVER_REFRESH_S = 0.1


def _stamp(t: float):
    from builtin_interfaces.msg import Time

    sec, nanosec = divmod(rm.time_ns(t), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _choice(name: str, value: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise VsrInputError(f"unsupported {name} {value!r}: allowed {', '.join(allowed)}")
    return value


#: The node's parameters (``ros_ws``-independent: also in ``config/sim_node.yaml``).
PARAMETERS = (
    NodeParam(
        "morphology", "biped-4x3", "robot shape: a named shape or a grid string", read_only=True
    ),
    NodeParam("sensors", "spined-touch-sighted", "sensor configuration", read_only=True),
    NodeParam(
        "terrain",
        "flat",
        "terrain: flat, hilly-H-W-SEED, hilly-H-W-rnd, steppy-...",
        read_only=True,
    ),
    NodeParam("seed", 0, "seed of a random terrain", 0, read_only=True),
    NodeParam(
        "substeps",
        0,
        "physics substeps per control step (0: the springs' default, 2 explicit, 1 soft; 1 is "
        "refused for explicit springs, which diverge)",
        0,
        64,
        read_only=True,
    ),
    NodeParam(
        "springs",
        "",
        "the voxels' springs: explicit, soft (dyn4j's soft joints, as 2D-VSR-Sim) or dyn4j "
        "(its 18 joints a voxel, with dyn4j's stiffness); empty: "
        "the fidelity profile's (described: explicit, 2d-vsr-sim: soft)",
        choices=("", *SPRING_MODELS),
        read_only=True,
    ),
    NodeParam(
        "bodies",
        "vertices",
        "the corner squares as bodies: vertices (the welded squares of a vertex as one body) or "
        "squares (every square its own body, dyn4j's island order; soft or dyn4j springs)",
        choices=BODY_MODELS,
        read_only=True,
    ),
    NodeParam(
        "fidelity",
        DEFAULT_FIDELITY,
        "the simulator's switches: described (the paper's text: vision rays at ±45°/±22.5°, "
        "touch 0/1, explicit springs) or 2d-vsr-sim (its code: rays at ±36°/±18°, touch "
        "averaged over 0.25 s, soft springs)",
        choices=FIDELITIES,
        read_only=True,
    ),
    NodeParam(
        "mode",
        "lockstep",
        "lockstep (waits for each step's actuation) or realtime",
        choices=MODES,
        read_only=True,
    ),
    NodeParam(
        "actuation_input",
        "array",
        "array (/vsr/actuation) or voxels (/vsr/voxel_X_Y/actuation)",
        choices=ACTUATION_INPUTS,
        read_only=True,
    ),
    NodeParam("publish_voxel_topics", True, "publish /vsr/voxel_X_Y/sensors", read_only=True),
    NodeParam(
        "autostart",
        False,
        "configure at once and activate once matched (no lifecycle manager needed)",
        read_only=True,
    ),
    NodeParam(
        "exit_when_done",
        False,
        "end the process when the episode ends (exit code 0 done, 1 failed): for launch files",
        read_only=True,
    ),
    NodeParam("record", "", "a bag directory: the node records the episode", read_only=True),
    NodeParam("metadata_file", "", "JSON merged into the run description", read_only=True),
    NodeParam(
        "run_id", "", "an orchestrator's run id, echoed in status and trajectory", read_only=True
    ),
    NodeParam(
        "duration",
        60.0,
        "simulated time of an episode, s (applies to the next start)",
        *DURATION_S,
        idle_only=True,
    ),
    NodeParam(
        "hold_at_s",
        -1.0,
        "stop before this sim time until resume (< 0: never; taken at configure)",
        -1.0,
        1e6,
        idle_only=True,
    ),
    NodeParam("hold_event", "pruning", "event written to the bag when resumed after the hold"),
    NodeParam(
        "actuation_timeout_s",
        5.0,
        "wall time without a valid actuation before the episode fails, s",
        0.01,
        1e6,
    ),
    NodeParam(
        "resend_after_s",
        1.0,
        "wall time without an answer after which the waited-for step's readings are sent again, s",
        0.01,
        1e6,
    ),
    NodeParam("marker_every", 1, "publish /vsr/markers every N steps", 1, 1_000_000),
    NodeParam(
        "realtime_factor",
        1.0,
        "realtime mode: simulated seconds per wall-clock second (takes effect at once)",
        0.01,
        100.0,
    ),
)


class SimNode(LifecycleNode):
    """The simulator node: a lifecycle node whose configure builds the world."""

    def __init__(self) -> None:
        super().__init__("sim_node", namespace="/vsr")
        self.state = "unconfigured"  # until configured (the parameter guard reads it)
        self.reason = ""
        v = declare_params(self, PARAMETERS,
                           running=lambda: self.state in ("running", "held", "paused"))  # fmt: skip
        self.params = v
        self.run_id = str(v["run_id"])
        self.mode = v["mode"]
        self.actuation_input = v["actuation_input"]
        self.duration_s = float(v["duration"])
        self.timeout_s = float(v["actuation_timeout_s"])
        self.resend_s = float(v["resend_after_s"])
        self.hold_at_s = float(v["hold_at_s"])
        self.hold_event = str(v["hold_event"])
        self.marker_every = int(v["marker_every"])
        self.record = str(v["record"]).strip()
        if self.record and Path(self.record).exists():
            raise VsrInputError(f"cannot record to {self.record!r}: it exists already (a bag is "
                                "a new directory)")  # fmt: skip
        self._episodes = 0  # recorded episodes (bag numbering)
        self._episodes_started = 0  # every activation from idle (status and trajectory say which)
        self._bag: Any = None
        self._steps_writer: Any = None
        self._paused_from = ""
        self.world: Any = None  # built by the first configure
        self._realtime_timer: Any = None  # mode realtime: its period follows realtime_factor
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.traj_t: list[float] = []
        self.traj_c: list[tuple[float, float]] = []
        self._refuse_bad_transitions()
        ns = self.get_namespace()
        self.create_service(Trigger, rm.topic("resume", ns), self._on_resume)
        self.create_service(GetStatus, rm.topic("status", ns), self._on_status)
        self.create_service(GetTrajectory, rm.topic("trajectory", ns), self._on_trajectory)
        self._autostart = bool(v["autostart"])
        self._exit_when_done = bool(v["exit_when_done"])
        if self._autostart and self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            raise VsrInputError(self.reason)

    def _refuse_bad_transitions(self) -> None:
        """A transition the state machine does not allow from the current state is answered
        ``success: false`` with the lifecycle's error logged (rclpy would raise it out of the
        service callback and end the node)."""
        service = self._service_change_state
        handle = service.callback

        def change_state(request, response):
            try:
                return handle(request, response)
            except _impl.RCLError as exc:
                transition = request.transition.label or f"id {request.transition.id}"
                current = self._state_machine.current_state[1]
                self.get_logger().error(
                    f"refused lifecycle transition {transition!r} in state {current!r}: {exc}"
                )
                response.success = False
                return response

        service.callback = change_state

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the world and the topics (once: what they depend on is read-only), reset."""
        try:
            if self.world is None:
                self._build(self.params)
        except VsrInputError as exc:
            self.reason = f"configure failed: {exc}"
            self.get_logger().error(self.reason)
            return TransitionCallbackReturn.FAILURE
        self._reset_state()
        self.hold_at_s = float(self.get_parameter("hold_at_s").value)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start the episode (once matched), or continue the paused one."""
        if self.state == "paused":
            self.state, self.last_progress = self._paused_from, time.monotonic()
            self._event("resumed")
            return TransitionCallbackReturn.SUCCESS
        if self.state != "idle":
            self.get_logger().error(f"activate: the episode is {self.state}: clean up and "
                                    "configure for a new one")  # fmt: skip
            return TransitionCallbackReturn.FAILURE
        if self.mode == "lockstep" and not self._matched():
            self.get_logger().warning(
                f"activate: no controller matched yet "
                f"({self.actuation_input} actuation and its readings)"
            )
            return TransitionCallbackReturn.FAILURE
        try:
            self._begin()
        except VsrInputError as exc:  # e.g. the numbered bag directory exists
            self.state, self.reason = "idle", str(exc)
            self.get_logger().error(f"activate: {exc}")
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Pause a running (or held) episode until the next activate."""
        if self.state in ("running", "held"):
            self._paused_from, self.state = self.state, "paused"
            self._event("paused")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """End the episode (its bag closed) and reset the world to t = 0."""
        self._stop_unfinished("cleaned up before its end")
        self._reset_state()
        self.state = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_unfinished("shut down before its end")
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def _build(self, v: dict[str, Any]) -> None:
        """The world of the read-only parameters, and every topic of its layout."""
        self.morphology = parse_morphology(v["morphology"])
        self.layout = parse_sensor_config(v["sensors"], self.morphology)
        self.terrain = build_terrain(v["terrain"], seed=int(v["seed"]))
        substeps = int(v["substeps"])
        options = fidelity(str(v["fidelity"])).sim_options(
            substeps if substeps > 0 else None, str(v["springs"]) or None, bodies=str(v["bodies"])
        )
        self.n_voxels = self.morphology.n_voxels
        self.metadata = self._run_metadata(str(v["metadata_file"]).strip())
        self.world = BatchWorld(self.morphology, self.layout, [self.terrain], options)

        qos = lockstep_qos()
        ns = self.get_namespace()
        self.pub_clock = self.create_publisher(Clock, "/clock", qos)
        self.pub_centre = self.create_publisher(PointStamped, rm.topic("centre", ns), qos)
        self.pub_readings = self.create_publisher(SensorReadings, rm.topic("readings", ns), qos)
        self._readings_codec = rm.readings_codec(rm.readings_labels(self.layout))
        self.pub_events = self.create_publisher(String, rm.topic("events", ns), qos)
        self.pub_state = self.create_publisher(RobotState, rm.topic("state", ns), qos)
        self.pub_markers = self.create_publisher(MarkerArray, rm.topic("markers", ns), qos)
        self.pub_metadata = self.create_publisher(String, rm.topic("metadata", ns), latched_qos())
        publish(self, self.pub_metadata, String(data=json.dumps(self.metadata, sort_keys=True)))
        self._terrain_cdr = rm.serialize(rm.terrain_marker_msg(0.0, self.terrain.points))
        self.pub_terrain = self.create_publisher(MarkerArray, rm.topic("terrain", ns),
                                                 latched_qos())  # fmt: skip
        publish(self, self.pub_terrain, self._terrain_cdr)
        self.voxel_pubs = []
        if v["publish_voxel_topics"] or self.actuation_input == "voxels":
            for i, (x, y) in enumerate(self.layout.voxels):
                o, n = self.layout.offsets[i], self.layout.readings_per_voxel[i]
                pub = self.create_publisher(VoxelSensors, rm.voxel_sensor_topic(x, y, ns), qos)
                codec = rm.voxel_sensors_codec(x, y, self.layout.voxel_labels(i))
                self.voxel_pubs.append((pub, slice(o, o + n), codec))
        self.actuation_subs = []
        if self.actuation_input == "array":
            self.actuation_subs.append(
                self.create_subscription(
                    Actuation, rm.topic("actuation", ns), self._on_actuation, qos, raw=True
                )
            )
        else:
            for i, (x, y) in enumerate(self.layout.voxels):
                self.actuation_subs.append(
                    self.create_subscription(
                        Actuation,
                        rm.voxel_actuation_topic(x, y, ns),
                        lambda raw, i=i: self._on_voxel_actuation(i, raw),
                        qos,
                        raw=True,
                    )
                )
        # wall-clock timers even under use_sim_time: the sim is the clock's source, and a timer
        # on its own /clock would stop whenever the clock does (waiting for an actuation)
        steady = steady_clock()
        self.create_timer(OBSERVER_REFRESH_S, self._watchdog, clock=steady)
        if self.mode == "realtime":
            period = CONTROL_DT_S / float(self.get_parameter("realtime_factor").value)
            self._realtime_timer = self.create_timer(period, self._realtime_tick, clock=steady)
        self._marker_subs = 0
        self._warm_layouts()
        self._refresh_observers()

    def _warm_layouts(self) -> None:
        """Build every topic's CDR template now, not during the first (timed) steps."""
        nv = self.n_voxels
        rm.state_codec(nv)
        rm.actuation_codec(nv)
        rm.actuation_codec(1)
        rm.voxel_markers_cdr(0.0, np.zeros((nv, 4, 2)), np.ones(nv))

    def _run_metadata(self, path: str) -> dict[str, Any]:
        from vsr_sim_pkg.bag_writer import run_metadata

        extra: dict[str, Any] = {}
        if path:
            try:
                extra = json.loads(Path(path).read_text())
            except (OSError, ValueError) as exc:
                raise VsrInputError(f"cannot read metadata_file {path!r}: {exc}") from None
            if not isinstance(extra, dict):
                raise VsrInputError(f"metadata_file {path!r} must hold a JSON object")
        return run_metadata(self.morphology, self.layout, self.terrain, extra)

    # ------------------------------------------------------------------ episode state
    def _reset_state(self) -> None:
        self.close()  # an episode being recorded ends here
        self.state = "idle"  # idle | running | held | paused | done | failed (or unconfigured)
        self.reason = ""
        self.readings = self.world.reset()
        self.actuation = np.zeros((1, self.n_voxels))
        self._voxel_got = np.zeros(self.n_voxels, dtype=bool)
        self._voxel_act = np.zeros(self.n_voxels)
        self.waiting_step: int | None = None  # the step whose actuation the node waits for
        self.last_progress = time.monotonic()
        self.rejected = 0
        self._warned: set[str] = set()  # the kinds of rejected actuation warned about
        self.resends = 0
        self._resent_at = 0.0
        self.wall_start = 0.0
        self.wall_s = 0.0
        self.traj_t: list[float] = []
        self.traj_c: list[tuple[float, float]] = []

    def _event(self, text: str) -> None:
        publish(self, self.pub_events, String(data=text))

    def _refresh_observers(self) -> None:
        """Which observer topics have subscribers (checked every 0.1 s, not every step)."""
        self._clock_on = self.pub_clock.get_subscription_count() > 0
        self._centre_on = self.pub_centre.get_subscription_count() > 0
        self._readings_on = (
            self.actuation_input == "array" or self.pub_readings.get_subscription_count() > 0
        )
        self._state_on = self.pub_state.get_subscription_count() > 0
        markers = self.pub_markers.get_subscription_count()
        if markers > self._marker_subs:  # a new viewer: it needs the terrain (sent once)
            publish(self, self.pub_markers, self._terrain_cdr)
        self._marker_subs = markers
        lockstep = self.actuation_input == "voxels"
        self._voxel_on = [(pub, sl, codec) for pub, sl, codec in self.voxel_pubs
                          if lockstep or pub.get_subscription_count() > 0]  # fmt: skip

    def _publish_state(self, readings: bool = True) -> None:
        t, w = self.world.t, self.world
        c = w.centre[0]
        self.traj_t.append(t)
        self.traj_c.append((float(c[0]), float(c[1])))
        if self._clock_on:
            publish(self, self.pub_clock, Clock(clock=_stamp(t)))
        if self._centre_on:
            point = Point(x=float(c[0]), y=float(c[1]), z=0.0)
            publish(self, self.pub_centre, PointStamped(header=rm_header(t), point=point))
        k = w.steps
        if self._state_on or self._marker_subs or self._steps_writer is not None:
            corners, area, touch = w.corners[0], w.area_ratios()[0], w.voxel_touch()[0]
            if self._state_on:
                state = rm.state_cdr(t, k, c, corners, area, touch, w.actuation[0])
                publish(self, self.pub_state, state)
            if self._marker_subs and k % self.marker_every == 0:
                publish(self, self.pub_markers, rm.voxel_markers_cdr(t, corners, area))
            if self._steps_writer is not None:
                self._steps_writer.step(t, c, corners, area, touch, self.readings[0],
                                        w.actuation[0])  # fmt: skip
        if readings:
            self._publish_readings()

    def _publish_readings(self) -> None:
        """The lockstep topics of the current step: what the controllers answer."""
        t, k, r = self.world.t, self.world.steps, self.readings[0]
        for pub, sl, codec in self._voxel_on:
            publish(self, pub, codec.encode(t, k, r[sl]))
        if self._readings_on:
            publish(self, self.pub_readings, self._readings_codec.encode(t, k, r))

    # ------------------------------------------------------------------ recording
    def _open_bag(self) -> None:
        if not self.record:
            return
        from vsr_sim_pkg.bag_writer import BagWriter, StepWriter

        self._episodes += 1
        path = self.record if self._episodes == 1 else f"{self.record}-{self._episodes}"
        # rclpy passes SIGINT on to Python as a KeyboardInterrupt in whatever callback runs: hold
        # it while a message is being written (SIGTERM only shuts the context down: no need)
        self._bag = BagWriter(path, hold=(signal.SIGINT,)).open()
        meta = self.metadata | ({} if self._episodes == 1 else {"episode": self._episodes})
        self._steps_writer = StepWriter(self._bag, self.layout, self.terrain, meta,
                                        marker_every=self.marker_every)  # fmt: skip

    def _finish_bag(self) -> None:
        if self._steps_writer is not None:
            self._steps_writer.finish({"sim": {"steps": self.world.steps, "wall_s": self.wall_s,
                                               "mode": self.mode}})  # fmt: skip
        self.close()

    def close(self) -> None:
        """Close the bag being written (complete or not); idempotent. Also called at shutdown."""
        bag, self._bag, self._steps_writer = self._bag, None, None
        if bag is not None:
            bag.close()

    # ------------------------------------------------------------------ stepping
    def _begin(self) -> None:
        self.state = "running"
        self._episodes_started += 1
        self.wall_start = time.perf_counter()
        self._open_bag()
        self._refresh_observers()
        self._event("started")
        self.get_logger().info(f"episode {self._episodes_started} started")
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
            self.waiting_step = self.world.steps if self.mode == "lockstep" else None
        else:
            self.waiting_step = None
            self.state = "done"
            self.wall_s = time.perf_counter() - self.wall_start
            self._finish_bag()
            self._event("done")
            self.get_logger().info(f"episode done: {self.world.steps} steps in {self.wall_s:.3f} s")
            if self._exit_when_done:
                end_process(self, 0)

    def _stop_unfinished(self, why: str) -> None:
        """Say on ``events`` that the episode in progress ends here unfinished (``stopped t=…:
        why``): without it its controllers, which learn of an episode's end only from the sim,
        went on reporting it running after a cleanup."""
        if self.state in ("running", "held", "paused"):
            self.get_logger().info(f"episode stopped at t={self.world.t:g} s: {why}")
            self._event(f"stopped t={self.world.t!r}: {why}")

    def _fail(self, reason: str) -> None:
        self.state, self.reason, self.waiting_step = "failed", reason, None
        self.get_logger().error(f"episode failed: {reason}")
        self._event(f"failed: {reason}")
        if self._exit_when_done:
            self.close()
            end_process(self, 1)

    def _realtime_tick(self) -> None:
        if self.state == "running":
            self._advance()

    # ------------------------------------------------------------------ callbacks
    def _reject(self, kind: str, what: str) -> None:
        """Count a rejected actuation; warn once per ``kind`` (as the controllers do: a flood
        of bad messages, e.g. a publisher at 5 Hz, stays one line; the count is in ``status``)."""
        self.rejected += 1
        if kind in self._warned:
            return
        self._warned.add(kind)
        k = self.waiting_step
        when = f"step {k} (t={control_time(k):.4f} s)" if k is not None else "realtime"
        self.get_logger().warning(
            f"rejected actuation for {when}: {what}; still waiting for a valid one (further "
            "ones only counted: status.rejected_actuations)"
        )

    def _actuation_values(self, raw: bytes, expected: int) -> np.ndarray | None:
        """The values of a valid actuation message for the current step, else None."""
        if self.state != "running":
            return None
        try:
            step, (values,) = rm.actuation_codec(expected).decode(raw)
        except ValueError as exc:
            self._reject("malformed", str(exc))
            return None
        if self.mode == "lockstep" and step != self.waiting_step:
            return None  # a late answer to an earlier step (or a future one)
        if not np.all(np.isfinite(values)):
            self._reject("non-finite", "NaN or infinite values")
            return None
        return values

    def _on_actuation(self, raw: bytes) -> None:
        got = self._actuation_values(raw, self.n_voxels)
        if got is None:
            return
        self.actuation = got.reshape(1, self.n_voxels).copy()
        if self.mode == "lockstep":
            self.waiting_step = None
            self._advance()

    def _on_voxel_actuation(self, voxel: int, raw: bytes) -> None:
        got = self._actuation_values(raw, 1)
        if got is None:
            return
        self._voxel_act[voxel] = got[0]
        if self.mode == "realtime":
            self.actuation = self._voxel_act.reshape(1, -1).copy()
            return
        self._voxel_got[voxel] = True
        if self._voxel_got.all():
            self.actuation = self._voxel_act.reshape(1, -1).copy()
            self._voxel_got[:] = False
            self.waiting_step = None
            self._advance()

    def _watchdog(self) -> None:
        with UnlessEnding(self):  # counts and transitions are refused too once the node ends
            self._watch()

    def _watch(self) -> None:
        """The watchdog's round (every 0.1 s): observers, autostart, resends, the stall."""
        self._refresh_observers()
        if (
            self._autostart
            and self.state == "idle"
            and (self.mode == "realtime" or self._matched())
        ):
            self._autostart = False
            self.trigger_activate()
        now = time.monotonic()
        waiting = self.state == "running" and self.waiting_step is not None
        quiet = now - max(self.last_progress, self._resent_at)
        if waiting and quiet > self.resend_s and now - self.last_progress <= self.timeout_s:
            # A reading lost to discovery (a writer that had not matched its reader yet) or a
            # slow controller: send the step again; controllers answer a repeat with their
            # cached answer, so nothing is computed twice.
            self._resent_at = now
            self.resends += 1
            self._publish_readings()
        stalled = now - self.last_progress > self.timeout_s
        if waiting and stalled:
            self._fail(
                f"no valid actuation for step {self.waiting_step} (t={self.world.t:.4f} s) "
                f"within actuation_timeout_s={self.timeout_s:g} s: is the controller alive?"
            )

    def _matched(self) -> bool:
        if self.actuation_input == "array":
            return (
                self.pub_readings.get_subscription_count() >= 1
                and self.actuation_subs[0].get_publisher_count() >= 1
            )
        return all(pub.get_subscription_count() >= 1 for pub, _, _ in self.voxel_pubs) and all(
            sub.get_publisher_count() >= 1 for sub in self.actuation_subs
        )

    def _on_parameters_set(self, parameters: list) -> None:
        """Run-time parameters take effect (checked before by :func:`declare_params`)."""
        for param in parameters:
            if param.name == "duration":
                self.duration_s = float(param.value)
            elif param.name == "hold_at_s":
                self.hold_at_s = float(param.value)
            elif param.name == "hold_event":
                self.hold_event = str(param.value)
            elif param.name == "actuation_timeout_s":
                self.timeout_s = float(param.value)
            elif param.name == "resend_after_s":
                self.resend_s = float(param.value)
            elif param.name == "marker_every":
                self.marker_every = int(param.value)
            elif param.name == "realtime_factor" and self._realtime_timer is not None:
                self._realtime_timer.timer_period_ns = round(CONTROL_DT_S / param.value * 1e9)

    def _on_resume(self, request, response):
        if self.state != "held":
            response.success, response.message = False, f"not held (state {self.state})"
            return response
        self.state = "running"
        self.last_progress = time.monotonic()
        if self._steps_writer is not None and self.hold_event:
            self._steps_writer.event(self.world.t, self.hold_event)
        self._event(f"resumed t={self.world.t!r}")  # live watchers see the hold end too
        self._release()
        response.success, response.message = True, f"resumed at t={self.world.t!r}"
        return response

    def _on_status(self, request, response):
        response.run_id, response.episode = self.run_id, self._episodes_started
        response.state, response.error = self.state, self.reason
        response.duration, response.mode = self.duration_s, self.mode
        response.actuation_input = self.actuation_input
        response.x = response.y = -1
        response.clock_s = node_clock_s(self)
        if self.world is None:  # not configured yet
            return response
        response.t, response.step = self.world.t, self.world.steps
        response.matched = self._matched()
        response.recording = self._bag is not None
        response.rejected_actuations = self.rejected
        response.resends = self.resends
        response.wall_s = self.wall_s
        response.n_voxels, response.n_readings = self.n_voxels, self.layout.n_readings
        return response

    def _on_trajectory(self, request, response):
        response.run_id, response.episode = self.run_id, self._episodes_started
        response.t = self.traj_t
        response.x = [c[0] for c in self.traj_c]
        response.y = [c[1] for c in self.traj_c]
        return response


def rm_header(t: float):
    from std_msgs.msg import Header

    return Header(stamp=_stamp(t), frame_id=rm.FRAME_ID)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run vsr_sim_pkg sim_node``."""
    spin_node(SimNode, args)


if __name__ == "__main__":
    main()
