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
