"""Distributed controllers through the ROS 2 graph, the sim node's observer topics and recording.

Same isolation as tests/test_ros_graph.py (its ``ros`` fixture: a private ``ROS_DOMAIN_ID`` per
test, loopback discovery, logs in ``tmp_path``, waits on matching, never fixed sleeps).
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from vsr_controller_pkg.controllers import (
    VoxelNetworkController,
    build_controller,
    controller_params,
)
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config

SHORT = ["--genome", "random:1", "--duration", "2", "--t-start", "0.5", "--t-prune", "1"]


# --------------------------------------------------------------------------- core, no ROS
@pytest.mark.parametrize(
    "arch,sensors",
    [("homo-distributed", "uniform"), ("hetero-distributed", "spined-touch-sighted")],
)
@pytest.mark.parametrize("prune", ["signal-variance:0.3:neuron", "random:0.5", "weight:0.4:layer"])
def test_voxel_networks_give_the_floats_of_the_in_process_controller(
    arch: str, sensors: str, prune: str
) -> None:
    """One VoxelNetworkController per voxel, signals passed with the one-step delay, equals the
    batched DistributedController bit for bit, pruning (per voxel, own seed) included."""
    m = parse_morphology("biped-4x3")
    s = parse_sensor_config(sensors, m)
    theta = np.random.default_rng(1).uniform(-1, 1, controller_params(arch, m, s, 1, 2))
    batched = build_controller(arch, m, s, 1, 2, theta, prune=prune, t_prune_s=0.5, seed=3)
    voxels = [VoxelNetworkController(arch, m, s, 1, 2, theta, v, prune, seed=3)
              for v in range(m.n_voxels)]  # fmt: skip
    twins = [VoxelNetworkController(arch, m, s, 1, 2, theta, v, prune, seed=3)
             for v in range(m.n_voxels)]  # fmt: skip
    outputs: list[np.ndarray | None] = [None] * m.n_voxels
    rng = np.random.default_rng(0)
    for k in range(1, 61):
        t = k / 60
        r = rng.normal(size=(1, s.n_readings))
        a = batched(t, r)[0]
        if t + 1e-9 >= 0.5 and not voxels[0].pruned:
            for v in voxels + twins:
                v.prune(t)
        given = [{d: outputs[j] if j >= 0 else None for d, j in v.neighbours.items()}
                 for v in voxels]  # fmt: skip
        ys = [v.step(t, r[0, v.readings], v.comm_input(g)) for v, g in zip(voxels, given)]
        fast = [v.step_from(t, r[0, v.readings], g) for v, g in zip(twins, given)]
        assert all(np.array_equal(a_, b_) for a_, b_ in zip(ys, fast))  # the node's hot path
        outputs = [y[1:] for y in ys]
        assert np.array_equal(a, [y[0] for y in ys]), k
    for key in ("active_connections", "total_connections", "multiply_adds"):
        assert sum(v.efficiency()[key] for v in voxels) == batched.efficiency(0)[key]


# --------------------------------------------------------------------------- graph
rclpy = pytest.importorskip("rclpy")
from rosgraph import VSR, WAIT_S, reserve_domain, run_vsr  # noqa: E402

from vsr_evolution_pkg.graph.episode import ros_environment  # noqa: E402

_domain, _vsr = reserve_domain, run_vsr

KEYS = (
    "vx",
    "vx_pre",
    "vx_post",
    "centre",
    "centres",
    "steps",
    "vx_window",
    "prune",
    "pruned_at",
    "active_connections",
    "total_connections",
    "multiply_adds",
    "params",
)


def _episode(tmp_path: Path, flags: list[str]) -> dict:
    env = ros_environment(_domain(), tmp_path, None)
    out = _vsr(["episode", "--backend", "ros", *flags, "--json", "--domain-id",
                env["ROS_DOMAIN_ID"], "--log-dir", str(tmp_path / "log")], env=env)  # fmt: skip
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


pytestmark = pytest.mark.ros


@pytest.mark.parametrize(
    "controller,hosting,fidelity",
    [
        ("homo-distributed", "host", "described"),
        ("hetero-distributed", "host", "described"),
        ("hetero-distributed", "same-process", "described"),
        ("hetero-distributed", "process", "described"),
        ("hetero-distributed", "host", "2d-vsr-sim"),  # re-pruned every step after the call
    ],
)
def test_distributed_episode_through_the_graph_gives_the_floats_of_simulate(
    tmp_path: Path, controller: str, hosting: str, fidelity: str
) -> None:
    flags = ["--controller", controller, *SHORT, "--prune", "abs-signal-mean:0.5:neuron",
             "--terrain", "hilly-1-10-0", "--fidelity", fidelity]  # fmt: skip
    sim = _vsr(["simulate", *flags, "--json"])
    assert sim.returncode == 0, sim.stderr
    a = json.loads(sim.stdout)
    hosting_flags = ["--same-process"] if hosting == "same-process" else ["--voxel-nodes", hosting]
    b = _episode(tmp_path, [*flags, *hosting_flags])
    for key in KEYS:
        assert b[key] == a[key], key
    assert b["signal_update"] == "delayed" and b["backend"] == "ros"
    assert a["fidelity"] == b["fidelity"] == fidelity


def test_the_sim_node_records_the_bag_of_simulate(tmp_path: Path) -> None:
    """Same genome, terrain, pruning: the node's bag reads back into the in-process arrays."""
    from vsr_evolution_pkg.analysis.bags import read_bag

    flags = ["--controller", "homo-distributed", *SHORT, "--prune", "signal-mean:0.5",
             "--terrain", "hilly-1-10-0"]  # fmt: skip
    sim = _vsr(["simulate", *flags, "--record", str(tmp_path / "inproc"), "--json"])
    assert sim.returncode == 0, sim.stderr
    b = _episode(tmp_path, [*flags, "--record", str(tmp_path / "graph")])
    assert b["record"] == str(tmp_path / "graph")
    x, y = read_bag(tmp_path / "inproc"), read_bag(tmp_path / "graph")
    for name in ("t", "centre", "corners", "area_ratio", "touch", "readings", "actuation"):
        assert np.array_equal(getattr(x, name), getattr(y, name)), name
    assert x.events == y.events and [e for _, e in y.events] == ["pruning"]
    assert x.morphology == y.morphology and x.terrain.name == y.terrain.name
    assert np.array_equal(x.terrain.points, y.terrain.points)


