"""Node parameters that mean what they say: declared with a description, a range and read-only.

A node lists its parameters as :class:`NodeParam` rows and calls :func:`declare_params`: each is
declared with a ``ParameterDescriptor`` (description, ``FloatingPointRange``/``IntegerRange``,
``read_only``), so ``vsr ros param describe``-style introspection shows them, and a set
(``vsr ros param set``, ``ros2 param set``) is checked before it happens: a read-only parameter is
refused by rclpy, a value of the wrong type or out of range by :func:`check_value` with the
reason, and a parameter that may change only between episodes is refused while one runs.
A parameter keeps its declared type (statically typed, as rclpy declares by default): an integer
given for a float (``param set duration 30``, ``duration: 30`` in a parameter file or ``-p
duration:=30``) is converted to a double before rclpy checks it, an integral float for an integer
(``marker_every: 2.0``) to an integer; any other type is refused by rclpy (``Wrong parameter
type, expected …``). Why convert rather than refuse: ros2cli and YAML read ``30`` as an integer,
and refusing it for a double is a classic annoyance. Why here: the simulator node and the
controller nodes share it, and ``vsr_sim_pkg`` is the bottom of the package stack.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.typed_values import describe_allowed, is_allowed

__all__ = [
    "NodeParam",
    "check_value",
    "declare_params",
    "file_parameters",
    "start_up_names",
    "warn_unknown_start_up",
]


@dataclass(frozen=True)
class NodeParam:
    """One parameter: name, default (its type is the parameter's), meaning and limits.

    ``minimum``/``maximum`` bound numbers (inclusive); ``choices`` lists allowed strings;
    ``read_only`` parameters fix what the node is built from (change them by restarting it);
    ``idle_only`` ones may change between episodes, not during one.
    """

    name: str
    default: Any
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False
    idle_only: bool = False

    def allowed(self) -> str:
        return describe_allowed(type(self.default), self.minimum, self.maximum,
                                choices=self.choices)  # fmt: skip


def check_value(param: NodeParam, value: Any) -> str | None:
    """Why ``value`` is not allowed for ``param`` (None: it is)."""
    if is_allowed(type(param.default), value, param.minimum, param.maximum,
                  choices=param.choices):  # fmt: skip
        return None
    return f"{param.name} = {value!r} is not allowed: {param.allowed()}"


def _descriptor(param: NodeParam) -> Any:
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    text = f"{param.description} ({param.allowed()}"
    text += (
        "; read-only: restart the node to change it)"
        if param.read_only
        else ("; between episodes only)" if param.idle_only else ")")
    )
    descriptor = ParameterDescriptor(description=text, read_only=param.read_only)
    kind = type(param.default)
    lo, hi = param.minimum, param.maximum
    if kind is float and (lo is not None or hi is not None):
        descriptor.floating_point_range = [
            FloatingPointRange(
                from_value=-1e300 if lo is None else float(lo),
                to_value=1e300 if hi is None else float(hi),
                step=0.0,
            )
        ]
    elif kind is int and (lo is not None or hi is not None):
        descriptor.integer_range = [
            IntegerRange(
                from_value=-(2**63) if lo is None else int(lo),
                to_value=2**63 - 1 if hi is None else int(hi),
                step=1,
            )
        ]
    # Not dynamic_typing: with it rclpy stores whatever type comes (``duration 3`` became an
    # integer while ``describe`` still said double); :func:`_converted` brings 3 to 3.0 instead.
    return descriptor


def _converted(param: NodeParam | None, given: Any) -> Any:
    """``given`` (an rclpy ``Parameter``) in ``param``'s declared type where the value is the
    same number in it (3 for a float: 3.0; 2.0 for an integer: 2); otherwise as it is (rclpy
    then refuses a wrong type with its reason)."""
    from rclpy.parameter import Parameter

    if param is None:
        return given
    kind, value = type(param.default), given.value
    if kind is float and given.type_ == Parameter.Type.INTEGER:
        return Parameter(given.name, Parameter.Type.DOUBLE, float(value))
    if (kind is int and given.type_ == Parameter.Type.DOUBLE and math.isfinite(value)
            and float(value).is_integer()):  # fmt: skip
        return Parameter(given.name, Parameter.Type.INTEGER, int(value))
    return given


def _start_up_value(node: Any, param: NodeParam) -> Any:
    """The value given for ``param`` at start-up (``-p``, a params file), converted by
    :func:`_converted`, or None if none was given.

    Start-up values bypass the pre-set callbacks, and rclpy offers no public way to read one
    before its parameter is declared; a declaration of any type (``dynamic_typing``) takes it
    as it came. So the parameter is first declared untyped, read and undeclared; the caller
    then declares it typed with the converted value and ``ignore_override``.
    """
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.parameter import Parameter

    probe = node.declare_parameter(param.name, None, ParameterDescriptor(dynamic_typing=True))
    node.undeclare_parameter(param.name)
    if probe.type_ == Parameter.Type.NOT_SET:
        return None
    return _converted(param, probe)


def declare_params(
    node: Any, params: Sequence[NodeParam], running: Callable[[], bool] = lambda: False
) -> dict[str, Any]:
    """Declare ``params`` on ``node`` (typed), convert numbers and refuse bad sets; return the
    start-up values (checked).

    A value given at start-up (``-p``, a params file) that is not allowed raises
    :class:`~vsr_sim_pkg.errors.VsrInputError` naming it; ``running()`` says whether an episode
    runs (then ``idle_only`` sets are refused). A parameter given at start-up that no node of
    the process has is warned about once they are all built (:func:`warn_unknown_start_up`).
    """
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.parameter import Parameter

    table = {p.name: p for p in params}
    values = {}
    for p in params:
        given = _start_up_value(node, p)
        if given is not None and given.type_ != Parameter.Type.from_parameter_value(p.default):
            raise VsrInputError(f"{p.name} = {given.value!r} is not allowed: {p.allowed()}")
        value = p.default if given is None else given.value
        try:
            values[p.name] = node.declare_parameter(
                p.name, value, _descriptor(p), ignore_override=True
            ).value
        except InvalidParameterValueException:  # out of the descriptor's range
            raise VsrInputError(f"{p.name} = {value!r} is not allowed: {p.allowed()}") from None
        reason = check_value(p, values[p.name])
        if reason is not None:
            raise VsrInputError(reason)

    def on_set(changes: list[Any]) -> Any:
        for change in changes:
            p = table.get(change.name)
            if p is None:
                continue
            reason = check_value(p, change.value)
            if reason is None and p.idle_only and running():
                reason = f"{p.name} cannot change while an episode runs (reset first)"
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def pre_set(changes: list[Any]) -> list[Any]:
        return [_converted(table.get(change.name), change) for change in changes]

    node.add_pre_set_parameters_callback(pre_set)
    node.add_on_set_parameters_callback(on_set)
    return values


def file_parameters(document: Any, node: str, path: str, use_wildcard: bool = True
                    ) -> dict[str, Any]:  # fmt: skip
    """The parameters a YAML parameter file gives ``node`` (as ``ros2 param load`` and
    ``--params-file`` read it): the ``/**`` section (unless ``use_wildcard`` is False), then
    the node's own by its full name, its name with ``/**/`` or without namespace; flattened to
    dotted names."""
    if not isinstance(document, dict):
        raise VsrInputError(f"{path}: a parameter file is a mapping of node names, got "
                            f"{type(document).__name__}")  # fmt: skip
    _, _, base = node.rpartition("/")
    keys = (["/**"] if use_wildcard else []) + [node, node.lstrip("/"), f"/**/{base}", base]
    found: dict[str, Any] = {}
    matched = False
    for key in dict.fromkeys(keys):
        section = document.get(key)
        if section is None:
            continue
        matched = True
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise VsrInputError(f"{path}: section {key!r} has no ros__parameters mapping")
        found.update(_flatten(params))
    if not matched:
        raise VsrInputError(f"{path}: no section for node {node!r} (expected one of "
                            f"{', '.join(repr(k) for k in dict.fromkeys(keys))})")  # fmt: skip
    return found


def _flatten(params: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def start_up_names(argv: Sequence[str], nodes: Sequence[str]) -> list[str]:
    """The parameters given to any of ``nodes`` (fully qualified names) at start-up by
    ``argv``'s ``--ros-args`` sections: each ``-p``/``--param NAME:=VALUE`` and the names of
    every ``--params-file`` section that is one of the nodes' (:func:`file_parameters`); each
    file read once. A file that cannot be read or has no section for a node gives none for it
    (rcl reports what it cannot read)."""
    from vsr_sim_pkg.files import load_yaml

    names: list[str] = []
    inside = False
    tokens = list(argv)
    for i, token in enumerate(tokens):
        if token == "--ros-args":
            inside = True
        elif token == "--":
            inside = False
        elif inside and i + 1 < len(tokens):
            given = tokens[i + 1]
            if token in ("-p", "--param") and ":=" in given:
                names.append(given.split(":=", 1)[0])
            elif token == "--params-file":
                try:
                    document = load_yaml(given, "parameter file")
                except (OSError, VsrInputError):
                    continue
                for node in nodes:
                    with contextlib.suppress(VsrInputError):
                        names += list(file_parameters(document, node, given))
    return list(dict.fromkeys(names))


#: The parameters rclpy declares on every node itself.
_RCLPY_OWN = ("use_sim_time", "start_type_description_service")


def warn_unknown_start_up(nodes: Sequence[Any], argv: Sequence[str] | None = None) -> list[str]:
    """Warn (the first node's logger) about each parameter given at start-up (in ``argv``,
    default the process's: :func:`start_up_names`, for any of ``nodes``) that none of the
    process's ``nodes`` has declared, with the closest declared name; return them. rclpy ignores
    such a parameter silently, so ``-p duration_s:=5`` for ``duration`` ran the default episode
    unnoticed. The nodes of one process share its command line (``with_sim``, a voxel host):
    a parameter is known if any of them has it."""
    import difflib

    argv = sys.argv if argv is None else argv
    known = list(dict.fromkeys(n for node in nodes for n in node.list_parameters([], 0).names
                               if n not in _RCLPY_OWN))  # fmt: skip
    given = start_up_names(argv, [node.get_fully_qualified_name() for node in nodes])
    unknown = [n for n in given if n not in (*known, *_RCLPY_OWN)]
    if unknown:

        def named(name: str) -> str:  # the likely typo's parameter, where one is close
            close = difflib.get_close_matches(name, known, n=1)
            return f"{name} (did you mean {close[0]}?)" if close else name

        whose = "this node's" if len(nodes) == 1 else "this process's nodes'"
        nodes[0].get_logger().warning(
            f"unknown parameter{'s' * (len(unknown) > 1)} {', '.join(map(named, unknown))} given "
            f"at start-up, ignored: {whose} parameters are {', '.join(known)}"
        )
    return unknown
