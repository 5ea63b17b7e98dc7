"""Introspection of a live ROS 2 graph over rclpy: what ``vsr ros`` and ``vsr bag record`` use.

PyPI has no ros2cli, so ``ros2 topic echo|hz``, ``ros2 param get|set`` and ``ros2 bag record``
are rebuilt here on rclpy's graph API. Everything spins an ``EventsExecutor`` with a timeout
(docs/ros2-wheels.md: without one it hangs) and waits on the graph (publisher counts, service
readiness) rather than on fixed sleeps.

* :class:`GraphSession`: one private context + node + executor, closed on exit; its
  :meth:`~GraphSession.call_services` calls services of any type at once, asking a read-only one
  again when its answer was lost.
* :func:`message_class` turns ``pkg/msg/Type`` (or ``pkg/Type``) into the rclpy class,
  :func:`service_class` ``pkg/srv/Type``; :func:`fill` sets a request's fields from a dict.
* :func:`offered_qos` makes a subscription that matches what the publishers offer (a best-effort
  publisher never reaches a reliable subscription; a transient-local one replays its latched
  message, e.g. ``/vsr/metadata``, only to a transient-local subscription).
* :func:`to_plain` turns a message into dicts/lists/numbers for printing or JSON.
* :class:`TopicMonitor` counts a topic's arrivals and bytes (``topic hz`` and ``topic bw``).

Node, topic, interface and parameter answers in ros2cli's formats are in
:mod:`vsr_evolution_pkg.graph.introspection`.
"""

from __future__ import annotations

import importlib
import math
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from vsr_sim_pkg import limits
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.ros_runtime import use_node_profile
from vsr_sim_pkg.rosbag2_mcap import TopicQos

#: Seconds without an answer after which :meth:`GraphSession.call_services` asks a read-only
#: service again.
RESEND_S = 2.0
#: Seconds the graph must stay unchanged before a discovery wait ends.
SETTLE_S = 0.5
#: Seconds a discovery wait may go on after its spin time, for the graph to settle.
SETTLE_LIMIT_S = 10.0
#: Seconds ``echo`` waits for a publisher to learn a topic's type, unless told otherwise.
TYPE_WAIT_S = 10.0
#: Services that only report (asking twice changes nothing), by the last part of their name.
READ_ONLY_SERVICES = ("status", "controller_status", "trajectory", "get_parameters",
                      "list_parameters", "describe_parameters", "get_parameter_types",
                      "get_state", "get_available_states", "get_available_transitions",
                      "get_transition_graph")  # fmt: skip


