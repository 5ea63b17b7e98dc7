"""The evolution node (start/stop/status, progress, resume) and ``vsr evolve --backend ros``.

Both must give exactly the run of an in-process ``vsr evolve`` with the same configuration.
"""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")

from rosgraph import ROOT, VSR, WAIT_S  # noqa: E402

RUN = ["--pop", "4", "--duration", "2", "--t-start", "1", "--t-prune", "1.5", "--prune",
       "weight:0.5", "--terrain", "hilly-1-10-rnd", "--seed", "4", "--quiet"]  # fmt: skip
#: The node's run as its parameters, and the same run as ``vsr evolve`` flags.
NODE_RUN = {
    "pop": 4,
    "duration": 2.0,
    "t_start": 1,
    "terrain": "hilly-1-10-rnd",
    "seed": 2,
    "gens": 40,
}
NODE_RUN_FLAGS = [
    "--pop",
    "4",
    "--duration",
    "2",
    "--t-start",
    "1",
    "--terrain",
    "hilly-1-10-rnd",
    "--seed",
    "2",
    "--gens",
    "40",
    "--quiet",
]


def _evolve(args: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*VSR, "evolve", *args], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=300)  # fmt: skip


def _history(run: Path) -> list[dict[str, str]]:
    with (run / "history.csv").open() as fh:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(fh)]


def _theta(run: Path) -> list[float]:
    return json.loads((run / "best.json").read_text())["theta"]


def test_evolve_through_the_graph_is_the_in_process_run(ros, tmp_path: Path) -> None:
    a, b = tmp_path / "in-process", tmp_path / "graph"
    done = _evolve([*RUN, "--gens", "1", "--out", str(a)])
    assert done.returncode == 0, done.stderr
    done = _evolve([*RUN, "--gens", "1", "--out", str(b), "--backend", "ros", "--json"],
                   env=ros.env)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["backend"] == "ros"
    assert _history(b) == _history(a)  # the same fitness floats, generation by generation
    assert _theta(b) == _theta(a)


def _progress(ros, messages: list[dict]) -> None:
    from std_msgs.msg import String

    ros.node.create_subscription(String, "/vsr/evolution/progress",
                                 lambda m: messages.append(json.loads(m.data)), 100)  # fmt: skip


def _status(ros) -> dict:
    answer = ros.call("evolution/status")
    assert answer.success
    return json.loads(answer.message)


def test_node_runs_stops_and_resumes_to_the_uninterrupted_result(ros, tmp_path: Path) -> None:
    out = tmp_path / "run"
    ros.start("vsr_evolution_pkg", "evolution_node", out=str(out), **NODE_RUN)
    messages: list[dict] = []
    _progress(ros, messages)
    assert _status(ros)["state"] == "idle"
    assert ros.call("evolution/stop").success is False  # nothing to stop
    answer = ros.call("evolution/start")
    assert answer.success, answer.message
    again = ros.call("evolution/start")  # idempotent: a resent start changes nothing
    assert again.success and "already running" in again.message, again.message
    assert ros.spin_until(lambda: any(m["event"] == "generation" for m in messages))
    assert ros.call("evolution/stop").success
    assert ros.spin_until(lambda: _status(ros)["state"] == "stopped")
    stopped_at = _status(ros)["generation"]
    assert 0 <= stopped_at < 40
    answer = ros.call("evolution/start")
    assert answer.success and "resumed" in answer.message, answer.message
    assert ros.spin_until(lambda: _status(ros)["state"] == "finished", 2 * WAIT_S)
    status = _status(ros)
    assert status["generation"] == 40 and status["summary"]["generations"] == 40
    gens = [m["generation"] for m in messages if m["event"] == "generation"]
    assert gens[0] == 0 and gens[-1] == 40
    reference = tmp_path / "reference"
    done = _evolve([*NODE_RUN_FLAGS, "--out", str(reference)])
    assert done.returncode == 0, done.stderr
    assert _history(out) == _history(reference)
    assert _theta(out) == _theta(reference)


def test_node_refuses_bad_configuration_and_keeps_running(ros, tmp_path: Path) -> None:
    ros.start("vsr_evolution_pkg", "evolution_node", out=str(tmp_path / "r"), pop=0,
              prune="weight:0.5")  # fmt: skip
    answer = ros.call("evolution/start")
    assert answer.success is False, answer.message
    assert (
        "bad pop 0 in the node's parameters (population size n_pop): allowed is an integer >= 4"
    ) in answer.message
    assert _status(ros)["state"] == "failed"
