"""``vsr ros launch FILE [name:=value …]``: the ROS 2 YAML launch format's core, without launch.

PyPI has no ``ros2 launch``, so this reads the subset of the YAML launch format the shipped
launch files use, written so that a full Jazzy install's ``ros2 launch`` accepts the same files:

* ``arg`` (``name``, ``default``, ``description``): a launch argument, set on the command line
  as ``name:=value``; ``$(var name)`` reads it;
* ``node`` (``pkg``, ``exec``, ``name``, ``namespace``, ``param``: a list of ``{name, value}``
  or ``{from: FILE}``, ``remap``: a list of ``{from, to}``, ``args``, ``output``,
  ``on_exit: shutdown``): one process, resolved like ``ros2 run``;
* ``group`` (a list of entities, or ``{scoped, children}``) with ``push_ros_namespace``
  (``push-ros-namespace``; ``namespace``): nodes inside get the namespace pushed before them;
* substitutions ``$(var NAME)``, ``$(env NAME [DEFAULT])``, ``$(find-pkg-share PKG)``.

Anything else is refused with the entity or attribute named and what is allowed, before any
process starts. Running (:func:`launch`): every node's output is printed line by line with its
name in front (``[sim_node] …``); a process that exits is reported with its exit code; one with
``on_exit: shutdown`` ends the launch when it exits; SIGINT/SIGTERM (Ctrl-C) stop every
process (SIGTERM, then SIGKILL after :data:`STOP_GRACE_S`), all within 5 s. The processes run
in their own sessions (a terminal's Ctrl-C reaches the launcher alone) and die with it
(:func:`~vsr_sim_pkg.processes.child_environment`).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vsr_sim_pkg.errors import VsrInputError

#: Seconds between SIGTERM and SIGKILL when the launch ends (all processes end within 5 s).
STOP_GRACE_S = 4.0
NODE_ATTRIBUTES = ("pkg", "exec", "name", "namespace", "param", "remap", "args", "output",
                   "on_exit")  # fmt: skip
ENTITIES = ("arg", "node", "group", "push_ros_namespace", "push-ros-namespace")
_SUBSTITUTION = re.compile(r"\$\(([a-z-]+)((?:\s+[^()\s]+)*)\s*\)")


@dataclass
class LaunchNode:
    """One ``node`` entity, substitutions resolved: what to start and how to report it."""

    package: str
    executable: str
    name: str
    namespace: str | None
    params: list[tuple[str, str]] = field(default_factory=list)
    param_files: list[str] = field(default_factory=list)
    remaps: list[tuple[str, str]] = field(default_factory=list)
    args: list[str] = field(default_factory=list)
    shutdown_on_exit: bool = False

    def command(self) -> list[str]:
        """The process's command line, as ``ros2 launch`` builds it."""
        from vsr_evolution_pkg.graph.episode import resolve_node

        argv = resolve_node(self.package, self.executable) + self.args + ["--ros-args"]
        argv += ["-r", f"__node:={self.name}"]
        if self.namespace is not None:
            argv += ["-r", f"__ns:={self.namespace}"]
        for path in self.param_files:
            argv += ["--params-file", path]
        for key, value in self.params:
            argv += ["-p", f"{key}:={value}"]
        for old, new in self.remaps:
            argv += ["-r", f"{old}:={new}"]
        return argv


def _share(package: str) -> str:
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # pragma: no cover - ROS is a dependency of the graph tools
        raise VsrInputError("$(find-pkg-share …) needs ament_index_python") from None
    try:
        return get_package_share_directory(package)
    except (PackageNotFoundError, ValueError, KeyError):
        raise VsrInputError(f"$(find-pkg-share {package}): no such package in the ament index "
                            "(run scripts/setup.sh)") from None  # fmt: skip


