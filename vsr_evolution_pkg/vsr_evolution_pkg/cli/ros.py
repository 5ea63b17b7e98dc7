"""``vsr ros``: ROS 2 tooling for installs without ros2cli (PyPI has no ``ros2``).

``vsr ros run PKG EXE [ARGS…]`` resolves like ``ros2 run`` (ament index:
``<prefix>/lib/<PKG>/<EXE>``) and execs it. ``vsr ros node|topic|service|action list`` ask
rclpy's graph API in the current ``ROS_DOMAIN_ID`` after a discovery window (``--wait``,
default 1 s: without a daemon, a new participant must first hear the others). ``vsr ros topic
echo|hz``, ``vsr ros param list|get|set`` and ``vsr ros service call NAME [REQUEST]`` (any
service type, found on the graph; the request as YAML, e.g. ``"{criterion: weight, rate:
0.5}"``) work like their ``ros2`` namesakes (:mod:`vsr_evolution_pkg.graph.tools`); ``vsr ros
action send_goal NAME [GOAL]`` sends a goal (any action type, the goal as YAML), prints
feedback (``--feedback``) and the result, and cancels the goal on Ctrl-C.
"""

from __future__ import annotations

import argparse

from vsr_evolution_pkg.cli.common import (
    add_json_argument,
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
    for group in ("node", "topic", "service", "action", "param"):
        g = sub.add_parser(group, help=f"{group} introspection")
        gs = g.add_subparsers(dest=f"{group}_command", metavar="SUBCOMMAND")
        if group != "param":
            lst = gs.add_parser("list", help=f"the {group}s of the graph")
            _common(lst)
            lst.set_defaults(func=_list, what=group)
        if group == "topic":
            echo = gs.add_parser("echo", help="print the messages of a topic",
                                 description="Print the next messages of TOPIC (its type is "
                                 "found in the graph; the subscription copies the publishers' "
                                 "QoS). One YAML-ish block per message, or one JSON object per "
                                 "line with --json.")  # fmt: skip
            echo.add_argument("topic", metavar="TOPIC")
            echo.add_argument(
                "--count",
                type=positive_int,
                default=1,
                help="messages to print (default: %(default)s)",
            )
            echo.add_argument(
                "--timeout",
                type=positive_float,
                default=10.0,
                metavar="SECONDS",
                help="give up after this long (default: %(default)s s)",
            )
            add_json_argument(echo)
            echo.set_defaults(func=_echo)
            hz = gs.add_parser(
                "hz",
                help="message rate of a topic",
                description="Count the messages of TOPIC over a wall-clock "
                "window from the first one received and print the rate and the "
                "spread of the intervals.",
            )
            hz.add_argument("topic", metavar="TOPIC")
            hz.add_argument(
                "--window",
                type=positive_float,
                default=2.0,
                metavar="SECONDS",
                help="measuring window (default: %(default)s s)",
            )
            hz.add_argument(
                "--timeout",
                type=positive_float,
                default=10.0,
                metavar="SECONDS",
                help="wait this long for a publisher and its first message "
                "(default: %(default)s s)",
            )
            add_json_argument(hz)
            hz.set_defaults(func=_hz)
        if group == "param":
            for verb, text in (
                ("list", "the parameters of a node and their values"),
                ("get", "parameter values of a node"),
                ("set", "set a parameter of a node (the value is YAML)"),
            ):
                q = gs.add_parser(verb, help=text)
                q.add_argument("node", metavar="NODE", help="fully qualified, e.g. /vsr/sim_node")
                if verb == "get":
                    q.add_argument("names", nargs="+", metavar="NAME")
                elif verb == "set":
                    q.add_argument("name", metavar="NAME")
                    q.add_argument(
                        "value",
                        metavar="VALUE",
                        help="YAML, as ros2 param set: 0.5, true, weight, '[1, 2]'",
                    )
                q.add_argument(
                    "--timeout",
                    type=positive_float,
                    default=10.0,
                    metavar="SECONDS",
                    help="default: %(default)s s",
                )
                add_json_argument(q)
                q.set_defaults(func=_param, verb=verb)
        if group == "action":
            goal = gs.add_parser(
                "send_goal", help="send an action goal (any type), print feedback and result",
                description="Send a goal to action NAME, as ros2 action send_goal does: its type "
                "is the one its server offers (or --type), the goal's fields come from GOAL (YAML "
                "or JSON, e.g. \"{out: out/evo, gens: 5}\"; empty: defaults). Waits for the "
                "result; Ctrl-C cancels the goal and waits for the server to confirm. Exit code "
                "0 when the goal succeeded or was cancelled by Ctrl-C, 1 when it was rejected or "
                "aborted.",
                epilog="example: vsr ros action send_goal /vsr/evolve \"{out: out/evo, gens: 5}\" "
                "--feedback",
            )  # fmt: skip
            _typed_call_arguments(goal, "goal", "action")
            goal.add_argument("--feedback", action="store_true",
                              help="print every feedback message")  # fmt: skip
            _common(goal)
            goal.add_argument(
                "--timeout",
                type=positive_float,
                default=10.0,
                metavar="SECONDS",
                help="for the server to appear and answer the goal (the run "
                "itself may take as long as it takes; default: %(default)s s)",
            )
            goal.set_defaults(func=_send_goal)
        if group == "service":
            call = gs.add_parser(
                "call", help="call a service (any type) with a YAML request",
                description="Call service NAME, as ros2 service call does: its type is the "
                "one its server offers (or --type), the request's fields come from REQUEST "
                "(YAML or JSON, e.g. \"{criterion: weight, rate: 0.5}\"; empty: defaults).",
            )  # fmt: skip
            _typed_call_arguments(call, "request", "srv")
            _common(call)
            call.add_argument("--timeout", type=positive_float, default=10.0, metavar="SECONDS")
            call.set_defaults(func=_call)
        g.set_defaults(func=_missing, group=group)
    parser.set_defaults(func=_missing, group="ros")


def _typed_call_arguments(p: argparse.ArgumentParser, field: str, kind: str) -> None:
    """NAME, the optional YAML of the ``field`` (request, goal), and ``--type PKG/kind/TYPE``."""
    p.add_argument("name", metavar="NAME")
    p.add_argument(field, metavar=field.upper(), nargs="?", default="{}",
                   help=f"the {field}'s fields (YAML; default: {{}})")  # fmt: skip
    what = {"srv": "service", "action": "action"}[kind]
    p.add_argument("--type", default=None, metavar=f"PKG/{kind}/TYPE",
                   help=f"the {what} type (default: the one on the graph)")  # fmt: skip


def _yaml_fields(text: str, field: str) -> dict:
    """The fields of a request or goal given as YAML (a clear error if it is not YAML)."""
    import yaml

    from vsr_sim_pkg.errors import VsrInputError

    try:
        return yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise VsrInputError(f"{field.upper()} {text!r} is not YAML: {exc}") from None


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--wait",
        type=positive_float,
        default=1.0,
        metavar="SECONDS",
        help="discovery window before answering; default: %(default)s s",
    )
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    """Dispatch ``vsr ros …`` (each subcommand sets its own ``func``)."""
    return args.func(args) if args.func is not run else _missing(args)


