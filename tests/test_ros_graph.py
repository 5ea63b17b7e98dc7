"""The ROS 2 graph: sim and central controller nodes as processes; ``vsr episode --backend ros``.

Every test has its own ``ROS_DOMAIN_ID`` (reserved machine-wide: ``tests/rosgraph.py``; safe
under ``pytest -n 2`` and beside other runs), discovery on loopback, ``ROS_LOG_DIR`` in
``tmp_path``, and waits on graph matching (never on fixed sleeps).
"""

from __future__ import annotations

import json
import os
import signal
import string
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")

from rosgraph import ROOT, VSR, WAIT_S, reserve_domain, run_vsr  # noqa: E402

from vsr_evolution_pkg.graph.episode import ros_environment  # noqa: E402

_vsr = run_vsr

EPISODE = ["--controller", "centralized", "--genome", "random:1", "--duration", "3",
           "--t-start", "1", "--t-prune", "1.5"]  # fmt: skip


# --------------------------------------------------------------------------- equivalence
@pytest.mark.parametrize(
    "prune,hosting",
    [
        (["weight:0.5"], []),
        (["signal-variance:0.3:neuron"], []),
        (["signal-variance:0.3:neuron"], ["--same-process"]),
        (["signal-mean:0.5", "--fidelity", "2d-vsr-sim"], []),  # soft springs, re-pruned after t_p
        # the sim node's overrides: identical floats only if both reach it (soft's own step is 1)
        (["weight:0.5", "--springs", "soft", "--substeps", "2"], []),
        (["signal-mean:0.5", "--fidelity", "2d-vsr-sim", "--bodies", "squares"], []),
    ],
)
def test_episode_through_the_graph_gives_the_same_vx_as_simulate(
    tmp_path: Path, prune: list[str], hosting: list[str], ros_domain: int
) -> None:
    """Data-driven criteria also match: the controller node sees exactly the same steps.

    ``--same-process`` (the sim node inside the controller's process) changes nothing either,
    nor 2D-VSR-Sim's profile (its sensors in the sim node; tanh, round and re-pruning before
    every step after the prune call in the controller node).
    """
    env = ros_environment(ros_domain, tmp_path, None)
    flags = [*EPISODE, "--prune", *prune, "--terrain", "hilly-1-10-0"]
    sim = _vsr(["simulate", *flags, "--json"])
    assert sim.returncode == 0, sim.stderr
    ros = _vsr(["episode", "--backend", "ros", *flags, *hosting, "--json", "--domain-id",
                env["ROS_DOMAIN_ID"], "--log-dir", str(tmp_path / "log")], env=env)  # fmt: skip
    assert ros.returncode == 0, ros.stderr
    a, b = json.loads(sim.stdout), json.loads(ros.stdout)
    for key in (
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
        "params",
    ):
        assert b[key] == a[key], key  # identical floats: the same code on the same inputs
    assert b["backend"] == "ros" and b["wall_s"] > 0 and b["fidelity"] == a["fidelity"]
    soft = a["fidelity"] == "2d-vsr-sim" or "soft" in prune
    assert b["springs"] == a["springs"] == ("soft" if soft else "explicit")
    assert b["bodies"] == a["bodies"] == ("squares" if "squares" in prune else "vertices")
    if a["fidelity"] == "2d-vsr-sim":  # re-pruning went on after t_p: more than rho pruned
        assert a["active_connections"] < a["total_connections"] // 2


