"""The sim node's lifecycle: configure builds the world, activate runs, deactivate pauses,
cleanup resets; a transition in a wrong order is refused with the lifecycle's own error."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")

from rosgraph import WAIT_S  # noqa: E402


def _lifecycle_state(ros) -> str:
    return ros.call("sim_node/get_state").current_state.label


def test_transitions_in_a_wrong_order_are_refused_and_the_node_keeps_running(ros) -> None:
    sim = ros.start("vsr_sim_pkg", "sim_node")
    assert _lifecycle_state(ros) == "unconfigured"
    assert ros.call("status").state == "unconfigured"
    assert not ros.transition("activate")  # not from unconfigured
    assert not ros.transition("deactivate")
    assert sim.proc.poll() is None and _lifecycle_state(ros) == "unconfigured"
    # by id (what ros2 lifecycle set sends): rclpy would raise out of the service callback
    assert not ros.call("sim_node/change_state", transition={"id": 3}).success  # activate
    assert sim.proc.poll() is None and _lifecycle_state(ros) == "unconfigured"
    assert ros.spin_until(lambda: "refused lifecycle transition" in sim.log.read_text())
    log = sim.log.read_text()
    assert "No transition matching activate found for current state unconfigured" in log, log
    assert "refused lifecycle transition 'id 3' in state 'unconfigured'" in log, log
    assert ros.transition("configure")
    assert _lifecycle_state(ros) == "inactive" and ros.call("status").state == "idle"
    assert not ros.transition("configure")  # inactive: configured already
    assert ros.transition("cleanup")
    assert _lifecycle_state(ros) == "unconfigured"
    assert ros.transition("configure") and ros.call("status").state == "idle"


def test_a_bad_parameter_fails_configure_with_the_reason(ros) -> None:
    sim = ros.start("vsr_sim_pkg", "sim_node", terrain="hilly-x")
    assert not ros.transition("configure")
    assert sim.proc.poll() is None and _lifecycle_state(ros) == "unconfigured"
    status = ros.call("status")
    assert status.state == "unconfigured"
    assert status.error.startswith("configure failed: ") and "hilly-x" in status.error, status
    assert "configure failed" in sim.log.read_text()


def test_deactivate_pauses_the_episode_and_activate_continues_it(ros) -> None:
    ros.start("vsr_sim_pkg", "sim_node", mode="realtime", duration=600.0)
    assert ros.transition("configure")
    assert ros.transition("activate")  # realtime: no controller needed
    assert ros.spin_until(lambda: ros.call("status").step > 5)
    assert ros.transition("deactivate")
    paused = ros.call("status")
    assert paused.state == "paused" and _lifecycle_state(ros) == "inactive"
    ros.spin_until(lambda: False, 0.5)
    assert ros.call("status").step == paused.step  # no stepping while inactive
    assert ros.transition("activate")
    assert ros.call("status").state == "running"
    assert ros.spin_until(lambda: ros.call("status").step > paused.step + 5, WAIT_S)
    status = ros.call("status")
    assert status.episode == 1  # the same episode, continued


def test_a_cleanup_before_the_end_is_announced_and_the_controller_reports_it_stopped(
    ros,
) -> None:
    """An episode cleaned up before its end says so on /vsr/events; its controller, which
    learns of an episode's end only from the sim, stops reporting it running and refuses to
    prune it; the sim's next episode runs it again from the start."""
    sim = ros.start("vsr_sim_pkg", "sim_node", duration=600.0, hold_at_s=0.5)
    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
    ros.start_episode()
    assert ros.spin_until(lambda: ros.call("status").state == "held")
    assert ros.call("controller_status").state == "running"
    assert ros.transition("deactivate") and ros.transition("cleanup")
    assert ros.spin_until(lambda: ros.call("controller_status").state == "stopped")
    refused = ros.call("prune", criterion="weight", rate=0.5)
    assert not refused.success, refused.message
    # the event carries the exact float of the step it stopped at, as held t=… does
    stopped = re.search(r"stopped t=([0-9.e+-]+): cleaned up before its end", refused.message)
    assert stopped and abs(float(stopped.group(1)) - 0.5) < 1e-9, refused.message
    assert "episode stopped at t=0.5 s: cleaned up before its end" in sim.log.read_text()
    bogus = ros.call("prune", criterion="bogus", rate=0.5)  # named as bad, not as too late
    assert not bogus.success and "invalid pruning parameters" in bogus.message, bogus.message
    ros.start_episode()  # a new episode: the controller runs again
    assert ros.spin_until(lambda: ros.call("status").state == "held")
    status = ros.call("controller_status")
    assert status.state == "running" and status.episode == 2, status


