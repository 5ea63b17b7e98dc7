"""``vsr bag record`` keeps every message of a realtime episode, reports the span of the stamps,
and says how many messages it lost when it falls behind (never silently)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosgraph import ROOT, VSR, WAIT_S

from vsr_evolution_pkg.graph.recorder import (
    LiveRecorder,
    StepGaps,
    message_step,
    message_time,
    resent_state,
)
from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.world import control_step, control_time

# ------------------------------------------------------------------------------------------------
# Without ROS: the step of a message, the gaps of a topic, the span and the held messages


@pytest.mark.parametrize("frame_id", ["", "w", "wo", "wor", rm.FRAME_ID])
def test_message_step_reads_the_step_of_every_vsr_interfaces_layout(frame_id: str) -> None:
    """Whatever the frame_id's length (the CDR pads the string to 4 bytes before the step)."""
    t, k = control_time(741), 741
    layouts = {
        rm.ROBOT_STATE: rm.state_cdr(t, k, [1.0, 2.0], np.zeros((2, 4, 2)), np.ones(2),
                                     np.zeros(2), np.zeros(2)),
        rm.ACTUATION: rm.actuation_codec(2).encode(t, k, [0.5, -0.5]),
        rm.SENSOR_READINGS: rm.readings_codec(("voxel_0_0/area", "voxel_1_0/area")).encode(
            t, k, [0.1, 0.2]),
        rm.VOXEL_SENSORS: rm.voxel_sensors_codec(3, 2, ("area",)).encode(t, k, [0.5]),
        rm.CHANNEL_MESSAGE: rm.channels_codec(3, 2, 1).encode(t, k, [1.0], [2.0], [3.0], [4.0]),
    }  # fmt: skip
    for msgtype, raw in layouts.items():
        msg = rm.deserialize(raw, msgtype)
        again = rm.serialize(dataclasses.replace(
            msg, header=dataclasses.replace(msg.header, frame_id=frame_id)))  # fmt: skip
        assert message_step(msgtype, again) == k, msgtype
    assert message_step(rm.CLOCK, rm.serialize(rm.clock_msg(t))) is None  # no step field
    assert message_step(rm.ROBOT_STATE, b"\0\1\0\0") is None  # cut short


def test_the_terrains_markers_are_told_apart_from_the_voxels() -> None:
    terrain = rm.serialize(rm.terrain_marker_msg(0.0, np.zeros((3, 2))))
    voxels = rm.voxel_markers_cdr(1.0, np.zeros((2, 4, 2)), np.ones(2))
    assert resent_state(rm.MARKER_ARRAY, terrain) and not resent_state(rm.MARKER_ARRAY, voxels)
    assert not resent_state(rm.CLOCK, rm.serialize(rm.clock_msg(0.0)))
    assert not resent_state(rm.MARKER_ARRAY, terrain[:20])  # cut short


def test_step_gaps_count_what_is_missing_per_topic() -> None:
    gaps = StepGaps()
    for step in (0, 1, 2, 5, 6):  # 3 and 4 missing
        gaps.see("/a", step)
    for step in (0, 2, 4, 8):  # every other step (marker_every 2): 6 missing
        gaps.see("/b", step)
    for step in (3, 3, 4, 5):  # a lockstep resend repeats a step: nothing missing
        gaps.see("/c", step)
    for step in (10, 11, 0, 1):  # a new episode starts at 0 again
        gaps.see("/d", step)
    gaps.see("/e", 7)  # one message: nothing to compare
    assert gaps.lost() == {"/a": 2, "/b": 1}


