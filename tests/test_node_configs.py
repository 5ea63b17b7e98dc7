"""Node parameter files (``<pkg>/config/*.yaml``, installed into ``share/<pkg>/config``): every
node starts from its file and holds its values; the files are keyed ``/**`` so a renamed node
reads them too; parameters are typed, ranged and read-only where the node cannot change them."""

from __future__ import annotations

import json
import subprocess

import pytest
import yaml

pytestmark = pytest.mark.ros
pytest.importorskip("rclpy")

from rosgraph import ROOT, VSR, WAIT_S, run_vsr  # noqa: E402

NODES = {  # file -> (package, executable, node name)
    "sim_node.yaml": ("vsr_sim_pkg", "sim_node", "/vsr/sim_node"),
    "central_controller_node.yaml": (
        "vsr_controller_pkg",
        "central_controller_node",
        "/vsr/central_controller_node",
    ),
    "voxel_controller_node.yaml": (
        "vsr_controller_pkg",
        "voxel_controller_node",
        "/vsr/voxel_controller_node",
    ),
    "evolution_node.yaml": ("vsr_evolution_pkg", "evolution_node", "/vsr/evolution_node"),
}


def _file(name: str):
    return ROOT / NODES[name][0] / "config" / name


def _start(ros, package: str, exe: str, *ros_args: str) -> subprocess.Popen:
    return subprocess.Popen([*VSR, "ros", "run", package, exe, "--ros-args", *ros_args],
                            env=ros.env, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip


def _param(*args: str, env: dict) -> subprocess.CompletedProcess:
    return run_vsr(["ros", "param", *args, "--timeout", str(WAIT_S)], env=env, timeout=WAIT_S + 30)


def test_every_package_config_belongs_to_a_node_and_is_installed() -> None:
    found = sorted(p.name for pkg in ("vsr_sim_pkg", "vsr_controller_pkg", "vsr_evolution_pkg")
                   for p in (ROOT / pkg / "config").glob("*.yaml"))  # fmt: skip
    assert found == sorted(NODES)
    for name, (package, _exe, _node) in NODES.items():
        data = yaml.safe_load(_file(name).read_text())
        assert list(data) == ["/**"], f"{name} is not keyed /** (a renamed node would miss it)"
        assert "config/*.yaml" in (ROOT / package / "setup.py").read_text()
        venv_copy = ROOT / ".venv" / "share" / package / "config" / name
        if venv_copy.parent.is_dir():
            assert venv_copy.read_text() == _file(name).read_text()


@pytest.mark.parametrize("name", sorted(NODES))
def test_node_starts_from_its_parameter_file(ros, name: str) -> None:
    expected = yaml.safe_load(_file(name).read_text())["/**"]["ros__parameters"]
    package, exe, node = NODES[name]
    proc = _start(ros, package, exe, "--params-file", str(_file(name)))
    try:
        got = _param("get", node, *expected, "--json", env=ros.env)
        assert got.returncode == 0, got.stderr
        assert json.loads(got.stdout) == expected
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_sim_node_parameters_mean_what_they_say(ros) -> None:
    """Renamed, from the /** file; read-only and out-of-range sets refused with the reason; a
    run-time parameter changes; a bad start-up value is one error line and exit 2."""
    proc = _start(
        ros,
        "vsr_sim_pkg",
        "sim_node",
        "--params-file",
        str(_file("sim_node.yaml")),
        "-r",
        "__node:=walker",
        "-r",
        "__ns:=/lab",
        "-p",
        "duration:=12",
    )
    try:
        got = _param("get", "/lab/walker", "duration", "terrain", "--json", env=ros.env)
        assert got.returncode == 0, got.stderr
        assert json.loads(got.stdout) == {"duration": 12, "terrain": "flat"}
        refused = _param("set", "/lab/walker", "morphology", "worm-5x2", env=ros.env)
        assert refused.returncode != 0 and "read-only" in refused.stdout + refused.stderr
        refused = _param("set", "/lab/walker", "duration", "-3", env=ros.env)  # -3.0: the range
        assert refused.returncode != 0 and "out of range Min: 0.01" in refused.stdout, (
            refused.stdout + refused.stderr)  # fmt: skip
        refused = _param("set", "/lab/walker", "marker_every", "2.5", env=ros.env)
        assert refused.returncode != 0 and "an integer" in refused.stdout + refused.stderr
        assert _param("set", "/lab/walker", "duration", "30", env=ros.env).returncode == 0
        got = _param("get", "/lab/walker", "duration", "morphology", "--json", env=ros.env)
        assert json.loads(got.stdout) == {"duration": 30, "morphology": "biped-4x3"}
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    bad = subprocess.run([*VSR, "ros", "run", "vsr_sim_pkg", "sim_node", "--ros-args", "-p",
                          "mode:=fast"], env=ros.env, cwd=ROOT, capture_output=True, text=True,
                         timeout=WAIT_S)  # fmt: skip
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == [
        "sim_node: error: mode = 'fast' is not allowed: one of lockstep, realtime"
    ]


def test_an_integer_for_a_double_parameter_stays_a_double(ros, tmp_path) -> None:
    """ros2cli and YAML read ``3`` as an integer: a double parameter takes it as 3.0 (set, load
    and start-up) and keeps its type; an integral double is an integer parameter's integer; any
    other type is refused naming the value and the type expected."""
    node = "/vsr/sim_node"
    proc = _start(ros, "vsr_sim_pkg", "sim_node", "-p", "duration:=12")
    try:
        assert _param("get", node, "duration", env=ros.env).stdout == "Double value is: 12.0\n"
        done = _param("set", node, "duration", "3", env=ros.env)
        assert done.stdout == "Set parameter successful\n", done.stderr
        assert _param("get", node, "duration", env=ros.env).stdout == "Double value is: 3.0\n"
        described = _param("describe", node, "duration", env=ros.env).stdout
        assert described.splitlines()[1] == "  Type: double"
        file = tmp_path / "params.yaml"
        file.write_text("/**:\n  ros__parameters:\n    duration: 2\n    marker_every: 3.0\n")
        done = _param("load", node, str(file), env=ros.env)
        assert done.returncode == 0, done.stdout + done.stderr
        dumped = yaml.safe_load(_param("dump", node, env=ros.env).stdout)[node]["ros__parameters"]
        assert type(dumped["duration"]) is float and dumped["duration"] == 2.0
        assert type(dumped["marker_every"]) is int and dumped["marker_every"] == 3
        done = _param("set", node, "duration", "abc", env=ros.env)
        assert done.returncode == 1 and done.stdout == (
            "Setting parameter failed: duration = 'abc' has the wrong type: expected a double, "
            "got a string\n")  # fmt: skip
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    bad = subprocess.run([*VSR, "ros", "run", "vsr_sim_pkg", "sim_node", "--ros-args", "-p",
                          "duration:=abc"], env=ros.env, cwd=ROOT, capture_output=True,
                         text=True, timeout=WAIT_S)  # fmt: skip
    assert bad.returncode == 2
    line = bad.stderr.strip().splitlines()[-1]
    assert line.startswith("sim_node: error: duration = 'abc' is not allowed: a number in "), line


@pytest.mark.parametrize(
    "exe,node,extra",
    [
        ("central_controller_node", "/vsr/central_controller_node", []),
        ("voxel_controller_node", "/vsr/voxel_controller_node", ["-p", "x:=0", "-p", "y:=0"]),
    ],
)
def test_controller_parameters_mean_what_they_say(ros, exe: str, node: str,
                                                  extra: list[str]) -> None:  # fmt: skip
    """The controllers' parameters are typed and ranged too: what builds the network is
    read-only, the pruning parameters change at run time within their range and choices."""
    proc = _start(ros, "vsr_controller_pkg", exe, *extra)
    try:
        refused = _param("set", node, "genome", "random:9", env=ros.env)
        assert refused.returncode != 0 and "read-only" in refused.stdout + refused.stderr
        refused = _param("set", node, "prune_rate", "1.5", env=ros.env)  # rclpy's own range check
        assert refused.returncode != 0 and "out of range Min: 0.0, Max: 1.0" in refused.stdout
        refused = _param("set", node, "prune_scope", "everything", env=ros.env)
        assert refused.returncode != 0 and "network, layer, neuron" in refused.stdout + (
            refused.stderr)  # fmt: skip
        assert _param("set", node, "prune_rate", "1", env=ros.env).returncode == 0
        assert _param("set", node, "prune_criterion", "weight", env=ros.env).returncode == 0
        got = _param("get", node, "prune_rate", "prune_criterion", "--json", env=ros.env)
        assert json.loads(got.stdout) == {"prune_rate": 1, "prune_criterion": "weight"}
        assert _param("get", node, "prune_rate", env=ros.env).stdout == "Double value is: 1.0\n"
        assert _param("set", node, "prune_criterion", "", env=ros.env).returncode == 0
        got = _param("get", node, "prune_criterion", "--json", env=ros.env)
        assert json.loads(got.stdout) == {"prune_criterion": ""}
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    bad = subprocess.run([*VSR, "ros", "run", "vsr_controller_pkg", exe, "--ros-args", *extra,
                          "-p", "layers:=-1"], env=ros.env, cwd=ROOT, capture_output=True,
                         text=True, timeout=WAIT_S)  # fmt: skip
    assert bad.returncode == 2, bad.stderr
    line = bad.stderr.strip().splitlines()[-1]  # one line naming the value and what is allowed
    # the value and what is allowed, once (rclpy's own wording of the range is not repeated)
    assert line == f"{exe}: error: layers = -1 is not allowed: an integer in [0, 16]", line


def test_start_up_names_are_read_as_rcl_reads_them(tmp_path) -> None:
    """-p/--param NAME:=VALUE inside --ros-args (not after its --), and the names of each
    --params-file section that is the node's; an unreadable file gives none."""
    from vsr_sim_pkg.ros_params import start_up_names

    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    a: 1\n    n: {m: 2}\n"
                      "other_node:\n  ros__parameters:\n    z: 3\n")  # fmt: skip
    argv = ["sim_node", "-p", "x:=0", "--ros-args", "-p", "duration:=3", "--param", "b:=x",
            "--params-file", str(params), "--params-file", str(tmp_path / "missing.yaml"),
            "--", "-p", "after:=1"]  # fmt: skip
    assert start_up_names(argv, ["/vsr/sim_node"]) == ["duration", "b", "a", "n.m"]
    assert start_up_names(["sim_node"], ["/vsr/sim_node"]) == []
    # several nodes of one process: each file section of any of them, a name once
    assert start_up_names(argv, ["/vsr/sim_node", "/vsr/other_node"]) == [
        "duration", "b", "a", "n.m", "z"]  # fmt: skip