# --------------------------------------------------------------------------- controller node
def test_prune_service_answers_failures_and_the_node_keeps_running(ros) -> None:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from vsr_interfaces.msg import Actuation, SensorReadings
    from vsr_sim_pkg.morphology import parse_morphology
    from vsr_sim_pkg.ros_messages import readings_labels
    from vsr_sim_pkg.sensors import parse_sensor_config

    layout = parse_sensor_config("spined-touch-sighted", parse_morphology("biped-4x3"))
    ctrl = ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1",
                     prune_criterion="signal-mean", prune_rate=0.5)  # fmt: skip
    answer = ros.call("prune")
    assert not answer.success and "no readings" in answer.message

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    replies: list[Actuation] = []
    pub = ros.node.create_publisher(SensorReadings, "/vsr/readings", qos)
    sub = ros.node.create_subscription(Actuation, "/vsr/actuation", replies.append, qos)
    # Both directions matched, seen from both ends (discovery is asymmetric: our end can see
    # the node's reader before the node's writer sees ours, and an answer to an unmatched
    # reader is lost on a busy machine).
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 1
                          and sub.get_publisher_count() >= 1)  # fmt: skip
    deadline = time.monotonic() + WAIT_S
    while not ros.call("controller_status").matched:
        assert time.monotonic() < deadline, "the controller never matched our endpoints"
        ros.spin_until(lambda: False, 0.1)
    # a message built by rclpy's own generated class (what any ROS 2 tool would send)
    reading = SensorReadings(step=1, labels=list(readings_labels(layout)),
                             values=[0.0] * layout.n_readings)  # fmt: skip
    reading.header.stamp.nanosec, reading.header.frame_id = 16_666_667, "world"
    pub.publish(reading)
    assert ros.spin_until(lambda: replies)
    (reply,) = replies  # the actuation answers the same step, stamped with its time
    assert reply.step == 1 and len(reply.values) == 10
    assert (reply.header.stamp.sec, reply.header.stamp.nanosec) == (0, 16_666_667)
    assert reply.header.frame_id == "world"
    pub.publish(reading)  # a repeat (the sim resends a step it got no answer for)
    assert ros.spin_until(lambda: len(replies) == 2)
    assert replies[1].step == 1 and list(replies[1].values) == list(reply.values)
    assert ros.call("controller_status").step == 1  # answered from the cache, computed once

    # the request names the variant; a bad or stale request changes nothing
    answer = ros.call("prune", criterion="signal-mean", rate=1.5)
    assert not answer.success and "invalid pruning parameters" in answer.message
    answer = ros.call("prune", criterion="signal-mean", rate=0.5, run_id="another")
    assert not answer.success and "a request for run 'another'" in answer.message
    answer = ros.call("prune", criterion="signal-mean", rate=0.5, episode=2)
    assert not answer.success and "a request for episode 2" in answer.message
    total = answer.total_connections
    assert answer.active_connections == total > 0
    # an empty criterion: the node parameters (set at run time) name it
    params = AsyncParameterClient(ros.node, "/vsr/central_controller_node")
    assert ros.spin_until(params.services_are_ready)
    fut = params.set_parameters([Parameter("prune_rate", value=0.5)])
    assert ros.spin_until(fut.done)
    answer = ros.call("prune", episode=1)
    assert answer.success, answer.message
    assert answer.pruned == total - answer.active_connections and 0 < answer.pruned < total
    assert answer.total_connections == total
    status = ros.call("controller_status")
    assert status.pruned and status.episode == 1 and status.step == 1 and status.state == "running"
    assert status.active_connections == answer.active_connections
    answer = ros.call("prune")
    assert not answer.success and "already pruned" in answer.message
    assert ctrl.proc.poll() is None


# --------------------------------------------------------------------------- faults
def test_killed_controller_fails_the_episode_within_the_actuation_timeout(ros) -> None:
    from geometry_msgs.msg import PointStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    sim = ros.start("vsr_sim_pkg", "sim_node", duration=600.0, actuation_timeout_s=1.0)
    ctrl = ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
    qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    centres: list[object] = []
    events: list[str] = []
    ros.node.create_subscription(PointStamped, "/vsr/centre", centres.append, qos)
    ros.node.create_subscription(String, "/vsr/events", lambda m: events.append(m.data), qos)
    ros.start_episode()
    assert ros.spin_until(lambda: len(centres) > 20)
    ctrl.proc.kill()
    killed = time.monotonic()
    assert ros.spin_until(lambda: any(e.startswith("failed") for e in events))
    assert time.monotonic() - killed < 1.0 + 2.0
    status = ros.call("status")
    assert status.state == "failed" and "actuation_timeout_s" in status.error
    assert sim.proc.poll() is None  # the node keeps running (and can be cleaned up)
    assert ros.reset_episode()


