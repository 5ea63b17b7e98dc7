"""``vsr ros``: ROS 2 tooling for installs without ros2cli (PyPI has no ``ros2``).

``vsr ros run PKG EXE [ARGS…]`` resolves like ``ros2 run`` (ament index:
``<prefix>/lib/<PKG>/<EXE>``) and execs it; ``vsr ros launch`` runs a YAML launch file. The
``node``, ``topic``, ``service``, ``action``, ``param`` and ``interface`` verbs take ros2cli's
flags and print ros2cli's formats (:mod:`vsr_evolution_pkg.graph.introspection`,
:mod:`vsr_evolution_pkg.graph.tools`), each with ``--json`` for scripts. Without ros2's daemon
every verb waits for discovery itself: ``--spin-time`` (default 1 s; none on the verbs that
wait for one node's services or one topic's endpoints anyway), then until the graph has not
changed for half a second. A bad name, an absent node or topic, a wrong type: one line on
stderr (ros2cli's wording where it has one) and exit 2.
"""

from __future__ import annotations

import argparse

from vsr_evolution_pkg.cli.common import (
    add_json_argument,
    non_negative_float,
    positive_float,
    positive_int,
    print_json,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "ros", help="ROS 2 tooling without ros2cli: run, node/topic/service/param tools",
        description="ROS 2 tooling over rclpy's graph API, for installs without ros2cli.",
    )  # fmt: skip
    sub = parser.add_subparsers(dest="ros_command", metavar="SUBCOMMAND", title="subcommands")
    run_p = sub.add_parser("run", help="run PKG EXE like ros2 run")
    run_p.add_argument("package", metavar="PKG")
    run_p.add_argument("executable", metavar="EXE")
    run_p.add_argument("rest", nargs=argparse.REMAINDER, metavar="ARGS")
    run_p.set_defaults(func=_run)
    launch_p = sub.add_parser(
        "launch", help="run a YAML launch file like ros2 launch",
        description="Run a ROS 2 YAML launch file (FILE, or PKG FILE from share/PKG/launch/) "
        "like ros2 launch: arg, node (pkg, exec, name, namespace, param / from, remap, args, "
        "on_exit: shutdown), group, push_ros_namespace; $(var), $(env), $(find-pkg-share). "
        "Output lines carry the node's name; Ctrl-C stops every process within 5 s.",
        epilog="example: vsr ros launch vsr_evolution_pkg centralized_episode.launch.yaml "
        "duration:=10",
    )  # fmt: skip
    launch_p.add_argument("target", nargs="+", metavar="FILE | PKG FILE",
                          help="the launch file, then name:=value launch arguments")  # fmt: skip
    launch_p.add_argument("--show-args", action="store_true",
                          help="print the arguments with their defaults and exit")  # fmt: skip
    launch_p.set_defaults(func=_launch)
    for group in ("node", "topic", "service", "action", "param", "interface", "lifecycle", "pkg"):
        g = sub.add_parser(group, help=f"{group} introspection, as ros2 {group}")
        gs = g.add_subparsers(dest=f"{group}_command", metavar="SUBCOMMAND")
        _GROUPS[group](gs)
        g.set_defaults(func=_missing, group=group, verbs=tuple(gs.choices))
    parser.set_defaults(func=_missing, group="ros", verbs=tuple(sub.choices))


def _verb(gs: argparse._SubParsersAction, name: str, text: str, func: object,
          description: str = "", **defaults: object) -> argparse.ArgumentParser:  # fmt: skip
    p = gs.add_parser(name, help=text, description=description or text[0].upper() + text[1:] + ".")
    p.set_defaults(func=func, **defaults)
    return p


def _list_verb(gs: argparse._SubParsersAction, what: str) -> None:
    p = _verb(gs, "list", f"the {what}s of the graph", _list, what=what,
              description=f"Print the {what}s of the graph (this ROS_DOMAIN_ID), one per line, "
              "after waiting for discovery: at least --spin-time, then until the graph has not "
              "changed for half a second (there is no ros2 daemon to ask).")  # fmt: skip
    if what != "node":
        p.add_argument("-t", "--show-types", action="store_true", help="add the types")
    p.add_argument(
        "-c",
        "--count-" + ("nodes" if what == "node" else f"{what}s"),
        dest="count",
        action="store_true",
        help=f"print only the number of {what}s",
    )
    hidden = "-a" if what == "node" else f"--include-hidden-{what}s"
    p.add_argument(
        *([hidden, "--all"] if what == "node" else [hidden]),
        dest="include_hidden",
        action="store_true",
        help=f"also the hidden {what}s (a name part with _)",
    )
    _spin_time(p)
    add_json_argument(p)


def _spin_time(p: argparse.ArgumentParser, default: float = 1.0) -> None:
    p.add_argument("--spin-time", "--wait", dest="spin_time", type=positive_float,
                   default=default, metavar="SECONDS",
                   help="discovery: spin at least this long, then until the graph is unchanged "
                   "for 0.5 s (at most 10 s more); default: %(default)s s")  # fmt: skip


def _first_spin_time(p: argparse.ArgumentParser) -> None:
    """``--spin-time`` for a verb that waits for what it needs by itself (a node's services, a
    publisher, subscriptions): an extra discovery wait first, none unless asked for (a default
    of 1 s would only slow every call down)."""
    p.add_argument("--spin-time", "--wait", dest="spin_time", type=positive_float,
                   default=None, metavar="SECONDS",
                   help="discovery first: spin at least this long, then until the graph is "
                   "unchanged for 0.5 s (at most 10 s more); default: no such wait, only the "
                   "verb's own for what it needs")  # fmt: skip