class GraphSession:
    """A private rclpy context with one node, for command-line tools (a context manager)."""

    def __init__(self, name: str = "vsr_ros_cli", *, namespace: str = "",
                 domain_id: int | None = None, signal_handlers: bool = True) -> None:  # fmt: skip
        """``domain_id`` None: ``ROS_DOMAIN_ID``. ``signal_handlers=False`` leaves SIGINT/SIGTERM
        to the caller (rclpy's own handlers shut the context down, which a loop that must finish
        its work cannot always see)."""
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.signals import SignalHandlerOptions

        use_node_profile()  # announced as the nodes are: heard at once, not at the next round
        if domain_id is None and os.environ.get("ROS_DOMAIN_ID"):
            domain_id = limits.domain_id(os.environ["ROS_DOMAIN_ID"], "ROS_DOMAIN_ID")
        elif domain_id is not None:
            domain_id = limits.domain_id(domain_id)
        self.rclpy = rclpy
        self.context = rclpy.Context()
        options = SignalHandlerOptions.ALL if signal_handlers else SignalHandlerOptions.NO
        # args=[]: not sys.argv, whose own flags rcl would read as ROS arguments (vsr bag play
        # -m A:=B drew rcl's "deprecated remap syntax" warning)
        rclpy.init(args=[], context=self.context, domain_id=domain_id,
                   signal_handler_options=options)  # fmt: skip
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context,
                                      start_parameter_services=False)  # fmt: skip
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict[str, Any] = {}

    def client(self, srv: Any, service: str) -> Any:
        """This session's client of ``service`` (made at the first ask, then kept: a new client
        must be matched by the server again before its answers arrive)."""
        if service not in self._clients:
            self._clients[service] = self.node.create_client(srv, service)
        return self._clients[service]

    def spin_for(self, seconds: float, done: Callable[[], bool] = lambda: False,
                 on_wait: Callable[[], None] = lambda: None) -> bool:  # fmt: skip
        """Spin until ``done()`` (True) or for ``seconds`` (False); ``on_wait`` runs before each
        spin (e.g. to check node processes, raising if one died)."""
        deadline = time.monotonic() + seconds
        while not done():
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            on_wait()
            self.executor.spin_once(timeout_sec=min(0.05, left))
        return True

    def graph_snapshot(self) -> tuple:
        """The graph as this node sees it now: node, topic and service names with types."""
        n = self.node
        return (sorted(n.get_node_names_and_namespaces()),
                sorted((t, tuple(ts)) for t, ts in n.get_topic_names_and_types()),
                sorted((s, tuple(ts)) for s, ts in n.get_service_names_and_types()))  # fmt: skip

    def discover(self, spin_time: float, present: Callable[[], bool] = lambda: True,
                 timeout_s: float | None = None) -> bool:  # fmt: skip
        """Wait for discovery as ros2cli's daemon would have: spin ``spin_time``, then until
        ``present()`` (up to ``timeout_s``, default ``spin_time`` + :data:`SETTLE_LIMIT_S`), then
        until the graph has not changed for :data:`SETTLE_S` (bounded by the same limit).

        Without a daemon a new participant hears the others one by one, and on a loaded machine
        their endpoints keep arriving for a while: a fixed window answered "no nodes" or half a
        service list while nodes were starting. Returns whether ``present()`` became true.
        """
        deadline = time.monotonic() + (spin_time + SETTLE_LIMIT_S if timeout_s is None
                                       else max(timeout_s, spin_time))  # fmt: skip
        self.spin_for(spin_time)
        found = self.spin_for(max(0.0, deadline - time.monotonic()), present)
        self.settle(self.graph_snapshot, deadline)
        return found or present()

    def settle(self, picture: Callable[[], Any], deadline: float,
               quiet_s: Callable[[Any], float] = lambda _: SETTLE_S,
               stop: Callable[[], bool] = lambda: False) -> None:  # fmt: skip
        """Spin until ``picture()`` (what discovery shows: :meth:`graph_snapshot`, or a tool's
        own view) has not changed for ``quiet_s(picture)`` seconds, or until the monotonic
        ``deadline`` or ``stop()``: endpoints keep arriving for a while on a loaded machine,
        one by one, and a quiet spell is the sign that discovery has caught up."""
        last, since = picture(), time.monotonic()
        while time.monotonic() < deadline and not stop():
            if time.monotonic() - since >= quiet_s(last):
                return
            self.spin_for(0.1, stop)
            now = picture()
            if now != last:
                last, since = now, time.monotonic()

    def wait_future(self, call: Callable[[], Any], seconds: float, what: str,
                    read_only: bool = False) -> Any:  # fmt: skip
        """The result of the future ``call()`` returns, or a clear error after ``seconds``.

        A ``read_only`` request without an answer after :data:`RESEND_S` is made again (see
        :meth:`call_services` for why answers get lost); the others are made once.
        """
        futures = [call()]
        resend_at = [time.monotonic() + RESEND_S]

        def resend() -> None:
            if read_only and time.monotonic() > resend_at[0]:
                resend_at[0] = time.monotonic() + RESEND_S
                futures.append(call())

        if not self.spin_for(seconds, lambda: any(f.done() for f in futures), resend):
            raise VsrInputError(f"{what} did not answer within {seconds:g} s")
        return next(f for f in futures if f.done()).result()

    def call_services(self, clients: list[Any], timeout_s: float,
                      on_wait: Callable[[], None] = lambda: None,
                      requests: list[Any] | None = None, *,
                      resend_all: bool = False) -> list[Any]:  # fmt: skip
        """Call ``clients`` at once (each with its request, by default an empty one of its
        type); their answers (None: none came).

        A read-only service (:data:`READ_ONLY_SERVICES`) without an answer after
        :data:`RESEND_S` is asked again: ``service_is_ready`` sees only this side of discovery,
        and a server drops a response whose reader it has not matched yet (Fast DDS waits
        100 ms for it; seen under CI load). The others change state (start, resume, prune), so
        they are asked once, unless ``resend_all`` (a caller to whom a repeated request does no
        harm). ``on_wait`` runs between spins (e.g. to check node processes).
        """
        if requests is None:
            requests = [c.srv_type.Request() for c in clients]
        futures = [c.call_async(r) for c, r in zip(clients, requests)]
        resend_at = [time.monotonic() + RESEND_S]

        def resend_and_wait() -> None:
            if time.monotonic() > resend_at[0]:
                resend_at[0] = time.monotonic() + RESEND_S
                for i, (c, f) in enumerate(zip(clients, futures)):
                    if not f.done() and (resend_all or _read_only(c.srv_name)):
                        futures[i] = c.call_async(requests[i])
            on_wait()

        self.spin_for(timeout_s, lambda: all(f.done() for f in futures), resend_and_wait)
        return [f.result() if f.done() else None for f in futures]

    def service_type(self, service: str, seconds: float) -> str:
        """The type of ``service`` once a server of it is seen (error after ``seconds``)."""
        return self._graph_type(
            service, seconds, self.node.get_service_names_and_types, lambda: True,
            f"no server of service {service!r} appeared within {seconds:g} s "
            "(see `vsr ros service list`)",
        )  # fmt: skip

    def topic_type(self, topic: str, seconds: float) -> str:
        """The type of ``topic`` once a publisher of it is seen (error after ``seconds``)."""
        return self._graph_type(
            topic, seconds, self.node.get_topic_names_and_types,
            lambda: self.node.count_publishers(topic) > 0,
            f"no publisher of topic {topic!r} appeared within {seconds:g} s "
            "(check the name with `vsr ros topic list` and ROS_DOMAIN_ID)",
        )  # fmt: skip

    def action_type(self, action: str, seconds: float) -> str:
        """The type of ``action`` once a server of it is seen (error after ``seconds``)."""
        from rclpy.action import get_action_names_and_types

        return self._graph_type(
            action, seconds, lambda: get_action_names_and_types(self.node), lambda: True,
            f"no server of action {action!r} appeared within {seconds:g} s "
            "(see `vsr ros action list`)",
        )  # fmt: skip

    def check_type(self, name: str, what: str, cls: Any, type_name: str) -> None:
        """Refuse at once a ``type_name`` (its class ``cls``) the graph does not know ``what``
        (topic, service, action) ``name`` by: one line naming the types it has. Nothing when
        ``name`` is not on the graph yet, or has ``cls`` among its types.

        Why: an endpoint of the wrong type never matches, so the wait for a server or a message
        would end in a timeout that says nothing of the type (``service '/vsr/prune' not
        available within 10 s``). The types are the other nodes' (topic endpoints, service and
        action servers): this session's own client or subscription of ``type_name`` counts for
        the name too once it is made."""
        types = self._others_types(name, what)
        if not types:
            return
        kind = {"topic": "msg", "service": "srv", "action": "action"}[what]
        for other in types:
            try:
                if message_class(other, kind) is cls:
                    return
            except VsrInputError:  # a type this install lacks: not the one asked for
                continue
        raise VsrInputError(f"{what} {name!r} has type {', '.join(types)}, not {type_name}")

    def _others_types(self, name: str, what: str) -> list[str]:
        """The types other nodes give ``what`` ``name`` (see :meth:`check_type`), sorted."""
        from rclpy.action import get_action_server_names_and_types_by_node

        n = self.node
        me = (n.get_name(), n.get_namespace())
        if what == "topic":
            infos = n.get_publishers_info_by_topic(name) + n.get_subscriptions_info_by_topic(name)
            return sorted({i.topic_type for i in infos if (i.node_name, i.node_namespace) != me})

        def servers(a: str, b: str) -> list:
            return get_action_server_names_and_types_by_node(n, a, b)

        by_node = n.get_service_names_and_types_by_node if what == "service" else servers
        found: set[str] = set()
        for node, ns in n.get_node_names_and_namespaces():
            if (node, ns) != me:
                found.update(t for other, ts in by_node(node, ns) if other == name for t in ts)
        return sorted(found)

    def _graph_type(self, name: str, seconds: float, names_and_types: Callable[[], list],
                    present: Callable[[], bool], missing: str) -> str:  # fmt: skip
        check_graph_name(name, missing.split()[3])  # "no server of service …": its kind
        found: list[str] = []

        def seen() -> bool:
            for other, types in names_and_types():
                if other == name and types and present():
                    found.append(types[0])
                    return True
            return False

        if not self.spin_for(seconds, seen):
            raise VsrInputError(missing)
        return found[0]

    def close(self) -> None:
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            self.rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> GraphSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _read_only(service: str) -> bool:
    return service.rsplit("/", 1)[-1] in READ_ONLY_SERVICES


