"""``vsr ros`` verbs against running nodes, in ros2cli's flags and output formats.

One graph for the module: a sim node in realtime mode (60 messages per second on every topic,
for as long as the module runs) and a central controller, in a private ``ROS_DOMAIN_ID``. Each
verb runs as a ``vsr`` subprocess: on a node or topic that exists, on one that does not (one
line, exit 2) and with a bad type. The text is compared line by line with the shapes ros2cli
prints (the ROS 2 documentation's examples), and the pure formatters with those examples
exactly.
"""

from __future__ import annotations

import json
import re
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from rosgraph import ROOT, VSR, WAIT_S, RosHarness, run_vsr  # noqa: E402

from vsr_evolution_pkg.graph import introspection as ins  # noqa: E402
from vsr_sim_pkg.ros_params import file_parameters  # noqa: E402

SIM = "/vsr/sim_node"
SPIN = ["--spin-time", "1"]


@pytest.fixture(scope="module")
def graph(tmp_path_factory) -> Iterator[RosHarness]:
    """The sim (realtime, 600 s) and a central controller, the episode running."""
    harness = RosHarness(tmp_path_factory.mktemp("ros2cli"))
    try:
        harness.start("vsr_sim_pkg", "sim_node", duration=600.0, mode="realtime")
        harness.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
        harness.start_episode()
        assert harness.spin_until(lambda: harness.node.count_publishers("/vsr/state") == 1)
        yield harness
    finally:
        harness.close()


def vsr(graph: RosHarness, *args: str, timeout: float = 2 * WAIT_S) -> subprocess.CompletedProcess:
    return run_vsr(["ros", *args], graph.env, timeout=timeout)


def ok(done: subprocess.CompletedProcess) -> str:
    assert done.returncode == 0, done.stderr
    return done.stdout


def refused(done: subprocess.CompletedProcess, text: str) -> None:
    """Exit 2 with one error line that says ``text``."""
    assert done.returncode == 2, (done.stdout, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0], done.stderr


pytestmark = pytest.mark.ros


def test_node_list_and_info(graph) -> None:
    names = ok(vsr(graph, "node", "list", *SPIN)).split()
    assert {SIM, "/vsr/central_controller_node"} <= set(names)
    assert int(ok(vsr(graph, "node", "list", "-c", *SPIN))) == len(names)
    lines = ok(vsr(graph, "node", "info", SIM, *SPIN)).splitlines()
    assert lines[0] == SIM
    sections = [line for line in lines if not line.startswith("    ")]
    assert sections == [SIM] + [f"  {s}:" for s in ins.NODE_SECTIONS]
    at = {s: lines.index(f"  {s}:") for s in ins.NODE_SECTIONS}
    publishers = lines[at["Publishers"] + 1 : at["Service Servers"]]
    assert "    /vsr/state: vsr_interfaces/msg/RobotState" in publishers
    servers = lines[at["Service Servers"] + 1 : at["Service Clients"]]
    assert "    /vsr/status: vsr_interfaces/srv/GetStatus" in servers
    assert not any("/_action/" in line for line in lines)  # hidden unless --include-hidden
    controller = json.loads(ok(vsr(graph, "node", "info", "/vsr/central_controller_node",
                                   "--json", *SPIN)))  # fmt: skip
    assert {"name": "/vsr/readings", "types": ["vsr_interfaces/msg/SensorReadings"]} in controller[
        "subscribers"]  # fmt: skip
    refused(vsr(graph, "node", "info", "/vsr/nobody", "--spin-time", "0.5"),
            "Unable to find node '/vsr/nobody'")  # fmt: skip
    refused(vsr(graph, "node", "info", "sim_node"), "must be fully qualified")