def test_a_recording_that_joins_late_spans_its_stamps(tmp_path: Path) -> None:
    """Joining a running episode at step 1300: the run description (latched, unstamped, first)
    is dated at the first stamp, the duration is the stamps' span, a skipped step is lost."""
    from vsr_evolution_pkg.analysis.bags import bag_info, bag_messages

    rec = LiveRecorder(None, tmp_path / "late", ("/vsr/*",))
    rec.bag.open()
    rec.take(rm.topic("metadata"), rm.STRING, rm.serialize(rm.string_msg('{"seed": 0}')))
    for k in (1300, 1301, 1302, 1305):
        state = rm.state_cdr(control_time(k), k, [0.0, 0.0], np.zeros((1, 4, 2)), np.ones(1),
                             np.zeros(1), np.zeros(1))  # fmt: skip
        rec.take(rm.topic("state"), rm.ROBOT_STATE, state)
    rec.close()
    s = rec.stats
    assert (s.start_s, s.end_s) == (control_time(1300), control_time(1305))
    assert s.duration_s == control_time(1305) - control_time(1300)
    assert s.lost == {"/vsr/state": 2} and s.lost_total == 2
    assert s.lost_warning().startswith("lost 2 messages the recorder could not take in time")
    assert s.messages == 5 and s.metadata
    times = {topic: ts for topic, _, ts, _ in bag_messages(tmp_path / "late")}
    assert times[rm.topic("metadata")] == rm.time_ns(control_time(1300))
    assert json.loads(bag_info(tmp_path / "late")["metadata"]["lost"]) == {"/vsr/state": 2}


def _state(k: int) -> bytes:
    return rm.state_cdr(control_time(k), k, [0.0, 0.0], np.zeros((1, 4, 2)), np.ones(1),
                        np.zeros(1), np.zeros(1))  # fmt: skip


def _events(text: str) -> tuple[str, str, bytes]:
    return rm.topic("events"), rm.STRING, rm.serialize(rm.string_msg(text))


def test_a_recording_that_began_after_the_episode_says_what_it_missed(tmp_path: Path) -> None:
    """Subscribed when the sim had published steps 0-28 (no gap after: ``lost`` stays empty):
    the messages missed per topic, at each topic's stride and from its first step (the readings
    start at 1), are in ``missed_start``, the warning and ``vsr.missed_start``; the bag is not
    the complete episode even though its end was heard."""
    from vsr_evolution_pkg.analysis.bags import bag_info

    readings = rm.readings_codec(("voxel_0_0/area",))
    rec = LiveRecorder(None, tmp_path / "late", ("/vsr/*", "/clock"))
    rec.bag.open()
    for k in range(29, 41):
        rec.take("/clock", rm.CLOCK, rm.serialize(rm.clock_msg(control_time(k))))
        rec.take(rm.topic("state"), rm.ROBOT_STATE, _state(k))
        rec.take(rm.topic("readings"), rm.SENSOR_READINGS,
                 readings.encode(control_time(k), k, [0.5]))  # fmt: skip
        if k % 2 == 0:  # markers every other step: 15 of them (0, 2, ..., 28) missed
            markers = rm.voxel_markers_cdr(control_time(k), np.zeros((1, 4, 2)), np.ones(1))
            rec.take(rm.topic("markers"), rm.MARKER_ARRAY, markers)
    rec.take(*_events("done"))
    rec.close()
    s = rec.stats
    missed = {"/clock": 29, rm.topic("markers"): 15, rm.topic("readings"): 28,
              rm.topic("state"): 29}  # fmt: skip
    assert s.lost == {} and s.missed_start == missed
    assert s.missed_start_warning() == (
        f"the recording began after the episode did (its first stamp: sim time "
        f"{control_time(29):.3f} s): 101 earlier messages were sent before the recorder "
        "subscribed (/clock: 29, /vsr/markers: 15, /vsr/readings: 28, /vsr/state: 29); start "
        "the recorder and wait for it before the sim is activated, or play the bag with "
        "--wait-for-subscribers"
    )
    meta = bag_info(tmp_path / "late")["metadata"]
    assert json.loads(meta["missed_start"]) == missed and meta["complete"] is False


def test_a_recording_from_the_first_step_missed_nothing(tmp_path: Path) -> None:
    rec = LiveRecorder(None, tmp_path / "whole", ("/vsr/*",))
    rec.bag.open()
    rec.take(*_events("started"))
    for k in range(0, 5):
        rec.take(rm.topic("state"), rm.ROBOT_STATE, _state(k))
    rec.take(*_events("done"))
    rec.close()
    assert rec.stats.missed_start == {} and rec.stats.missed_start_warning() == ""
    assert rec.stats.lost == {}