def test_the_events_say_when_a_hold_begins_and_ends(ros) -> None:
    """/vsr/events: started, held t=…, resumed t=… (the same t, on /vsr/resume), done; a live
    watcher sees when the hold ended, which only the bag's pruning event said."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    events: list[str] = []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    sub = ros.node.create_subscription(String, "/vsr/events", lambda m: events.append(m.data),
                                       qos)  # fmt: skip
    ros.start("vsr_sim_pkg", "sim_node", duration=1.0, hold_at_s=0.5)
    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
    assert ros.transition("configure")  # the events' publisher exists from here
    assert ros.spin_until(lambda: sub.get_publisher_count() > 0)
    ros.start_episode()
    assert ros.spin_until(lambda: ros.call("status").state == "held")
    held_t = ros.call("status").t
    pruned = ros.call("prune", criterion="weight", rate=0.5)  # says which step runs pruned
    assert pruned.success and pruned.message.endswith(f"from the next, t={held_t!r} s, on"), (
        pruned.message
    )
    assert ros.call("resume").success
    assert ros.spin_until(lambda: "done" in events), events
    assert [e.split(" ")[0] for e in events] == ["started", "held", "resumed", "done"], events
    held, resumed = (float(e.split("t=")[1]) for e in events[1:3])
    assert held == resumed and abs(held - 0.5) < 1e-9, events


def test_autostart_configures_and_activates_by_itself(ros, tmp_path: Path) -> None:
    ros.start("vsr_sim_pkg", "sim_node", mode="realtime", duration=0.5, autostart=True)
    assert ros.spin_until(lambda: ros.call("status").state == "done")
    assert _lifecycle_state(ros) == "active"


def test_use_sim_time_puts_every_node_on_the_sims_clock(ros) -> None:
    """With use_sim_time the nodes' ROS clocks follow the /clock the sim publishes (the sim's
    own timers stay on wall time, so it does not stop when its clock waits for a controller)."""
    ros.start("vsr_sim_pkg", "sim_node", duration=1.0, use_sim_time=True)
    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1",
              use_sim_time=True)  # fmt: skip
    ros.start_episode()
    assert ros.spin_until(lambda: ros.call("status").state == "done")
    t_end = ros.call("status").t
    assert t_end >= 1.0
    # the last /clock is the last step's time (in nanoseconds: within half a nanosecond)
    assert ros.spin_until(lambda: abs(ros.call("controller_status").clock_s - t_end) < 1e-9)
    assert abs(ros.call("status").clock_s - t_end) < 1e-9


def test_without_use_sim_time_a_node_is_on_wall_time(ros) -> None:
    import time

    ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1")
    assert abs(ros.call("controller_status").clock_s - time.time()) < 60.0


def test_realtime_factor_changes_the_pace_while_running(ros) -> None:
    """A set of realtime_factor takes effect at once (checked from above: a timer never fires
    sooner than its period, however loaded the machine is)."""

    from rosgraph import run_vsr

    ros.start("vsr_sim_pkg", "sim_node", mode="realtime", duration=600.0)
    ros.start_episode()
    assert ros.spin_until(lambda: ros.call("status").step > 3)
    done = run_vsr(["ros", "param", "set", "/vsr/sim_node", "realtime_factor", "0.05"], ros.env)
    assert done.returncode == 0 and done.stdout == "Set parameter successful\n", done.stderr
    bad = run_vsr(["ros", "param", "set", "/vsr/sim_node", "realtime_factor", "0"], ros.env)
    assert bad.returncode == 1 and "Setting parameter failed: " in bad.stdout, bad  # below 0.01
    ros.spin_until(lambda: False, 0.5)  # the tick due under the old period has passed
    before = ros.call("status").step
    ros.spin_until(lambda: False, 2.0)
    # 2 s at 0.05 x 60 steps/s: at most 6 steps (+1 for the tick in progress), not ~120
    assert ros.call("status").step - before <= 7


@pytest.mark.parametrize("architecture", ["centralized", "homo-distributed"])
def test_a_second_episode_starts_unpruned_and_repeats_the_first(ros, architecture: str) -> None:
    """After deactivate, cleanup, configure, activate the controllers start over from θ: not
    pruned before t_p, prunable at t_p, the same floats as the first episode; a prune request
    after an episode's end is refused."""
    from vsr_sim_pkg.morphology import parse_morphology

    prune = {"prune_criterion": "signal-mean", "prune_rate": 0.5}
    if architecture == "centralized":
        ros.start("vsr_sim_pkg", "sim_node", duration=1.0, hold_at_s=0.5)
        ros.start("vsr_controller_pkg", "central_controller_node", genome="random:1", **prune)
        nodes = [""]
    else:  # every voxel in one host: co-hosted neighbours hand their channels over directly
        ros.start("vsr_sim_pkg", "sim_node", duration=1.0, hold_at_s=0.5, sensors="uniform",
                  actuation_input="voxels")  # fmt: skip
        ros.start("vsr_controller_pkg", "voxel_controller_host", genome="random:2",
                  architecture=architecture, **prune)  # fmt: skip
        nodes = [f"voxel_{x}_{y}/" for x, y in parse_morphology("biped-4x3").voxels]
    episodes = []
    for episode in (1, 2):
        ros.start_episode()
        assert ros.spin_until(lambda: ros.call("status").state == "held")
        pruned = []
        for node in nodes:
            status = ros.call(f"{node}controller_status")
            assert status.episode == episode and not status.pruned, (node, status)
            assert status.active_connections == status.total_connections > 0
            answer = ros.call(f"{node}prune", episode=episode)
            assert answer.success, (node, answer.message)
            pruned.append(answer.active_connections)
        assert ros.call("resume").success
        assert ros.spin_until(lambda: ros.call("status").state == "done")
        trajectory = ros.call("trajectory")
        assert trajectory.episode == episode
        episodes.append((list(trajectory.t), list(trajectory.x), list(trajectory.y), pruned))
        for node in nodes:  # once the sim's "done" has reached the node
            assert ros.spin_until(lambda n=node: "has ended" in ros.call(
                f"{n}prune", criterion="weight", rate=0.5).message), node  # fmt: skip
            assert ros.call(f"{node}controller_status").state == "done", node
        assert ros.reset_episode()
    assert episodes[1] == episodes[0]  # identical floats: the same controller, the same inputs