def message_class(type_name: str, kind: str = "msg") -> Any:
    """The rclpy class of ``pkg/msg/Type`` (``pkg/Type`` accepted); a clear error otherwise."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != kind:
        raise VsrInputError(f"bad {kind} type {type_name!r}: expected pkg/{kind}/Type")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError) as exc:
        raise VsrInputError(f"unknown {kind} type {type_name!r}: {exc}") from exc


def service_class(type_name: str) -> Any:
    """The rclpy class of ``pkg/srv/Type`` (``pkg/Type`` accepted); a clear error otherwise."""
    return message_class(type_name, "srv")


def action_class(type_name: str) -> Any:
    """The rclpy class of ``pkg/action/Type`` (``pkg/Type`` accepted); a clear error otherwise."""
    return message_class(type_name, "action")


def goal_state(status: int) -> str:
    """The name of an ``action_msgs/GoalStatus`` value (``SUCCEEDED``, ``CANCELED``, …)."""
    from action_msgs.msg import GoalStatus

    names = {getattr(GoalStatus, n): n.removeprefix("STATUS_")
             for n in dir(GoalStatus) if n.startswith("STATUS_")}  # fmt: skip
    return names.get(status, str(status))


class GoalClient:
    """One action goal from a :class:`GraphSession`: send, watch feedback, cancel, result.

    ``server_is_ready`` sees only this side of discovery: under load the server may not have
    matched this client yet, and a goal request, or its answer, is then lost (seen in CI: no
    answer within 60 s). So the goal goes out with an id of its own and is sent again, with the
    same id, every :data:`RESEND_S` without an answer. The server accepts an id once: a repeat
    of a goal it has is refused, and its status topic (``_action/status``, which this client
    watches) then tells that the first one was accepted. Before the first send, the server's
    node must also have answered a read-only call (its ``get_parameters`` service).
    """

    def __init__(self, session: GraphSession, name: str, action_type: Any) -> None:
        from action_msgs.msg import GoalStatusArray
        from rclpy.action import ActionClient
        from rclpy.qos import qos_profile_action_status_default

        self.session, self.name, self.type = session, name, action_type
        self.client = ActionClient(session.node, action_type, name)
        self.handle: Any = None
        self._accepted: set[bytes] = set()  # goal ids the server's status lists
        self._status = session.node.create_subscription(
            GoalStatusArray, f"{name}/_action/status", self._on_status,
            qos_profile_action_status_default,
        )  # fmt: skip

    def _on_status(self, msg: Any) -> None:
        self._accepted.update(bytes(s.goal_info.goal_id.uuid) for s in msg.status_list)

    def send(self, goal: Any, timeout_s: float,
             on_feedback: Callable[[Any], None] = lambda _m: None) -> bool:  # fmt: skip
        """Send ``goal``; whether the server accepted it (a clear error if it never answers)."""
        import uuid

        from rcl_interfaces.srv import GetParameters
        from rclpy.action import get_action_server_names_and_types_by_node
        from rclpy.action.client import ClientGoalHandle
        from unique_identifier_msgs.msg import UUID

        s = self.session
        if not s.spin_for(timeout_s, self.client.server_is_ready):
            raise VsrInputError(f"no server of action {self.name!r} within {timeout_s:g} s")
        servers = [f"{ns.rstrip('/')}/{node}" for node, ns in s.node.get_node_names_and_namespaces()
                   if any(a == self.name for a, _ in
                          get_action_server_names_and_types_by_node(s.node, node, ns))]  # fmt: skip
        for server in servers[:1]:  # the probe: a read-only call answered by the server's node
            probe = s.node.create_client(GetParameters, f"{server}/get_parameters")
            s.spin_for(timeout_s, probe.service_is_ready)
            s.call_services([probe], timeout_s)
            s.node.destroy_client(probe)
        goal_id = UUID(uuid=list(uuid.uuid4().bytes))
        key = bytes(goal_id.uuid)

        def feedback(m: Any) -> None:
            on_feedback(m.feedback)

        deadline = time.monotonic() + timeout_s

        def accepted() -> bool:
            if key not in self._accepted:
                return False
            response = self.type.Impl.SendGoalService.Response(accepted=True)
            self.handle = ClientGoalHandle(self.client, goal_id, response)
            return True

        while True:
            future = self.client.send_goal_async(goal, feedback, goal_uuid=goal_id)
            left = max(deadline - time.monotonic(), 0.0)
            s.spin_for(min(RESEND_S, left), lambda f=future: f.done() or key in self._accepted)
            if future.done():
                self.handle = future.result()
                if self.handle.accepted:
                    return True
                # refused: by the server's goal callback, or as a repeat of a goal it accepted
                # (whose answer was lost); its status says which
                return s.spin_for(RESEND_S, lambda: key in self._accepted) and accepted()
            if accepted():  # the answer was lost, the status was not
                return True
            if time.monotonic() >= deadline:
                raise VsrInputError(f"action {self.name!r} (goal) did not answer within "
                                    f"{timeout_s:g} s")  # fmt: skip

    def cancel(self, timeout_s: float) -> Any:
        """Ask the server to cancel the goal; its answer (``action_msgs/CancelGoal``)."""
        return self.session.wait_future(self.handle.cancel_goal_async, timeout_s,
                                        f"action {self.name!r} (cancel)")  # fmt: skip

    def result(self, timeout_s: float) -> tuple[str, Any]:
        """The goal's final state (``SUCCEEDED``, ``CANCELED``, ``ABORTED``) and result.

        The server answers a result request when the goal ends; a request (or its answer) lost
        to discovery would wait for ever, so it is asked again after :data:`RESEND_S`, then at
        doubling intervals up to a minute (asking twice changes nothing)."""
        futures: list[Any] = []
        deadline, wait = time.monotonic() + timeout_s, RESEND_S
        while True:
            futures.append(self.handle.get_result_async())
            left = max(deadline - time.monotonic(), 0.0)
            if self.session.spin_for(min(wait, left), lambda: any(f.done() for f in futures)):
                answer = next(f for f in futures if f.done()).result()
                return goal_state(answer.status), answer.result
            if time.monotonic() >= deadline:
                raise VsrInputError(f"action {self.name!r} (result) did not answer within "
                                    f"{timeout_s:g} s")  # fmt: skip
            wait = min(2 * wait, 60.0)


def fill(msg: Any, values: dict[str, Any], where: str = "request", now: Any = None) -> Any:
    """Set ``msg``'s fields from ``values`` (nested dicts for nested messages, lists of dicts
    for sequences of them); returns ``msg``.

    As in ``ros2 topic pub``, ``now`` (a ``builtin_interfaces/Time``) fills a time field given
    as ``now`` and the stamp of a header given as ``auto``. An unknown field or a value of the
    wrong type is a VsrInputError naming the field and what the message allows (what ``ros2
    service call … "{yaml}"`` reports).
    """
    if not isinstance(values, dict):
        raise VsrInputError(f"the {where} must be a mapping of field: value, got {values!r}")
    fields = msg.get_fields_and_field_types()
    for name, value in values.items():
        if name not in fields:
            raise VsrInputError(f"{where} has no field {name!r}: allowed are "
                                f"{', '.join(fields) or 'none'}")  # fmt: skip
        kind, inner = fields[name], f"{where}.{name}"
        current = getattr(msg, name)
        if hasattr(current, "get_fields_and_field_types"):
            if value in ("now", "auto") and now is not None:
                value = _stamped(kind, value, now, inner)
            fill(current, value, inner, now)
            continue
        element, sequence = _element(kind)
        if "/" in element:  # a sequence of messages
            if not isinstance(value, list):
                raise VsrInputError(f"bad {inner} {value!r}: the field is {kind} (a list)")
            cls = message_class(element)
            setattr(msg, name, [fill(cls(), v, f"{inner}[{i}]", now) for i, v in enumerate(value)])
            continue
        items = value if sequence else [value]
        checked = [_primitive(element, v) for v in (items if isinstance(items, list) else [None])]
        if not isinstance(items, list) or any(c is _BAD for c in checked):
            raise VsrInputError(f"bad {inner} {value!r}: the field is {kind}")
        try:
            setattr(msg, name, checked if sequence else checked[0])
        except (AssertionError, TypeError, ValueError) as exc:  # rclpy's bounds and lengths
            raise VsrInputError(f"bad {inner} {value!r}: the field is {kind} ({exc})") from None
    return msg


def _element(kind: str) -> tuple[str, bool]:
    """A field type's element type and whether the field is a sequence or an array:
    ``sequence<double, 5>`` and ``double[3]`` hold ``double``; ``string<=8`` is one string."""
    if kind.startswith("sequence<"):
        return kind[len("sequence<") : -1].split(",")[0], True
    if kind.endswith("]"):
        return kind[: kind.index("[")], True
    return kind, False


def _stamped(kind: str, keyword: str, now: Any, where: str) -> dict[str, Any]:
    """The fields ``now`` (a time field) or ``auto`` (a header) stand for."""
    stamp = {"sec": now.sec, "nanosec": now.nanosec}
    if keyword == "now" and kind == "builtin_interfaces/Time":
        return stamp
    if keyword == "auto" and kind == "std_msgs/Header":
        return {"stamp": stamp}
    raise VsrInputError(f"bad {where} {keyword!r}: 'now' fills a builtin_interfaces/Time, "
                        f"'auto' a std_msgs/Header; the field is {kind}")  # fmt: skip


_BAD = object()
_INTEGERS = ("byte", "char", "octet", "int8", "uint8", "int16", "uint16", "int32", "uint32",
             "int64", "uint64")  # fmt: skip


def _primitive(kind: str, value: Any) -> Any:
    """``value`` as a ``kind`` field takes it (ints are doubles too), or :data:`_BAD`."""
    if kind in ("double", "float"):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return float(value) if ok else _BAD
    if kind in _INTEGERS:
        ok = isinstance(value, int) and not isinstance(value, bool)
        return value if ok and (value >= 0 or not kind.startswith(("u", "byte", "octet"))) else _BAD
    if kind == "boolean":
        return value if isinstance(value, bool) else _BAD
    if kind.startswith("string"):
        return value if isinstance(value, str) else _BAD
    return value  # another kind: rclpy's own checks (if any) decide


def offered_qos(node: Any, topic: str, depth: int = 100) -> Any:
    """A subscription QoS compatible with every publisher of ``topic`` (reliable if all are)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    infos = node.get_publishers_info_by_topic(topic)
    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos
    )
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def publishers_qos(node: Any, topic: str) -> list[TopicQos]:
    """What each publisher of ``topic`` offers, as a bag stores it (``offered_qos_profiles``)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    out = []
    for info in node.get_publishers_info_by_topic(topic):
        q = info.qos_profile
        out.append(TopicQos(
            reliability="reliable" if q.reliability == ReliabilityPolicy.RELIABLE
            else "best_effort",
            durability="transient_local" if q.durability == DurabilityPolicy.TRANSIENT_LOCAL
            else "volatile",
            history="keep_all" if q.history == HistoryPolicy.KEEP_ALL else "keep_last",
            depth=int(q.depth),
        ))  # fmt: skip
    return out


def to_plain(msg: Any) -> Any:
    """``msg`` as nested dicts / lists / numbers / strings (arrays become lists)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: to_plain(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)):
        return [to_plain(v) for v in msg]
    if hasattr(msg, "tolist"):  # numpy arrays and array.array
        return msg.tolist()
    if isinstance(msg, float) and not math.isfinite(msg):
        return str(msg)
    if isinstance(msg, bytes):
        return list(msg)
    return msg