def test_topic_list_info_and_type(graph) -> None:
    plain = ok(vsr(graph, "topic", "list", *SPIN)).split("\n")
    assert "/vsr/state" in plain and not any(" [" in line for line in plain)
    typed = ok(vsr(graph, "topic", "list", "-t", *SPIN)).splitlines()
    assert "/vsr/state [vsr_interfaces/msg/RobotState]" in typed
    info = ok(vsr(graph, "topic", "info", "/vsr/state", *SPIN)).splitlines()
    assert info[:2] == ["Type: vsr_interfaces/msg/RobotState", "Publisher count: 1"]
    assert re.fullmatch(r"Subscription count: \d+", info[2]) and len(info) == 3
    verbose = ok(vsr(graph, "topic", "info", "/vsr/state", "-v", *SPIN))
    parts = verbose.split("\n\n")
    assert parts[:2] == ["Type: vsr_interfaces/msg/RobotState", "Publisher count: 1"]
    endpoint = parts[2].splitlines()
    assert endpoint[:3] == ["Node name: sim_node", "Node namespace: /vsr",
                            "Topic type: vsr_interfaces/msg/RobotState"]  # fmt: skip
    assert endpoint[3].startswith("Topic type hash: RIHS01_")
    assert endpoint[4:][:1] == ["Endpoint type: PUBLISHER"]
    assert re.fullmatch(r"GID: ([0-9a-f]{2}\.){15}[0-9a-f]{2}", endpoint[5])
    assert endpoint[6:9] == [
        "QoS profile:",
        "  Reliability: RELIABLE",
        "  History (Depth): UNKNOWN",
    ]
    assert ok(vsr(graph, "topic", "type", "/vsr/state", *SPIN)) == "vsr_interfaces/msg/RobotState\n"
    refused(vsr(graph, "topic", "info", "/vsr/nothing", *SPIN), "Unknown topic '/vsr/nothing'")
    refused(vsr(graph, "topic", "type", "vsr/state"), "bad topic name")


def test_echo_prints_ros2s_yaml_documents(graph) -> None:
    out = ok(vsr(graph, "topic", "echo", "/vsr/centre", "--once"))
    assert out.endswith("\n---\n")
    message = yaml.safe_load(out.removesuffix("---\n"))
    assert list(message) == ["header", "point"] and message["header"]["frame_id"] == "world"
    assert set(message["header"]["stamp"]) == {"sec", "nanosec"}
    assert isinstance(message["point"]["x"], float)
    x = ok(vsr(graph, "topic", "echo", "/vsr/centre", "--once", "--field", "point.x"))
    assert float(x.removesuffix("\n---\n"))
    cut = yaml.safe_load(ok(vsr(graph, "topic", "echo", "/vsr/voxel_0_0/sensors", "--once", "-l",
                                "1")).removesuffix("---\n"))  # fmt: skip
    assert cut["values"][-1] == "..." and len(cut["values"]) == 2
    lines = ok(vsr(graph, "topic", "echo", "/vsr/centre", "--count", "3", "--json")).splitlines()
    assert len(lines) == 3 and all("point" in json.loads(line) for line in lines)
    refused(vsr(graph, "topic", "echo", "/vsr/centre", "--once", "--field", "point.w"),
            "bad field 'point.w': point has no 'w' (fields: x, y, z)")  # fmt: skip
    refused(vsr(graph, "topic", "echo", "/vsr/centre", "std_msgs/msg/String", "--once"),
            "has type geometry_msgs/msg/PointStamped, not std_msgs/msg/String")  # fmt: skip
    refused(vsr(graph, "topic", "echo", "/vsr/nothing", "--once", "--timeout", "1"),
            "no publisher of topic '/vsr/nothing'")  # fmt: skip


def test_hz_and_bw_print_ros2s_lines(graph) -> None:
    out = ok(vsr(graph, "topic", "hz", "/clock", "--duration", "3.5"))
    reports = re.findall(r"average rate: (\d+\.\d{3})\n\tmin: \d+\.\d{3}s max: \d+\.\d{3}s "
                         r"std dev: \d+\.\d{5}s window: (\d+)\n", out)  # fmt: skip
    rest = "".join(re.split(r"average rate[^\n]*\n\t[^\n]*\n", out))
    assert len(reports) >= 2 and rest.replace("no new messages\n", "") == "", out
    assert all(10 < float(rate) < 200 for rate, _ in reports)  # realtime: 60 Hz, load permitting
    summary = json.loads(ok(vsr(graph, "topic", "hz", "/clock", "--duration", "2", "--json")))
    assert summary["messages"] > 20 and summary["rate_hz"] > 10
    out = ok(vsr(graph, "topic", "bw", "/vsr/state", "--duration", "3.5", "-w", "20"))
    lines = out.splitlines()
    assert lines[0] == "Subscribed to [/vsr/state]"
    unit = r"\d+(\.\d\d)? (B|KB|MB)"
    body = "\n".join(lines[1:]) + "\n"
    reports = re.findall(rf"{unit}/s from (\d+) messages\n\tMessage size mean: {unit} min: {unit} "
                         rf"max: {unit}\n", body)  # fmt: skip
    assert len(reports) >= 2 and all(r[2] == "20" for r in reports[1:]), out
    refused(vsr(graph, "topic", "hz", "/vsr/nothing", "--timeout", "1"), "no publisher of topic")