def test_vsr_episode_reports_a_dead_controller(tmp_path: Path, monkeypatch) -> None:
    """The orchestrator notices its controller process dying and says so (exit 1, one line)."""
    import vsr_evolution_pkg.graph.episode as re_mod

    real = re_mod.start_node

    def start_broken(package, exe, params, env, logs, **kwargs):
        if exe == "central_controller_node":
            params = dict(params, morphology="no-such-shape")  # dies while starting
        return real(package, exe, params, env, logs, **kwargs)

    monkeypatch.setattr(re_mod, "start_node", start_broken)
    from vsr_evolution_pkg.evolution.episodes import EpisodeSpec

    spec = EpisodeSpec(controller="centralized", duration_s=3.0, t_start_s=1.0, genome="random:1")
    start = time.monotonic()
    with pytest.raises(re_mod.RosEpisodeError, match="central_controller_node exited"):
        re_mod.run_ros_episode(spec, domain_id=reserve_domain(), log_dir=tmp_path / "log",
                               actuation_timeout_s=1.0)  # fmt: skip
    assert time.monotonic() - start < 25


def _sim_awaiting_actuation(ros, actuation_timeout_s: float):
    """A sim node in an episode, waiting for the answer to its first readings: (its process,
    an Actuation publisher matched to it, the steps of the readings seen so far, that step)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from vsr_interfaces.msg import Actuation, SensorReadings

    sim = ros.start("vsr_sim_pkg", "sim_node", duration=1.0,
                    actuation_timeout_s=actuation_timeout_s)  # fmt: skip
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    readings: list[int] = []
    ros.node.create_subscription(SensorReadings, "/vsr/readings",
                                 lambda m: readings.append(m.step), qos)  # fmt: skip
    pub = ros.node.create_publisher(Actuation, "/vsr/actuation", qos)
    ros.start_episode()
    assert ros.spin_until(lambda: readings and pub.get_subscription_count() >= 1)
    return sim, pub, readings, readings[-1]


def test_bad_actuation_is_rejected_and_logged(ros) -> None:
    from vsr_interfaces.msg import Actuation

    sim, pub, readings, k = _sim_awaiting_actuation(ros, actuation_timeout_s=3.0)
    for _ in range(3):  # a flood: counted every time, warned once per kind
        pub.publish(Actuation(step=k, values=[0.0] * 3))  # wrong length
        pub.publish(Actuation(step=k, values=[float("nan")] * 10))  # NaN
    pub.publish(Actuation(step=k, values=[0.0] * 10))  # valid: the sim steps on
    assert ros.spin_until(lambda: len(readings) >= 2)
    status = ros.call("status")
    assert status.rejected_actuations == 6 and status.state == "running"
    assert sim.proc.poll() is None
    log = (ros.logs / "sim_node.out").read_text()
    assert log.count("rejected actuation") == 2, log
    assert "NaN or infinite" in log and "only counted" in log


def test_a_step_without_an_answer_is_sent_again(ros) -> None:
    """The first answer is withheld (as if lost to discovery): the sim publishes the step again
    after resend_after_s, the answer to the repeat lets it step on."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from vsr_interfaces.msg import Actuation, SensorReadings

    ros.start("vsr_sim_pkg", "sim_node", duration=1.0, resend_after_s=0.3)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    seen: list[int] = []
    pub = ros.node.create_publisher(Actuation, "/vsr/actuation", qos)

    def answer(m: SensorReadings) -> None:
        seen.append(m.step)
        if len(seen) > 1:  # ignore the very first message of step 1
            pub.publish(Actuation(step=m.step, values=[0.0] * 10))

    ros.node.create_subscription(SensorReadings, "/vsr/readings", answer, qos)
    ros.start_episode()
    deadline = time.monotonic() + WAIT_S
    while (status := ros.call("status")).state != "done":
        assert time.monotonic() < deadline, status.state
        ros.spin_until(lambda: False, 0.1)
    assert seen[:2] == [1, 1]  # the withheld step came again
    steps = [k for i, k in enumerate(seen) if i == 0 or seen[i - 1] != k]
    assert steps == list(range(1, 61))  # then every step once (more repeats on a slow machine)
    assert status.resends >= 1 and status.step == 60