def test_a_clock_ticking_between_the_steps_is_not_counted_as_lost(tmp_path: Path) -> None:
    """``vsr bag play --clock``'s /clock at 40 Hz of playback time (between the 60 Hz steps,
    with the pass-start tick on one) beside a whole /vsr/state: no loss, and the drain does not
    wait for the clock; a gap on /vsr/state is still counted."""
    rec = LiveRecorder(None, tmp_path / "clock", ("/vsr/*", "/clock"))
    rec.bag.open()
    rec.take("/clock", rm.CLOCK, rm.serialize(rm.clock_msg(0.0)))
    for k in range(0, 61):
        if k != 30:  # one state lost
            rec.take(rm.topic("state"), rm.ROBOT_STATE, _state(k))
        if k % 3 == 1:  # a tick every 25 ms, 40 Hz, never on a step
            rec.take("/clock", rm.CLOCK, rm.serialize(rm.clock_msg((k // 3 + 1) * 0.025 - 0.001)))
    assert rec.behind() == [rm.topic("state")]
    rec.close()
    assert rec.stats.lost == {rm.topic("state"): 1} and rec.stats.missed_start == {}
    assert rec.stats.topics["/clock"] == 21


class _ScriptedExecutor:
    """Stands in for the graph session's executor: each ``spin_once`` waits its timeout (nothing
    came) until ``silent`` calls have passed, then hands the ``late`` messages to the recorder,
    as DDS does with samples it resends after the publisher's next heartbeat."""

    def __init__(self, silent: int, late: list[tuple[str, str, bytes]]) -> None:
        self.silent, self.late, self.spins = silent, late, 0
        self.recorder: LiveRecorder | None = None

    def spin_once(self, timeout_sec: float) -> None:
        import time

        self.spins += 1
        if self.spins <= self.silent or not self.late:
            time.sleep(timeout_sec)
            return
        self.recorder.take(*self.late.pop(0))


def _centre(k: int) -> tuple[str, str, bytes]:
    msg = rm.centre_msg(control_time(k), (k, 1.0))
    return rm.topic("centre"), rm.POINT_STAMPED, rm.serialize(msg)


def _drained(tmp_path: Path, silent: int, withheld: range) -> tuple[LiveRecorder, Any]:
    """A 120-step episode whose /clock came whole and whose /vsr/centre misses ``withheld``
    steps, which come after ``silent`` empty spins of the stop's drain."""
    late = [_centre(k) for k in withheld]
    executor = _ScriptedExecutor(silent, late)
    rec = LiveRecorder(dataclasses.make_dataclass("S", ["executor"])(executor), tmp_path / "b")
    executor.recorder = rec
    rec.bag.open()
    for k in range(120):
        rec.take("/clock", rm.CLOCK, rm.serialize(rm.clock_msg(control_time(k))))
        if k not in withheld:
            rec.take(*_centre(k))
    return rec, executor


def test_the_stops_drain_waits_for_a_topic_that_is_behind(tmp_path: Path) -> None:
    """The last 20 centres come 10 empty spins (>= 0.5 s) after the stop: longer than the quiet
    period, so a drain that stopped at quiet would lose them; one that waits for the topics
    that are behind takes them all, and stops at quiet once nothing is behind."""
    rec, executor = _drained(tmp_path, silent=10, withheld=range(100, 120))
    assert rec.behind() == [rm.topic("centre")]
    rec.drain(10.0)
    assert rec.stats.topics == {"/clock": 120, rm.topic("centre"): 120}
    assert rec.behind() == [] and executor.spins < 10 + 20 + 10  # no wait once caught up
    rec.close()


def test_the_stops_drain_is_prompt_when_nothing_is_behind(tmp_path: Path) -> None:
    rec, executor = _drained(tmp_path, silent=0, withheld=range(0))
    assert rec.behind() == []
    rec.drain(10.0)
    assert executor.spins <= 8  # quiet for 0.3 s at 0.05 s a spin (or fewer, slower spins)
    rec.close()


def test_the_stops_drain_gives_up_on_what_does_not_come(tmp_path: Path, monkeypatch) -> None:
    """Steps that never come (lost in the middle, or a tail DDS does not resend): the drain
    waits REPAIR_WAIT_S of quiet for them, not its whole bound, and the losses are reported."""
    import time

    from vsr_evolution_pkg.graph import recorder

    monkeypatch.setattr(recorder, "REPAIR_WAIT_S", 0.5)
    rec, _ = _drained(tmp_path, silent=10**6, withheld=range(50, 52))
    assert rec.behind() == [rm.topic("centre")]  # steps 50, 51 missing: told by the stamps
    start = time.monotonic()
    rec.drain(60.0)
    assert time.monotonic() - start < 30.0  # far below the bound: it gave up after 0.5 s quiet
    rec.close()
    assert rec.stats.topics[rm.topic("centre")] == 118
    assert rec.stats.lost == {rm.topic("centre"): 2}


# ------------------------------------------------------------------------------------------------
# On a live graph


def _steps(bag: Path) -> dict[str, list[int]]:
    """The control step of every stamped message of ``bag``, per topic (the terrain markers,
    stamped at the start, left out)."""
    from vsr_evolution_pkg.analysis.bags import bag_messages

    out: dict[str, list[int]] = {}
    for topic, msgtype, _, raw in bag_messages(bag):
        t = message_time(msgtype, raw)
        if t is not None and not resent_state(msgtype, raw):
            out.setdefault(topic, []).append(control_step(t))
    return out


@pytest.mark.ros
@pytest.mark.slow
def test_a_realtime_episode_is_recorded_whole(ros, tmp_path: Path) -> None:
    """5 s at 60 Hz on every topic (~1,000 messages/s): every step of every topic, from the
    placement on; the duration is the stamps' span."""
    ros.start("vsr_sim_pkg", "sim_node", mode="realtime", duration=5.0)
    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
    assert ros.transition("configure")  # the sim's topics exist from configure on
    bag = tmp_path / "rt"
    recorder = subprocess.Popen([*VSR, "bag", "record", "-o", str(bag), "--until-done", "--json"],
                                cwd=ROOT, env=ros.env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)  # fmt: skip
    topics = ["/vsr/events", "/vsr/state", "/clock", "/vsr/centre", "/vsr/readings",
              "/vsr/markers", "/vsr/voxel_0_0/sensors", "/vsr/voxel_3_2/sensors",
              "/vsr/metadata"]  # fmt: skip
    for name in topics:
        assert ros.spin_until(lambda n=name: ros.node.count_subscribers(n) >= 1), name
    assert ros.spin_until(lambda: ros.node.count_subscribers("/vsr/actuation") >= 2)
    ros.start_episode()
    out, err = recorder.communicate(timeout=4 * WAIT_S)
    assert recorder.returncode == 0, err
    assert "lost" not in err
    stats = json.loads(out)
    last = ros.call("status").step  # the sim's last step (t >= 5 s)
    assert stats["stopped_by"] == "event: done" and stats["lost"] == {}
    assert (stats["start_s"], stats["end_s"]) == (0.0, control_time(last))
    assert stats["duration_s"] == control_time(last)
    steps = _steps(bag)
    every = list(range(last + 1))  # the placement (0) and each step
    for topic in ("/clock", "/vsr/centre", "/vsr/state", "/vsr/markers"):
        assert steps[topic] == every, topic
    lockstep = [t for t in steps if t.endswith("/sensors")] + ["/vsr/readings", "/vsr/actuation"]
    assert len(lockstep) == 12
    for topic in lockstep:  # (no readings at the placement: nothing to answer there)
        assert steps[topic] == every[1:], topic


@pytest.mark.ros
def test_a_recorder_that_falls_behind_says_how_many_it_lost(ros, tmp_path: Path) -> None:
    """A recorder that takes nothing while 49 messages come (a slow writer, made exact: its
    queue holds 5): 44 are lost, and counted, in the stats and in the bag."""
    from rclpy.duration import Duration

    from vsr_evolution_pkg.analysis.bags import bag_info
    from vsr_evolution_pkg.graph.tools import GraphSession
    from vsr_interfaces.msg import RobotState

    def state(k: int) -> bytes:
        return rm.state_cdr(control_time(k), k, [0.0, 0.0], np.zeros((1, 4, 2)), np.ones(1),
                            np.zeros(1), np.zeros(1))  # fmt: skip

    pub = ros.node.create_publisher(RobotState, "/vsr/state", rm.QOS_DEPTH)
    phase = [0]

    def script() -> bool:
        """Runs between two spins of the recorder (its ``stop``): while it runs, the recorder
        takes nothing."""
        if phase[0] == 0 and pub.get_subscription_count() > 0:
            pub.publish(state(0))
            phase[0] = 1
        elif phase[0] == 1 and rec.stats.messages == 1:
            for k in range(1, 50):
                pub.publish(state(k))
            # acknowledged: in the recorder's queue, which keeps the last 5
            assert ros.spin_until(lambda: pub.wait_for_all_acked(Duration(seconds=0)))
            phase[0] = 2
        return phase[0] == 2 and rec.stats.messages == 6

    with GraphSession("slow_recorder", domain_id=ros.domain, signal_handlers=False) as session:
        rec = LiveRecorder(session, tmp_path / "slow", ("/vsr/state",), depth=5)
        stats = rec.record(WAIT_S, False, stop=script)
    assert stats.stopped_by == "signal" and stats.topics == {"/vsr/state": 6}
    assert stats.lost == {"/vsr/state": 44}
    assert stats.lost_warning() == ("lost 44 messages the recorder could not take in time "
                                    "(/vsr/state: 44); the bag holds the rest")  # fmt: skip
    assert json.loads(bag_info(tmp_path / "slow")["metadata"]["lost"]) == {"/vsr/state": 44}


@pytest.mark.ros
@pytest.mark.slow
def test_a_recorder_that_joins_a_running_episode_says_what_it_missed(ros, tmp_path: Path) -> None:
    """The sim publishing before the recorder subscribed (a recorder started before a sim that
    is activated at once only hears the topics once they are there): its first steps and the
    ``started`` event never came, and no gap shows it. Said in one warning, ``missed_start``
    and ``vsr.missed_start``; ``lost`` stays empty and the bag is not complete."""
    from vsr_evolution_pkg.analysis.bags import bag_info
    from vsr_interfaces.msg import RobotState
    from vsr_sim_pkg.ros_runtime import lockstep_qos

    ros.start("vsr_sim_pkg", "sim_node", mode="realtime", duration=6.0)
    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
    seen: list[int] = []
    ros.node.create_subscription(RobotState, "/vsr/state", lambda m: seen.append(m.step),
                                 lockstep_qos())  # fmt: skip
    ros.start_episode()
    assert ros.spin_until(lambda: bool(seen) and seen[-1] >= 20)
    bag = tmp_path / "late"
    args = ["-o", str(bag), "/vsr/state", "/clock", "/vsr/events", "--until-done", "--json"]
    recorder = subprocess.Popen([*VSR, "bag", "record", *args], cwd=ROOT, env=ros.env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    out, err = recorder.communicate(timeout=4 * WAIT_S)
    assert recorder.returncode == 0, err
    stats = json.loads(out)
    first = {topic: steps[0] for topic, steps in _steps(bag).items()}
    assert stats["stopped_by"] == "event: done" and stats["lost"] == {}
    assert stats["missed_start"] == first and min(first.values()) >= 20, (first, stats)
    assert stats["start_s"] == control_time(min(first.values()))
    warnings = [line for line in err.splitlines() if line.startswith("vsr: warning:")]
    assert len(warnings) == 1 and "the recording began after the episode did" in warnings[0]
    meta = bag_info(bag)["metadata"]
    assert json.loads(meta["missed_start"]) == first and meta["complete"] is False