def _timeout(p: argparse.ArgumentParser, what: str, default: float = 10.0) -> None:
    p.add_argument("--timeout", type=positive_float, default=default, metavar="SECONDS",
                   help=f"{what} (default: %(default)s s)")  # fmt: skip


def _node_verbs(gs: argparse._SubParsersAction) -> None:
    _list_verb(gs, "node")
    info = _verb(gs, "info", "a node's subscribers, publishers, services and actions", _node_info,
                 description="Print NODE's endpoints in ros2 node info's sections: Subscribers, "
                 "Publishers, Service Servers, Service Clients, Action Servers, Action Clients "
                 "(name: types).")  # fmt: skip
    info.add_argument("node", metavar="NODE", help="fully qualified, e.g. /vsr/sim_node")
    info.add_argument("--include-hidden", action="store_true",
                      help="also hidden topics, services and actions")  # fmt: skip
    _spin_time(info)
    add_json_argument(info)


def _topic_verbs(gs: argparse._SubParsersAction) -> None:
    _list_verb(gs, "topic")
    info = _verb(
        gs,
        "info",
        "a topic's type and publisher/subscription counts",
        _topic_info,
        description="Print TOPIC's type and its publisher and subscription counts; with "
        "-v each endpoint (node, type hash, GID, QoS), as ros2 topic info does.",
    )
    info.add_argument("topic", metavar="TOPIC")
    info.add_argument("-v", "--verbose", action="store_true",
                      help="each publisher's and subscription's node and QoS")  # fmt: skip
    _spin_time(info)
    add_json_argument(info)
    _type_verb(gs, "topic", _topic_type)
    _find_verb(gs, "topic", "msg")
    echo = _verb(gs, "echo", "print the messages of a topic", _echo,
                 description="Print the messages of TOPIC (its type is found on the graph; the "
                 "subscription matches the publishers' QoS) as ros2 topic echo does: one YAML "
                 "document per message, ended by ---; arrays and strings are cut at "
                 "--truncate-length unless --full-length. Runs until Ctrl-C, --once or --count "
                 "messages (one JSON object per line with --json).")  # fmt: skip
    echo.add_argument("topic", metavar="TOPIC")
    echo.add_argument("message_type", nargs="?", metavar="MESSAGE_TYPE",
                      help="ignored when the graph has the topic; checked against it")  # fmt: skip
    stop = echo.add_mutually_exclusive_group()
    stop.add_argument("--once", action="store_true", help="print one message and exit")
    stop.add_argument("--count", type=positive_int, default=None, metavar="N",
                      help="print N messages and exit")  # fmt: skip
    echo.add_argument("--field", metavar="FIELD", help="print only this field (a.b.c)")
    echo.add_argument("--full-length", "-f", action="store_true", help="never cut arrays/strings")
    echo.add_argument(
        "--truncate-length",
        "-l",
        type=positive_int,
        default=128,
        metavar="N",
        help="cut arrays and strings after N elements (default: %(default)s)",
    )
    echo.add_argument("--flow-style", action="store_true", help="YAML flow style")
    _first_spin_time(echo)
    echo.add_argument("--timeout", type=positive_float, default=None, metavar="SECONDS",
                      help="give up after this long (default: wait for the messages as long as "
                      "it takes, as ros2 does; a topic without publisher is an error after 10 s "
                      "unless MESSAGE_TYPE is given)")  # fmt: skip
    add_json_argument(echo)
    for name, text, window in (("hz", "message rate of a topic", 10000),
                               ("bw", "bandwidth of a topic", 100)):  # fmt: skip
        m = _verb(gs, name, text, _monitor, verb=name,
                  description=f"Print the {'receiving rate' if name == 'hz' else 'bandwidth'} "
                  f"of TOPIC once a second, as ros2 topic {name} does, over the last WINDOW "
                  "messages (received raw, nothing deserialised; times are the arrival's "
                  "wall time, ros2's --wall-time). Runs until Ctrl-C or --duration; --json: one "
                  "summary object at the end.")  # fmt: skip
        m.add_argument("topic", metavar="TOPIC")
        m.add_argument("-w", "--window", type=positive_int, default=window, metavar="WINDOW",
                       help="messages to compute over (default: %(default)s)")  # fmt: skip
        m.add_argument("--wall-time", action="store_true",
                       help="accepted for ros2 compatibility (always wall time)")  # fmt: skip
        m.add_argument("--duration", type=positive_float, default=None, metavar="SECONDS",
                       help="stop after this long (default: Ctrl-C)")  # fmt: skip
        _timeout(m, "wait this long for a publisher")
        _first_spin_time(m)
        add_json_argument(m)
    pub = _verb(gs, "pub", "publish a message on a topic", _pub,
                description="Publish VALUES (YAML, e.g. \"{data: 0.5}\"; {header: auto} and "
                "{stamp: now} fill stamps) as MESSAGE_TYPE on TOPIC, as ros2 topic pub does: at "
                "--rate Hz until Ctrl-C, or --once / --times N messages (then it first waits for "
                "a matching subscription).",
                epilog="example: vsr ros topic pub --once /vsr/events std_msgs/msg/String "
                "\"{data: hello}\"")  # fmt: skip
    pub.add_argument("topic", metavar="TOPIC")
    pub.add_argument("message_type", metavar="MESSAGE_TYPE", help="e.g. std_msgs/msg/String")
    pub.add_argument("values", nargs="?", default="{}", metavar="VALUES",
                     help="the message's fields (YAML; default: {})")  # fmt: skip
    pub.add_argument("-r", "--rate", type=positive_float, default=1.0, metavar="N",
                     help="publishing rate in Hz (default: %(default)s)")  # fmt: skip
    pub.add_argument("-p", "--print", dest="print_nth", type=int, default=1, metavar="N",
                     help="print every N-th message (0: none; default: %(default)s)")  # fmt: skip
    times = pub.add_mutually_exclusive_group()
    times.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    times.add_argument("-t", "--times", type=positive_int, default=None, metavar="N",
                       help="publish N messages and exit")  # fmt: skip
    pub.add_argument("-w", "--wait-matching-subscriptions", type=int, default=None, metavar="N",
                     help="wait for N matching subscriptions first (default: 1 with --once or "
                     "--times, else 0)")  # fmt: skip
    pub.add_argument(
        "--max-wait-time-secs",
        type=positive_float,
        default=None,
        metavar="S",
        help="give up waiting for subscriptions after S s (default: no limit)",
    )
    pub.add_argument(
        "--keep-alive",
        type=non_negative_float,
        default=0.1,
        metavar="S",
        help="keep the publisher S s after the last message (default: %(default)s)",
    )
    pub.add_argument("--qos-depth", type=positive_int, default=10, metavar="N")
    pub.add_argument("--qos-reliability", choices=("reliable", "best_effort"), default="reliable")
    pub.add_argument("--qos-durability", choices=("volatile", "transient_local"),
                     default="volatile")  # fmt: skip
    _first_spin_time(pub)


