"""What every vsr node shares: the spin loop, the lockstep QoS and the raw array parser.

rclpy is imported only inside the functions (at call time), so this module stays importable (and
:func:`parse_array_cdr` testable) without ROS.

``rclpy.experimental.EventsExecutor`` hangs (99 % CPU, deaf to signals) when spun without a
timeout (docs/ros2-wheels.md), so every spin has one; SIGINT/SIGTERM end the loop cleanly and each
node's ``close()`` (if it has one: the sim node closes its bag there) runs before shutdown.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.processes import die_with_parent
from vsr_sim_pkg.ros_messages import QOS_DEPTH
from vsr_sim_pkg.ros_params import warn_unknown_start_up

#: The one setting every wait on the graph derives from (discovery, answers, starting): seconds,
#: from ``$VSR_ROS_WAIT_S``. Generous, because a loaded 2-core machine can take tens of seconds to
#: schedule three processes; nothing waits this long when the graph is healthy.
WAIT_ENV = "VSR_ROS_WAIT_S"
DEFAULT_WAIT_S = 60.0


#: Fast DDS: servers wait up to 5 s for a new client's reply reader before they answer. A
#: service answers over a reader that its server has to discover; rmw_fastrtps waits for it for
#: the reply writer's ``max_blocking_time`` (read from the ``service`` publisher profile; 100 ms
#: by default) and then drops the answer. A fresh server's first answer took 96 ms on an idle
#: machine here, so under load a new client (every ``ros2 service call``) lost one now and then.
SERVICE_REPLY_PROFILE = """  <publisher profile_name="service">
    <qos><reliability><max_blocking_time><sec>5</sec></max_blocking_time></reliability></qos>
  </publisher>
"""
#: The variables and the file through which Fast DDS finds a user's own XML profiles.
USER_PROFILE_ENV = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
USER_PROFILE_FILE = "DEFAULT_FASTRTPS_PROFILES.xml"


def fastdds_profiles(elements: str) -> str:
    """A Fast DDS XML profiles file holding ``elements`` (profile elements, one per line)."""
    return (
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
        f"{elements}</profiles>\n"
    )


#: Fast DDS participant profile: frequent initial announcements and short lease announcements.
#: Without it a new participant (every ``vsr ros`` verb, every node) heard a node of a busy graph
#: only at its next announcement, 3 s apart by default: on a loaded 2-core machine ``vsr ros
#: service list`` printed 0 of 24 services in two runs of six, and the endpoints came 1.1-3.3 s
#: after the start; with the nodes on this profile, 0.15-0.75 s (docs/ros2-wheels.md).
FAST_DISCOVERY_PROFILE = """\
  <participant profile_name="vsr_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>20</count><period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
"""
#: Every node's Fast DDS profiles where the user gives none (:func:`use_node_profile`).
NODE_PROFILE = fastdds_profiles(FAST_DISCOVERY_PROFILE + SERVICE_REPLY_PROFILE)


def use_node_profile() -> Path | None:
    """Point Fast DDS at :data:`NODE_PROFILE` unless the user configures it.

    Called by every node process, and by the command-line tools' sessions, before
    ``rclpy.init``. A profile of the user's own (either
    variable of :data:`USER_PROFILE_ENV`, or :data:`USER_PROFILE_FILE` in the working directory)
    or another RMW than Fast DDS is left alone: then None. Otherwise the profile is written once
    per content to the temporary directory (atomically) and its path returned.
    """
    import hashlib
    import tempfile

    if any(os.environ.get(name) for name in USER_PROFILE_ENV) or Path(USER_PROFILE_FILE).exists():
        return None
    if os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return None
    text = NODE_PROFILE
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"vsr-fastdds-{digest}.xml"
    if not path.exists():
        part = path.with_name(f"{path.name}.{os.getpid()}.part")
        part.write_text(text)
        os.replace(part, path)
    os.environ[USER_PROFILE_ENV[0]] = str(path)
    return path


class UnlessEnding:
    """``with UnlessEnding(node):`` a callback's graph calls, given up quietly once ``node`` is
    ending. rclpy's SIGINT/SIGTERM handler shuts the context down while a callback may still be
    running, and rcl then refuses every publish, count and lifecycle transition with
    ``RCLError`` ("publisher's context is invalid"): raised out of the callback, the executor
    logged it as FATAL with a traceback (a Ctrl-C of a launch, 2 runs in 5). The spin loop ends
    next, and each node's ``close()`` runs (the sim closes its bag, marked incomplete). An error
    while the context is still valid is raised."""

    __slots__ = ("node",)

    def __init__(self, node: Any) -> None:
        self.node = node

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: Any, exc: Any, tb: Any) -> bool:
        if kind is None:
            return False
        from rclpy.impl.implementation_singleton import rclpy_implementation as _impl

        return issubclass(kind, _impl.RCLError) and not self.node.context.ok()


def publish(node: Any, pub: Any, msg: Any) -> None:
    """``pub.publish(msg)``, dropped once ``node`` is ending (:class:`UnlessEnding`)."""
    with UnlessEnding(node):
        pub.publish(msg)


def ros_wait_s() -> float:
    """How long to wait for the graph (``$VSR_ROS_WAIT_S``, default :data:`DEFAULT_WAIT_S`)."""
    given = os.environ.get(WAIT_ENV, "").strip()
    if not given:
        return DEFAULT_WAIT_S
    try:
        value = float(given)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        from vsr_sim_pkg.errors import VsrInputError

        raise VsrInputError(f"{WAIT_ENV}={given!r}: allowed is a positive number of seconds")
    return value


def lockstep_qos() -> Any:
    """The QoS of every lockstep topic: reliable, keep last :data:`QOS_DEPTH` (one message per
    step is in flight, the rest is headroom for slow observers)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)