def _missing(args: argparse.Namespace) -> int:
    from vsr_sim_pkg.errors import VsrInputError

    raise VsrInputError(f"'{args.group}' needs a subcommand (see: vsr ros --help)")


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
        for name, (default, text) in declared.items():
            print(f"{name}:={default if default is not None else '(required)'}"
                  + (f"  # {text}" if text else ""))  # fmt: skip
        return 0
    return launch(nodes, env=_ament_environment())


def _list(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.tools import GraphSession

    s = GraphSession()
    try:
        s.spin_for(args.wait)
        me = s.node.get_fully_qualified_name()
        if args.what == "node":
            names = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in
                           s.node.get_node_names_and_namespaces())  # fmt: skip
            items = [{"name": n} for n in names if n != me]
        elif args.what == "topic":
            items = [{"name": n, "types": t} for n, t in sorted(s.node.get_topic_names_and_types())]
        elif args.what == "action":
            from rclpy.action import get_action_names_and_types

            items = [{"name": n, "types": t} for n, t in sorted(get_action_names_and_types(s.node))]
        else:
            items = [{"name": n, "types": t}
                     for n, t in sorted(s.node.get_service_names_and_types())
                     if not n.startswith(me + "/")]  # fmt: skip
    finally:
        s.close()
    if args.json:
        print_json({args.what + "s": items})
    else:
        for item in items:
            types = item.get("types")
            print(item["name"] + (f" [{', '.join(types)}]" if types else ""))
    return 0