def test_hz_says_no_new_messages_once_a_publisher_stops(graph) -> None:
    """As ros2 topic hz: a report with nothing new since the last says so, instead of the last
    rate again (it kept printing the held sim's old rate)."""
    import time

    from std_msgs.msg import String

    pub = graph.node.create_publisher(String, "/vsr/burst", 10)
    hz = subprocess.Popen([*VSR, "ros", "topic", "hz", "/vsr/burst", "--duration", "8"], cwd=ROOT,
                          env=graph.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True)  # fmt: skip
    try:
        assert graph.spin_until(lambda: pub.get_subscription_count() > 0)
        for k in range(40):  # a burst of 40 messages in about 1 s, then nothing
            pub.publish(String(data=str(k)))
            graph.spin_until(lambda: False, 0.025)
        deadline = time.monotonic() + 4 * WAIT_S
        while hz.poll() is None and time.monotonic() < deadline:
            graph.spin_until(lambda: False, 0.1)
        out, err = hz.communicate(timeout=WAIT_S)
    finally:
        hz.kill()
        graph.node.destroy_publisher(pub)
    assert hz.returncode == 0, err
    assert "average rate: " in out and out.rstrip().endswith("no new messages"), out


def test_pub_publishes_what_echo_receives(graph) -> None:
    import time

    # the echo is given the type: no priming publisher whose late message it could print
    echo = subprocess.Popen(
        [*VSR, "ros", "topic", "echo", "/test/pub", "geometry_msgs/msg/PointStamped", "--count",
         "2", "--json", "--timeout", str(2 * WAIT_S)], cwd=ROOT, env=graph.env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 2 * WAIT_S
        while graph.node.count_subscribers("/test/pub") == 0:
            assert time.monotonic() < deadline and echo.poll() is None, echo.stderr
            time.sleep(0.1)
        out = ok(
            vsr(
                graph,
                "topic",
                "pub",
                "-t",
                "2",
                "-r",
                "20",
                "/test/pub",
                "geometry_msgs/msg/PointStamped",
                "{header: auto, point: {x: 1.5}}",
            )
        )
        got, err = echo.communicate(timeout=2 * WAIT_S)
    finally:
        echo.kill()
    assert echo.returncode == 0, err
    lines = out.splitlines()
    assert lines[0] == "publisher: beginning loop"
    assert lines[1].startswith("publishing #1: geometry_msgs.msg.PointStamped(header=std_msgs.msg"
                               ".Header(stamp=builtin_interfaces.msg.Time(sec=")  # fmt: skip
    assert lines[3].startswith("publishing #2: ")
    messages = [json.loads(line) for line in got.splitlines()]
    assert [m["point"]["x"] for m in messages] == [1.5, 1.5]
    assert all(m["header"]["stamp"]["sec"] > 0 for m in messages)  # auto: stamped now
    refused(vsr(graph, "topic", "pub", "--once", "/t", "std_msgs/msg/String", "{dat: x}"),
            "message has no field 'dat': allowed are data")  # fmt: skip
    refused(vsr(graph, "topic", "pub", "--once", "/t", "std_msgs/msg/Strin"),
            "unknown msg type 'std_msgs/msg/Strin'")  # fmt: skip
    refused(vsr(graph, "topic", "pub", "--once", "/t", "std_msgs/msg/Header", "{stamp: auto}"),
            "'now' fills a builtin_interfaces/Time, 'auto' a std_msgs/Header")  # fmt: skip
    refused(vsr(graph, "topic", "pub", "--once", "--max-wait-time-secs", "0.5", "/nobody",
                "std_msgs/msg/String"), "0 of 1 subscription(s) of '/nobody' matched")  # fmt: skip


def test_service_type_and_call_with_ros2s_arguments(graph) -> None:
    assert ok(vsr(graph, "service", "type", "/vsr/status", *SPIN)) == (
        "vsr_interfaces/srv/GetStatus\n")  # fmt: skip
    out = ok(vsr(graph, "service", "call", "/vsr/status", "vsr_interfaces/srv/GetStatus"))
    first, _, rest = out.partition("\n\n")
    assert first.startswith("requester: making request: vsr_interfaces.srv.GetStatus_Request(")
    assert rest.startswith("response:\nvsr_interfaces.srv.GetStatus_Response(")
    refused(vsr(graph, "service", "type", "/vsr/nothing", "--spin-time", "0.5"),
            "Unknown service '/vsr/nothing'")  # fmt: skip
    refused(vsr(graph, "service", "call", "/vsr/status", "vsr_interfaces/srv/Nope"),
            "unknown srv type 'vsr_interfaces/srv/Nope'")  # fmt: skip
    refused(vsr(graph, "service", "call", "/vsr/status", "vsr_interfaces/srv/GetStatus", "{}",
                "{}"), "got extra")  # fmt: skip


def test_param_describe_dump_and_load(graph, tmp_path: Path) -> None:
    out = ok(vsr(graph, "param", "describe", SIM, "duration", "morphology"))
    lines = out.splitlines()
    assert lines[:2] == ["Parameter name: duration", "  Type: double"]
    assert lines[2].startswith("  Description: simulated time of an episode")
    assert lines[3:6] == ["  Constraints:", "    Min value: 0.016666666666666666",
                          "    Max value: 1000000.0"]  # fmt: skip
    at = lines.index("Parameter name: morphology")
    assert lines[at + 1] == "  Type: string" and "    Read only: true" in lines[at:]
    dumped = yaml.safe_load(ok(vsr(graph, "param", "dump", SIM)))
    assert list(dumped) == [SIM] and list(dumped[SIM]) == ["ros__parameters"]
    params = dumped[SIM]["ros__parameters"]
    assert params["duration"] == 600.0 and params["morphology"] == "biped-4x3"
    assert ok(vsr(graph, "param", "get", SIM, "morphology")) == "String value is: biped-4x3\n"
    listed = ok(vsr(graph, "param", "list", SIM, "--param-type")).splitlines()
    assert listed[0] == f"{SIM}:" and "  duration (type: double)" in listed
    good = tmp_path / "good.yaml"
    good.write_text("/**:\n  ros__parameters:\n    marker_every: 2\n")
    assert ok(vsr(graph, "param", "load", SIM, str(good))) == (
        "Set parameter marker_every successful\n")  # fmt: skip
    assert ok(vsr(graph, "param", "get", SIM, "marker_every")) == "Integer value is: 2\n"
    mixed = tmp_path / "mixed.yaml"
    mixed.write_text("sim_node:\n  ros__parameters:\n    realtime_factor: 0.0\n    "
                     "morphology: worm-5x2\n")  # fmt: skip
    done = vsr(graph, "param", "load", SIM, str(mixed))
    assert done.returncode == 1, done.stderr
    assert done.stdout.splitlines() == [
        "Set parameter realtime_factor failed: Parameter realtime_factor out of range Min: "
        "0.01, Max: 100.0, value: 0.0",
        "Set parameter morphology failed: Trying to set a read-only parameter: morphology.",
    ]
    other = tmp_path / "other.yaml"
    other.write_text("/vsr/other_node:\n  ros__parameters:\n    x: 1\n")
    refused(vsr(graph, "param", "load", SIM, str(other)), "no section for node '/vsr/sim_node'")
    refused(vsr(graph, "param", "describe", SIM, "nope"), "has no parameter 'nope'")
    refused(vsr(graph, "param", "dump", "/vsr/nobody", "--timeout", "1"),
            "node '/vsr/nobody' has no parameter services")  # fmt: skip


def test_interface_list_show_and_packages() -> None:
    out = run_vsr(["ros", "interface", "list"])
    lines = ok(out).splitlines()
    assert [line for line in lines if not line.startswith("    ")] == ["Messages:", "Services:",
                                                                       "Actions:"]  # fmt: skip
    assert "    vsr_interfaces/msg/VoxelSensors" in lines
    assert "    vsr_interfaces/action/Evolve" in lines[lines.index("Actions:") :]
    only = ok(run_vsr(["ros", "interface", "list", "-s"])).splitlines()
    assert only[0] == "Services:" and "    vsr_interfaces/srv/Prune" in only
    shown = ok(run_vsr(["ros", "interface", "show", "vsr_interfaces/msg/VoxelSensors"]))
    assert "std_msgs/Header header\n\tbuiltin_interfaces/Time stamp\n\t\tint32 sec\n\t\t" \
        "uint32 nanosec\n\tstring frame_id\nint32 x" in shown  # fmt: skip
    assert shown.startswith("# The sensor readings of one voxel")
    bare = ok(run_vsr(["ros", "interface", "show", "vsr_interfaces/srv/Prune", "--no-comments"]))
    assert "#" not in bare and "\n---\n" in bare
    package = ok(run_vsr(["ros", "interface", "package", "vsr_interfaces"])).split()
    assert "vsr_interfaces/srv/Prune" in package and "vsr_interfaces/action/Evolve" in package
    assert "vsr_interfaces" in ok(run_vsr(["ros", "interface", "packages"])).split()
    refused(run_vsr(["ros", "interface", "show", "std_msgs/msg/Nope"]),
            "Unknown interface 'std_msgs/msg/Nope'")  # fmt: skip
    refused(run_vsr(["ros", "interface", "show", "nopkg/msg/X"]), "Unknown package 'nopkg'")
    refused(run_vsr(["ros", "interface", "show", "a/b/c/d"]), "bad interface 'a/b/c/d'")


def test_run_names_a_missing_package_or_executable() -> None:
    """As ros2 run: an unknown package is named as such, not as a missing executable of it."""
    refused(run_vsr(["ros", "run", "nopkg", "x"]), "package 'nopkg' not found")
    refused(run_vsr(["ros", "run", "vsr_sim_pkg", "nox"]),
            "no executable 'nox' in package 'vsr_sim_pkg'")  # fmt: skip
    refused(run_vsr(["ros", "topic"]), "'topic' needs a subcommand: list, info, type, find, "
            "echo, hz, bw, pub (see: vsr ros topic --help)")  # fmt: skip


# -- the formatters against the ROS 2 documentation's examples, exactly --------------------------


def test_node_info_format_is_ros2s() -> None:
    """ros2 docs, "Understanding nodes": ``ros2 node info /my_turtle`` (sections abridged)."""
    sections = {s: [] for s in ins.NODE_SECTIONS}
    sections["Subscribers"] = [("/parameter_events", ["rcl_interfaces/msg/ParameterEvent"]),
                               ("/turtle1/cmd_vel", ["geometry_msgs/msg/Twist"])]  # fmt: skip
    sections["Action Servers"] = [("/turtle1/rotate_absolute",
                                   ["turtlesim/action/RotateAbsolute"])]  # fmt: skip
    assert ins.format_node_info("/my_turtle", sections) == (
        "/my_turtle\n"
        "  Subscribers:\n"
        "    /parameter_events: rcl_interfaces/msg/ParameterEvent\n"
        "    /turtle1/cmd_vel: geometry_msgs/msg/Twist\n"
        "  Publishers:\n"
        "  Service Servers:\n"
        "  Service Clients:\n"
        "  Action Servers:\n"
        "    /turtle1/rotate_absolute: turtlesim/action/RotateAbsolute\n"
        "  Action Clients:"
    )


def test_topic_info_and_param_formats_are_ros2s() -> None:
    """ros2 docs, "Understanding topics" and "Understanding parameters"."""
    info = {"type": "geometry_msgs/msg/Twist", "publisher_count": 1, "subscription_count": 2}
    assert ins.format_topic_info(info) == (
        "Type: geometry_msgs/msg/Twist\nPublisher count: 1\nSubscription count: 2")  # fmt: skip
    assert ins.format_value(150) == "Integer value is: 150"
    assert ins.format_value(0.5) == "Double value is: 0.5"
    assert ins.format_value(True) == "Boolean value is: True"
    assert ins.format_value(["a", "b"]) == "String values are: ['a', 'b']"
    descriptor = {"name": "background_b", "type": 2, "description": "Blue channel",
                  "read_only": False, "additional_constraints": "",
                  "floating_point_range": [], "integer_range": [{"from_value": 0,
                  "to_value": 255, "step": 1}]}  # fmt: skip
    assert ins.format_descriptor(descriptor) == (
        "Parameter name: background_b\n  Type: integer\n  Description: Blue channel\n"
        "  Constraints:\n    Min value: 0\n    Max value: 255\n    Step: 1")  # fmt: skip
    assert ins.param_dump({"a.b": 1, "c": "x"}, "/turtlesim") == {
        "/turtlesim": {"ros__parameters": {"a": {"b": 1}, "c": "x"}}}  # fmt: skip


def test_parameter_files_are_read_as_the_nodes_read_them() -> None:
    from vsr_sim_pkg.errors import VsrInputError

    doc = {"/**": {"ros__parameters": {"a": 1, "n": {"m": 2}}},
           "/vsr/sim_node": {"ros__parameters": {"a": 3}}}  # fmt: skip
    assert file_parameters(doc, "/vsr/sim_node", "f") == {"a": 3, "n.m": 2}
    assert file_parameters(doc, "/vsr/sim_node", "f", use_wildcard=False) == {"a": 3}
    assert file_parameters({"sim_node": {"ros__parameters": {"b": 1}}}, "/vsr/sim_node",
                               "f") == {"b": 1}  # fmt: skip
    with pytest.raises(VsrInputError, match="no ros__parameters mapping"):
        file_parameters({"/**": {"params": {}}}, "/vsr/sim_node", "f")
    with pytest.raises(VsrInputError, match="a mapping of node names, got list"):
        file_parameters([1], "/vsr/sim_node", "f")


def test_discovery_waits_until_the_graph_settles(monkeypatch) -> None:
    """A graph still changing keeps the wait going; a settled one ends it after SETTLE_S."""
    import time

    from vsr_evolution_pkg.graph import tools

    monkeypatch.setattr(tools, "SETTLE_S", 0.3)
    with tools.GraphSession("settle_test", signal_handlers=False) as session:
        changes = iter(range(8))  # the graph changes on the first 8 looks, then settles
        monkeypatch.setattr(session, "graph_snapshot", lambda: next(changes, "settled"))
        started = time.monotonic()
        assert session.discover(0.1)
        waited = time.monotonic() - started
        assert next(changes, "done") == "done"  # every change was seen
        assert waited >= 0.1 + 8 * 0.1 + 0.3 - 0.05
        monkeypatch.setattr(session, "graph_snapshot", lambda: "still")
        started = time.monotonic()
        assert not session.discover(0.1, lambda: False, timeout_s=0.2)
        assert time.monotonic() - started < 5.0  # bounded: absent stays absent


def test_a_late_subscriber_gets_the_latched_terrain(graph) -> None:
    """The episode has long started: /vsr/terrain still hands its one message to a new
    subscriber (transient local), the terrain's polyline as a LINE_STRIP."""
    from vsr_sim_pkg.terrain import build_terrain

    out = ok(vsr(graph, "topic", "echo", "/vsr/terrain", "--once", "--full-length"))
    (marker,) = yaml.safe_load(out.removesuffix("---\n"))["markers"]
    assert marker["ns"] == "terrain" and marker["type"] == 4  # LINE_STRIP
    points = [[p["x"], p["y"]] for p in marker["points"]]
    assert points == build_terrain("flat").points.tolist()
    info = ok(vsr(graph, "topic", "info", "/vsr/terrain", "-v", *SPIN))
    assert "  Durability: TRANSIENT_LOCAL" in info.split("Subscription count")[0]


def test_find_and_pkg_verbs(graph) -> None:
    assert ok(vsr(graph, "topic", "find", "vsr_interfaces/msg/RobotState", *SPIN)) == "/vsr/state\n"
    found = ok(vsr(graph, "service", "find", "lifecycle_msgs/srv/GetState", *SPIN)).split()
    assert found == [f"{SIM}/get_state"]
    assert ok(vsr(graph, "topic", "find", "std_msgs/msg/Bool", "-c", *SPIN)) == "0\n"
    refused(vsr(graph, "topic", "find", "std_msgs/msg/Nope"), "unknown msg type")
    exes = ok(run_vsr(["ros", "pkg", "executables", "vsr_sim_pkg"])).splitlines()
    assert "vsr_sim_pkg sim_node" in exes
    assert "vsr_interfaces" in ok(run_vsr(["ros", "pkg", "list"])).split()
    assert Path(ok(run_vsr(["ros", "pkg", "prefix", "vsr_interfaces"])).strip()).is_dir()
    refused(run_vsr(["ros", "pkg", "prefix", "nopkg"]), "Package not found: 'nopkg'")


def test_lifecycle_verbs(ros) -> None:
    ros.start("vsr_sim_pkg", "sim_node", duration=5.0)
    assert ros.call("status").state == "unconfigured"  # up
    assert ok(run_vsr(["ros", "lifecycle", "nodes", *SPIN], ros.env)).split() == [SIM]
    assert ok(run_vsr(["ros", "lifecycle", "get", SIM], ros.env)) == "unconfigured [1]\n"
    listed = ok(run_vsr(["ros", "lifecycle", "list", SIM], ros.env))
    assert listed.startswith("- configure [1]\n\tStart: unconfigured\n\tGoal: configuring\n")
    done = run_vsr(["ros", "lifecycle", "set", SIM, "configure"], ros.env)
    assert ok(done) == "Transitioning successful\n"
    assert ok(run_vsr(["ros", "lifecycle", "get", SIM], ros.env)) == "inactive [2]\n"
    refused(
        run_vsr(["ros", "lifecycle", "set", SIM, "fly"], ros.env),
        "Unknown transition requested 'fly', available ones are: cleanup, activate, shutdown",
    )
    refused(
        run_vsr(["ros", "lifecycle", "get", "/vsr/nobody", "--timeout", "1"], ros.env),
        "no lifecycle node '/vsr/nobody'",
    )
    refused(  # a node that is there, without a lifecycle (this test's own): said as such
        run_vsr(["ros", "lifecycle", "get", "/vsr/test_node", "--timeout", str(WAIT_S)], ros.env),
        "'/vsr/test_node' is not a lifecycle node (it offers no /vsr/test_node/get_state",
    )


def test_echo_with_a_type_waits_for_a_publisher_that_comes_later(graph) -> None:
    """ros2 topic echo TOPIC TYPE subscribes at once and waits (no default timeout): the
    message of a publisher that appears afterwards is printed."""
    from std_msgs.msg import String

    echo = subprocess.Popen([*VSR, "ros", "topic", "echo", "/test/later", "std_msgs/msg/String",
                             "--once", "--json"], cwd=ROOT, env=graph.env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        assert graph.spin_until(lambda: graph.node.count_subscribers("/test/later") == 1)
        pub = graph.node.create_publisher(String, "/test/later", 10)
        assert graph.spin_until(lambda: pub.get_subscription_count() == 1)
        pub.publish(String(data="late"))
        out, err = echo.communicate(timeout=2 * WAIT_S)
    finally:
        echo.kill()
    assert echo.returncode == 0, err
    assert json.loads(out) == {"data": "late"}


def test_every_graph_verb_takes_spin_time() -> None:
    """docs/interfaces.md: every verb that waits for discovery takes --spin-time (alias --wait);
    only run, launch, interface and pkg, which never look at the graph, do not."""
    from vsr_evolution_pkg.cli import build_parser

    parser = build_parser()
    ros = next(a for a in parser._subparsers._group_actions[0].choices["ros"]._actions
               if a.dest == "ros_command")  # fmt: skip
    checked = []
    for group, group_parser in ros.choices.items():
        if group in ("run", "launch", "interface", "pkg"):
            continue
        verbs = next(a for a in group_parser._actions if a.dest == f"{group}_command")
        for verb, verb_parser in verbs.choices.items():
            flags = {f for a in verb_parser._actions for f in a.option_strings}
            assert {"--spin-time", "--wait"} <= flags, f"vsr ros {group} {verb}"
            checked.append(f"{group} {verb}")
    assert {"param list", "param get", "param load", "topic echo", "lifecycle get"} <= set(checked)
    args = parser.parse_args(["ros", "param", "get", SIM, "duration", "--spin-time", "2"])
    assert args.spin_time == 2.0
    args = parser.parse_args(["ros", "param", "list", SIM, "--wait", "0.5"])
    assert args.spin_time == 0.5


def test_param_list_and_get_wait_spin_time_first(graph) -> None:
    out = ok(vsr(graph, "param", "get", SIM, "morphology", "--spin-time", "1"))
    assert out == "String value is: biped-4x3\n"
    assert "  duration" in ok(vsr(graph, "param", "list", SIM, "--wait", "1")).splitlines()


def test_a_wrong_type_is_named_at_once(graph) -> None:
    """A service or topic the graph knows by another type: one line naming both, exit 2, at
    once (not a timeout that says nothing of the type)."""
    import time

    start = time.monotonic()
    refused(vsr(graph, "service", "call", "/vsr/prune", "std_srvs/srv/Trigger", "{}"),
            "service '/vsr/prune' has type vsr_interfaces/srv/Prune, not std_srvs/srv/Trigger"
            )  # fmt: skip
    refused(vsr(graph, "topic", "echo", "/vsr/state", "std_msgs/msg/String", "--once",
                "--timeout", "30"),
            "topic '/vsr/state' has type vsr_interfaces/msg/RobotState, not std_msgs/msg/String"
            )  # fmt: skip
    assert time.monotonic() - start < 25  # neither waited for its timeout


def test_echo_names_the_type_of_a_publisher_that_comes_later(graph) -> None:
    """A publisher of another type heard after echo subscribed (slow discovery): the type
    is named then, not after the timeout as "got 0 of 1 messages"."""
    from std_msgs.msg import String

    echo = subprocess.Popen([*VSR, "ros", "topic", "echo", "/test/other", "std_msgs/msg/Header",
                             "--once", "--timeout", str(2 * WAIT_S)], cwd=ROOT, env=graph.env,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        assert graph.spin_until(lambda: graph.node.count_subscribers("/test/other") == 1)
        pub = graph.node.create_publisher(String, "/test/other", 10)
        graph.spin_until(lambda: echo.poll() is not None)
        out, err = echo.communicate(timeout=WAIT_S)
    finally:
        echo.kill()
        graph.node.destroy_publisher(pub)
    assert echo.returncode == 2, (out, err)
    assert err.strip().splitlines() == [
        "vsr: error: topic '/test/other' has type std_msgs/msg/String, not std_msgs/msg/Header"
    ]


def test_param_set_an_empty_string_and_an_unknown_name(graph) -> None:
    """ros2 param set NODE NAME '' sets an empty string (an empty criterion: none); a
    parameter the node does not have is named, with the ones it has."""
    node = "/vsr/central_controller_node"
    assert ok(vsr(graph, "param", "set", node, "prune_criterion", "weight")) == (
        "Set parameter successful\n")  # fmt: skip
    assert ok(vsr(graph, "param", "set", node, "prune_criterion", "")) == (
        "Set parameter successful\n")  # fmt: skip
    assert ok(vsr(graph, "param", "get", node, "prune_criterion")) == "String value is: \n"
    assert ok(vsr(graph, "param", "set", SIM, "hold_event", "")) == "Set parameter successful\n"
    got = json.loads(ok(vsr(graph, "param", "get", SIM, "hold_event", "--json")))
    assert got == {"hold_event": ""}
    assert ok(vsr(graph, "param", "set", SIM, "hold_event", "pruning")) == (
        "Set parameter successful\n")  # fmt: skip
    done = vsr(graph, "param", "set", SIM, "nonexistent", "1")
    refused(done, "node '/vsr/sim_node' has no parameter 'nonexistent'; it has: ")
    assert "duration" in done.stderr and "[]" not in done.stderr