def latched_qos(depth: int = 1) -> Any:
    """Reliable, transient local: a late subscriber still gets the last ``depth`` messages."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)  # fmt: skip


#: Layouts seen by :func:`parse_array_cdr`, by message length: (prefix bytes, data position,
#: count, data_offset). A topic's messages all share one layout (labels and shape are fixed),
#: so after the first message parsing is one prefix comparison instead of walking the dims.
_LAYOUTS: dict[int, tuple[bytes, int, int, int]] = {}


def parse_array_cdr(raw: bytes) -> tuple[np.ndarray, int]:
    """``(data, data_offset)`` of a little-endian CDR ``std_msgs/Float64MultiArray``.

    Lockstep subscriptions take the raw bytes (``raw=True``): building the Python message costs
    more than the rest of a step. Raises ValueError on anything malformed. The returned array
    is a read-only view of ``raw``.
    """
    known = _LAYOUTS.get(len(raw))
    if known is not None and raw.startswith(known[0]):
        _, pos, n, offset = known
        return np.frombuffer(raw, dtype="<f8", count=n, offset=pos), offset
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
        value = int.from_bytes(body[pos : pos + 4], "little")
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
    if 4 + pos + 8 * n == len(raw) and len(_LAYOUTS) < 1024:
        _LAYOUTS[len(raw)] = (bytes(raw[: 4 + pos]), 4 + pos, n, offset)
    return np.frombuffer(body[pos : pos + 8 * n], dtype="<f8"), offset


def steady_clock() -> Any:
    """A monotonic wall clock for timers that must tick whatever ``use_sim_time`` says
    (watchdogs, the realtime stepping, discovery checks)."""
    from rclpy.clock import Clock, ClockType

    return Clock(clock_type=ClockType.STEADY_TIME)


def node_clock_s(node: Any) -> float:
    """``node``'s ROS clock in seconds: sim time (the last ``/clock``) under ``use_sim_time``,
    else wall time (what the status services report as ``clock_s``)."""
    return node.get_clock().now().nanoseconds / 1e9


def end_process(node: Any, code: int) -> None:
    """End the spin loop of the process running ``node``; it then exits with ``code`` (the
    largest of its nodes' codes): an ``exit_when_done`` node in a launch file."""
    node.exit_code = int(code)
    node.context.try_shutdown()


def spin_node(make_node: Callable[[], Any], args: list[str] | None = None, *,
              multi_threaded: bool = False) -> None:  # fmt: skip
    """Initialise rclpy, build the node with ``make_node``, spin until shutdown, clean up."""
    spin_nodes(lambda: [make_node()], args, multi_threaded=multi_threaded)


class _Held:
    text = ""


@contextlib.contextmanager
def _stderr_held() -> Iterator[_Held]:
    """Hold what is written to file descriptor 2 in the block (rcl logs from C, past Python's
    ``sys.stderr``): a malformed ``--ros-args`` made rcl print ``[ERROR] [rcl]: Failed to
    parse global arguments`` before the node's own one-line error. The caller writes
    ``text`` out when the block succeeded and drops it when it raised."""
    import tempfile

    held = _Held()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield held
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            held.text = sink.read().decode(errors="replace")


def spin_nodes(make_nodes: Callable[[], list[Any]], args: list[str] | None = None, *,
               multi_threaded: bool = False) -> None:  # fmt: skip
    """:func:`spin_node` for several nodes in one process, all on one EventsExecutor.

    One executor for many nodes is much cheaper than one process per node (docs/ros2-wheels.md:
    10 voxel controllers in one process ~1,030 lockstep steps/s, as 10 processes ~600-710).
    ``multi_threaded``: a ``MultiThreadedExecutor`` instead, for a node whose callbacks block
    (an action's execute callback waits for its run; EventsExecutor would stop answering).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation as _impl
    from rclpy.task import Future

    nodes: list[Any] = []
    die_with_parent()  # started by an orchestrator (VSR_PARENT_PID): do not outlive it
    use_node_profile()
    try:
        with _stderr_held() as held:
            rclpy.init(args=args)
    except _impl.RCLError as exc:  # malformed --ros-args: rcl says why; its own log line dropped
        detail = " ".join(str(exc).split()).split(", at ")[0]
        print(f"{Path(sys.argv[0]).name}: error: bad --ros-args: {detail}", file=sys.stderr)
        raise SystemExit(2) from None
    sys.stderr.write(held.text)  # what rcl said while it started (nothing, as a rule)
    try:
        if multi_threaded:
            from rclpy.executors import MultiThreadedExecutor

            executor = MultiThreadedExecutor()
        else:
            executor = EventsExecutor()
        for node in make_nodes():
            nodes.append(node)
            executor.add_node(node)
        warn_unknown_start_up(nodes, args)  # rclpy ignores a parameter no node declared
        # spin_until_future_complete on a future that never completes handles every event of
        # the 0.1 s in C++; spin_once returns to Python after each one (measured: sim + 10
        # voxel nodes in one process ~1,150-1,500 -> ~1,500-1,800 lockstep steps/s).
        never = Future()
        while rclpy.ok():
            executor.spin_until_future_complete(never, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _impl.RCLError:
        if rclpy.ok():  # a real error; otherwise SIGINT/SIGTERM came while the node was built
            raise
    except VsrInputError as exc:  # a bad parameter: one line, exit 2 (as the CLI does)
        print(f"{Path(sys.argv[0]).name}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        for node in nodes:
            close = getattr(node, "close", None)
            if close is not None:
                close()
        rclpy.try_shutdown()
    code = max((getattr(node, "exit_code", 0) for node in nodes), default=0)
    if code:
        raise SystemExit(code)