@pytest.mark.parametrize(
    ("package", "exe", "args", "typo", "meant", "whose"),
    [
        ("vsr_sim_pkg", "sim_node", [], "duration_s", "duration", "this node's"),
        ("vsr_evolution_pkg", "evolution_node", [], "popp", "pop", "this node's"),
        # one process, two nodes, one command line: the sim's duration is no controller's, and
        # the controller's with_sim no sim's, yet neither is unknown to the process
        ("vsr_controller_pkg", "central_controller_node",
         ["-p", "with_sim:=true", "-p", "duration:=3.0"], "durtion", "duration",
         "this process's nodes'"),
    ],
)  # fmt: skip
def test_an_unknown_start_up_parameter_is_named(
    ros, package: str, exe: str, args: list[str], typo: str, meant: str, whose: str
) -> None:
    """rclpy ignores a parameter no node declares; the process warns, naming it and the one
    that was likely meant, and runs on (a typo ran the default episode unnoticed)."""
    proc = subprocess.Popen([*VSR, "ros", "run", package, exe, "--ros-args", *args, "-p",
                             f"{typo}:=3"], env=ros.env, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    import threading

    watchdog = threading.Timer(WAIT_S, proc.kill)  # no warning: stderr ends, the test fails
    watchdog.start()
    try:
        line = ""
        for line in proc.stderr:  # the warning comes while the node starts
            if "unknown parameter" in line:
                break
        assert f"unknown parameter {typo} (did you mean {meant}?) given at start-up, ignored: " \
            f"{whose} parameters are " in line, line  # fmt: skip
        assert proc.poll() is None  # it runs on
    finally:
        watchdog.cancel()
        proc.terminate()
        proc.wait(timeout=10)