@pytest.mark.parametrize(
    "package,exe,service",
    [
        ("vsr_sim_pkg", "sim_node", "status"),
        ("vsr_controller_pkg", "central_controller_node", "controller_status"),
        ("vsr_controller_pkg", "voxel_controller_host", "voxel_0_0/controller_status"),
    ],
)
def test_sigterm_stops_a_node_within_5_s(ros, package: str, exe: str, service: str) -> None:
    proc = ros.start(package, exe)
    ros.call(service)  # it answers (call asserts that): up and spinning
    proc.proc.send_signal(signal.SIGTERM)
    start = time.monotonic()
    proc.proc.wait(timeout=5.0)
    assert time.monotonic() - start < 5.0
    assert proc.proc.returncode in (0, -signal.SIGTERM), proc.tail()


def test_sigterm_while_starting_exits_cleanly(ros) -> None:
    proc = ros.start("vsr_sim_pkg", "sim_node")
    assert ros.spin_until(lambda: "sim_node" in ros.node.get_node_names())
    proc.proc.send_signal(signal.SIGTERM)
    proc.proc.wait(timeout=WAIT_S)  # clean, not fast: a loaded machine may take a while
    assert proc.proc.returncode in (0, -signal.SIGTERM), proc.tail()


# --------------------------------------------------------------------------- discovery profile
SERVE_ONCE = """
import os
import rclpy
from std_srvs.srv import Trigger
from vsr_sim_pkg.ros_runtime import use_node_profile
use_node_profile()  # what every node does before rclpy.init
print(os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"))
rclpy.init()
node = rclpy.create_node("profile_check")
node.create_service(Trigger, "check", lambda req, resp: setattr(resp, "message", "ok") or resp)
client = node.create_client(Trigger, "check")
assert client.wait_for_service(timeout_sec=30.0)
future = client.call_async(Trigger.Request())
rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
print(future.result().message)
"""