def _service_verbs(gs: argparse._SubParsersAction) -> None:
    _list_verb(gs, "service")
    _type_verb(gs, "service", _service_type)
    _find_verb(gs, "service", "srv")
    call = _verb(gs, "call", "call a service (any type) with a YAML request", _call,
                 description="Call service NAME, as ros2 service call does: its type is TYPE, "
                 "--type or the one its server offers; the request's fields come from REQUEST "
                 "(YAML or JSON, e.g. \"{criterion: weight, rate: 0.5}\"; empty: defaults).",
                 epilog="example: vsr ros service call /vsr/prune vsr_interfaces/srv/Prune "
                 "\"{criterion: weight, rate: 0.5}\"")  # fmt: skip
    _typed_call_arguments(call, "request", "srv")
    _spin_time(call)
    _timeout(call, "for the server to appear and answer")
    add_json_argument(call)


def _type_verb(gs: argparse._SubParsersAction, what: str, func: object) -> None:
    kind = _verb(gs, "type", f"the {what}'s type", func)
    kind.add_argument("name", metavar=what.upper())
    _spin_time(kind)


def _find_verb(gs: argparse._SubParsersAction, what: str, kind: str) -> None:
    find = _verb(gs, "find", f"the {what}s of a type", _find, what=what,
                 description=f"Print the {what}s whose type is TYPE (pkg/{kind}/Type), one per "
                 "line, as ros2 " + what + " find does.")  # fmt: skip
    find.add_argument("type", metavar="TYPE")
    find.add_argument("-c", "--count", action="store_true", help="print only the number")
    _spin_time(find)


def _action_verbs(gs: argparse._SubParsersAction) -> None:
    _list_verb(gs, "action")
    _type_verb(gs, "action", _action_type)
    info = _verb(
        gs,
        "info",
        "an action's clients and servers",
        _action_info,
        description="Print the nodes that serve and use ACTION, as ros2 action info.",
    )
    info.add_argument("name", metavar="ACTION")
    info.add_argument("-t", "--show-types", action="store_true", help="add the types")
    _spin_time(info)
    add_json_argument(info)
    goal = _verb(gs, "send_goal", "send an action goal (any type), print feedback and result",
                 _send_goal,
                 description="Send a goal to action NAME, as ros2 action send_goal does: its "
                 "type is TYPE, --type or the one its server offers; the goal's fields come from "
                 "GOAL (YAML or JSON, e.g. \"{out: out/evo, gens: 5}\"; empty: defaults). Waits "
                 "for the result; Ctrl-C (or SIGTERM) cancels the goal and waits for the server to "
                 "confirm. Exit code 0 when the goal succeeded, 1 when it was rejected or "
                 "aborted, 130 (143 on SIGTERM) when interrupted, after the cancel.",
                 epilog="example: vsr ros action send_goal /vsr/evolve \"{out: out/evo, gens: 5}\" "
                 "--feedback")  # fmt: skip
    _typed_call_arguments(goal, "goal", "action")
    goal.add_argument("-f", "--feedback", action="store_true", help="print every feedback message")
    _spin_time(goal)
    _timeout(goal, "for the server to appear and answer the goal (the run itself may take as "
             "long as it takes)")  # fmt: skip
    add_json_argument(goal)


def _param_verbs(gs: argparse._SubParsersAction) -> None:
    verbs = (("list", "the parameters of a node", _param),
             ("get", "parameter values of a node", _param),
             ("set", "set a parameter of a node (the value is YAML)", _param),
             ("describe", "type, description and constraints of parameters", _param_describe),
             ("dump", "a node's parameters as a parameter file (YAML on stdout)", _param_dump),
             ("load", "set a node's parameters from a parameter file", _param_load))  # fmt: skip
    for verb, text, func in verbs:
        q = _verb(gs, verb, text, func, verb=verb)
        q.add_argument("node", metavar="NODE", help="fully qualified, e.g. /vsr/sim_node")
        if verb in ("get", "describe"):
            q.add_argument("names", nargs="+", metavar="NAME")
        elif verb == "set":
            q.add_argument("name", metavar="NAME")
            q.add_argument("value", metavar="VALUE",
                           help="YAML, as ros2 param set: 0.5, true, weight, '[1, 2]'")  # fmt: skip
        elif verb == "load":
            q.add_argument("file", metavar="FILE", help="a parameter file (ros__parameters YAML)")
            q.add_argument("--no-use-wildcard", action="store_true",
                           help="ignore the file's /** section")  # fmt: skip
        elif verb == "list":
            q.add_argument("--param-type", action="store_true", help="add each one's type")
        _timeout(q, "for the node's parameter services")
        _first_spin_time(q)
        if verb != "dump":
            add_json_argument(q)


