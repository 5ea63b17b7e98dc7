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