class _Reader:
    """Walks a launch description: arguments, pushed namespaces, the nodes it describes."""

    def __init__(self, path: Path, given: dict[str, str]) -> None:
        self.path = path
        self.given = dict(given)
        self.args: dict[str, str] = {}
        self.declared: dict[str, tuple[str | None, str]] = {}
        self.nodes: list[LaunchNode] = []

    def fail(self, what: str) -> VsrInputError:
        return VsrInputError(f"{self.path}: {what}")

    def text(self, value: Any, where: str) -> str:
        """``value`` as a string with its substitutions done (YAML scalars as YAML writes them)."""
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif isinstance(value, int | float):
            value = repr(value)
        elif isinstance(value, list):
            value = "[" + ", ".join(self.text(v, where) for v in value) + "]"
        elif not isinstance(value, str):
            raise self.fail(f"{where}: {value!r} is not a scalar")

        def substitute(match: re.Match) -> str:
            kind, rest = match.group(1), match.group(2).split()
            if kind == "var" and len(rest) == 1:
                if rest[0] not in self.args:
                    raise self.fail(f"{where}: $(var {rest[0]}) names no arg declared before it "
                                    f"(declared: {', '.join(self.args) or 'none'})")  # fmt: skip
                return self.args[rest[0]]
            if kind == "env" and len(rest) in (1, 2):
                if rest[0] in os.environ:
                    return os.environ[rest[0]]
                if len(rest) == 2:
                    return rest[1]
                raise self.fail(f"{where}: $(env {rest[0]}) is not set and has no default")
            if kind == "find-pkg-share" and len(rest) == 1:
                return _share(rest[0])
            raise self.fail(
                f"{where}: unsupported substitution {match.group(0)!r} (allowed: $(var NAME), "
                "$(env NAME [DEFAULT]), $(find-pkg-share PKG))"
            )

        return _SUBSTITUTION.sub(substitute, value)

    def entities(self, items: Any, namespace: list[str], where: str) -> None:
        if not isinstance(items, list):
            raise self.fail(f"{where} must be a list of entities, got {items!r}")
        scope = list(namespace)  # a group's pushes end with the group
        for i, item in enumerate(items):
            at = f"{where}[{i}]"
            if not (isinstance(item, dict) and len(item) == 1):
                raise self.fail(
                    f"{at}: an entity is a mapping with one key ({', '.join(ENTITIES)})"
                )
            ((kind, body),) = item.items()
            if kind == "arg":
                self.arg(body, at)
            elif kind == "node":
                self.node(body, scope, at)
            elif kind == "group":
                children = body.get("children") if isinstance(body, dict) else body
                self.entities(children, scope, f"{at}.group")
            elif kind in ("push_ros_namespace", "push-ros-namespace"):
                if not isinstance(body, dict) or "namespace" not in body:
                    raise self.fail(f"{at}: {kind} needs a namespace")
                scope.append(self.text(body["namespace"], f"{at}.namespace"))
            else:
                raise self.fail(f"{at}: unsupported entity {kind!r} (allowed: "
                                f"{', '.join(ENTITIES)})")  # fmt: skip

    def arg(self, body: Any, where: str) -> None:
        if not isinstance(body, dict) or "name" not in body:
            raise self.fail(f"{where}: an arg needs a name")
        unknown = set(body) - {"name", "default", "description"}
        if unknown:
            raise self.fail(f"{where}: unsupported arg attribute {sorted(unknown)[0]!r} "
                            "(allowed: name, default, description)")  # fmt: skip
        name = str(body["name"])
        default = None if "default" not in body else self.text(body["default"], where)
        self.declared[name] = (default, str(body.get("description", "")))
        if name in self.given:
            self.args[name] = self.given.pop(name)
        elif default is not None:
            self.args[name] = default
        else:
            raise self.fail(f"argument {name!r} is required: give {name}:=VALUE")

    def node(self, body: Any, namespace: list[str], where: str) -> None:
        if not isinstance(body, dict):
            raise self.fail(f"{where}: a node is a mapping of attributes")
        unknown = set(body) - set(NODE_ATTRIBUTES)
        if unknown:
            raise self.fail(f"{where}: unsupported node attribute {sorted(unknown)[0]!r} "
                            f"(allowed: {', '.join(NODE_ATTRIBUTES)})")  # fmt: skip
        for key in ("pkg", "exec"):
            if key not in body:
                raise self.fail(f"{where}: a node needs {key}")
        t = self.text
        executable = t(body["exec"], f"{where}.exec")
        node = LaunchNode(t(body["pkg"], f"{where}.pkg"), executable,
                          t(body.get("name", executable), f"{where}.name"),
                          _namespace(namespace, body.get("namespace"), t, where))  # fmt: skip
        for j, param in enumerate(body.get("param", []) or []):
            at = f"{where}.param[{j}]"
            if isinstance(param, dict) and set(param) == {"from"}:
                node.param_files.append(t(param["from"], at))
            elif isinstance(param, dict) and set(param) == {"name", "value"}:
                node.params.append((t(param["name"], at), t(param["value"], at)))
            else:
                raise self.fail(f"{at}: a param is {{name, value}} or {{from: FILE}}")
        for j, rule in enumerate(body.get("remap", []) or []):
            at = f"{where}.remap[{j}]"
            if not (isinstance(rule, dict) and set(rule) == {"from", "to"}):
                raise self.fail(f"{at}: a remap is {{from, to}}")
            node.remaps.append((t(rule["from"], at), t(rule["to"], at)))
        if "args" in body:
            node.args = t(body["args"], f"{where}.args").split()
        on_exit = body.get("on_exit")
        if on_exit not in (None, "shutdown"):
            raise self.fail(f"{where}: on_exit {on_exit!r} (allowed: shutdown)")
        node.shutdown_on_exit = on_exit == "shutdown"
        self.nodes.append(node)