def _interface_verbs(gs: argparse._SubParsersAction) -> None:
    lst = _verb(
        gs,
        "list",
        "the installed messages, services and actions",
        _interface_list,
        description="Print the interfaces installed in the ament index (this venv and "
        "AMENT_PREFIX_PATH): Messages, Services, Actions, as ros2 interface list does.",
    )
    for flag, kind in (("-m", "msg"), ("-s", "srv"), ("-a", "action")):
        long = {"msg": "--only-msgs", "srv": "--only-srvs", "action": "--only-actions"}[kind]
        lst.add_argument(flag, long, dest="kinds", action="append_const", const=kind,
                         help=f"only the {kind} interfaces")  # fmt: skip
    add_json_argument(lst)
    show = _verb(gs, "show", "the definition of an interface", _interface_show,
                 description="Print the definition of TYPE (pkg/msg/T, pkg/srv/T, pkg/action/T "
                 "or pkg/T) as ros2 interface show does: as written, each field of a message "
                 "type followed by that type's fields indented by a tab.")  # fmt: skip
    show.add_argument("type", metavar="TYPE", help="e.g. vsr_interfaces/msg/VoxelSensors")
    comments = show.add_mutually_exclusive_group()
    comments.add_argument("--all-comments", action="store_const", dest="comments", const="all",
                          help="keep the nested types' comments too")  # fmt: skip
    comments.add_argument("--no-comments", action="store_const", dest="comments", const="none",
                          help="no comments at all")  # fmt: skip
    packages = _verb(gs, "packages", "the packages that have interfaces", _interface_packages)
    add_json_argument(packages)
    package = _verb(gs, "package", "the interfaces of a package", _interface_packages)
    package.add_argument("package", metavar="PACKAGE")
    add_json_argument(package)


def _lifecycle_verbs(gs: argparse._SubParsersAction) -> None:
    nodes = _verb(gs, "nodes", "the nodes that have a lifecycle", _lifecycle, verb="nodes")
    _spin_time(nodes)
    for verb, text in (("get", "a lifecycle node's state"),
                       ("list", "the transitions a lifecycle node can take now"),
                       ("set", "trigger a transition of a lifecycle node")):  # fmt: skip
        q = _verb(gs, verb, text, _lifecycle, verb=verb)
        q.add_argument("node", metavar="NODE", help="fully qualified, e.g. /vsr/sim_node")
        if verb == "set":
            q.add_argument("transition", metavar="TRANSITION",
                           help="a label (configure, activate, deactivate, cleanup, shutdown) "
                           "or its id")  # fmt: skip
        _timeout(q, "for the node and its answer")
        _first_spin_time(q)
        add_json_argument(q)


def _pkg_verbs(gs: argparse._SubParsersAction) -> None:
    _verb(gs, "list", "the packages of the ament index", _pkg, verb="list")
    prefix = _verb(gs, "prefix", "the install prefix of a package", _pkg, verb="prefix")
    prefix.add_argument("package", metavar="PACKAGE")
    exes = _verb(gs, "executables", "the executables vsr ros run can start", _pkg,
                 verb="executables")  # fmt: skip
    exes.add_argument("package", metavar="PACKAGE", nargs="?")


_GROUPS = {
    "node": _node_verbs,
    "topic": _topic_verbs,
    "service": _service_verbs,
    "action": _action_verbs,
    "param": _param_verbs,
    "interface": _interface_verbs,
    "lifecycle": _lifecycle_verbs,
    "pkg": _pkg_verbs,
}


def _typed_call_arguments(p: argparse.ArgumentParser, field: str, kind: str) -> None:
    """NAME, then ros2's optional TYPE and the YAML of the ``field`` (request, goal), and
    ``--type PKG/kind/TYPE``."""
    p.add_argument("name", metavar="NAME")
    p.add_argument("typed", nargs="*", metavar=f"[TYPE] {field.upper()}",
                   help=f"the {'service' if kind == 'srv' else 'action'} type as ros2 gives it "
                   f"(pkg/{kind}/Type; default: the one on the graph), then the {field}'s "
                   "fields (YAML; default: {})")  # fmt: skip
    p.add_argument("--type", default=None, metavar=f"PKG/{kind}/TYPE",
                   help="the type (another way to give it)")  # fmt: skip
    p.set_defaults(field=field, kind=kind)


def _type_and_fields(args: argparse.Namespace) -> tuple[str | None, dict]:
    """The TYPE (None: find it on the graph) and the fields of ``args.typed``."""
    import re

    from vsr_sim_pkg.errors import VsrInputError

    rest = list(args.typed)
    kind = args.type
    pattern = rf"^[A-Za-z]\w*/({args.kind}/)?[A-Za-z]\w*$"
    if rest and re.match(pattern, rest[0]) and kind is None:
        kind = rest.pop(0)
    if len(rest) > 1:
        raise VsrInputError(f"expected NAME [TYPE] [{args.field.upper()}], got extra "
                            f"{' '.join(repr(r) for r in rest[1:])}")  # fmt: skip
    return kind, _yaml_fields(rest[0] if rest else "{}", args.field)


