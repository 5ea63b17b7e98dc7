"""``vsr ros``: ROS 2 tooling for installs without ros2cli (PyPI has no ``ros2``).

``vsr ros run PKG EXE [ARGS…]`` resolves like ``ros2 run`` (ament index:
``<prefix>/lib/<PKG>/<EXE>``) and execs it. ``vsr ros node list``, ``vsr ros topic list`` and
``vsr ros service list`` ask rclpy's graph API in the current ``ROS_DOMAIN_ID`` after a
discovery window (``--wait``, default 1 s: without a daemon, a new participant must first hear
the others). ``vsr ros service call NAME`` calls a service whose request is empty
(``std_srvs/Trigger``, ``std_srvs/Empty``) and prints the answer.
"""

from __future__ import annotations

import argparse

from vsr_evolution_pkg.cli.common import add_json_argument, positive_float, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "ros", help="ROS 2 tooling without ros2cli: run, node/topic/service introspection",
        description="ROS 2 tooling over rclpy's graph API, for installs without ros2cli.",
    )  # fmt: skip
    sub = parser.add_subparsers(dest="ros_command", metavar="SUBCOMMAND", title="subcommands")
    run_p = sub.add_parser("run", help="run PKG EXE like ros2 run")
    run_p.add_argument("package", metavar="PKG")
    run_p.add_argument("executable", metavar="EXE")
    run_p.add_argument("rest", nargs=argparse.REMAINDER, metavar="ARGS")
    run_p.set_defaults(func=_run)
    for group in ("node", "topic", "service"):
        g = sub.add_parser(group, help=f"{group} introspection")
        gs = g.add_subparsers(dest=f"{group}_command", metavar="SUBCOMMAND")
        lst = gs.add_parser("list", help=f"the {group}s of the graph")
        _common(lst)
        lst.set_defaults(func=_list, what=group)
        if group == "service":
            call = gs.add_parser("call", help="call a service with an empty request (Trigger)")
            call.add_argument("name", metavar="NAME")
            call.add_argument("--type", default="std_srvs/srv/Trigger",
                              help="std_srvs/srv/Trigger (default) or std_srvs/srv/Empty")
            _common(call)
            call.add_argument("--timeout", type=positive_float, default=10.0, metavar="SECONDS")
            call.set_defaults(func=_call)
        g.set_defaults(func=_missing, group=group)
    parser.set_defaults(func=_missing, group="ros")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--wait", type=positive_float, default=1.0, metavar="SECONDS",
                   help="discovery window before answering; default: %(default)s s")
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    """Dispatch ``vsr ros …`` (each subcommand sets its own ``func``)."""
    return args.func(args) if args.func is not run else _missing(args)


def _missing(args: argparse.Namespace) -> int:
    from vsr_sim_pkg.errors import VsrInputError

    raise VsrInputError(f"'{args.group}' needs a subcommand (see: vsr ros --help)")


def _run(args: argparse.Namespace) -> int:
    import os
    import sys

    from vsr_evolution_pkg.ros_episode import resolve_node

    env = dict(os.environ)
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        env["AMENT_PREFIX_PATH"] = os.pathsep.join([*prefixes, sys.prefix])
    argv = resolve_node(args.package, args.executable) + list(args.rest)
    os.execvpe(argv[0], argv, env)
    return 0  # not reached


class _Session:
    def __init__(self) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("vsr_ros_cli", context=self.context,
                                      start_parameter_services=False)  # fmt: skip
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_for(self, seconds: float, done=lambda: False) -> bool:
        import time

        deadline = time.monotonic() + seconds
        while not done():
            if time.monotonic() >= deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def _list(args: argparse.Namespace) -> int:
    s = _Session()
    try:
        s.spin_for(args.wait)
        me = s.node.get_fully_qualified_name()
        if args.what == "node":
            names = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in
                           s.node.get_node_names_and_namespaces())  # fmt: skip
            items = [{"name": n} for n in names if n != me]
        elif args.what == "topic":
            items = [{"name": n, "types": t} for n, t in sorted(s.node.get_topic_names_and_types())]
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
    from vsr_sim_pkg.errors import VsrInputError

    if args.type in ("std_srvs/srv/Trigger", "std_srvs/Trigger"):
        from std_srvs.srv import Trigger as Srv
    elif args.type in ("std_srvs/srv/Empty", "std_srvs/Empty"):
        from std_srvs.srv import Empty as Srv
    else:
        raise VsrInputError(f"unsupported service type {args.type!r}: allowed are "
                            "std_srvs/srv/Trigger, std_srvs/srv/Empty")  # fmt: skip
    s = _Session()
    try:
        client = s.node.create_client(Srv, args.name)
        if not s.spin_for(max(args.timeout, args.wait), client.service_is_ready):
            raise VsrInputError(f"service {args.name!r} not available within {args.timeout:g} s")
        future = client.call_async(Srv.Request())
        if not s.spin_for(args.timeout, future.done):
            raise VsrInputError(f"service {args.name!r} did not answer within {args.timeout:g} s")
        answer = future.result()
    finally:
        s.close()
    result = {k: getattr(answer, k) for k in answer.get_fields_and_field_types()}
    if args.json:
        print_json(result)
    else:
        for key, value in result.items():
            print(f"{key}: {value}")
    return 0
