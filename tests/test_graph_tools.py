"""``vsr ros topic echo|hz``, ``vsr ros param list|get|set`` and ``vsr bag record`` on a live graph.

A sim node and a central controller node run as processes in a private ``ROS_DOMAIN_ID``; the
tools run as ``vsr`` subprocesses in that domain. Waits are on the graph (subscription counts),
never on fixed sleeps.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")

from rosgraph import ROOT, VSR, WAIT_S  # noqa: E402

from vsr_evolution_pkg.graph.recorder import message_time  # noqa: E402
from vsr_sim_pkg import ros_messages as rm  # noqa: E402


def _vsr(ros, args: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(VSR + args, capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env=ros.env)  # fmt: skip


_spawned: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_leftover_processes():
    """A tool still running when its test failed (a timeout) is killed, not left behind."""
    yield
    while _spawned:
        proc = _spawned.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


def _spawn(ros, args: list[str]) -> subprocess.Popen:
    proc = subprocess.Popen([*VSR, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, env=ros.env)  # fmt: skip
    _spawned.append(proc)
    return proc


def _start_episode(ros) -> None:
    ros.start_episode()


def test_param_list_get_set_on_a_running_node(ros) -> None:
    ros.start("vsr_sim_pkg", "sim_node", duration=7.0)
    assert ros.call("status").state == "unconfigured"  # up
    got = _vsr(ros, ["ros", "param", "get", "/vsr/sim_node", "duration", "morphology", "--json"])
    assert got.returncode == 0, got.stderr
    assert json.loads(got.stdout) == {"duration": 7.0, "morphology": "biped-4x3"}
    listed = _vsr(ros, ["ros", "param", "list", "/vsr/sim_node", "--json"])
    assert listed.returncode == 0, listed.stderr
    assert {"duration", "terrain", "sensors", "seed"} <= set(json.loads(listed.stdout))
    done = _vsr(ros, ["ros", "param", "set", "/vsr/sim_node", "duration", "2.5"])
    assert done.returncode == 0 and done.stdout == "Set parameter successful\n", done.stderr
    got = _vsr(ros, ["ros", "param", "get", "/vsr/sim_node", "duration", "--json"])
    assert json.loads(got.stdout) == {"duration": 2.5}
    missing = _vsr(ros, ["ros", "param", "get", "/vsr/sim_node", "no_such", "--timeout", "5"])
    assert missing.returncode == 2 and "no parameter 'no_such'" in missing.stderr
    absent = _vsr(ros, ["ros", "param", "get", "/vsr/nobody", "x", "--timeout", "1"])
    assert absent.returncode == 2 and "no parameter services" in absent.stderr
    relative = _vsr(ros, ["ros", "param", "get", "sim_node", "x"])
    assert relative.returncode == 2 and "fully qualified" in relative.stderr


def test_echo_hz_and_live_recording_of_an_episode(ros, tmp_path: Path) -> None:
    ros.start("vsr_sim_pkg", "sim_node", duration=2.0)
    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
    assert ros.transition("configure")  # the sim's topics exist from configure on
    wanted = ("/vsr/actuation", "/vsr/state", "/vsr/readings", "/vsr/centre", "/clock")
    assert ros.spin_until(lambda: all(ros.node.count_publishers(t) >= 1 for t in wanted))
    # every published topic's subscribers before the recorder (the controller's, on some)
    before = {name: ros.node.count_subscribers(name)
              for name, _ in ros.node.get_topic_names_and_types()
              if (name.startswith("/vsr/") or name == "/clock")
              and ros.node.count_publishers(name) > 0}  # fmt: skip
    bag = tmp_path / "live"
    recorder = _spawn(ros, ["bag", "record", "-o", str(bag), "--until-done", "--json"])
    echo = _spawn(
        ros, ["ros", "topic", "echo", "/vsr/centre", "--count", "3", "--json", "--timeout", "40"]
    )
    # the episode starts once the recorder subscribes to every topic (and the echo to the centre)
    for name, n in before.items():
        k = n + (2 if name == "/vsr/centre" else 1)
        assert ros.spin_until(lambda t=name, k=k: ros.node.count_subscribers(t) >= k, 20), name
    _start_episode(ros)
    out, err = echo.communicate(timeout=2 * WAIT_S)
    assert echo.returncode == 0, err
    messages = [json.loads(line) for line in out.splitlines()]
    assert len(messages) == 3
    assert messages[0]["header"]["frame_id"] == rm.FRAME_ID
    assert {"x", "y", "z"} <= set(messages[0]["point"])
    out, err = recorder.communicate(timeout=2 * WAIT_S)
    assert recorder.returncode == 0, err
    stats = json.loads(out)
    assert stats["stopped_by"] == "event: done"
    steps = round(2.0 * 60)  # 60 control steps per second
    assert stats["topics"]["/vsr/centre"] >= steps, stats
    assert stats["start_s"] == 0.0 and abs(stats["duration_s"] - 2.0) < 0.02
    info = _vsr(ros, ["bag", "info", str(bag), "--json"])
    assert info.returncode == 0, info.stderr
    topics = json.loads(info.stdout)["topics"]
    names = {t["name"] for t in topics}
    assert {"/vsr/centre", "/clock", "/vsr/readings", "/vsr/actuation", "/vsr/events"} <= names
    assert "/vsr/voxel_0_0/sensors" in names
    # the live bag is the in-process recording of the same episode, step for step
    npz = tmp_path / "local.npz"
    sim = _vsr(ros, ["simulate", "--controller", "centralized", "--genome", "random:1",
                     "--duration", "2", "--t-start", "1", "--record", str(npz)])  # fmt: skip
    assert sim.returncode == 0, sim.stderr
    from vsr_evolution_pkg.analysis.bags import read_bag
    from vsr_sim_pkg.recording import Recording

    live, local = read_bag(bag), Recording.load(npz)
    assert live.n_steps == local.n_steps
    np.testing.assert_array_equal(live.morphology.grid, local.morphology.grid)
    np.testing.assert_array_equal(live.t, local.t)
    for name in ("centre", "corners", "area_ratio", "touch", "actuation"):
        np.testing.assert_array_equal(getattr(live, name), getattr(local, name), err_msg=name)
    sent = ~np.isnan(live.readings).any(axis=1)  # none before the first controlled step
    assert sent.sum() >= live.n_steps - 2
    np.testing.assert_array_equal(live.readings[sent], local.readings[sent])


def test_hz_reports_a_rate_and_no_publisher_is_a_clear_error(ros) -> None:
    ros.start("vsr_sim_pkg", "sim_node", duration=600.0)
    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
    assert ros.transition("configure")  # the sim's topics exist from configure on
    hz = _spawn(
        ros, ["ros", "topic", "hz", "/clock", "--duration", "1.5", "--timeout", "40", "--json"]
    )
    assert ros.spin_until(lambda: ros.node.count_subscribers("/clock") >= 1)
    _start_episode(ros)
    out, err = hz.communicate(timeout=2 * WAIT_S)
    assert hz.returncode == 0, err
    result = json.loads(out)
    assert result["messages"] > 50 and result["rate_hz"] > 50  # lockstep runs far above 50 Hz
    nobody = _vsr(ros, ["ros", "topic", "echo", "/vsr/nothing", "--timeout", "1"])
    assert nobody.returncode == 2 and "no publisher of topic '/vsr/nothing'" in nobody.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_recording_leaves_a_readable_bag(ros, tmp_path: Path, sig) -> None:
    ros.start("vsr_sim_pkg", "sim_node", duration=600.0)
    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
    assert ros.transition("configure")  # the sim's topics exist from configure on
    bag = tmp_path / "cut"
    recorder = _spawn(ros, ["bag", "record", "-o", str(bag), "--json"])
    for name in ("/vsr/state", "/vsr/centre", "/vsr/metadata"):
        assert ros.spin_until(lambda n=name: ros.node.count_subscribers(n) >= 1, 20), name
    _start_episode(ros)
    centres = []
    from geometry_msgs.msg import PointStamped

    ros.node.create_subscription(PointStamped, "/vsr/centre", centres.append, 1000)
    assert ros.spin_until(lambda: len(centres) > 120, 30)  # two seconds of sim time at least
    recorder.send_signal(sig)
    out, err = recorder.communicate(timeout=WAIT_S)
    assert recorder.returncode == 0, err
    assert json.loads(out)["stopped_by"] == "signal"
    from vsr_evolution_pkg.analysis.bags import bag_info, read_bag

    rec = read_bag(bag)
    assert rec.n_steps > 10  # (the recorder lags a lockstep sim: what it had is kept)
    assert bag_info(bag)["metadata"]["complete"] is False  # cut short, and says so


def test_recording_nothing_is_a_clear_error(ros, tmp_path: Path) -> None:
    rec = _vsr(ros, ["bag", "record", "-o", str(tmp_path / "b"), "--duration", "1"])
    assert rec.returncode == 2 and "recorded no message" in rec.stderr
    again = _vsr(ros, ["bag", "record", "-o", str(tmp_path / "b"), "--duration", "1"])
    assert again.returncode == 2 and "exists already" in again.stderr


def test_message_time_reads_the_sim_time_of_every_stamped_layout() -> None:
    from vsr_sim_pkg.world import control_time

    t, k = control_time(741), 741  # a control step's time: given back exactly
    assert message_time(rm.CLOCK, rm.serialize(rm.clock_msg(t))) == t
    assert message_time(rm.POINT_STAMPED, rm.serialize(rm.centre_msg(t, [1.0, 2.0]))) == t
    state = rm.state_cdr(t, k, [1.0, 2.0], np.zeros((2, 4, 2)), np.ones(2), np.zeros(2),
                         np.zeros(2))  # fmt: skip
    assert message_time(rm.ROBOT_STATE, state) == t
    assert message_time(rm.ACTUATION, rm.actuation_codec(2).encode(t, k, [0.5, -0.5])) == t
    sensors = rm.voxel_sensors_codec(0, 0, ("area",)).encode(t, k, [0.5])
    assert message_time(rm.VOXEL_SENSORS, sensors) == t
    markers = rm.voxel_markers_cdr(t, np.zeros((2, 4, 2)), np.ones(2))
    assert message_time(rm.MARKER_ARRAY, markers) == t
    other = 12.345  # not a control step's time: the stamp's nanoseconds
    assert message_time(rm.CLOCK, rm.serialize(rm.clock_msg(other))) == other
    assert message_time(rm.STRING, rm.serialize(rm.string_msg("done"))) is None
    assert message_time(rm.ACTUATION, b"\x00\x01") is None


def test_fill_sets_request_fields_and_names_what_is_wrong() -> None:
    from vsr_evolution_pkg.graph.tools import fill, service_class
    from vsr_sim_pkg.errors import VsrInputError

    prune = service_class("vsr_interfaces/srv/Prune")
    request = fill(prune.Request(), {"criterion": "weight", "rate": 1, "episode": 2})
    assert (request.criterion, request.rate, request.episode) == ("weight", 1.0, 2)
    with pytest.raises(VsrInputError, match=r"request has no field 'ratio': allowed are run_id, "
                       r"episode, criterion, rate, scope"):  # fmt: skip
        fill(prune.Request(), {"ratio": 0.5})
    with pytest.raises(VsrInputError, match=r"bad request.rate 'half': the field is double"):
        fill(prune.Request(), {"rate": "half"})
    with pytest.raises(VsrInputError, match=r"bad request.episode -1: the field is uint32"):
        fill(prune.Request(), {"episode": -1})
    with pytest.raises(VsrInputError, match=r"bad request.criterion True: the field is string"):
        fill(prune.Request(), {"criterion": True})
    with pytest.raises(VsrInputError, match="must be a mapping"):
        fill(prune.Request(), ["weight"])
    with pytest.raises(VsrInputError, match="bad srv type 'vsr_interfaces/msg/Prune'"):
        service_class("vsr_interfaces/msg/Prune")


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))


class _LossyClient:
    """A Trigger client whose first ``lost`` answers never come (a dropped response)."""

    def __init__(self, srv_name: str, lost: int) -> None:
        from std_srvs.srv import Trigger

        self.srv_name, self.lost, self.calls, self.srv_type = srv_name, lost, 0, Trigger

    def call_async(self, request):
        from rclpy.task import Future
        from std_srvs.srv import Trigger

        self.calls += 1
        future = Future()
        if self.calls > self.lost:
            future.set_result(Trigger.Response(success=True, message=str(self.calls)))
        return future


@pytest.mark.parametrize("read_only", ["/vsr/voxel_0_0/controller_status",
                                       "/vsr/sim_node/get_state",
                                       "/vsr/sim_node/get_available_transitions",
                                       "/vsr/sim_node/list_parameters",
                                       "/vsr/sim_node/describe_parameters"])  # fmt: skip
def test_call_services_asks_a_read_only_service_again(monkeypatch, read_only: str) -> None:
    """A lost status (or lifecycle state, or parameter list) answer is asked for again; a lost
    start is not (it changes state)."""
    from vsr_evolution_pkg.graph import tools as graph_tools
    from vsr_evolution_pkg.graph.tools import GraphSession

    monkeypatch.setattr(graph_tools, "RESEND_S", 0.1)
    status = _LossyClient(read_only, lost=2)
    start = _LossyClient("/vsr/sim_node/change_state", lost=1)
    waits: list[None] = []
    with GraphSession("resend_test", signal_handlers=False) as session:
        answers = session.call_services([status, start], 1.0, lambda: waits.append(None))
    assert answers[0].success and answers[0].message == "3" and status.calls == 3
    assert answers[1] is None and start.calls == 1
    assert waits  # on_wait ran between spins


@pytest.mark.parametrize("read_only", [True, False])
def test_wait_future_asks_again_only_when_read_only(monkeypatch, read_only: bool) -> None:
    """A parameter list (read-only) whose first answer is lost is asked for again; a parameter
    set is asked once and ends in a clear error."""
    from vsr_evolution_pkg.graph import tools as graph_tools
    from vsr_evolution_pkg.graph.tools import GraphSession
    from vsr_sim_pkg.errors import VsrInputError

    monkeypatch.setattr(graph_tools, "RESEND_S", 0.1)
    client = _LossyClient("/vsr/sim_node/list_parameters", lost=1)
    with GraphSession("wait_future_test", signal_handlers=False) as session:
        if read_only:
            answer = session.wait_future(lambda: client.call_async(None), 1.0, "list", True)
            assert answer.message == "2" and client.calls == 2
        else:
            with pytest.raises(VsrInputError, match=r"set did not answer within 0\.5 s"):
                session.wait_future(lambda: client.call_async(None), 0.5, "set")
            assert client.calls == 1


def test_a_session_keeps_its_clients() -> None:
    """One client per service for the whole session: a new one would need matching again by
    the server, whose answers to an unmatched reader are dropped."""
    from std_srvs.srv import Trigger

    from vsr_evolution_pkg.graph.tools import GraphSession

    with GraphSession("clients_test", signal_handlers=False) as session:
        first = session.client(Trigger, "/vsr/a/start")
        assert session.client(Trigger, "/vsr/a/start") is first
        assert session.client(Trigger, "/vsr/b/start") is not first
