"""Packaging: the three ament_python packages parse, colcon sees and builds them, and the venv's
ament index (set up by scripts/setup.sh) finds them."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("vsr_sim_pkg", "vsr_controller_pkg", "vsr_evolution_pkg")
VENV = REPO / ".venv"


def venv_tool(name: str) -> Path:
    """A tool of the repository's venv (or of the running interpreter's environment)."""
    for candidate in (VENV / "bin" / name, Path(sys.executable).parent / name):
        if candidate.is_file():
            return candidate
    pytest.skip(f"{name} is not installed (run scripts/setup.sh)")


def colcon(tmp_path: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run colcon from the repository root, its logs under ``tmp_path`` (not ./log)."""
    env = dict(os.environ, COLCON_HOME=str(tmp_path / "colcon-home"))
    return subprocess.run(
        [str(venv_tool("colcon")), "--log-base", str(tmp_path / "log"), *args],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_parses(pkg: str) -> None:
    path = REPO / pkg / "package.xml"
    root = ET.parse(path).getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == pkg
    assert root.findtext("export/build_type") == "ament_python"
    catkin_pkg = pytest.importorskip("catkin_pkg.package")
    parsed = catkin_pkg.parse_package(str(path))  # what colcon-ros uses; strict about fields
    assert parsed.name == pkg
    assert (REPO / pkg / "resource" / pkg).is_file()
    assert (REPO / "ros_ws" / "src" / pkg / "package.xml").is_file()  # the workspace link


def test_colcon_list_sees_ament_python_packages(tmp_path: Path) -> None:
    proc = colcon(tmp_path, "list", "--base-paths", "ros_ws/src", timeout=120)
    assert proc.returncode == 0, proc.stderr
    found = {}
    for line in proc.stdout.splitlines():
        name, _path, kind = line.split("\t")
        found[name] = kind
    for pkg in PACKAGES:
        # A package.xml that fails to parse makes colcon fall back to a plain Python package.
        assert found.get(pkg) == "(ros.ament_python)", proc.stdout + proc.stderr
    assert found.get("vsr_interfaces") == "(ros.ament_cmake)", proc.stdout + proc.stderr


@pytest.mark.slow
def test_colcon_build(tmp_path: Path) -> None:
    proc = colcon(
        tmp_path,
        "build",
        "--base-paths",
        "ros_ws/src",
        "--build-base",
        str(tmp_path / "build"),
        "--install-base",
        str(tmp_path / "install"),
        "--event-handlers",
        "console_direct-",
        # the rosidl package takes minutes; scripts/setup.sh builds it, and the README's colcon
        # block (tests/test_readme.py) builds the whole workspace
        "--packages-ignore",
        "vsr_interfaces",
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    install = tmp_path / "install"
    for pkg in PACKAGES:
        assert (install / pkg / "share" / pkg / "package.xml").is_file()
        marker = install / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg
        assert marker.is_file()
    assert os.access(install / "vsr_evolution_pkg" / "lib" / "vsr_evolution_pkg" / "vsr", os.X_OK)


def test_venv_ament_index_finds_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    """scripts/setup.sh registers the editable installs in .venv's ament index."""
    if not (VENV / "share" / "ament_index").is_dir():
        pytest.skip("no .venv ament index (run scripts/setup.sh)")
    ament_index_python = pytest.importorskip("ament_index_python")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(VENV))
    for pkg in PACKAGES:
        prefix = Path(ament_index_python.get_package_prefix(pkg))
        assert prefix.resolve() == VENV.resolve()
        share = Path(ament_index_python.get_package_share_directory(pkg))
        assert (share / "package.xml").is_file()
    assert set(ament_index_python.get_packages_with_prefixes()) >= set(PACKAGES)
    # `vsr ros run` / `ros2 run` resolve <prefix>/lib/<pkg>/<exe>.
    assert os.access(VENV / "lib" / "vsr_evolution_pkg" / "vsr", os.X_OK)
