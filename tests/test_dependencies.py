"""Dependencies a release would ship: every import declared, every requirement locked.

The packages' ``setup.py`` must name (in ``install_requires`` or an extra) the distribution of
every third-party module their code imports; ``requirements.lock`` must pin every requirement
of ``requirements*.txt``; and ``pip install ./vsr_sim_pkg`` alone must give a working simulator.
"""

from __future__ import annotations

import ast
import contextlib
import re
import subprocess
import sys
import textwrap
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("vsr_sim_pkg", "vsr_controller_pkg", "vsr_evolution_pkg")
#: Modules that come with the ROS 2 wheels (the ``ros`` extra), not as their own distributions.
ROS_MODULES = {
    "rclpy",
    "std_msgs",
    "std_srvs",
    "geometry_msgs",
    "visualization_msgs",
    "rosgraph_msgs",
    "rcl_interfaces",
    "builtin_interfaces",
    "vsr_interfaces",  # ours, built from ros_ws by the set-up (scripts/build-interfaces.sh)
    "ament_index_python",
    "lifecycle_msgs",
    "action_msgs",
    "unique_identifier_msgs",
}


def _name(requirement: str) -> str:
    """The normalized distribution name of a requirement string (PEP 503)."""
    name = re.split(r"[\[<>=!~;\s]", requirement.strip(), maxsplit=1)[0]
    return re.sub(r"[-_.]+", "-", name).lower()


def _setup_requirements(package: str) -> tuple[set[str], dict[str, set[str]]]:
    """``install_requires`` and ``extras_require`` of a package's setup.py (read, not run)."""
    tree = ast.parse((ROOT / package / "setup.py").read_text())
    constants: dict[str, object] = {}
    found: dict[str, object] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            with contextlib.suppress(ValueError):
                constants[node.targets[0].id] = ast.literal_eval(node.value)
        if isinstance(node, ast.keyword) and node.arg in ("install_requires", "extras_require"):
            source = ast.unparse(node.value)
            found[node.arg] = eval(source, {}, dict(constants))  # literals and named lists only
    requires = {_name(r) for r in found.get("install_requires", [])}
    extras = {k: {_name(r) for r in v} for k, v in dict(found.get("extras_require", {})).items()}
    return requires, extras


def _third_party_imports(package: str) -> set[str]:
    tops = set()
    for path in (ROOT / package / package).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                tops |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                tops.add(node.module.split(".")[0])
    return {
        t
        for t in tops
        if t not in sys.stdlib_module_names and t not in PACKAGES and t != "__future__"
    }


@pytest.mark.parametrize("package", PACKAGES)
def test_every_third_party_import_is_declared(package: str) -> None:
    requires, extras = _setup_requirements(package)
    declared = requires.union(*extras.values())
    # a package's extras may name another of ours with its extras (vsr_sim_pkg[video])
    for own in PACKAGES:
        if _name(own) in declared:
            own_requires, own_extras = _setup_requirements(own)
            declared |= own_requires.union(*own_extras.values())
    distributions = packages_distributions()
    missing = {}
    for module in sorted(_third_party_imports(package)):
        if module in ROS_MODULES:
            assert "ros" in extras or any("ros-jazzy" in d for d in declared), package
            continue
        names = {_name(d) for d in distributions.get(module, [module])}
        if not names & declared:
            missing[module] = sorted(names)
    assert not missing, f"{package}/setup.py does not declare the distributions of {missing}"


def test_the_lock_pins_every_requirement() -> None:
    lock = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        if line and not line.startswith("#"):
            name, _, version = line.partition("==")
            assert version, f"requirements.lock: {line!r} is not pinned with =="
            lock[_name(name)] = version
    for req_file in ("requirements.txt", "requirements-dev.txt"):
        for line in (ROOT / req_file).read_text().splitlines():
            line = line.split("#", 1)[0].strip()
            if line and not line.startswith("-r"):
                assert _name(line) in lock, f"{req_file}: {line!r} is not in requirements.lock"


def test_setup_installs_under_the_lock() -> None:
    text = (ROOT / "scripts" / "setup.sh").read_text()
    assert "-c requirements.lock" in text and "requirements.lock" in text.split("stamp_inputs")[1]


def test_setup_leaves_a_linked_environment_alone(tmp_path: Path) -> None:
    """A copy whose ``.venv`` links another checkout's (the README test's copies do) must not
    reinstall into it even when its stamp is stale: pip would point the editable packages at
    the copy, which is deleted after. Here the linked environment's python logs its calls."""
    import os
    import shutil

    env_dir = tmp_path / "theirs" / ".venv"
    (env_dir / "bin").mkdir(parents=True)
    calls = tmp_path / "calls.log"
    python = env_dir / "bin" / "python"
    python.write_text(
        f'#!/usr/bin/env bash\necho "$@" >> "{calls}"\nexec "{sys.executable}" "$@"\n'
    )
    python.chmod(0o755)
    (env_dir / "bin" / "vsr").write_text("#!/usr/bin/env bash\nexit 1\n")
    (env_dir / "bin" / "vsr").chmod(0o755)
    (env_dir / ".stamp").write_text("stale\n")
    copy = tmp_path / "copy"
    (copy / "scripts").mkdir(parents=True)
    shutil.copy(ROOT / "scripts" / "setup.sh", copy / "scripts" / "setup.sh")
    (copy / "scripts" / "build-interfaces.sh").write_text("exit 0\n")
    for pkg in PACKAGES:
        (copy / pkg / "resource").mkdir(parents=True)
        (copy / pkg / "resource" / pkg).write_text("")
        (copy / pkg / "package.xml").write_text("<package/>\n")
    os.symlink(env_dir, copy / ".venv")
    done = subprocess.run(["bash", str(copy / "scripts" / "setup.sh")], capture_output=True,
                          text=True, env={**os.environ, "VSR_SKIP_WARMUP": "1"},
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "another checkout's: not reinstalled from here" in done.stderr
    assert "-m pip" not in calls.read_text()
    assert (env_dir / ".stamp").read_text() == "stale\n"


@pytest.mark.slow
def test_vsr_sim_pkg_alone_installs_and_runs_an_episode(tmp_path: Path) -> None:
    """A clean virtual environment, ``pip install ./vsr_sim_pkg`` and nothing else."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    done = subprocess.run([str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                           "-c", str(ROOT / "requirements.lock"), str(ROOT / "vsr_sim_pkg")],
                          capture_output=True, text=True, timeout=900)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    probe = textwrap.dedent("""
        import sys
        from vsr_sim_pkg import BatchWorld, build_terrain, parse_morphology, parse_sensor_config
        from vsr_sim_pkg import run_episode
        body = parse_morphology("biped-4x3")
        sensors = parse_sensor_config("spined-touch-sighted", body)
        world = BatchWorld(body, sensors, [build_terrain("flat")])
        result = run_episode(world, lambda t, r: r[:, :10] * 0.0, 0.5)
        from vsr_sim_pkg import ros_messages as rm  # the vsr_interfaces types, shipped
        raw = rm.actuation_codec(2).encode(0.5, 30, [0.25, -0.25])
        assert rm.deserialize(raw, rm.ACTUATION).step == 30
        print(result.steps, float(result.centre[-1, 0, 0]))
        assert not any(m.startswith(("vsr_controller_pkg", "vsr_evolution_pkg", "rclpy"))
                       for m in sys.modules)
    """)
    done = subprocess.run([str(py), "-c", probe], capture_output=True, text=True, timeout=900,
                          cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    steps, x = done.stdout.split()
    assert int(steps) == 31 and float(x) > 0  # t += 1/60 sums to 0.4999… after 30 steps