#: A sim node whose context is shut down (what rclpy's SIGINT/SIGTERM handler does) while a
#: lockstep episode waits for an actuation, which then arrives: the callback steps and publishes
#: into the shut-down context, then the watchdog asks for the subscription counts.
CALLBACKS_AFTER_SHUTDOWN = """
import sys
import numpy as np
import rclpy
from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.sim_node import SimNode
rclpy.init(args=["--ros-args", "-p", "record:=" + sys.argv[1]])
node = SimNode()
node.trigger_configure()
node._begin()  # the episode, without waiting for a controller to match
assert node.state == "running" and node.waiting_step == 1
rclpy.try_shutdown()
n = node.n_voxels
node._on_actuation(rm.actuation_codec(n).encode(node.world.t, node.waiting_step, np.zeros(n)))
node._watchdog()
node.close()
print(node.state, node.world.steps)
"""


def test_callbacks_after_sigint_end_quietly_and_the_bag_closes_incomplete(
    ros_domain: int, tmp_path: Path
) -> None:
    """Publishing after the context is shut down raises RCLError ("publisher's context is
    invalid"); out of a callback the executor logs it as FATAL with a traceback. The sim node
    drops those messages instead, and the bag still closes, marked incomplete."""
    from vsr_evolution_pkg.analysis.bags import bag_info, read_bag
    from vsr_evolution_pkg.graph.episode import ros_environment

    bag = tmp_path / "bag"
    done = subprocess.run([sys.executable, "-c", CALLBACKS_AFTER_SHUTDOWN, str(bag)],
                          env=ros_environment(ros_domain, tmp_path, None), capture_output=True,
                          text=True, timeout=3 * WAIT_S, cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["running", "2"]  # stepped under the actuation that came
    assert "Traceback" not in done.stderr and "context is invalid" not in done.stderr
    assert bag_info(bag)["metadata"]["complete"] is False
    assert read_bag(bag).n_steps == 3  # the placement and steps 1 and 2