def echo(
    session: GraphSession,
    topic: str,
    count: float,
    timeout_s: float,
    on_message: Callable[[dict[str, Any]], None],
    type_name: str | None = None,
) -> int:
    """Hand the next ``count`` messages of ``topic`` (math.inf: until ``timeout_s`` or Ctrl-C)
    to ``on_message``; the number received. ``type_name``, if given, must be the topic's.

    As ``ros2 topic echo``: without ``type_name`` the topic's type is learnt from a publisher,
    waited for up to :data:`TYPE_WAIT_S` (or ``timeout_s`` if shorter); with it, the
    subscription starts at once. Then messages come for as long as ``timeout_s`` says
    (math.inf: for ever, until Ctrl-C)."""
    if type_name is not None:  # subscribe at once, matching whatever publishers there are
        check_graph_name(topic, "topic")
        cls = message_class(type_name)

        def types() -> list[str]:
            return dict(session.node.get_topic_names_and_types()).get(topic, [])

        session.spin_for(min(timeout_s, 1.0), lambda: bool(types()))  # discovery, if it is up
        session.check_type(topic, "topic", cls, type_name)
    else:
        cls = message_class(session.topic_type(topic, min(timeout_s, TYPE_WAIT_S)))
    received = 0
    failed: list[VsrInputError] = []  # raised here, not inside the executor's callback

    def callback(msg: Any) -> None:
        nonlocal received
        if received < count and not failed:
            try:
                on_message(to_plain(msg))
                received += 1
            except VsrInputError as exc:
                failed.append(exc)

    def done() -> bool:
        if type_name is not None and not received:  # a publisher heard late: its type too
            session.check_type(topic, "topic", cls, type_name)
        return received >= count or bool(failed)

    sub = session.node.create_subscription(cls, topic, callback,
                                           offered_qos(session.node, topic))  # fmt: skip
    try:
        session.spin_for(timeout_s, done)
        if failed:
            raise failed[0]
    except KeyboardInterrupt:
        if count != math.inf:
            raise
    finally:
        session.node.destroy_subscription(sub)
    return received