def _yaml_fields(text: str, field: str) -> dict:
    """The fields of a request or goal given as YAML (a clear error if it is not YAML)."""
    import yaml

    from vsr_sim_pkg.errors import VsrInputError

    try:
        return yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise VsrInputError(f"{field.upper()} {text!r} is not YAML: {exc}") from None


def run(args: argparse.Namespace) -> int:
    """Dispatch ``vsr ros …`` (each subcommand sets its own ``func``)."""
    return args.func(args) if args.func is not run else _missing(args)


def _missing(args: argparse.Namespace) -> int:
    from vsr_sim_pkg.errors import VsrInputError

    where = "vsr ros" if args.group == "ros" else f"vsr ros {args.group}"
    raise VsrInputError(
        f"'{args.group}' needs a subcommand: {', '.join(args.verbs)} (see: {where} --help)"
    )


def _ament_environment() -> dict[str, str]:
    """This environment with the venv on AMENT_PREFIX_PATH (where the nodes are indexed)."""
    import os
    import sys

    env = dict(os.environ)
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([*prefixes, sys.prefix])
    return env


def _run(args: argparse.Namespace) -> int:
    import os

    from vsr_evolution_pkg.graph.episode import resolve_node

    env = _ament_environment()
    argv = resolve_node(args.package, args.executable) + list(args.rest)
    os.execvpe(argv[0], argv, env)
    return 0  # not reached


