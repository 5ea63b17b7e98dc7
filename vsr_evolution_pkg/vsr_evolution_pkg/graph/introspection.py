"""ros2cli's introspection answers, rebuilt on rclpy's graph API and the ament index.

``vsr ros node info``, ``topic info``, ``interface list|show`` and ``param
describe|dump|load`` print what their ``ros2`` namesakes print, line for line (the section
names, the indentation, rclpy's own endpoint description), so that what users and scripts
read from ros2cli reads the same here. The functions return data; the ``format_*`` ones
render ros2cli's text from it, and ``vsr ros … --json`` prints the data instead.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from vsr_evolution_pkg.graph.tools import GraphSession, check_node_name, to_plain
from vsr_sim_pkg.errors import VsrInputError

#: ``node info``'s sections, in ros2cli's order.
NODE_SECTIONS = ("Subscribers", "Publishers", "Service Servers", "Service Clients",
                 "Action Servers", "Action Clients")  # fmt: skip
#: The primitive field types of the ROS interface definition language.
PRIMITIVES = frozenset(
    (
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    )
)
#: ``ros2 param describe``'s name of each ``rcl_interfaces/ParameterType``.
PARAMETER_TYPES = {0: "not set", 1: "boolean", 2: "integer", 3: "double", 4: "string",
                   5: "byte array", 6: "boolean array", 7: "integer array", 8: "double array",
                   9: "string array"}  # fmt: skip


def hidden(name: str) -> bool:
    """Whether a topic or service is hidden (a name part starts with ``_``, as ros2cli
    decides: an action's ``_action/…`` topics and services)."""
    return any(part.startswith("_") for part in name.split("/"))


def find_node(session: GraphSession, name: str, spin_time: float) -> bool:
    """Whether node ``name`` is on the graph, after a discovery wait for it: ``spin_time``, then
    up to the settling limit as for a topic (a node seen by ``node list`` a moment before was
    still not heard within ``spin_time`` alone by a new participant on a loaded machine)."""
    check_node_name(name)

    def present() -> bool:
        return name in node_names(session)

    return session.discover(spin_time, present)


def node_names(session: GraphSession) -> list[str]:
    """The fully qualified names of the graph's nodes (this tool's own node left out)."""
    me = session.node.get_fully_qualified_name()
    names = (f"{ns.rstrip('/')}/{n}" for n, ns in session.node.get_node_names_and_namespaces())
    return sorted(n for n in names if n != me)


def node_info(session: GraphSession, name: str, include_hidden: bool = False
              ) -> dict[str, list[tuple[str, list[str]]]]:  # fmt: skip
    """``name``'s endpoints by ``node info`` section: (topic/service/action, types) pairs."""
    from rclpy.action import (
        get_action_client_names_and_types_by_node,
        get_action_server_names_and_types_by_node,
    )

    n = session.node
    namespace, _, node = name.rpartition("/")
    namespace = namespace or "/"
    calls = (n.get_subscriber_names_and_types_by_node, n.get_publisher_names_and_types_by_node,
             n.get_service_names_and_types_by_node, n.get_client_names_and_types_by_node,
             lambda a, b: get_action_server_names_and_types_by_node(n, a, b),
             lambda a, b: get_action_client_names_and_types_by_node(n, a, b))  # fmt: skip
    sections = {}
    for section, call in zip(NODE_SECTIONS, calls):
        found = sorted((t, list(types)) for t, types in call(node, namespace))
        sections[section] = [(t, types) for t, types in found if include_hidden or not hidden(t)]
    return sections


def format_node_info(name: str, sections: dict[str, list[tuple[str, list[str]]]]) -> str:
    """``ros2 node info``'s text: the name, then each section's ``name: types`` lines."""
    lines = [name]
    for section in NODE_SECTIONS:
        lines.append(f"  {section}:")
        lines += [f"    {t}: {', '.join(types)}" for t, types in sections[section]]
    return "\n".join(lines)


def topic_info(session: GraphSession, topic: str, verbose: bool) -> dict[str, Any]:
    """A topic's type, its publishers' and subscriptions' counts and (``verbose``) their
    endpoints: rclpy's ``TopicEndpointInfo`` (node, type hash, GID, QoS)."""
    types = dict(session.node.get_topic_names_and_types()).get(topic)
    if not types:
        raise VsrInputError(f"Unknown topic '{topic}'")
    n = session.node
    info: dict[str, Any] = {"type": types[0] if len(types) == 1 else list(types),
                            "publisher_count": n.count_publishers(topic),
                            "subscription_count": n.count_subscribers(topic)}  # fmt: skip
    if verbose:
        info["publishers"] = n.get_publishers_info_by_topic(topic)
        info["subscriptions"] = n.get_subscriptions_info_by_topic(topic)
    return info


def format_topic_info(info: dict[str, Any]) -> str:
    """``ros2 topic info [-v]``'s text (blank lines between the parts when verbose)."""
    verbose = "publishers" in info
    end = "\n\n" if verbose else "\n"
    text = f"Type: {info['type']}{end}Publisher count: {info['publisher_count']}{end}"
    if verbose:
        text += "".join(f"{e}{end}" for e in info["publishers"])
    text += f"Subscription count: {info['subscription_count']}{end}"
    if verbose:
        text += "".join(f"{e}{end}" for e in info["subscriptions"])
    return text.rstrip("\n")


def endpoint_plain(info: Any) -> dict[str, Any]:
    """A ``TopicEndpointInfo`` as JSON-able fields (the QoS policies by name)."""
    q = info.qos_profile
    return {"node_name": info.node_name, "node_namespace": info.node_namespace,
            "topic_type": info.topic_type, "topic_type_hash": str(info.topic_type_hash),
            "endpoint_type": info.endpoint_type.name,
            "qos": {"reliability": q.reliability.name, "history": q.history.name,
                    "depth": q.depth, "durability": q.durability.name,
                    "liveliness": q.liveliness.name}}  # fmt: skip


# -- interfaces: the ament index's rosidl_interfaces resource and the share/ definitions ----------


def interface_names() -> dict[str, list[str]]:
    """Every installed interface by kind (``msg``, ``srv``, ``action``) as ``pkg/kind/Type``."""
    from ament_index_python import get_resource, get_resources

    found: dict[str, list[str]] = {"msg": [], "srv": [], "action": []}
    for package in sorted(get_resources("rosidl_interfaces")):
        content, _ = get_resource("rosidl_interfaces", package)
        for line in content.splitlines():
            kind, _, file = line.partition("/")
            stem, dot, suffix = file.rpartition(".")
            if kind in found and dot and suffix == kind:
                found[kind].append(f"{package}/{kind}/{stem}")
    return {k: sorted(v) for k, v in found.items()}


def format_interface_list(names: dict[str, list[str]], kinds: tuple[str, ...]) -> str:
    """``ros2 interface list``'s text: Messages, Services, Actions, four-space indented."""
    titles = {"msg": "Messages", "srv": "Services", "action": "Actions"}
    lines = []
    for kind in kinds:
        lines.append(f"{titles[kind]}:")
        lines += [f"    {n}" for n in names[kind]]
    return "\n".join(lines)


def interface_file(type_name: str) -> Path:
    """The installed definition of ``pkg/kind/Type`` (``pkg/Type``: a message, service or action,
    whichever exists); a clear error naming what is installed otherwise."""
    from ament_index_python import PackageNotFoundError, get_package_share_directory

    parts = type_name.split("/")
    if len(parts) not in (2, 3) or not all(parts) or (len(parts) == 3 and parts[1] not in
                                                        ("msg", "srv", "action")):  # fmt: skip
        raise VsrInputError(f"bad interface {type_name!r}: expected pkg/msg/Type, pkg/srv/Type "
                            "or pkg/action/Type")  # fmt: skip
    try:
        share = Path(get_package_share_directory(parts[0]))
    except PackageNotFoundError:
        raise VsrInputError(f"Unknown package '{parts[0]}' (see: vsr ros interface list)") from None
    kinds = [parts[1]] if len(parts) == 3 else ["msg", "srv", "action"]
    for kind in kinds:
        path = share / kind / f"{parts[-1]}.{kind}"
        if path.is_file():
            return path
    raise VsrInputError(f"Unknown interface '{type_name}' (see: vsr ros interface list)")


def interface_text(type_name: str, comments: str = "nested-none") -> str:
    """``ros2 interface show``'s text: the definition as written, each field of a message type
    followed by that type's definition indented one tab deeper (without its comments unless
    ``comments == "all"``; ``"none"``: no comments anywhere)."""
    path = interface_file(type_name)
    package = path.parent.parent.name
    own = comments if comments in ("all", "none") else "keep"
    return "\n".join(_definition_lines(path.read_text(), package, 0, own, comments))


def _definition_lines(text: str, package: str, depth: int, own: str, nested: str) -> list[str]:
    lines = []
    for raw in text.splitlines():
        line = raw.rstrip()
        bare = line.split("#", 1)[0].rstrip()
        if own == "none" or (depth > 0 and nested != "all"):
            if not bare:
                continue
            line = bare
        lines.append("\t" * depth + line)
        field_type = bare.split()[0] if bare and bare != "---" and "=" not in bare else ""
        nested_path = _message_path(field_type, package)
        if nested_path is not None:
            lines += _definition_lines(nested_path.read_text(), nested_path.parent.parent.name,
                                       depth + 1, own, nested)  # fmt: skip
    return lines


def _message_path(field_type: str, package: str) -> Path | None:
    """The definition file of a field's message type (None: a primitive or nothing)."""
    base = field_type.split("[")[0].split("<=")[0]
    if not base or base in PRIMITIVES:
        return None
    if "/" in base:
        pkg, _, name = base.rpartition("/")
        pkg = pkg.split("/")[0]
    else:
        pkg, name = ("std_msgs", base) if base == "Header" else (package, base)
    try:
        return interface_file(f"{pkg}/msg/{name}")
    except VsrInputError:
        return None


# -- parameters ----------------------------------------------------------------------------------


def _parameter_client(session: GraphSession, node: str, timeout_s: float) -> Any:
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(session.node, check_node_name(node))
    if not session.spin_for(timeout_s, client.services_are_ready):
        raise VsrInputError(f"node {node!r} has no parameter services within {timeout_s:g} s "
                            "(check `vsr ros node list`)")  # fmt: skip
    return client


def param_describe(session: GraphSession, node: str, names: list[str], timeout_s: float
                   ) -> list[dict[str, Any]]:  # fmt: skip
    """The descriptors of ``names`` (type, description, read-only, range) as plain dicts."""
    client = _parameter_client(session, node, timeout_s)
    listed = session.wait_future(lambda: client.list_parameters([], 0), timeout_s,
                                 "list_parameters", read_only=True)  # fmt: skip
    known = set(listed.result.names)
    for name in names:
        if name not in known:
            raise VsrInputError(f"node {node!r} has no parameter {name!r}; it has: "
                                f"{', '.join(sorted(known))}")  # fmt: skip
    answer = session.wait_future(lambda: client.describe_parameters(names), timeout_s,
                                 "describe_parameters", read_only=True)  # fmt: skip
    return [to_plain(d) for d in answer.descriptors]


def format_descriptor(d: dict[str, Any]) -> str:
    """``ros2 param describe``'s text for one parameter."""
    lines = [f"Parameter name: {d['name']}", f"  Type: {PARAMETER_TYPES.get(d['type'], d['type'])}"]
    if d["description"]:
        lines.append(f"  Description: {d['description']}")
    lines.append("  Constraints:")
    if d["read_only"]:
        lines.append("    Read only: true")
    ranges = d["floating_point_range"] + d["integer_range"]
    if ranges:
        lines += [f"    Min value: {ranges[0]['from_value']}",
                  f"    Max value: {ranges[0]['to_value']}"]  # fmt: skip
        if ranges[0]["step"]:
            lines.append(f"    Step: {ranges[0]['step']}")
    if d["additional_constraints"]:
        lines.append(f"    Additional constraints: {d['additional_constraints']}")
    return "\n".join(lines)


def param_dump(values: dict[str, Any], node: str) -> dict[str, Any]:
    """``ros2 param dump``'s document: ``{node: {ros__parameters: …}}``, dotted names nested."""
    nested: dict[str, Any] = {}
    for name in sorted(values):
        *parents, leaf = name.split(".")
        where = nested
        for part in parents:
            where = where.setdefault(part, {})
        where[leaf] = values[name]
    return {node: {"ros__parameters": nested}}


def param_load(session: GraphSession, node: str, values: dict[str, Any], timeout_s: float
               ) -> list[dict[str, Any]]:  # fmt: skip
    """Set ``values`` on ``node``, one result per parameter (its success and the node's reason),
    as ``ros2 param load`` does (not atomically: each is accepted or refused on its own).

    A parameter the node does not declare is refused here, by name: rclpy's own answer names
    an empty list (``Invalid access to undeclared parameter(s): []``). A null value is refused
    before anything is sent: rclpy reads it as "not set", which undeclares the parameter."""
    from rclpy.parameter import Parameter

    params = []
    for name, value in values.items():
        if value is None:
            raise VsrInputError(f"parameter {name!r} has no value (null): give one, e.g. '' "
                                "for empty text")  # fmt: skip
        try:
            params.append(Parameter(name, value=value))
        except (TypeError, ValueError) as exc:
            raise VsrInputError(f"unsupported value {value!r} of parameter {name!r}: {exc}"
                                ) from None  # fmt: skip
    client = _parameter_client(session, node, timeout_s)
    return _set_parameters(session, client, node, params,
                           _parameter_names(session, client, timeout_s), timeout_s)  # fmt: skip


def _set_parameters(session: GraphSession, client: Any, node: str, params: list[Any],
                    known: list[str], timeout_s: float) -> list[dict[str, Any]]:  # fmt: skip
    """Send the ``params`` that ``node`` declares (``known``); one result per parameter."""
    sent = [p for p in params if p.name in known]
    answer = (session.wait_future(lambda: client.set_parameters(sent), timeout_s,
                                  "set_parameters") if sent else None)  # fmt: skip
    results = dict(zip((p.name for p in sent), answer.results if answer else ()))
    out = []
    for p in params:
        r = results.get(p.name)
        if r is None:
            out.append({"name": p.name, "successful": False,
                        "reason": f"node {node!r} has no parameter {p.name!r} (see: vsr ros "
                        f"param list {node})"})  # fmt: skip
        else:
            out.append({"name": p.name, "successful": bool(r.successful),
                        "reason": _set_reason(p, r.reason)})  # fmt: skip
    return out


def _parameter_names(session: GraphSession, client: Any, timeout_s: float) -> list[str]:
    """The names of the parameters the node of ``client`` declares, sorted."""
    listed = session.wait_future(lambda: client.list_parameters([], 0), timeout_s,
                                 "list_parameters", read_only=True)  # fmt: skip
    return sorted(listed.result.names)


def _set_reason(param: Any, reason: str) -> str:
    """The node's reason for refusing ``param``, rclpy's wrong-type one with the value named:
    ``duration = 'abc' has the wrong type: expected a double, got a string``."""
    import re

    found = re.match(r"Wrong parameter type, expected 'Type\.(\w+)' got 'Type\.(\w+)'$", reason)
    if found is None:
        return reason
    expected, got = (found[i].lower().replace("_", " ") for i in (1, 2))
    return (f"{param.name} = {param.value!r} has the wrong type: expected "
            f"{_article(expected)}, got {_article(got)}")  # fmt: skip


def _article(kind: str) -> str:
    return ("an " if kind[0] in "aeiou" else "a ") + kind


def param_get(session: GraphSession, node: str, names: list[str], timeout_s: float
              ) -> dict[str, Any]:  # fmt: skip
    """Values of parameters ``names`` of ``node`` (all of them when ``names`` is empty)."""
    from rclpy.parameter import parameter_value_to_python

    client = _parameter_client(session, node, timeout_s)
    known = _parameter_names(session, client, timeout_s)
    missing = [n for n in names if n not in known]
    if missing:
        raise VsrInputError(f"node {node!r} has no parameter {missing[0]!r}; it has: "
                            f"{', '.join(known)}")  # fmt: skip
    names = names or known
    answer = session.wait_future(lambda: client.get_parameters(names), timeout_s,
                                 "get_parameters", read_only=True)  # fmt: skip
    values = {}
    for name, value in zip(names, answer.values):
        if value.type == 0:  # PARAMETER_NOT_SET
            raise VsrInputError(f"node {node!r} has no parameter {name!r}")
        values[name] = to_plain(parameter_value_to_python(value))
    return values


def format_value(value: Any) -> str:
    """``ros2 param get``'s line for a value: ``Double value is: 0.5``, ``String values are: …``."""
    kinds = ((bool, "Boolean"), (int, "Integer"), (float, "Double"), (str, "String"))
    if isinstance(value, list):
        kind = next((k for t, k in kinds if value and isinstance(value[0], t)), "Byte")
        return f"{kind} values are: {value}"
    return f"{next(k for t, k in kinds if isinstance(value, t))} value is: {value}"


def param_set(session: GraphSession, node: str, name: str, text: str, timeout_s: float
              ) -> dict[str, Any]:  # fmt: skip
    """Set parameter ``name`` of ``node`` to ``text`` read as ``ros2 param set`` reads it.

    As ros2cli's ``get_parameter_value``: YAML that gives a bool, a number, text or a list is
    that value; anything else (``''``, ``null``, a mapping) is the text itself, a string: an
    empty argument sets an empty string (read as YAML it is null, which rclpy takes for "not
    set" and refuses as an undeclare). A parameter the node does not have is an error naming
    it and the ones it has."""
    import yaml
    from rclpy.parameter import Parameter

    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text  # ros2cli: what YAML cannot read is a string
    if not isinstance(value, bool | int | float | str | list):
        value = text
    try:
        param = Parameter(name, value=value)
    except (TypeError, ValueError) as exc:  # a list of mixed types
        raise VsrInputError(f"unsupported value {text!r} of parameter {name!r}: {exc}") from None
    client = _parameter_client(session, node, timeout_s)
    known = _parameter_names(session, client, timeout_s)
    if name not in known:
        raise VsrInputError(f"node {node!r} has no parameter {name!r}; it has: "
                            f"{', '.join(known)}")  # fmt: skip
    (result,) = _set_parameters(session, client, node, [param], known, timeout_s)
    return {"node": node, "name": name, "value": to_plain(value), **result}


# -- messages as ros2 topic echo prints them -----------------------------------------------------

#: Array elements and string characters ``topic echo`` shows before cutting (ros2cli's default).
TRUNCATE_LENGTH = 128


def truncated(value: Any, length: int | None = TRUNCATE_LENGTH) -> Any:
    """``value`` (from :func:`~vsr_evolution_pkg.graph.tools.to_plain`) with arrays and strings
    longer than ``length`` cut and marked ``...`` as ``ros2 topic echo`` does (None: whole)."""
    if length is None:
        return value
    if isinstance(value, dict):
        return {k: truncated(v, length) for k, v in value.items()}
    if isinstance(value, list):
        head = [truncated(v, length) for v in value[:length]]
        return [*head, "..."] if len(value) > length else head
    if isinstance(value, str) and len(value) > length:
        return value[:length] + "..."
    return value


def message_yaml(plain: Any, flow_style: bool = False) -> str:
    """A message (plain fields) as ``ros2 topic echo`` prints it: YAML, fields in the message's
    order, block style unless ``flow_style``; a scalar (``--field`` of a number) as itself."""
    import yaml

    if not isinstance(plain, dict | list):
        return str(plain)
    return yaml.safe_dump(plain, sort_keys=False, allow_unicode=True, width=2**31 - 1,
                          default_flow_style=flow_style).rstrip("\n")  # fmt: skip


def field(plain: Any, path: str) -> Any:
    """The ``--field a.b.c`` part of a message (plain fields); a clear error naming the parts."""
    value = plain
    for i, part in enumerate(path.split(".")):
        if not isinstance(value, dict) or part not in value:
            where = ".".join(path.split(".")[:i]) or "the message"
            allowed = ", ".join(value) if isinstance(value, dict) else "none (not a message)"
            raise VsrInputError(f"bad field {path!r}: {where} has no {part!r} (fields: {allowed})")
        value = value[part]
    return value


def topic_pub(session: GraphSession, topic: str, type_name: str, values: dict[str, Any], *,
              rate_hz: float, times: int | None, wait_matching: int, max_wait_s: float | None,
              keep_alive_s: float, qos: Any, on_publish: Any) -> int:  # fmt: skip
    """Publish ``values`` as a ``type_name`` on ``topic`` as ``ros2 topic pub`` does: after
    ``wait_matching`` subscriptions matched (up to ``max_wait_s``), ``times`` messages (None:
    until Ctrl-C) at ``rate_hz``; ``now``/``auto`` stamps are filled at each publish (this
    node's clock). ``on_publish(k, msg)`` after each; returns the number published."""
    import math
    import time

    from vsr_evolution_pkg.graph.tools import check_graph_name, fill, message_class

    check_graph_name(topic, "topic")
    cls = message_class(type_name)
    fill(cls(), values, "message", session.node.get_clock().now().to_msg())  # bad fields: now
    publisher = session.node.create_publisher(cls, topic, qos)
    try:
        wait = math.inf if max_wait_s is None else max_wait_s
        if wait_matching and not session.spin_for(
            wait, lambda: publisher.get_subscription_count() >= wait_matching
        ):
            raise VsrInputError(
                f"{publisher.get_subscription_count()} of {wait_matching} "
                f"subscription(s) of {topic!r} matched within {wait:g} s"
            )
        sent, due = 0, time.monotonic()
        while times is None or sent < times:
            session.spin_for(max(0.0, due - time.monotonic()))
            msg = fill(cls(), values, "message", session.node.get_clock().now().to_msg())
            publisher.publish(msg)
            sent += 1
            on_publish(sent, msg)
            due += 1.0 / rate_hz
        session.spin_for(keep_alive_s)  # let the last one be delivered before the writer goes
    finally:
        session.node.destroy_publisher(publisher)
    return sent


# -- actions, lifecycle nodes, packages ----------------------------------------------------------


def action_info(session: GraphSession, action: str) -> dict[str, list[tuple[str, list[str]]]]:
    """The nodes that serve and that use ``action`` (``ros2 action info``), with its types."""
    from rclpy.action import (
        get_action_client_names_and_types_by_node,
        get_action_server_names_and_types_by_node,
    )

    found: dict[str, list[tuple[str, list[str]]]] = {"clients": [], "servers": []}
    for node, ns in session.node.get_node_names_and_namespaces():
        full = f"{ns.rstrip('/')}/{node}"
        for side, call in (("clients", get_action_client_names_and_types_by_node),
                           ("servers", get_action_server_names_and_types_by_node)):  # fmt: skip
            for name, types in call(session.node, node, ns):
                if name == action:
                    found[side].append((full, list(types)))
    return {side: sorted(v) for side, v in found.items()}


def format_action_info(action: str, info: dict[str, list[tuple[str, list[str]]]],
                       show_types: bool) -> str:  # fmt: skip
    """``ros2 action info [-t]``'s text."""
    lines = [f"Action: {action}"]
    for side, title in (("clients", "Action clients"), ("servers", "Action servers")):
        lines.append(f"{title}: {len(info[side])}")
        lines += [f"    {node}" + (f" [{', '.join(types)}]" if show_types else "")
                  for node, types in info[side]]  # fmt: skip
    return "\n".join(lines)


def lifecycle_nodes(session: GraphSession) -> list[str]:
    """The nodes that have a lifecycle (a ``<node>/get_state`` service of that type)."""
    services = dict(session.node.get_service_names_and_types())
    return [n for n in node_names(session)
            if "lifecycle_msgs/srv/GetState" in services.get(f"{n}/get_state", [])]  # fmt: skip


#: The lifecycle services :func:`lifecycle_call` calls, with their types.
LIFECYCLE_SERVICES = {
    "get_state": "lifecycle_msgs/srv/GetState",
    "change_state": "lifecycle_msgs/srv/ChangeState",
    "get_available_transitions": "lifecycle_msgs/srv/GetAvailableTransitions",
}


def find_lifecycle_node(session: GraphSession, node: str, timeout_s: float) -> None:
    """Wait for lifecycle node ``node`` on the graph; a clear error when it does not come."""
    check_node_name(node)
    # wait for the node itself, then for the graph to settle (its services come with it): a
    # node without a lifecycle is then said to be one at once, not after the whole timeout,
    # which on a loaded machine could also pass before the node was seen at all
    if not session.discover(min(timeout_s, 1.0), lambda: node in node_names(session),
                            timeout_s=timeout_s):  # fmt: skip
        raise VsrInputError(f"Node not found: no lifecycle node {node!r} within {timeout_s:g} s "
                            "(see: vsr ros lifecycle nodes)")  # fmt: skip
    if node not in lifecycle_nodes(session):  # there, without a lifecycle: say so
        raise VsrInputError(f"{node!r} is not a lifecycle node (it offers no {node}/get_state "
                            "service; see: vsr ros lifecycle nodes)")  # fmt: skip


def lifecycle_call(session: GraphSession, node: str, service: str, timeout_s: float,
                   **fields: Any) -> Any:  # fmt: skip
    """Call lifecycle service ``service`` (:data:`LIFECYCLE_SERVICES`) of ``node``, found with
    :func:`find_lifecycle_node`; its answer, or a clear error.

    The clients of all the node's lifecycle services are made at the first call and kept in
    the session: a server drops the answer to a reader it has not matched yet (seen under CI
    load), so ``set``'s change_state must not be the first request of a brand-new client. The
    read-only ones are asked again (:meth:`GraphSession.call_services`); once one of them
    answered, the server has most likely matched the change_state client made beside it.
    """
    from vsr_evolution_pkg.graph.tools import fill, service_class

    clients = {name: session.client(service_class(kind), f"{node}/{name}")
               for name, kind in LIFECYCLE_SERVICES.items()}  # fmt: skip
    client = clients[service]
    full = f"{node}/{service}"
    if not session.spin_for(timeout_s, client.service_is_ready):
        raise VsrInputError(f"service {full!r} not available within {timeout_s:g} s")
    request = fill(client.srv_type.Request(), fields)
    (answer,) = session.call_services([client], timeout_s, requests=[request])
    if answer is None:
        raise VsrInputError(f"{full} did not answer within {timeout_s:g} s")
    return answer


def packages() -> dict[str, str]:
    """Every package of the ament index, with its prefix (``ros2 pkg list|prefix``)."""
    from ament_index_python import get_packages_with_prefixes

    return dict(sorted(get_packages_with_prefixes().items()))


def executables(package: str | None = None) -> list[tuple[str, str]]:
    """(package, executable) pairs that ``vsr ros run`` can start (``ros2 pkg executables``):
    the executable files in ``<prefix>/lib/<package>/``."""
    import os

    every = packages()
    if package is not None and package not in every:
        raise VsrInputError(f"Package not found: {package!r} (see: vsr ros pkg list)")
    found = []
    for name, prefix in every.items():
        if package not in (None, name):
            continue
        lib = Path(prefix) / "lib" / name
        if lib.is_dir():
            found += [(name, f.name) for f in sorted(lib.iterdir())
                      if f.is_file() and os.access(f, os.X_OK)]  # fmt: skip
    return found