def _namespace(pushed: list[str], own: Any, text: Any, where: str) -> str | None:
    """The node's namespace: its own (absolute wins) under the pushed ones; None: the node's."""
    parts = [text(p, where).strip("/") for p in pushed]
    if own is not None:
        mine = text(own, f"{where}.namespace")
        if mine.startswith("/"):
            return mine
        parts.append(mine.strip("/"))
    parts = [p for p in parts if p]
    return "/" + "/".join(parts) if parts else None


def read_launch(path: str | Path, given: dict[str, str]) -> tuple[list[LaunchNode], dict]:
    """The nodes of a YAML launch file and its declared args (``{name: (default, help)}``)."""
    from vsr_sim_pkg.files import load_yaml

    p = Path(path)
    try:
        data = load_yaml(p, "launch file")
    except OSError as exc:
        raise VsrInputError(f"cannot read launch file {str(p)!r}: {exc.strerror}") from None
    reader = _Reader(p, given)
    if not (isinstance(data, dict) and set(data) == {"launch"}):
        raise reader.fail("a YAML launch file is one mapping 'launch:' holding a list of entities")
    reader.entities(data["launch"], [], "launch")
    if reader.given:
        raise reader.fail(f"no arg {sorted(reader.given)[0]!r} in this launch file (declared: "
                          f"{', '.join(reader.declared) or 'none'})")  # fmt: skip
    if not reader.nodes:
        raise reader.fail("it launches no node")
    return reader.nodes, reader.declared


def parse_assignments(items: list[str]) -> dict[str, str]:
    """``name:=value`` command-line launch arguments."""
    out = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not name:
            raise VsrInputError(f"launch argument {item!r}: expected name:=value")
        out[name] = value
    return out


@dataclass
class _Running:
    node: LaunchNode
    proc: subprocess.Popen
    pump: threading.Thread
    reported: bool = False


def _pump(name: str, stream: Any, lock: threading.Lock) -> None:
    for line in iter(stream.readline, b""):
        with lock:
            sys.stdout.write(f"[{name}] {line.decode(errors='replace').rstrip()}\n")
            sys.stdout.flush()
    stream.close()


def launch(nodes: list[LaunchNode], *, env: dict[str, str] | None = None) -> int:
    """Run the nodes until one with ``on_exit: shutdown`` exits, all have exited, or a signal.

    Returns the exit code: 0 for a clean end, 1 if a process died (non-zero exit) before the
    launch ended, 128 + the signal for SIGINT/SIGTERM.
    """
    from vsr_sim_pkg.processes import child_environment

    lock = threading.Lock()
    stop: list[int] = []
    handlers = {sig: signal.signal(sig, lambda s, _f: stop.append(s))
                for sig in (signal.SIGINT, signal.SIGTERM)}  # fmt: skip
    running: list[_Running] = []
    died = False
    ended_by = ""
    try:
        base = child_environment(dict(os.environ if env is None else env))
        base.setdefault("PYTHONUNBUFFERED", "1")
        for node in nodes:
            # its own session: a terminal's Ctrl-C reaches the launcher only, which then stops
            # every process with SIGTERM (rclpy shuts down cleanly; SIGINT would raise a
            # KeyboardInterrupt inside whatever callback runs)
            proc = subprocess.Popen(node.command(), env=base, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True)  # fmt: skip
            pump = threading.Thread(target=_pump, args=(node.name, proc.stdout, lock),
                                    daemon=True)  # fmt: skip
            pump.start()
            running.append(_Running(node, proc, pump))
            _say(lock, f"started {node.name} ({node.package} {node.executable}, pid {proc.pid})")
        while not stop:
            for r in running:
                code = r.proc.poll()
                if code is None or r.reported:
                    continue
                r.reported = True
                r.pump.join(timeout=1.0)
                died |= code != 0
                _say(lock, f"{r.node.name} exited with code {code}"
                     + ("" if code == 0 else " (it died)"))  # fmt: skip
                if r.node.shutdown_on_exit:
                    ended_by = f"{r.node.name} exited (on_exit: shutdown)"
            if ended_by or all(r.reported for r in running):
                break
            time.sleep(0.1)
        if stop:
            ended_by = f"{signal.Signals(stop[0]).name}"
    finally:
        _stop_all(running, lock)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    if ended_by:
        _say(lock, f"ended: {ended_by}")
    if stop:
        return 128 + stop[0]
    return 1 if died else 0


def _stop_all(running: list[_Running], lock: threading.Lock) -> None:
    alive = [r for r in running if r.proc.poll() is None]
    for r in alive:
        r.proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + STOP_GRACE_S
    for r in alive:
        try:
            r.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            r.proc.kill()
            r.proc.wait()
            _say(lock, f"{r.node.name} did not stop within {STOP_GRACE_S:g} s: killed")
    for r in running:
        r.pump.join(timeout=1.0)


def _say(lock: threading.Lock, text: str) -> None:
    with lock:
        print(f"[launch] {text}", flush=True)
