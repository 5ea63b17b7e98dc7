"""``vsr bag play``: a bag's messages published on the live graph again, exactly as stored."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")

from rosgraph import ROOT, VSR, WAIT_S, run_vsr  # noqa: E402


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    """A 1 s episode recorded in-process (61 steps)."""
    path = tmp_path_factory.mktemp("play") / "bag"
    done = run_vsr(["simulate", "--controller", "centralized", "--genome", "random:1",
                    "--duration", "1", "--record", str(path)], timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return path


def test_play_publishes_every_message_of_a_topic_as_recorded(ros, bag: Path) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message

    from vsr_evolution_pkg.analysis.bags import bag_messages
    from vsr_interfaces.msg import RobotState

    got: list = []
    ros.node.create_subscription(
        RobotState,
        "/vsr/state",
        got.append,
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
    )
    player = subprocess.Popen(
        [*VSR, "bag", "play", str(bag), "/vsr/state", "--fast", "--json",
         "--wait-for-subscribers", str(WAIT_S)],
        cwd=ROOT, env=ros.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    stored = [deserialize_message(raw, RobotState)
              for topic, _, _, raw in bag_messages(bag) if topic == "/vsr/state"]  # fmt: skip
    assert len(stored) == 61
    assert ros.spin_until(lambda: len(got) == len(stored) or player.poll() not in (None, 0))
    out, err = player.communicate(timeout=WAIT_S)
    assert player.returncode == 0, err
    stats = json.loads(out)
    assert stats["topics"] == {"/vsr/state": 61} and stats["unmatched"] == []
    assert [m.step for m in got] == [m.step for m in stored] == list(range(61))
    assert [m.centre_x for m in got] == [m.centre_x for m in stored]
    assert [list(m.corners) for m in got] == [list(m.corners) for m in stored]
    assert got[-1].header.stamp == stored[-1].header.stamp


def test_play_refuses_a_pattern_matching_nothing_and_a_missing_bag(ros, bag: Path) -> None:
    nothing = run_vsr(["bag", "play", str(bag), "/nothing"], ros.env)
    assert nothing.returncode == 2
    assert f"no message of {bag} is on a topic matching /nothing" in nothing.stderr
    missing = run_vsr(["bag", "play", str(bag) + "-not-there"], ros.env)
    assert missing.returncode == 2 and "No such file or directory" in missing.stderr
    bad = run_vsr(["bag", "play", str(bag), "--rate", "0"], ros.env)
    assert bad.returncode == 2 and "--rate" in bad.stderr


# ------------------------------------------------------------------------------------------------
# ros2 bag play's flags: --clock, --topics, --loop, --start-offset; the play -> record round trip

#: How far a message may arrive from its due time (relative to the first), and a use_sim_time
#: clock from the stamp of the message being handled, on a loaded 2-core machine (the player
#: paces against the wall clock from the start, so lateness does not add up).
TIMING_TOL_S = 0.3
#: How far from the original a latched message may be logged when re-recorded (sim seconds:
#: the recorder dates it by the messages it heard last, in the order they came).
LATCHED_LOG_TOL_S = 0.1


def _reliable(depth: int = 1000):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def _listen_to_state_and_metadata(ros) -> tuple[list[int], list[str]]:
    """The steps of the /vsr/state messages and the texts of the (latched) /vsr/metadata ones
    that ``ros``'s test node will get."""
    from std_msgs.msg import String

    from vsr_interfaces.msg import RobotState
    from vsr_sim_pkg.ros_runtime import latched_qos

    states: list[int] = []
    meta: list[str] = []
    ros.node.create_subscription(RobotState, "/vsr/state", lambda m: states.append(m.step),
                                 _reliable())  # fmt: skip
    ros.node.create_subscription(String, "/vsr/metadata", lambda m: meta.append(m.data),
                                 latched_qos(1))  # fmt: skip
    return states, meta