@pytest.mark.parametrize("given", [True, False], ids=["orchestrator", "node-default"])
def test_fast_dds_accepts_the_profiles(tmp_path: Path, ros_domain: int, given: bool) -> None:
    """The orchestrator's profile (fast discovery; servers wait up to 5 s for a new client's
    reply reader), or, where nobody gives one, the nodes' own (that wait alone): Fast DDS parses
    it without an error and a service answers under it. Fast DDS reports a typo in an element
    and then ignores the profile."""
    from vsr_evolution_pkg.graph.episode import FASTDDS_PROFILE
    from vsr_sim_pkg.ros_runtime import SERVICE_REPLY_PROFILE, USER_PROFILE_ENV

    profile = tmp_path / "fastdds.xml"
    profile.write_text(FASTDDS_PROFILE)
    env = ros_environment(ros_domain, tmp_path, profile if given else None)
    if not given:
        for name in (*USER_PROFILE_ENV, "RMW_IMPLEMENTATION"):
            env.pop(name, None)
    done = subprocess.run([sys.executable, "-c", SERVE_ONCE], env=env, capture_output=True,
                          text=True, timeout=WAIT_S, cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    used, answer = done.stdout.split()
    assert answer == "ok"
    assert SERVICE_REPLY_PROFILE in Path(used).read_text()
    assert (Path(used) == profile) is given
    assert "XMLPARSER" not in done.stderr and "Error" not in done.stderr, done.stderr


def test_nodes_leave_a_users_own_profile_alone(tmp_path: Path, monkeypatch) -> None:
    """A profile the user gives (either variable, or the file Fast DDS reads from the working
    directory), or another RMW, is not replaced by the nodes' default."""
    from vsr_sim_pkg.ros_runtime import USER_PROFILE_ENV, USER_PROFILE_FILE, use_node_profile

    monkeypatch.chdir(tmp_path)
    for name in (*USER_PROFILE_ENV, "RMW_IMPLEMENTATION"):
        monkeypatch.delenv(name, raising=False)
    for name in USER_PROFILE_ENV:
        monkeypatch.setenv(name, "/my/profile.xml")
        assert use_node_profile() is None
        assert os.environ[name] == "/my/profile.xml"
        monkeypatch.delenv(name)
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    assert use_node_profile() is None
    monkeypatch.delenv("RMW_IMPLEMENTATION")
    (tmp_path / USER_PROFILE_FILE).write_text("<profiles/>")
    assert use_node_profile() is None
    assert not any(os.environ.get(name) for name in USER_PROFILE_ENV)
    (tmp_path / USER_PROFILE_FILE).unlink()
    written = use_node_profile()
    assert written is not None and os.environ[USER_PROFILE_ENV[0]] == str(written)
    assert use_node_profile() is None  # now it is set: a second call changes nothing


# --------------------------------------------------------------------------- tooling, packaging
@pytest.mark.slow
def test_vsr_ros_run_and_introspection(ros) -> None:
    env = ros.env
    proc = subprocess.Popen([*VSR, "ros", "run", "vsr_sim_pkg", "sim_node"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        out = _vsr(["ros", "service", "call", "/vsr/status", "--json", "--timeout", "20"], env=env)
        assert out.returncode == 0, out.stderr
        assert json.loads(out.stdout)["state"] == "unconfigured"
        out = _vsr(["ros", "service", "call", "/vsr/sim_node/change_state",
                    "{transition: {label: configure}}", "--json"], env=env)  # fmt: skip
        assert out.returncode == 0 and json.loads(out.stdout)["success"] is True, out.stderr
        out = _vsr(["ros", "service", "call", "/vsr/status", "--json"], env=env)
        answer = json.loads(out.stdout)
        assert answer["state"] == "idle" and answer["n_voxels"] == 10
        out = _vsr(["ros", "node", "list", "--json", "--wait", "3"], env=env)
        assert {"name": "/vsr/sim_node"} in json.loads(out.stdout)["nodes"]
        out = _vsr(["ros", "topic", "list", "--json", "--wait", "3"], env=env)
        names = {t["name"] for t in json.loads(out.stdout)["topics"]}
        assert {"/vsr/readings", "/vsr/centre", "/vsr/voxel_0_0/sensors", "/clock"} <= names
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)


@pytest.mark.slow
def test_colcon_built_executables_run(ros, tmp_path: Path) -> None:
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.is_file():
        pytest.skip("colcon is not installed (run scripts/setup.sh)")
    build = subprocess.run(
        [str(colcon), "--log-base", str(tmp_path / "clog"), "build", "--base-paths", "ros_ws/src",
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install"),
         "--packages-select", "vsr_sim_pkg", "vsr_controller_pkg",
         "--packages-ignore", "vsr_interfaces",  # built into the venv by the set-up
         "--event-handlers", "console_direct-"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
        env=dict(os.environ, COLCON_HOME=str(tmp_path / "colcon-home")),
    )  # fmt: skip
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-2000:]
    for pkg, exe, service in (("vsr_sim_pkg", "sim_node", "status"),
                              ("vsr_controller_pkg", "central_controller_node",
                               "controller_status"),
                              ("vsr_controller_pkg", "voxel_controller_host",
                               "voxel_3_2/controller_status")):  # fmt: skip
        path = tmp_path / "install" / pkg / "lib" / pkg / exe
        assert os.access(path, os.X_OK), path
        out = tmp_path / f"{exe}.out"
        with out.open("wb") as fh:  # NUMBA_DEBUG_CACHE: a compile prints "data saved"
            proc = subprocess.Popen([str(path)], env=dict(ros.env, NUMBA_DEBUG_CACHE="1"),
                                    stdout=fh, stderr=subprocess.STDOUT)  # fmt: skip
        try:
            if pkg == "vsr_sim_pkg":
                assert ros.transition("configure")  # builds the world: loads the kernels
            ros.call(service)  # it answers (call asserts that)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=5)
        log = out.read_text(errors="replace")
        assert "data saved" not in log, log[-2000:]
        assert "data loaded" in log or pkg != "vsr_sim_pkg", log[-2000:]  # the sim's kernels


def test_parse_array_cdr_reads_any_float64_multiarray() -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

    from vsr_sim_pkg.ros_messages import array_cdr
    from vsr_sim_pkg.ros_runtime import parse_array_cdr

    data, offset = parse_array_cdr(array_cdr(0.25, np.arange(10.0), ("voxel",)))
    assert offset == 1 and data[0] == 0.25 and list(data[1:]) == list(range(10))
    dims = [MultiArrayDimension(label="abcde", size=2, stride=2),
            MultiArrayDimension(label="x", size=1, stride=1)]  # fmt: skip
    msg = Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=1), data=[3.0, 4.0, 5.0])
    data, offset = parse_array_cdr(serialize_message(msg))
    assert offset == 1 and list(data) == [3.0, 4.0, 5.0]
    with pytest.raises(ValueError):
        parse_array_cdr(serialize_message(msg)[:-8])


