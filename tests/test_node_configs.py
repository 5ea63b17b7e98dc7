"""``ros_ws/config/*.yaml``: every node starts from its parameter file and holds its values."""

from __future__ import annotations

import json
import subprocess

import pytest
import yaml

pytestmark = pytest.mark.ros
pytest.importorskip("rclpy")

from rosgraph import ROOT, VSR, run_vsr  # noqa: E402

CONFIG = ROOT / "ros_ws" / "config"
NODES = {  # file -> (package, executable)
    "sim_node.yaml": ("vsr_sim_pkg", "sim_node"),
    "central_controller_node.yaml": ("vsr_controller_pkg", "central_controller_node"),
    "voxel_controller_node.yaml": ("vsr_controller_pkg", "voxel_controller_node"),
    "evolution_node.yaml": ("vsr_evolution_pkg", "evolution_node"),
}


def test_every_config_file_belongs_to_a_node() -> None:
    assert sorted(p.name for p in CONFIG.glob("*.yaml")) == sorted(NODES)


@pytest.mark.parametrize("name", sorted(NODES))
def test_node_starts_from_its_parameter_file(ros, name: str) -> None:
    data = yaml.safe_load((CONFIG / name).read_text())
    ((node_name, body),) = data.items()
    expected = body["ros__parameters"]
    package, exe = NODES[name]
    proc = subprocess.Popen([*VSR, "ros", "run", package, exe, "--ros-args", "--params-file",
                             str(CONFIG / name)], env=ros.env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        got = run_vsr(["ros", "param", "get", node_name, *expected, "--json", "--timeout", "20"],
                      env=ros.env)  # fmt: skip
        assert got.returncode == 0, got.stderr
        assert json.loads(got.stdout) == expected
    finally:
        proc.terminate()
        proc.wait(timeout=10)