def _player(env: dict[str, str], bag: Path, *args: str) -> subprocess.Popen:
    """``vsr bag play BAG ARGS --json``, waiting for subscribers before the first message."""
    return subprocess.Popen(
        [*VSR, "bag", "play", str(bag), *args, "--json", "--wait-for-subscribers", str(WAIT_S)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _finished(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=2 * WAIT_S)
    assert proc.returncode == 0, err
    return json.loads(out)


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _by_topic(messages: list) -> dict[str, list]:
    out: dict[str, list] = {}
    for topic, msgtype, ts, raw in messages:
        out.setdefault(topic, []).append((msgtype, ts, raw))
    return out


@pytest.fixture(scope="module")
def replayed(bag: Path, tmp_path_factory) -> Path:
    """``bag`` played (``--rate 5``) into ``vsr bag record``: the re-recorded bag."""
    import signal

    from rosgraph import RosHarness

    tmp = tmp_path_factory.mktemp("replayed")
    ros = RosHarness(tmp)
    out = tmp / "re"
    try:
        recorder = subprocess.Popen([*VSR, "bag", "record", "-o", str(out), "--json"], cwd=ROOT,
                                    env=ros.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True)  # fmt: skip
        try:
            stats = _finished(_player(ros.env, bag, "--rate", "5"))
        finally:
            # the player ends once every message was acknowledged, i.e. is queued for the
            # recorder, which takes what is queued before it closes the bag
            recorder.send_signal(signal.SIGINT)
        recorded = _finished(recorder)
    finally:
        ros.close()
    assert stats["unmatched"] == [] and stats["loops"] == 1
    assert recorded["topics"] == stats["topics"] and recorded["lost"] == {}
    assert recorded["missed_start"] == {} and recorded["start_s"] == 0.0
    assert recorded["duration_s"] == pytest.approx(1.0, abs=1e-9)
    return out


def test_a_played_bag_records_back_message_for_message(bag: Path, replayed: Path) -> None:
    """Same topics, and per topic the same messages in the same order at the same log times.

    Not bit for bit, by design: the middleware pads each serialised message to a multiple of 4
    bytes (ros2 bag record stores the same padding). The recorder logs a message at its stamp
    (sim time), so the log-time gaps are the original's exactly, except on the latched topics
    (the run description, the terrain and its copies in later keyframes) and for the terrain's
    markers: their stamp is when they were made, so they are logged at the sim time reached
    when they came, within :data:`LATCHED_LOG_TOL_S` of the original."""
    from vsr_evolution_pkg.analysis.bags import bag_messages
    from vsr_evolution_pkg.graph.player import latched_topics
    from vsr_evolution_pkg.graph.recorder import resent_state

    original, again = _by_topic(bag_messages(bag)), _by_topic(bag_messages(replayed))
    assert sorted(again) == sorted(original)
    latched = latched_topics(bag, set(original))
    assert {"/vsr/metadata"} <= latched
    for topic, messages in original.items():
        got = again[topic]
        assert [m[0] for m in got] == [m[0] for m in messages], topic
        padded = [raw + b"\0" * (-len(raw) % 4) for _, _, raw in messages]
        assert [raw for _, _, raw in got] == padded, topic
        for (msgtype, ts, raw), (_, logged, _) in zip(messages, got):
            if topic in latched or resent_state(msgtype, raw):
                assert abs(logged - ts) / 1e9 <= LATCHED_LOG_TOL_S, (topic, ts, logged)
            else:
                assert logged == ts, (topic, ts, logged)


def test_analyze_finds_the_same_features_in_the_re_recorded_bag(
    bag: Path, replayed: Path, tmp_path: Path
) -> None:
    import csv

    import numpy as np

    from vsr_evolution_pkg.analysis.bags import read_bag

    done = run_vsr(["analyze", str(bag), str(replayed), "--out", str(tmp_path / "a"),
                    "--windows", "0:1", "--json"], timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    first, second = csv.DictReader((tmp_path / "a" / "features.csv").open())
    assert first["source"] == str(bag) and second["source"] == str(replayed)
    assert {k: v for k, v in first.items() if k != "source"} == {
        k: v for k, v in second.items() if k != "source"
    }
    a, b = read_bag(bag), read_bag(replayed)
    for name in ("t", "centre", "corners", "area_ratio", "touch", "readings", "actuation"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _recorder(ros, out: Path, *topics: str) -> subprocess.Popen:
    """``vsr bag record -o OUT TOPICS --json``, running (its node on the graph) for 2 s: a
    recorder started before the player, as one is."""
    proc = subprocess.Popen([*VSR, "bag", "record", "-o", str(out), *topics, "--json"], cwd=ROOT,
                            env=ros.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    assert ros.spin_until(lambda: "vsr_bag_recorder" in ros.node.get_node_names()
                          or proc.poll() is not None)  # fmt: skip
    ros.spin_until(lambda: proc.poll() is not None, 2.0)
    assert proc.poll() is None, proc.communicate()
    return proc


def _stopped(proc: subprocess.Popen) -> tuple[dict, str]:
    import signal

    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=2 * WAIT_S)
    assert proc.returncode == 0, err
    return json.loads(out), err


def test_play_waits_for_a_running_recorder_by_default(ros, bag: Path, tmp_path: Path) -> None:
    """No --wait-for-subscribers: the player still waits for discovery, so a recorder already
    running subscribes to every topic before the first message and gets the whole bag (at
    once, it got only what came after its subscriptions matched, lost: {} and no warning)."""
    recorder = _recorder(ros, tmp_path / "re")
    try:
        player = subprocess.Popen([*VSR, "bag", "play", str(bag), "--rate", "5", "--json"],
                                  cwd=ROOT, env=ros.env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)  # fmt: skip
        out, err = player.communicate(timeout=2 * WAIT_S)
    finally:
        recorded, rec_err = _stopped(recorder)
    assert player.returncode == 0 and "warning" not in err, err
    stats = json.loads(out)
    assert stats["unmatched"] == [] and stats["messages"] == sum(stats["topics"].values())
    assert recorded["topics"] == stats["topics"], rec_err
    assert recorded["lost"] == {} and recorded["missed_start"] == {} and recorded["start_s"] == 0.0
    assert "warning" not in rec_err


def test_play_warns_in_one_line_about_topics_nobody_subscribed_to(ros, bag: Path) -> None:
    done = run_vsr(["bag", "play", str(bag), "/vsr/state", "--fast", "--json"], ros.env)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines() == [
        "vsr: warning: nobody subscribed to /vsr/state before the first message (their "
        "messages go to no one); to wait for subscribers still to come, give "
        "--wait-for-subscribers SECONDS"
    ]
    assert json.loads(done.stdout)["unmatched"] == ["/vsr/state"]
    # --wait-for-subscribers 0 chose not to wait: no advice to wait, the topics still listed
    done = run_vsr(["bag", "play", str(bag), "/vsr/state", "--fast", "--json",
                    "--wait-for-subscribers", "0"], ros.env)  # fmt: skip
    assert done.returncode == 0 and "warning" not in done.stderr, done.stderr
    assert json.loads(done.stdout)["unmatched"] == ["/vsr/state"]


def test_a_played_clock_records_without_false_losses(ros, bag: Path, tmp_path: Path) -> None:
    """``--clock``'s 40 Hz /clock (best effort, ticking between the 60 Hz steps) recorded beside
    the state: no loss reported for it (its jumps of 1-2 steps once read as 104 lost)."""
    recorder = _recorder(ros, tmp_path / "clocked", "/clock", "/vsr/state")
    try:
        stats = _finished(_player(ros.env, bag, "--topics", "/vsr/state", "--clock"))
    finally:
        recorded, err = _stopped(recorder)
    assert stats["unmatched"] == [] and stats["clock_messages"] >= 10
    assert recorded["lost"] == {} and "lost" not in err, err
    assert recorded["topics"]["/vsr/state"] == 61 and recorded["topics"]["/clock"] >= 10


def test_clock_drives_a_use_sim_time_node_at_the_bags_pace(ros, bag: Path) -> None:
    """``--clock``: a ``use_sim_time`` node's clock follows the stamps of the messages it gets;
    the bag's own /clock is not played; the messages come at the bag's pace."""
    import time

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from vsr_interfaces.msg import RobotState

    sim_time = [Parameter("use_sim_time", value=True)]
    node = rclpy.create_node("sim_time_node", context=ros.session.context,
                             parameter_overrides=sim_time)  # fmt: skip
    ros.executor.add_node(node)
    got: list[tuple[int, int, float]] = []  # stamp, the node's clock, arrival (monotonic)
    node.create_subscription(RobotState, "/vsr/state", lambda m: got.append(
        (_ns(m.header.stamp), node.get_clock().now().nanoseconds, time.monotonic())),
        _reliable())  # fmt: skip
    clocks: list[int] = []
    best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    ros.node.create_subscription(Clock, "/clock", lambda m: clocks.append(_ns(m.clock)),
                                 best_effort)  # fmt: skip
    player = _player(ros.env, bag, "--topics", "/vsr/state", "/clock", "--clock")
    assert ros.spin_until(lambda: len(got) == 61 or player.poll() not in (None, 0))
    stats = _finished(player)
    end = 1_000_000_000  # the last stamp: the clock's last tick
    assert ros.spin_until(lambda: clocks[-1:] == [end] and node.get_clock().now().nanoseconds
                          == end, 10)  # fmt: skip
    assert stats["topics"] == {"/vsr/state": 61}  # the recorded /clock: not played
    assert stats["clock_hz"] == 40.0 and stats["clock_messages"] >= 10
    # The pass-start tick is 0; /clock is best effort, so under load a tick sent before this
    # reader matched the player may be lost: the first one heard is then a later one.
    assert clocks == sorted(clocks) and 0 <= clocks[0] <= TIMING_TOL_S * 1e9, clocks[:3]
    stamps = [s for s, _, _ in got]
    assert stamps == sorted(stamps) and len(stamps) == 61
    worst_clock = max(abs(clock - s) for s, clock, _ in got) / 1e9
    assert worst_clock <= TIMING_TOL_S, worst_clock
    late = [abs((t - got[0][2]) - (s - got[0][0]) / 1e9) for s, _, t in got]
    assert max(late) <= TIMING_TOL_S, max(late)
    node.destroy_node()


def test_start_offset_skips_what_comes_before_it_but_the_latched_topics(ros, bag: Path) -> None:
    states, meta = _listen_to_state_and_metadata(ros)
    player = _player(ros.env, bag, "/vsr/state", "/vsr/metadata", "--start-offset", "0.51",
                     "--fast")  # fmt: skip
    assert ros.spin_until(lambda: len(states) == 30 or player.poll() not in (None, 0))
    stats = _finished(player)
    assert states == list(range(31, 61))  # t = 31/60 s is the first at or after 0.51 s
    assert len(meta) == 1 and json.loads(meta[0])["morphology_name"] == "biped-4x3"
    assert stats["topics"] == {"/vsr/state": 30, "/vsr/metadata": 1}


@pytest.mark.parametrize("offset", ["-1", "nan", "1.5"])
def test_a_bad_start_offset_is_refused_in_one_line(ros, bag: Path, offset: str) -> None:
    bad = run_vsr(["bag", "play", str(bag), "--start-offset", offset], ros.env)
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines() == [
        f"vsr: error: bad start offset {float(offset)!r} s: allowed is 0 <= S <= 1 (the span "
        f"of {bag}, in seconds)"
    ]


def test_only_the_recorded_clock_with_clock_is_refused(ros, bag: Path) -> None:
    done = run_vsr(["bag", "play", str(bag), "/clock", "--clock"], ros.env)
    assert done.returncode == 2 and "the recorded /clock is not played with --clock" in done.stderr


def test_loop_plays_again_until_a_signal_latched_topics_once(ros, bag: Path) -> None:
    import signal

    states, meta = _listen_to_state_and_metadata(ros)
    player = _player(ros.env, bag, "--topics", "/vsr/state", "/vsr/metadata", "--loop",
                     "--rate", "10")  # fmt: skip
    assert ros.spin_until(lambda: len(states) > 2 * 61 or player.poll() is not None)
    player.send_signal(signal.SIGINT)
    stats = _finished(player)
    assert stats["stopped_by"] == "signal" and stats["loops"] >= 2
    assert ros.spin_until(lambda: len(states) == stats["topics"]["/vsr/state"], 10)
    passes = [states[k : k + 61] for k in range(0, len(states), 61)]
    assert all(p == list(range(61)) for p in passes[:-1]) and passes[-1] == list(
        range(len(passes[-1]))
    )
    assert len(passes) - (len(passes[-1]) < 61) == stats["loops"]
    assert len(meta) == 1 and stats["topics"]["/vsr/metadata"] == 1


def test_remap_regex_exclusions_and_delay_as_ros2_bag_play(ros, bag: Path) -> None:
    """``-e`` picks the state, the centre and the voxels' sensors, ``-x`` and
    ``--exclude-topics`` drop all but the state again, ``-m`` renames it (a subscriber on the
    new name gets every step, the old name nothing), ``-d`` waits before the first message."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from vsr_interfaces.msg import RobotState

    renamed: list[int] = []
    old: list[int] = []
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    ros.node.create_subscription(RobotState, "/replay/state", lambda m: renamed.append(m.step),
                                 reliable)  # fmt: skip
    ros.node.create_subscription(RobotState, "/vsr/state", lambda m: old.append(m.step), reliable)
    player = _player(ros.env, bag, "-e", r"/vsr/(state|centre|voxel_\d_\d/sensors)", "-x",
                     r".*/voxel_.*", "--exclude-topics", "/vsr/c*", "-m",
                     "/vsr/state:=/replay/state", "-d", "0.5", "--fast")  # fmt: skip
    assert ros.spin_until(lambda: len(renamed) == 61 or player.poll() not in (None, 0))
    stats = _finished(player)
    assert renamed == list(range(61)) and old == []
    assert stats["topics"] == {"/replay/state": 61}
    # the 0.5 s delay is inside the timed play, before the first message
    assert stats["wall_s"] >= 0.5 and "/replay/state" not in stats["unmatched"]


def test_bad_remap_and_delay_are_refused_in_one_line(ros, bag: Path) -> None:
    remap = run_vsr(["bag", "play", str(bag), "-m", "/vsr/state=/x"], ros.env)
    assert remap.returncode == 2 and "bad remap '/vsr/state=/x'" in remap.stderr
    delay = run_vsr(["bag", "play", str(bag), "-d", "-1"], ros.env)
    assert delay.returncode == 2 and "bad delay -1.0 s: allowed is a number >= 0" in delay.stderr