def _call(args: argparse.Namespace) -> int:

    from vsr_evolution_pkg.graph.tools import GraphSession, fill, service_class, to_plain
    from vsr_sim_pkg.errors import VsrInputError

    fields = _yaml_fields(args.request, "request")
    s = GraphSession()
    try:
        wait = max(args.timeout, args.wait)
        srv = service_class(args.type or s.service_type(args.name, wait))
        request = fill(srv.Request(), fields)
        client = s.node.create_client(srv, args.name)
        if not s.spin_for(wait, client.service_is_ready):
            raise VsrInputError(f"service {args.name!r} not available within {args.timeout:g} s")
        future = client.call_async(request)
        if not s.spin_for(args.timeout, future.done):
            raise VsrInputError(f"service {args.name!r} did not answer within {args.timeout:g} s")
        answer = future.result()
    finally:
        s.close()
    result = to_plain(answer)
    if args.json:
        print_json(result)
    else:
        _print_yaml(result)
    return 0


def _send_goal(args: argparse.Namespace) -> int:
    import json
    import math
    import sys

    from vsr_evolution_pkg.graph.tools import GoalClient, GraphSession, action_class, fill, to_plain

    fields = _yaml_fields(args.goal, "goal")

    def show(what: str, message: object) -> None:
        plain = to_plain(message)
        if args.json:
            print(json.dumps({what: plain}), flush=True)
        else:
            print(f"{what}:")
            _print_yaml(plain, 1)
            print(flush=True)

    s = GraphSession(signal_handlers=False)  # Ctrl-C here cancels the goal, then waits
    try:
        wait = max(args.timeout, args.wait)
        action = action_class(args.type or s.action_type(args.name, wait))
        goal = fill(action.Goal(), fields, "goal")
        client = GoalClient(s, args.name, action)
        on_feedback = (lambda m: show("feedback", m)) if args.feedback else (lambda _m: None)
        if not client.send(goal, wait, on_feedback):
            print(f"goal rejected by {args.name}", flush=True)
            return 1
        if not args.json:
            print(f"goal accepted by {args.name}", flush=True)
        wanted = "SUCCEEDED"
        try:
            state, result = client.result(math.inf)
        except KeyboardInterrupt:
            wanted = "CANCELED"  # what the user asked for
            print("cancelling the goal (Ctrl-C) …", file=sys.stderr, flush=True)
            client.cancel(args.timeout)
            state, result = client.result(math.inf)
    finally:
        s.close()
    show("result", result)
    if not args.json:
        print(f"goal finished: {state}", flush=True)
    return 0 if state == wanted else 1


def _echo(args: argparse.Namespace) -> int:
    import json

    from vsr_evolution_pkg.graph.tools import GraphSession, echo

    def show(message: dict) -> None:
        if args.json:
            print(json.dumps(message), flush=True)
        else:
            _print_yaml(message)
            print("---", flush=True)

    with GraphSession() as s:
        got = echo(s, args.topic, args.count, args.timeout, show)
    if got < args.count:
        from vsr_sim_pkg.errors import VsrInputError

        raise VsrInputError(f"got {got} of {args.count} messages on {args.topic!r} within "
                            f"{args.timeout:g} s")  # fmt: skip
    return 0


def _print_yaml(value: object, indent: int = 0) -> None:
    pad = "  " * indent
    for key, item in value.items():  # type: ignore[attr-defined]
        if isinstance(item, dict):
            print(f"{pad}{key}:")
            _print_yaml(item, indent + 1)
        elif isinstance(item, list) and item and isinstance(item[0], dict):
            print(f"{pad}{key}:")
            for element in item:
                print(f"{pad}- ")
                _print_yaml(element, indent + 1)
        else:
            print(f"{pad}{key}: {item}")


def _hz(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.tools import GraphSession, hz

    with GraphSession() as s:
        result = hz(s, args.topic, args.window, args.timeout)
    if args.json:
        print_json(result)
    elif result["messages"] < 2:
        print(f"{args.topic}: {result['messages']} message(s) in {args.window:g} s")
    else:
        print(
            f"{args.topic}: average rate {result['rate_hz']:.1f} Hz over "
            f"{result['messages']} messages; intervals min {result['min_s'] * 1e3:.2f} ms, "
            f"max {result['max_s'] * 1e3:.2f} ms, std {result['std_s'] * 1e3:.2f} ms"
        )
    return 0


def _param(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.graph.tools import GraphSession, param_get, param_set

    with GraphSession() as s:
        if args.verb == "set":
            result = param_set(s, args.node, args.name, args.value, args.timeout)
        else:
            names = [] if args.verb == "list" else list(args.names)
            result = param_get(s, args.node, names, args.timeout)
    if args.json:
        print_json(result)
    elif args.verb == "set":
        print("set: ok" if result["successful"] else f"set: refused: {result['reason']}")
    else:
        for name, value in result.items():
            print(f"{name}: {value}")
    if args.verb == "set" and not result["successful"]:
        return 1
    return 0
