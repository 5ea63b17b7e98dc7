"""``vsr ros launch``: the YAML launch files shipped in vsr_evolution_pkg/launch, and the runner.

The reader is tested without ROS (every shipped file, overrides, every refusal); the runner
runs each shipped file to completion in a private ROS domain, ends a running launch with
SIGINT within 5 s, and reports a process that dies.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vsr_evolution_pkg.graph.launch import parse_assignments, read_launch
from vsr_sim_pkg.errors import VsrInputError

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "vsr_evolution_pkg" / "launch"
FILES = sorted(p.name for p in LAUNCH.glob("*.launch.yaml"))


def test_every_shipped_launch_file_reads_and_is_installed() -> None:
    assert FILES == ["centralized_episode.launch.yaml", "distributed_episode.launch.yaml",
                     "evolution.launch.yaml"]  # fmt: skip
    counts = {}
    for name in FILES:
        nodes, declared = read_launch(LAUNCH / name, {})
        counts[name] = len(nodes)
        assert all(n.namespace == "/vsr" for n in nodes), name  # push_ros_namespace
        assert sum(n.shutdown_on_exit for n in nodes) == 1, name  # one node ends the launch
        for node in nodes:
            argv = node.command()
            assert ["-r", f"__node:={node.name}"] == argv[argv.index("-r") :][:2]
            assert argv[argv.index("__ns:=/vsr") - 1 :][:2] == ["-r", "__ns:=/vsr"]
            for path in node.param_files:  # $(find-pkg-share …) resolved to the installed file
                assert Path(path).is_file(), path
        assert "ns" in declared
        setup = (ROOT / "scripts" / "setup.sh").read_text() + (
            ROOT / "vsr_evolution_pkg" / "setup.py").read_text()  # fmt: skip
        assert "launch/*.launch.yaml" in setup
    assert counts == {
        "centralized_episode.launch.yaml": 2,
        "distributed_episode.launch.yaml": 11,
        "evolution.launch.yaml": 1,
    }
    nodes, _ = read_launch(LAUNCH / "distributed_episode.launch.yaml", {})
    voxels = sorted((dict(n.params)["x"], dict(n.params)["y"]) for n in nodes[1:])
    assert len(set(voxels)) == 10


def test_arguments_substitute_and_override(tmp_path: Path) -> None:
    nodes, _ = read_launch(LAUNCH / "centralized_episode.launch.yaml",
                           parse_assignments(["duration:=3.5", "ns:=robots/r1",
                                              "genome:=best.json"]))  # fmt: skip
    sim, ctrl = nodes
    assert ("duration", "3.5") in sim.params and ("autostart", "true") in sim.params
    assert ("genome", "best.json") in ctrl.params
    assert sim.namespace == ctrl.namespace == "/robots/r1"
    assert ("/clock", "/clock") in sim.remaps
    os.environ["VSR_TEST_LAUNCH_VALUE"] = "from-env"
    f = tmp_path / "t.launch.yaml"
    f.write_text(
        "launch:\n"
        "- arg: {name: a, default: x}\n"
        "- node:\n"
        "    pkg: vsr_sim_pkg\n"
        "    exec: sim_node\n"
        "    namespace: /abs\n"
        "    param:\n"
        "    - {name: p, value: $(env VSR_TEST_LAUNCH_VALUE)}\n"
        "    - {name: q, value: $(env VSR_NOT_SET_ANYWHERE fallback)}\n"
        "    - {name: r, value: [1, 2.5]}\n"
        "    - {name: s, value: pre-$(var a)-post}\n"
    )
    (node,), _ = read_launch(f, {})
    assert node.namespace == "/abs" and node.name == "sim_node"
    assert node.params == [("p", "from-env"), ("q", "fallback"), ("r", "[1, 2.5]"),
                           ("s", "pre-x-post")]  # fmt: skip


@pytest.mark.parametrize(
    "text,message",
    [
        ("launch:\n- include: {file: x}\n", "unsupported entity 'include'"),
        ("launch:\n- node: {pkg: a, exec: b, respawn: true}\n",
         r"unsupported node attribute 'respawn' \(allowed: pkg, exec, name"),
        ("launch:\n- node: {pkg: a}\n", "a node needs exec"),
        ("launch:\n- arg: {name: a}\n- node: {pkg: a, exec: b}\n",
         "argument 'a' is required: give a:=VALUE"),
        ("launch:\n- node: {pkg: a, exec: $(var nope)}\n",
         r"\$\(var nope\) names no arg declared before it"),
        ("launch:\n- node: {pkg: a, exec: $(command ls)}\n",
         r"unsupported substitution '\$\(command ls\)'"),
        ("launch:\n- node: {pkg: a, exec: b, param: [{name: x}]}\n",
         r"a param is \{name, value\} or \{from: FILE\}"),
        ("launch:\n- node: {pkg: a, exec: b, on_exit: restart}\n",
         "on_exit 'restart' \\(allowed: shutdown\\)"),
        ("nodes: []\n", "one mapping 'launch:'"),
        ("launch: [\n", "not valid YAML"),
        ("launch:\n- arg: {name: a, default: x}\n", "it launches no node"),
    ],
)  # fmt: skip
def test_a_bad_launch_file_is_refused_naming_what(tmp_path: Path, text: str,
                                                  message: str) -> None:  # fmt: skip
    f = tmp_path / "bad.launch.yaml"
    f.write_text(text)
    with pytest.raises(VsrInputError, match=message):
        read_launch(f, {})


def test_an_unknown_argument_or_assignment_is_refused() -> None:
    with pytest.raises(VsrInputError, match=r"no arg 'durtion' in this launch file \(declared: ns"):
        read_launch(LAUNCH / "centralized_episode.launch.yaml", {"durtion": "3"})
    with pytest.raises(VsrInputError, match="expected name:=value"):
        parse_assignments(["duration=3"])


def test_show_args_lists_the_arguments_as_ros2_launch_does(capsys: pytest.CaptureFixture) -> None:
    """``--show-args`` prints ros2 launch's layout: a block per declared argument with its
    quoted name, its description and its default; a required one has no default line."""
    from vsr_evolution_pkg.cli import main

    assert main(["ros", "launch", "vsr_evolution_pkg", "centralized_episode.launch.yaml",
                 "--show-args"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    _, declared = read_launch(LAUNCH / "centralized_episode.launch.yaml", {})
    assert out.startswith("Arguments (pass arguments as '<name>:=<value>'):\n\n    'ns':\n")
    blocks = out.split("\n\n")[1:]
    assert len(blocks) == len(declared)
    for block, (name, (default, text)) in zip(blocks, declared.items(), strict=True):
        lines = block.rstrip("\n").split("\n")
        assert lines[0] == f"    '{name}':"
        assert lines[1] == f"        {text or 'no description given'}"  # as ros2 launch says
        assert lines[2:] == ([] if default is None else [f"        (default: '{default}')"])


def test_every_argument_of_our_launch_files_is_described() -> None:
    """``--show-args`` is how a user learns a launch file: none of ours leaves one bare."""
    for path in sorted(LAUNCH.glob("*.launch.yaml")):
        _, declared = read_launch(path, {})
        bare = [name for name, (_, text) in declared.items() if not text]
        assert not bare, f"{path.name}: {bare}"


# --------------------------------------------------------------------------- through the graph
rclpy = pytest.importorskip("rclpy")
from rosgraph import VSR, WAIT_S  # noqa: E402

TIMEOUT_S = 6 * WAIT_S  # node start-up on a loaded 2-core machine, then the episode


def _launch(ros, args: list[str], timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run([*VSR, "ros", "launch", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=ros.env)  # fmt: skip


@pytest.mark.ros
@pytest.mark.e2e
def test_the_centralized_launch_runs_an_episode_to_completion(ros, tmp_path: Path) -> None:
    from vsr_evolution_pkg.analysis.bags import read_bag

    bag = tmp_path / "bag"
    done = _launch(ros, ["vsr_evolution_pkg", "centralized_episode.launch.yaml", "duration:=2",
                         f"record:={bag}", "genome:=random:3"])  # fmt: skip
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    out = done.stdout
    assert "[sim_node]" in out and "episode done: 121 steps" in out
    assert "[launch] ended: sim_node exited (on_exit: shutdown)" in out
    assert read_bag(bag).n_steps == 122  # the placement and 121 steps, recorded by the sim


@pytest.mark.ros
@pytest.mark.e2e
@pytest.mark.slow
def test_the_distributed_launch_runs_an_episode_to_completion(ros) -> None:
    done = _launch(ros, [str(LAUNCH / "distributed_episode.launch.yaml"), "duration:=1",
                         "architecture:=hetero-distributed"])  # fmt: skip
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert done.stdout.count("[launch] started voxel_controller_") == 10
    assert "episode done: 60 steps" in done.stdout


@pytest.mark.ros
@pytest.mark.e2e
def test_the_evolution_launch_runs_a_run_to_completion(ros, tmp_path: Path) -> None:
    out = tmp_path / "evo"
    done = _launch(ros, ["vsr_evolution_pkg", "evolution.launch.yaml", f"out:={out}", "gens:=1",
                         "pop:=4", "duration:=1", "t_start:=0.25"])  # fmt: skip
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert len((out / "history.csv").read_text().splitlines()) == 1 + 2  # header, gens 0 and 1
    assert (out / "best.json").is_file()
    # exit_when_done ends the process only once the run has ended as vsr evolve ends one: its
    # learning curve written and a line saying how it ended (was: killed before either)
    assert (out / "fitness.png").stat().st_size > 0, done.stdout[-3000:]
    assert f"evolution finished in {out} after generation 1: best v_x = " in done.stdout
    assert f"genome {out / 'best.json'}" in done.stdout


@pytest.mark.ros
@pytest.mark.e2e
def test_the_evolution_launch_can_serve_goals_instead(ros, tmp_path: Path) -> None:
    """autostart:=false exit_when_done:=false: no run at start; the node serves Evolve goals
    (one run, then another goal's) until the launch is stopped."""
    out = tmp_path / "evo"
    launch = subprocess.Popen([*VSR, "ros", "launch", "vsr_evolution_pkg", "evolution.launch.yaml",
                               f"out:={out}", "pop:=4", "duration:=1", "t_start:=0.25",
                               "autostart:=false", "exit_when_done:=false"], cwd=ROOT,
                              env=ros.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True)  # fmt: skip
    try:
        for gens in (1, 2):  # the second goal resumes the first's run directory
            goal = subprocess.run([*VSR, "ros", "action", "send_goal", "/vsr/evolve",
                                   f"{{gens: {gens}}}", "--json", "--timeout", str(TIMEOUT_S)],
                                  cwd=ROOT, env=ros.env, capture_output=True, text=True,
                                  timeout=2 * TIMEOUT_S)  # fmt: skip
            assert goal.returncode == 0, goal.stdout[-2000:] + goal.stderr[-2000:]
            result = json.loads(goal.stdout.splitlines()[-1])["result"]
            assert result["success"] and result["last_generation"] == gens, result
        assert launch.poll() is None  # still serving
    finally:
        launch.send_signal(signal.SIGINT)
        rest, _ = launch.communicate(timeout=30)
    assert launch.returncode == 128 + signal.SIGINT, rest[-3000:]
    assert len((out / "history.csv").read_text().splitlines()) == 1 + 3  # gens 0, 1 and 2


@pytest.mark.ros
@pytest.mark.e2e
def test_sigint_ends_every_process_within_5_s(ros) -> None:
    psutil = pytest.importorskip("psutil")
    proc = subprocess.Popen([*VSR, "ros", "launch", "vsr_evolution_pkg",
                             "centralized_episode.launch.yaml", "duration:=100000"], cwd=ROOT,
                            env=ros.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)  # fmt: skip
    lines: list[str] = []
    deadline = time.monotonic() + TIMEOUT_S
    for line in proc.stdout:  # type: ignore[union-attr]
        lines.append(line)
        if "episode 1 started" in line:
            break
        assert time.monotonic() < deadline, "".join(lines)
    children = psutil.Process(proc.pid).children(recursive=True)
    assert len(children) >= 2
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=30)
    assert time.monotonic() - sent < 5.0, rest
    assert proc.returncode == 128 + signal.SIGINT
    assert "[launch] ended: SIGINT" in rest
    # a step's messages published after the SIGINT are dropped, not a FATAL callback error
    assert "[sim_node] [FATAL]" not in rest and "Traceback" not in rest, rest
    _, alive = psutil.wait_procs(children, timeout=0.5)
    assert not alive, alive


@pytest.mark.ros
@pytest.mark.e2e
def test_a_process_that_dies_is_reported(ros, tmp_path: Path) -> None:
    f = tmp_path / "dies.launch.yaml"
    f.write_text("launch:\n- node:\n    pkg: vsr_sim_pkg\n    exec: sim_node\n    name: broken\n"
                 "    param:\n    - {name: morphology, value: not-a-shape}\n"
                 "    - {name: autostart, value: true}\n")  # fmt: skip
    done = _launch(ros, [str(f)])
    assert done.returncode == 1, done.stdout + done.stderr
    assert "[launch] broken exited with code 2 (it died)" in done.stdout
    assert "[broken]" in done.stdout and "morphology" in done.stdout  # its own error line


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v"]))