def test_voxel_prune_service_refuses_and_the_node_keeps_running(ros) -> None:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from vsr_interfaces.msg import Actuation, VoxelSensors

    node = ros.start("vsr_controller_pkg", "voxel_controller_node", x=0, y=0, genome="random:2",
                     prune_criterion="signal-mean", prune_rate=0.5)  # fmt: skip
    answer = ros.call("voxel_0_0/prune")
    assert not answer.success and "no readings" in answer.message
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    replies: list[tuple[float, int]] = []
    pub = ros.node.create_publisher(VoxelSensors, "/vsr/voxel_0_0/sensors", qos)
    sub = ros.node.create_subscription(
        Actuation,
        "/vsr/voxel_0_0/actuation",
        lambda m: replies.append((m.step, len(m.values))),
        qos,
    )
    # Both directions matched, seen from both ends (discovery is asymmetric: an answer to a
    # reader the node's writer has not matched yet is lost on a busy machine).
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 1
                          and sub.get_publisher_count() >= 1)  # fmt: skip
    deadline = time.monotonic() + WAIT_S
    while not ros.call("voxel_0_0/controller_status").matched:
        assert time.monotonic() < deadline, "the voxel node never matched our endpoints"
        ros.spin_until(lambda: False, 0.1)
    layout = parse_sensor_config("uniform", parse_morphology("biped-4x3"))
    labels = list(layout.voxel_labels(0))  # voxel (0, 0)
    # first step: signals are zeros
    pub.publish(VoxelSensors(x=0, y=0, step=1, labels=labels, values=[0.0] * len(labels)))
    assert ros.spin_until(lambda: replies)
    assert replies == [(1, 1)]

    params = AsyncParameterClient(ros.node, "/vsr/voxel_controller_node")
    assert ros.spin_until(params.services_are_ready)
    fut = params.set_parameters([Parameter("prune_scope", value="everything")])
    assert ros.spin_until(fut.done)
    (result,) = fut.result().results  # refused by the parameter's choices, naming them
    assert not result.successful and "network, layer, neuron" in result.reason
    answer = ros.call("voxel_0_0/prune", criterion="signal-mean", rate=0.5, scope="everything")
    assert not answer.success and "invalid pruning parameters" in answer.message
    fut = params.set_parameters([Parameter("prune_scope", value="neuron")])
    assert ros.spin_until(fut.done)
    answer = ros.call("voxel_0_0/prune")  # another data-driven variant: no statistics for it
    assert not answer.success and "needs signal statistics" in answer.message
    fut = params.set_parameters([Parameter("prune_scope", value="network")])
    assert ros.spin_until(fut.done)
    answer = ros.call("voxel_0_0/prune")
    assert answer.success, answer.message
    assert answer.pruned > 0 and answer.active_connections < answer.total_connections
    answer = ros.call("voxel_0_0/prune")
    assert not answer.success and "already pruned" in answer.message
    status = ros.call("voxel_0_0/controller_status")
    assert status.pruned and (status.x, status.y) == (0, 0) and status.step == 1
    assert node.proc.poll() is None


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_realtime_sim_publishes_the_observer_topics_and_closes_its_bag_on_a_signal(
    ros, tmp_path: Path, sig: signal.Signals
) -> None:
    """Realtime mode steps with no controller at all (zero actuation); a viewer gets markers
    (terrain and voxels), states and the latched metadata; SIGTERM or SIGINT (which rclpy
    turns into a KeyboardInterrupt inside a callback) leaves a readable bag."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from vsr_evolution_pkg.analysis.bags import read_bag
    from vsr_interfaces.msg import RobotState

    bag = tmp_path / "live"
    sim = ros.start("vsr_sim_pkg", "sim_node", mode="realtime", duration=600.0,
                    record=str(bag), marker_every=2)  # fmt: skip
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)  # fmt: skip
    states: list[RobotState] = []
    markers: list[str] = []
    meta: list[str] = []
    ros.node.create_subscription(RobotState, "/vsr/state", states.append, qos)
    ros.node.create_subscription(
        MarkerArray, "/vsr/markers", lambda m: markers.extend(x.ns for x in m.markers), qos
    )
    ros.node.create_subscription(String, "/vsr/metadata", lambda m: meta.append(m.data), latched)
    assert ros.transition("configure")  # builds the world, opens the topics
    assert ros.spin_until(lambda: meta)
    assert json.loads(meta[0])["morphology_name"] == "biped-4x3"
    assert ros.transition("activate")  # realtime: no controller needed
    assert ros.spin_until(lambda: len(states) > 10 and "terrain" in markers
                          and "voxels" in markers)  # fmt: skip
    last = states[-1]
    assert len(last.corners) == 8 * len(last.area_ratios) == 80 and len(last.touch) == 10
    assert last.header.frame_id == "world" and last.step > states[0].step
    status = ros.call("status")
    assert status.mode == "realtime" and status.recording
    sim.proc.send_signal(sig)
    assert sim.proc.wait(timeout=WAIT_S) == 0
    rec = read_bag(bag)
    assert rec.n_steps > 10 and rec.t[0] == 0.0 and np.all(np.diff(rec.t) > 0)
    assert np.all(rec.actuation[0] == 0.0)  # (later rows: whatever valid actuation came in)


def test_sim_cleanup_closes_the_bag_and_the_next_episode_records_to_a_new_one(
    ros, tmp_path: Path
) -> None:
    from vsr_evolution_pkg.analysis.bags import read_bag

    bag = tmp_path / "ep"
    ros.start("vsr_sim_pkg", "sim_node", mode="realtime", duration=0.5, record=str(bag))
    ros.start_episode()
    deadline = time.monotonic() + WAIT_S
    while ros.call("status").state != "done":
        assert time.monotonic() < deadline
        ros.spin_until(lambda: False, 0.1)
    assert ros.reset_episode()
    ros.start_episode()
    assert ros.reset_episode()  # mid-episode: closed, marked incomplete
    assert read_bag(bag).n_steps == 31 + 1  # the placement and the steps to 0.5 s
    assert read_bag(tmp_path / "ep-2").n_steps >= 1


def test_vsr_ros_run_resolves_the_voxel_controller_node(ros) -> None:
    """``vsr ros run`` finds the new executable like ``ros2 run`` (venv ament index, lib/)."""
    import subprocess

    proc = subprocess.Popen([*VSR, "ros", "run", "vsr_controller_pkg",
                             "voxel_controller_node", "--ros-args", "-p", "x:=3", "-p", "y:=2",
                             "-p", "architecture:=hetero-distributed", "-p",
                             "sensors:=spined-touch-sighted"], env=ros.env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        status = ros.call("voxel_3_2/controller_status")
        assert (status.x, status.y) == (3, 2) and status.step == 0 and not status.pruned
        assert status.state == "waiting" and status.params > 0
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)


def test_voxel_nodes_flag_offers_every_hosting() -> None:
    """The CLI spells ``ros_episode.VOXEL_HOSTING`` out (to stay fast to import): same list."""
    from vsr_evolution_pkg.cli import build_parser
    from vsr_evolution_pkg.graph.episode import VOXEL_HOSTING

    episode = build_parser()._subparsers._group_actions[0].choices["episode"]
    action = next(a for a in episode._actions if a.dest == "voxel_nodes")
    assert tuple(action.choices) == VOXEL_HOSTING


def test_bench_ros_reports_every_configuration(ros_domain: int) -> None:
    """``vsr bench ros --json`` runs each configuration and reports its steps (no timing)."""
    import os

    env = os.environ | {"ROS_DOMAIN_ID": str(ros_domain)}
    out = run_vsr(["bench", "ros", "--duration", "1", "--repeats", "1", "--json"], env=env,
                  timeout=240)  # fmt: skip
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    graph = ["centralized", "centralized_same_process", "distributed", "distributed_same_process"]
    assert set(result) == {*graph, "in_process", "transport"}
    for name in [*graph, "in_process"]:
        assert result[name]["steps"] == 60, name  # 1 s at 60 Hz
        assert result[name]["steps_per_s"] > 0
    # the same random genome and flat terrain: the configurations agree on the robot's v_x
    assert result["distributed"]["vx"] == result["distributed_same_process"]["vx"]
    assert result["centralized"]["vx"] == result["centralized_same_process"]["vx"]
    assert result["centralized"]["vx"] == result["in_process"]["vx"]


def test_same_process_with_one_process_per_voxel_is_refused(tmp_path: Path) -> None:
    out = _vsr(["episode", "--controller", "homo-distributed", "--sensors", "uniform",
                "--duration", "1", "--same-process", "--voxel-nodes", "process"])  # fmt: skip
    assert out.returncode == 2
    assert "one process per voxel" in out.stderr and "Traceback" not in out.stderr