def _launch(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vsr_evolution_pkg.graph.launch import launch, parse_assignments, read_launch
    from vsr_sim_pkg.errors import VsrInputError

    items = list(args.target)
    path = Path(items.pop(0))
    if not path.is_file() and items and ":=" not in items[0]:
        from vsr_evolution_pkg.graph.launch import _share

        package, name = str(path), items.pop(0)
        path = Path(_share(package)) / "launch" / name
        if not path.is_file():
            raise VsrInputError(f"no launch file {name!r} in {package}'s share/launch")
    nodes, declared = read_launch(path, {} if args.show_args else parse_assignments(items))
    if args.show_args:
        print(launch_arguments_text(declared))
        return 0
    return launch(nodes, env=_ament_environment())


def launch_arguments_text(declared: dict[str, tuple[str | None, str]]) -> str:
    """``--show-args``'s listing, laid out as ``ros2 launch --show-args`` lays it out (a block
    per argument: its quoted name, its description, its default if it has one), so that
    whoever reads ros2's reads ours."""
    lines = ["Arguments (pass arguments as '<name>:=<value>'):"]
    for name, (default, text) in declared.items():
        lines += ["", f"    '{name}':", f"        {text or 'no description given'}"]
        if default is not None:
            lines.append(f"        (default: '{default}')")
    if not declared:
        lines += ["", "  No arguments."]
    return "\n".join(lines)


def _session(**kwargs: object) -> object:
    from vsr_evolution_pkg.graph.tools import GraphSession

    return GraphSession(**kwargs)


def _first_discovery(s: object, args: argparse.Namespace) -> None:
    """The discovery wait of :func:`_first_spin_time`'s ``--spin-time``, when one is given."""
    if getattr(args, "spin_time", None):
        s.discover(args.spin_time)


def _list(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import hidden, node_names

    with _session() as s:
        s.discover(args.spin_time)
        me = s.node.get_fully_qualified_name()
        if args.what == "node":
            items = [{"name": n} for n in node_names(s)]
        elif args.what == "topic":
            items = [{"name": n, "types": t} for n, t in sorted(s.node.get_topic_names_and_types())]
        elif args.what == "action":
            from rclpy.action import get_action_names_and_types

            items = [{"name": n, "types": t} for n, t in sorted(get_action_names_and_types(s.node))]
        else:
            items = [{"name": n, "types": t}
                     for n, t in sorted(s.node.get_service_names_and_types())
                     if not n.startswith(me + "/")]  # fmt: skip
    items = [i for i in items if args.include_hidden or not hidden(i["name"])]
    if args.json:
        print_json({args.what + "s": items})
    elif args.count:
        print(len(items))
    else:
        for item in items:
            show = getattr(args, "show_types", False)
            print(item["name"] + (f" [{', '.join(item['types'])}]" if show else ""))
    return 0


def _node_info(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import find_node, format_node_info, node_info
    from vsr_sim_pkg.errors import VsrInputError

    with _session() as s:
        if not find_node(s, args.node, args.spin_time):
            raise VsrInputError(f"Unable to find node '{args.node}' (see: vsr ros node list)")
        sections = node_info(s, args.node, args.include_hidden)
    if args.json:
        print_json({"node": args.node, **{k.lower().replace(" ", "_"): [
            {"name": n, "types": t} for n, t in v] for k, v in sections.items()}})  # fmt: skip
    else:
        print(format_node_info(args.node, sections))
    return 0


def _present(s: object, kind: str, name: str, spin_time: float) -> list[str]:
    """The types of topic or service ``name`` once it is on the graph (ros2cli's "Unknown
    topic" / "Unknown service" when it is not)."""
    from vsr_evolution_pkg.graph.tools import check_graph_name
    from vsr_sim_pkg.errors import VsrInputError

    check_graph_name(name, kind)
    every = (s.node.get_topic_names_and_types if kind == "topic"
             else s.node.get_service_names_and_types)  # fmt: skip
    if not s.discover(spin_time, lambda: name in dict(every())):
        raise VsrInputError(f"Unknown {kind} '{name}' (see: vsr ros {kind} list)")
    return list(dict(every())[name])


def _topic_info(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import endpoint_plain, format_topic_info, topic_info

    with _session() as s:
        _present(s, "topic", args.topic, args.spin_time)
        info = topic_info(s, args.topic, args.verbose)
    if args.json:
        for side in ("publishers", "subscriptions"):
            if side in info:
                info[side] = [endpoint_plain(e) for e in info[side]]
        print_json({"topic": args.topic, **info})
    else:
        print(format_topic_info(info))
    return 0


def _topic_type(args: argparse.Namespace) -> int:
    with _session() as s:
        print("\n".join(_present(s, "topic", args.name, args.spin_time)))
    return 0


def _service_type(args: argparse.Namespace) -> int:
    with _session() as s:
        print("\n".join(_present(s, "service", args.name, args.spin_time)))
    return 0


def _call(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.tools import fill, service_class, to_plain
    from vsr_sim_pkg.errors import VsrInputError

    kind, fields = _type_and_fields(args)
    with _session() as s:
        wait = max(args.timeout, args.spin_time)
        srv = service_class(kind or s.service_type(args.name, wait))
        request = fill(srv.Request(), fields)
        client = s.node.create_client(srv, args.name)

        def ready() -> bool:
            if kind is not None:  # the graph may know the service by another type
                s.check_type(args.name, "service", srv, kind)
            return client.service_is_ready()

        if not s.spin_for(wait, ready):
            raise VsrInputError(f"service {args.name!r} not available within {args.timeout:g} s")
        if not args.json:
            print(f"requester: making request: {request!r}\n", flush=True)
        future = client.call_async(request)
        if not s.spin_for(args.timeout, future.done):
            raise VsrInputError(f"service {args.name!r} did not answer within {args.timeout:g} s")
        answer = future.result()
    if args.json:
        print_json(to_plain(answer))
    else:
        print(f"response:\n{answer!r}\n")
    return 0


def _send_goal(args: argparse.Namespace) -> int:
    import json
    import math
    import sys

    from vsr_evolution_pkg.graph.introspection import message_yaml
    from vsr_evolution_pkg.graph.tools import GoalClient, action_class, fill, to_plain

    kind, fields = _type_and_fields(args)

    def show(what: str, message: object) -> None:
        plain = to_plain(message)
        if args.json:
            print(json.dumps({what: plain}), flush=True)
        else:
            print(f"{what.capitalize()}:\n" + _indented(message_yaml(plain), 4) + "\n", flush=True)

    with _session(signal_handlers=False) as s:  # Ctrl-C here cancels the goal, then waits
        wait = max(args.timeout, args.spin_time)
        if not args.json:
            print("Waiting for an action server to become available...", flush=True)
        action = action_class(kind or s.action_type(args.name, wait))
        goal = fill(action.Goal(), fields, "goal")
        if not args.json:
            print("Sending goal:\n" + _indented(message_yaml(to_plain(goal)), 5) + "\n",
                  flush=True)  # fmt: skip
        client = GoalClient(s, args.name, action)
        if kind is not None:  # a server of another type never gets ready: say so at once
            s.spin_for(wait, lambda: s.check_type(args.name, "action", action, kind)
                       or client.client.server_is_ready())  # fmt: skip
        on_feedback = (lambda m: show("feedback", m)) if args.feedback else (lambda _m: None)
        if not client.send(goal, wait, on_feedback):
            print("Goal was rejected.", flush=True)
            return 1
        if not args.json:
            goal_id = bytes(client.handle.goal_id.uuid).hex()
            print(f"Goal accepted with ID: {goal_id}\n", flush=True)
        interrupted: KeyboardInterrupt | None = None
        try:
            state, result = client.result(math.inf)
        except KeyboardInterrupt as exc:  # SIGTERM too (vsr_sim_pkg.processes.Terminated)
            interrupted = exc
            signal = "SIGTERM" if getattr(exc, "exit_code", 130) != 130 else "Ctrl-C"
            print(f"cancelling the goal ({signal}) …", file=sys.stderr, flush=True)
            client.cancel(args.timeout)
            state, result = client.result(math.inf)
    show("result", result)
    if not args.json:
        print(f"Goal finished with status: {state}", flush=True)
    if interrupted is not None:  # cancelled and reported: now exit 130/143 as every vsr command
        raise interrupted
    return 0 if state == "SUCCEEDED" else 1


def _indented(text: str, spaces: int) -> str:
    return "\n".join(" " * spaces + line for line in text.splitlines())


def _echo(args: argparse.Namespace) -> int:
    import json
    import math

    from vsr_evolution_pkg.graph import introspection as ins
    from vsr_evolution_pkg.graph.tools import echo

    count = 1 if args.once else args.count
    timeout = math.inf if args.timeout is None else args.timeout  # ros2: wait for messages

    def show(message: dict) -> None:
        if args.field:
            message = ins.field(message, args.field)
        if args.json:
            print(json.dumps(message), flush=True)
        else:
            cut = None if args.full_length else args.truncate_length
            print(ins.message_yaml(ins.truncated(message, cut), args.flow_style) + "\n---",
                  flush=True)  # fmt: skip

    with _session() as s:
        _first_discovery(s, args)
        got = echo(s, args.topic, count or math.inf, timeout, show, args.message_type)
    if count and got < count:
        from vsr_sim_pkg.errors import VsrInputError

        raise VsrInputError(f"got {got} of {count} messages on {args.topic!r} within "
                            f"{timeout:g} s")  # fmt: skip
    return 0


def _monitor(args: argparse.Namespace) -> int:
    import contextlib
    import math

    from vsr_evolution_pkg.graph.tools import TopicMonitor

    reported = [0]  # messages received at the last report

    def report() -> None:
        if args.json:
            return
        if reported[0] and monitor.received == reported[0]:  # as ros2: not the old rate again
            print("no new messages", flush=True)
            return
        reported[0] = monitor.received
        if args.verb == "hz" and (r := monitor.rate()):
            print(f"average rate: {r['rate_hz']:.3f}\n\tmin: {r['min_s']:.3f}s max: "
                  f"{r['max_s']:.3f}s std dev: {r['std_s']:.5f}s window: {r['window']}",
                  flush=True)  # fmt: skip
        elif args.verb == "bw" and (b := monitor.bandwidth()):
            print(f"{_bytes(b['bytes_per_s'], b['bytes_per_s'])}/s from {b['window']} messages"
                  f"\n\tMessage size mean: {_bytes(b['mean_bytes'], b['bytes_per_s'])} min: "
                  f"{_bytes(b['min_bytes'], b['bytes_per_s'])} max: "
                  f"{_bytes(b['max_bytes'], b['bytes_per_s'])}", flush=True)  # fmt: skip

    with _session() as s:
        _first_discovery(s, args)
        monitor = TopicMonitor(s, args.topic, args.window, args.timeout)
        if args.verb == "bw" and not args.json:
            print(f"Subscribed to [{args.topic}]", flush=True)
        with contextlib.suppress(KeyboardInterrupt):  # ros2 topic hz|bw end on Ctrl-C
            monitor.run(math.inf if args.duration is None else args.duration, report)
        summary = {
            "topic": args.topic,
            "messages": monitor.received,
            **(
                (monitor.rate() or {"rate_hz": 0.0})
                if args.verb == "hz"
                else (monitor.bandwidth() or {"bytes_per_s": 0.0})
            ),
        }
        monitor.close()
    if args.json:
        print_json(summary)
    return 0


def _bytes(value: float, scale: float) -> str:
    """ros2 topic bw's units: B, KB or MB, chosen by the bandwidth (``scale``) for all four."""
    if scale < 1000:
        return f"{value:.0f} B"
    return f"{value / 1000:.2f} KB" if scale < 1000000 else f"{value / 1e6:.2f} MB"


def _pub(args: argparse.Namespace) -> int:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from vsr_evolution_pkg.graph.introspection import topic_pub

    values = _yaml_fields(args.values, "values")
    times = 1 if args.once else args.times
    wait = args.wait_matching_subscriptions
    qos = QoSProfile(depth=args.qos_depth,
                     reliability=ReliabilityPolicy[args.qos_reliability.upper()],
                     durability=DurabilityPolicy[args.qos_durability.upper()])  # fmt: skip

    def printed(k: int, msg: object) -> None:
        if k == 1:
            print("publisher: beginning loop", flush=True)
        if args.print_nth and k % args.print_nth == 0:
            print(f"publishing #{k}: {msg!r}\n", flush=True)

    with _session() as s:
        _first_discovery(s, args)
        try:
            topic_pub(s, args.topic, args.message_type, values, rate_hz=args.rate, times=times,
                      wait_matching=wait if wait is not None else (1 if times else 0),
                      max_wait_s=args.max_wait_time_secs, keep_alive_s=args.keep_alive,
                      qos=qos, on_publish=printed)  # fmt: skip
        except KeyboardInterrupt:
            if times:
                raise
    return 0


def _param(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import format_value, param_get, param_set

    with _session() as s:
        _first_discovery(s, args)
        if args.verb == "set":
            result = param_set(s, args.node, args.name, args.value, args.timeout)
        else:
            names = [] if args.verb == "list" else list(args.names)
            result = param_get(s, args.node, names, args.timeout)
    if args.json:
        print_json(result)
    elif args.verb == "set":
        print("Set parameter successful" if result["successful"]
              else f"Setting parameter failed: {result['reason']}")  # fmt: skip
    elif args.verb == "list":
        print(f"{args.node}:")
        for name, value in result.items():
            kind = format_value(value).split(" ", 1)[0].lower()
            print(f"  {name}" + (f" (type: {kind})" if args.param_type else ""))
    elif len(result) == 1:
        print(format_value(next(iter(result.values()))))
    else:
        for name, value in result.items():
            print(f"{name}:\n  {format_value(value)}")
    return 1 if args.verb == "set" and not result["successful"] else 0


def _param_describe(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import format_descriptor, param_describe

    with _session() as s:
        _first_discovery(s, args)
        descriptors = param_describe(s, args.node, list(args.names), args.timeout)
    if args.json:
        print_json({"descriptors": descriptors})
    else:
        print("\n".join(format_descriptor(d) for d in descriptors))
    return 0


def _param_dump(args: argparse.Namespace) -> int:
    import yaml

    from vsr_evolution_pkg.graph.introspection import param_dump, param_get

    with _session() as s:
        _first_discovery(s, args)
        values = param_get(s, args.node, [], args.timeout)
    print(yaml.safe_dump(param_dump(values, args.node), default_flow_style=False,
                         sort_keys=False).rstrip("\n"))  # fmt: skip
    return 0


def _param_load(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import param_load
    from vsr_evolution_pkg.graph.tools import check_node_name
    from vsr_sim_pkg.files import load_yaml
    from vsr_sim_pkg.ros_params import file_parameters

    check_node_name(args.node)
    values = file_parameters(load_yaml(args.file, "parameter file"), args.node, args.file,
                             use_wildcard=not args.no_use_wildcard)  # fmt: skip
    with _session() as s:
        _first_discovery(s, args)
        results = param_load(s, args.node, values, args.timeout)
    if args.json:
        print_json({"results": results})
    for r in results if not args.json else ():
        print(f"Set parameter {r['name']} successful" if r["successful"]
              else f"Set parameter {r['name']} failed: {r['reason']}")  # fmt: skip
    return 0 if all(r["successful"] for r in results) else 1


def _interface_list(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import format_interface_list, interface_names

    names = interface_names()
    kinds = tuple(dict.fromkeys(args.kinds or ("msg", "srv", "action")))
    if args.json:
        print_json({k: names[k] for k in kinds})
    else:
        print(format_interface_list(names, kinds))
    return 0


def _interface_show(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import interface_text

    print(interface_text(args.type, args.comments or "nested-none"))
    return 0


def _interface_packages(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import interface_names
    from vsr_sim_pkg.errors import VsrInputError

    every = [n for kind in interface_names().values() for n in kind]
    package = getattr(args, "package", None)
    if package is None:
        found = sorted({n.split("/")[0] for n in every})
    else:
        found = sorted(n for n in every if n.split("/")[0] == package)
        if not found:
            raise VsrInputError(f"Unknown package '{package}' (see: vsr ros interface packages)")
    if args.json:
        print_json({"packages" if package is None else "interfaces": found})
    else:
        print("\n".join(found))
    return 0


def _find(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.tools import message_class

    kind = {"topic": "msg", "service": "srv"}[args.what]
    wanted = message_class(args.type, kind)
    with _session() as s:
        s.discover(args.spin_time)
        every = (s.node.get_topic_names_and_types() if args.what == "topic"
                 else s.node.get_service_names_and_types())  # fmt: skip
    found = []
    for name, types in sorted(every):
        if any(_same_type(t, wanted, kind) for t in types):
            found.append(name)
    print(len(found) if args.count else "\n".join(found))
    return 0


def _same_type(type_name: str, wanted: object, kind: str) -> bool:
    from vsr_evolution_pkg.graph.tools import message_class
    from vsr_sim_pkg.errors import VsrInputError

    try:
        return message_class(type_name, kind) is wanted
    except VsrInputError:  # a type this install does not have: not the one asked for
        return False


def _action_type(args: argparse.Namespace) -> int:
    with _session() as s:
        print(s.action_type(args.name, args.spin_time + 10.0))
    return 0


def _action_info(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import action_info, format_action_info
    from vsr_evolution_pkg.graph.tools import check_graph_name

    check_graph_name(args.name, "action")
    with _session() as s:
        s.discover(args.spin_time)
        info = action_info(s, args.name)
    if args.json:
        print_json({"action": args.name, **{side: [{"node": n, "types": t} for n, t in v]
                                            for side, v in info.items()}})  # fmt: skip
    else:
        print(format_action_info(args.name, info, args.show_types))
    return 0


def _lifecycle(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import (
        find_lifecycle_node,
        lifecycle_call,
        lifecycle_nodes,
    )
    from vsr_sim_pkg.errors import VsrInputError

    with _session() as s:
        if args.verb == "nodes":
            s.discover(args.spin_time)
            print("\n".join(lifecycle_nodes(s)))
            return 0
        _first_discovery(s, args)
        find_lifecycle_node(s, args.node, args.timeout)  # once, for every call below
        if args.verb == "get":
            state = lifecycle_call(s, args.node, "get_state", args.timeout).current_state
            result = {"state": state.label, "id": state.id}
            text = f"{state.label} [{state.id}]"
        elif args.verb == "list":
            answer = lifecycle_call(s, args.node, "get_available_transitions", args.timeout)
            result = {"transitions": [{"label": t.transition.label, "id": t.transition.id,
                                       "start": t.start_state.label, "goal": t.goal_state.label}
                                      for t in answer.available_transitions]}  # fmt: skip
            text = "\n".join(f"- {t['label']} [{t['id']}]\n\tStart: {t['start']}\n\tGoal: "
                             f"{t['goal']}" for t in result["transitions"])  # fmt: skip
        else:
            available = lifecycle_call(s, args.node, "get_available_transitions", args.timeout)
            labels = {t.transition.label: t.transition.id for t in available.available_transitions}
            ids = {str(i): i for i in labels.values()}
            if args.transition not in labels and args.transition not in ids:
                raise VsrInputError(
                    f"Unknown transition requested {args.transition!r}, "
                    f"available ones are: {', '.join(labels) or 'none'}"
                )
            tid = labels.get(args.transition, ids.get(args.transition))
            done = lifecycle_call(s, args.node, "change_state", args.timeout,
                                  transition={"id": tid}).success  # fmt: skip
            result = {"transition": args.transition, "successful": bool(done)}
            text = "Transitioning successful" if done else "Transitioning failed"
    if args.json:
        print_json(result)
    else:
        print(text)
    return 1 if args.verb == "set" and not result["successful"] else 0


def _pkg(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.introspection import executables, packages
    from vsr_sim_pkg.errors import VsrInputError

    if args.verb == "list":
        print("\n".join(packages()))
    elif args.verb == "prefix":
        prefix = packages().get(args.package)
        if prefix is None:
            raise VsrInputError(f"Package not found: {args.package!r} (see: vsr ros pkg list)")
        print(prefix)
    else:
        for package, exe in executables(args.package):
            print(f"{package} {exe}")
    return 0