class TopicMonitor:
    """Arrival times and sizes of a topic's messages, received raw (nothing is deserialised):
    what ``ros2 topic hz`` and ``ros2 topic bw`` compute, over the last ``window`` messages.

    Times are this process's monotonic clock at arrival (ros2cli's ``--wall-time``): the
    receiving rate, which is what a subscriber gets, not the publisher's sim-time rate.
    """

    def __init__(self, session: GraphSession, topic: str, window: int, timeout_s: float) -> None:
        from collections import deque

        cls = message_class(session.topic_type(topic, timeout_s))
        self.session, self.topic, self.received = session, topic, 0
        self.times: deque[float] = deque(maxlen=window + 1)  # window intervals for hz
        self.sizes: deque[int] = deque(maxlen=window + 1)
        self.window = window
        self.sub = session.node.create_subscription(
            cls, topic, self._arrived, offered_qos(session.node, topic), raw=True
        )

    def _arrived(self, raw: bytes) -> None:
        self.times.append(time.monotonic())
        self.sizes.append(len(raw))
        self.received += 1

    def rate(self) -> dict[str, Any] | None:
        """Mean rate and the intervals' min, max and standard deviation (None: < 2 messages)."""
        if len(self.times) < 2:
            return None
        gaps = np.diff(np.asarray(self.times))
        mean = float(gaps.mean())
        return {
            "rate_hz": 1.0 / mean if mean > 0 else 0.0,
            "min_s": float(gaps.min()),
            "max_s": float(gaps.max()),
            "std_s": float(gaps.std()),
            "window": len(gaps),
        }

    def bandwidth(self) -> dict[str, Any] | None:
        """Bytes per second over the window (to now) and the messages' sizes (None: < 2)."""
        sizes = list(self.sizes)[-self.window :]
        times = list(self.times)[-self.window :]
        span = time.monotonic() - times[0] if len(times) >= 2 else 0.0
        if span <= 0:
            return None
        return {"bytes_per_s": sum(sizes) / span, "window": len(sizes),
                "mean_bytes": sum(sizes) / len(sizes), "min_bytes": min(sizes),
                "max_bytes": max(sizes)}  # fmt: skip

    def run(self, duration_s: float, every: Callable[[], None], period_s: float = 1.0) -> None:
        """Spin for ``duration_s`` (math.inf: until Ctrl-C), calling ``every`` each period once
        messages arrive (as ros2cli prints once a second)."""
        end = time.monotonic() + duration_s
        due = time.monotonic() + period_s
        while time.monotonic() < end:
            self.session.spin_for(min(due, end) - time.monotonic())
            if time.monotonic() >= due:
                due += period_s
                if self.received:
                    every()

    def close(self) -> None:
        self.session.node.destroy_subscription(self.sub)