def test_non_finite_readings_are_refused_by_the_controller(ros) -> None:
    """A NaN reading is never computed on (it would poison the signal statistics and so the
    pruning): the controller refuses the message, warns once, counts it, and answers the next
    valid one; pruning after it succeeds."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from vsr_interfaces.msg import Actuation, SensorReadings
    from vsr_sim_pkg.morphology import parse_morphology
    from vsr_sim_pkg.ros_messages import readings_labels
    from vsr_sim_pkg.sensors import parse_sensor_config

    ctrl = ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1",
                     prune_criterion="abs-signal-mean", prune_rate=0.5)  # fmt: skip
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    answers: list[Actuation] = []
    ros.node.create_subscription(Actuation, "/vsr/actuation", answers.append, qos)
    pub = ros.node.create_publisher(SensorReadings, "/vsr/readings", qos)
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 1)
    layout = parse_sensor_config("spined-touch-sighted", parse_morphology("biped-4x3"))
    labels, n = list(readings_labels(layout)), layout.n_readings
    for bad in (float("nan"), float("inf")):
        pub.publish(SensorReadings(step=1, labels=labels, values=[0.5] * (n - 1) + [bad]))
    ros.spin_until(lambda: bool(answers), 1.0)
    assert not answers  # refused, not answered
    for step in (1, 2, 3):
        pub.publish(SensorReadings(step=step, labels=labels, values=[0.5] * n))
    assert ros.spin_until(lambda: len(answers) >= 3)
    assert all(np.all(np.isfinite(a.values)) for a in answers)
    status = ros.call("controller_status")
    assert status.rejected_messages == 2 and status.step == 3
    result = ros.call("prune")
    assert result.success, result.message
    log = (ros.logs / "central_controller_node.out").read_text()
    assert log.count("NaN or infinite") == 1  # warned once, then only counted
    assert ctrl.proc.poll() is None


def _random_words(rng: np.random.Generator, n: int) -> list[str]:
    alphabet = np.array(list(string.printable))
    return ["".join(rng.choice(alphabet, size=rng.integers(0, 12))) for _ in range(n)]


def _random_floats(rng: np.random.Generator, n: int) -> list[float]:
    special = np.array([np.nan, np.inf, -np.inf, 1e308, -1e308, 0.0, 1.0])
    values = rng.normal(0, 10, size=n)
    pick = rng.random(n) < 0.3
    values[pick] = rng.choice(special, size=int(pick.sum()))
    return values.tolist()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fuzzed_messages_and_service_calls_leave_the_controller_serving(
    controller_under_fuzz, seed: int
) -> None:
    """Random SensorReadings (any step up to 2^32 - 1, any length and labels, NaN/inf/huge
    values) and Prune requests (any criterion, rate, scope), 60 of each from a seeded generator:
    the node answers what is valid, refuses the rest with a reason, and keeps serving (a valid
    reading is still answered; it never dies). A step of 2^31 once built a 68 GB table."""
    from vsr_interfaces.msg import SensorReadings

    ros, pub, answers, labels, n = controller_under_fuzz
    rng = np.random.default_rng(seed)
    for _ in range(60):
        step = int(rng.choice([0, 1, 2**31, 2**32 - 1, int(rng.integers(0, 10**9))]))
        length = int(rng.choice([0, n - 1, n, n + 1, int(rng.integers(0, 100))]))
        names = labels if rng.random() < 0.5 else _random_words(rng, int(rng.integers(0, 4)))
        pub.publish(SensorReadings(step=step, labels=names, values=_random_floats(rng, length)))
    for _ in range(6):
        criterion = str(rng.choice(["weight", "random", "signal-variance", *_random_words(rng, 2)]))
        rate = _random_floats(rng, 1)[0]
        scope = str(rng.choice(["network", "layer", "neuron", *_random_words(rng, 1)]))
        # a lost answer (a new client's reply reader not yet matched by the server, under
        # load) is asked for again: pruning twice does no harm here, only the answer counts
        result = ros.call("prune", again=True, criterion=criterion, rate=rate, scope=scope)
        assert result.success or result.message, (criterion, rate, scope)
    before = len(answers)
    pub.publish(SensorReadings(step=10**6 + seed, labels=labels, values=[0.5] * n))
    assert ros.spin_until(lambda: len(answers) > before)
    assert all(np.all(np.isfinite(a.values)) for a in answers)
    assert ros.procs[0].proc.poll() is None
    status = ros.call("controller_status")
    assert status.rejected_messages > 0


@pytest.fixture
def controller_under_fuzz(ros):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from vsr_interfaces.msg import Actuation, SensorReadings
    from vsr_sim_pkg.morphology import parse_morphology
    from vsr_sim_pkg.ros_messages import readings_labels
    from vsr_sim_pkg.sensors import parse_sensor_config

    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:2")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    answers: list = []
    ros.node.create_subscription(Actuation, "/vsr/actuation", answers.append, qos)
    pub = ros.node.create_publisher(SensorReadings, "/vsr/readings", qos)
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 1)
    layout = parse_sensor_config("spined-touch-sighted", parse_morphology("biped-4x3"))
    return ros, pub, answers, list(readings_labels(layout)), layout.n_readings


def test_fuzzed_actuation_leaves_the_simulator_stepping(ros) -> None:
    """80 random Actuation messages (any step, length, NaN/inf/huge values) while the sim waits
    for step k's answer: each is applied only if valid for step k, the rest are refused and
    counted; a valid answer still steps the sim on, and the node never dies."""
    from vsr_interfaces.msg import Actuation

    sim, pub, readings, k = _sim_awaiting_actuation(ros, actuation_timeout_s=30.0)
    rng = np.random.default_rng(7)
    for _ in range(80):
        step = int(rng.choice([k + 1, k + 2, 2**32 - 1, int(rng.integers(0, 10**9))]))
        length = int(rng.choice([0, 9, 11, int(rng.integers(0, 40))]))
        pub.publish(Actuation(step=step, values=_random_floats(rng, length)))
    pub.publish(Actuation(step=k, values=[float("nan")] * 10))
    pub.publish(Actuation(step=k, values=[0.0] * 10))  # valid: the sim steps on
    assert ros.spin_until(lambda: len(readings) >= 2 and readings[-1] > k)
    status = ros.call("status")
    assert status.rejected_actuations >= 1 and status.state == "running"
    assert sim.proc.poll() is None
