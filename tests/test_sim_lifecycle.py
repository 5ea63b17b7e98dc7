"""The sim node's lifecycle: configure builds the world, activate runs, deactivate pauses,
cleanup resets; a transition in a wrong order is refused with the lifecycle's own error."""

from __future__ import annotations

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