def check_graph_name(name: str, kind: str) -> str:
    """``name`` if it is a valid fully qualified ROS name of a topic, service or action, else a
    one-line error at once (rather than a wait for something that cannot exist)."""
    from rclpy.validate_full_topic_name import validate_full_topic_name

    if not name.startswith("/"):
        raise VsrInputError(f"bad {kind} name {name!r}: a fully qualified name starts with '/'")
    try:
        validate_full_topic_name(name, is_service=kind == "service")
    except Exception as exc:  # rclpy's InvalidTopicNameException / InvalidServiceNameException
        detail = " ".join(str(exc).split()).split("\n")[0]
        raise VsrInputError(f"bad {kind} name {name!r}: {detail}") from None
    return name


def check_node_name(name: str) -> str:
    """``name`` if it is a valid fully qualified node name, else a one-line error at once."""
    if not name.startswith("/"):
        raise VsrInputError(f"node name {name!r} must be fully qualified, e.g. /vsr/sim_node")
    from rclpy.validate_namespace import validate_namespace
    from rclpy.validate_node_name import validate_node_name

    namespace, _, node = name.rpartition("/")
    try:
        validate_node_name(node)
        validate_namespace(namespace or "/")
    except Exception as exc:
        detail = " ".join(str(exc).split())
        raise VsrInputError(f"bad node name {name!r}: {detail}") from None
    return name
