"""vsr_interfaces: the graph's own messages, services and action, built by set-up from wheels."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from vsr_evolution_pkg.evolution.settings import RUN_SETTINGS

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "vsr_interfaces"
msg = pytest.importorskip("vsr_interfaces.msg")
srv = pytest.importorskip("vsr_interfaces.srv")
action = pytest.importorskip("vsr_interfaces.action")


def test_every_interface_file_is_generated_and_imports() -> None:
    cmake = (PACKAGE / "CMakeLists.txt").read_text()
    listed = set(re.findall(r'"((?:msg|srv|action)/\w+\.(?:msg|srv|action))"', cmake))
    files = {str(p.relative_to(PACKAGE)) for kind in ("msg", "srv", "action")
             for p in (PACKAGE / kind).glob(f"*.{kind}")}  # fmt: skip
    assert listed == files
    modules = {"msg": msg, "srv": srv, "action": action}
    for name in files:
        kind, stem = name.split("/")[0], Path(name).stem
        assert hasattr(modules[kind], stem), f"vsr_interfaces.{kind}.{stem} was not generated"
    assert (ROOT / "ros_ws" / "src" / "vsr_interfaces" / "package.xml").is_file()


def test_stamped_messages_carry_a_header_and_named_fields() -> None:
    for name in ("VoxelSensors", "SensorReadings", "Actuation", "RobotState", "ChannelMessage"):
        fields = getattr(msg, name).get_fields_and_field_types()
        assert fields["header"] == "std_msgs/Header", name
        assert fields["step"] == "uint32", name
    sensors = msg.VoxelSensors(x=2, y=1, labels=["area", "touch"], values=[0.5, 1.0])
    assert list(sensors.values) == [0.5, 1.0] and sensors.labels == ["area", "touch"]


def test_the_evolve_goal_has_every_run_setting() -> None:
    goal = action.Evolve.Goal.get_fields_and_field_types()
    assert set(RUN_SETTINGS) <= set(goal), set(RUN_SETTINGS) - set(goal)
    feedback = msg.EvolutionProgress.get_fields_and_field_types()
    assert {"generation", "evaluations", "best", "median", "worst"} <= set(feedback)
    prune = srv.Prune.Request.get_fields_and_field_types()
    assert {"run_id", "episode", "criterion", "rate", "scope"} <= set(prune)


@pytest.mark.ros
def test_publish_subscribe_and_call_through_rmw(ros) -> None:
    """Through the middleware: a stamped message and a service with the generated types."""
    node = ros.node
    got: list = []
    node.create_subscription(msg.VoxelSensors, "/vsr/test/sensors", got.append, 10)
    pub = node.create_publisher(msg.VoxelSensors, "/vsr/test/sensors", 10)

    def on_prune(request, response):
        response.success, response.message = True, f"{request.criterion} {request.rate:g}"
        response.pruned = round(request.rate * 10)
        return response

    node.create_service(srv.Prune, "/vsr/test/prune", on_prune)
    sent = msg.VoxelSensors(x=1, y=0, step=3, labels=["area"], values=[0.25])
    sent.header.stamp.sec, sent.header.stamp.nanosec, sent.header.frame_id = 0, 50_000_000, "world"
    assert ros.spin_until(lambda: pub.publish(sent) or bool(got))
    assert (got[0].x, got[0].step, list(got[0].values)) == (1, 3, [0.25])
    assert (got[0].header.stamp.nanosec, got[0].header.frame_id) == (50_000_000, "world")
    client = node.create_client(srv.Prune, "/vsr/test/prune")
    assert ros.spin_until(client.service_is_ready)
    future = client.call_async(srv.Prune.Request(criterion="weight", rate=0.5, scope="network"))
    assert ros.spin_until(future.done)
    answer = future.result()
    assert answer.success and answer.message == "weight 0.5" and answer.pruned == 5
