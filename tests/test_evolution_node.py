"""The evolution node (the Evolve action: goal, feedback, cancel, resume) and ``vsr evolve
--backend ros``.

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

from rosgraph import ROOT, VSR, WAIT_S, run_vsr  # noqa: E402

RUN = ["--pop", "4", "--duration", "2", "--t-start", "1", "--t-prune", "1.5", "--prune",
       "weight:0.5", "--terrain", "hilly-1-10-rnd", "--seed", "4", "--quiet"]  # fmt: skip
#: Generations of the node's run: long enough (~10 s) for a cancel to land mid-run on a loaded
#: machine (the cancel follows the first generation's feedback by a few round trips).
GENS = 60
#: The node's run as its parameters, and the same run as ``vsr evolve`` flags.
NODE_RUN = {
    "pop": 4,
    "duration": 6.0,
    "t_start": 1,
    "terrain": "hilly-1-10-rnd",
    "seed": 2,
    "gens": GENS,
}
NODE_RUN_FLAGS = [
    "--pop",
    "4",
    "--duration",
    "6",
    "--t-start",
    "1",
    "--terrain",
    "hilly-1-10-rnd",
    "--seed",
    "2",
    "--gens",
    str(GENS),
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


def _history_bytes(run: Path) -> bytes:
    """history.csv without its wall_s column (the only column that is not the run's result)."""
    lines = (run / "history.csv").read_text().splitlines()
    return "\n".join(line.rsplit(",", 1)[0] for line in lines).encode()


def _goal(ros, **fields):
    from vsr_evolution_pkg.graph.tools import GoalClient
    from vsr_interfaces.action import Evolve

    return GoalClient(ros.session, "/vsr/evolve", Evolve), Evolve.Goal(**fields)


@pytest.mark.parametrize("lost", ["request", "answer"])
def test_a_lost_goal_request_or_answer_is_healed(ros, tmp_path: Path, lost: str) -> None:
    """Under load the server may not have matched this client yet: a goal request that never
    arrives is sent again with the same id; an answer that never arrives is read from the
    server's status topic (a repeat of the id is refused as a duplicate). Either way the goal
    runs once and its result comes."""
    from rclpy.task import Future

    ros.start("vsr_evolution_pkg", "evolution_node", out=str(tmp_path / "r"), pop=4,
              duration=2.0, t_start=1.0)  # fmt: skip
    client, goal = _goal(ros, gens=1)
    real, calls = client.client.send_goal_async, []

    def lossy(*args, **kwargs):
        calls.append(bytes(kwargs["goal_uuid"].uuid))
        if len(calls) > 1:
            return real(*args, **kwargs)
        if lost == "answer":
            real(*args, **kwargs)  # the server gets it; its answer is dropped here
        return Future()  # never done

    client.client.send_goal_async = lossy
    assert client.send(goal, WAIT_S)
    if lost == "request":
        assert len(calls) == 2  # sent again after RESEND_S, with the same goal id
    assert len(set(calls)) == 1  # one goal id, however often it was sent
    state, result = client.result(2 * WAIT_S)
    assert state == "SUCCEEDED" and result.success, result.message
    assert result.last_generation == 1
    history = (tmp_path / "r" / "history.csv").read_text().splitlines()
    assert len(history) == 3  # the header and generations 0 and 1: the goal ran once


def test_cancel_then_a_new_goal_gives_the_uninterrupted_run(ros, tmp_path: Path) -> None:
    from vsr_interfaces.msg import EvolutionProgress
    from vsr_sim_pkg.ros_runtime import latched_qos

    out = tmp_path / "run"
    ros.start("vsr_evolution_pkg", "evolution_node", out=str(out), **NODE_RUN)
    topic: list = []
    ros.node.create_subscription(EvolutionProgress, "/vsr/evolution/progress", topic.append,
                                 latched_qos(100))  # fmt: skip
    feedback: list = []
    first, goal = _goal(ros)  # every field at its default: the node's parameters
    assert first.send(goal, WAIT_S, feedback.append)
    assert ros.spin_until(lambda: len(feedback) >= 1)
    busy, goal = _goal(ros)  # one run at a time: a second goal is aborted, naming the run
    assert busy.send(goal, WAIT_S)
    state, result = busy.result(WAIT_S)
    assert state == "ABORTED" and f"a run is executing in {out}" in result.message, result
    first.cancel(WAIT_S)
    state, result = first.result(2 * WAIT_S)
    assert state == "CANCELED" and result.stopped and not result.success, result
    stopped_at = result.last_generation
    assert 0 <= stopped_at < GENS and feedback[-1].progress.generation == stopped_at
    second, goal = _goal(ros, out=str(out))  # the same run directory: resumed
    assert second.send(goal, WAIT_S, feedback.append)
    state, result = second.result(4 * WAIT_S)
    assert state == "SUCCEEDED" and result.success and "(resumed)" in result.message, result
    assert result.last_generation == GENS and result.best_genome == str(out / "best.json")
    # every generation once, in order, as feedback and on the progress topic
    assert [m.progress.generation for m in feedback] == list(range(GENS + 1))
    assert ros.spin_until(lambda: len(topic) == GENS + 1)
    assert [m.generation for m in topic] == list(range(GENS + 1))
    reference = tmp_path / "reference"
    done = _evolve([*NODE_RUN_FLAGS, "--out", str(reference)])
    assert done.returncode == 0, done.stderr
    assert _history_bytes(out) == _history_bytes(reference)
    assert (out / "best.json").read_bytes() == (reference / "best.json").read_bytes()
    assert result.best_fitness == float(_history(reference)[-1]["best"])


def test_a_bad_goal_is_aborted_with_the_reason_and_a_good_one_overrides_parameters(
    ros, tmp_path: Path
) -> None:
    # a run directory vsr made that holds no checkpoint (a run stopped before generation 0
    # ended): the good goal below starts it again rather than asking for a --resume
    out = tmp_path / "r"
    assert _evolve([*RUN, "--gens", "0", "--out", str(out)]).returncode == 0
    (out / "checkpoint.npz").unlink()
    ros.start("vsr_evolution_pkg", "evolution_node", out=str(out), pop=0,
              prune="weight:0.5")  # fmt: skip
    client, goal = _goal(ros)
    assert client.send(goal, WAIT_S)
    state, result = client.result(WAIT_S)
    assert state == "ABORTED" and not result.success
    assert (
        "bad pop 0 in the node's parameters (population size n_pop): allowed is an integer >= 4"
    ) in result.message
    assert result.last_generation == -1 and result.best_genome == ""
    # a refusal of the core names the node's parameters, not the CLI's flags
    client, goal = _goal(ros, pop=4, duration=2.0, t_prune=3.0)
    assert client.send(goal, WAIT_S)
    state, result = client.result(WAIT_S)
    assert state == "ABORTED", result.message
    assert "t_prune 3 s is not before the episode's end (duration 2 s)" in result.message
    assert "--" not in result.message, result.message
    # the node keeps running; a goal's fields win over the parameters
    client, goal = _goal(ros, pop=4, gens=1, duration=2.0, t_start=1.0, t_prune=1.5,
                         terrain="flat")  # fmt: skip
    assert client.send(goal, WAIT_S)
    state, result = client.result(2 * WAIT_S)
    assert state == "SUCCEEDED", result.message
    assert result.last_generation == 1 and result.evaluations == 8


def test_vsr_ros_action_send_goal(ros, tmp_path: Path) -> None:
    ros.start("vsr_evolution_pkg", "evolution_node", out=str(tmp_path / "r"), pop=4,
              duration=2.0, t_start=1.0)  # fmt: skip
    bad = run_vsr(["ros", "action", "send_goal", "/vsr/evolve", "{gens: many}"], ros.env,
                  timeout=2 * WAIT_S)  # fmt: skip
    assert bad.returncode == 2 and "gens" in bad.stderr, bad.stderr
    assert run_vsr(["ros", "action", "type", "/vsr/evolve"], ros.env).stdout == (
        "vsr_interfaces/action/Evolve\n"
    )
    info = run_vsr(["ros", "action", "info", "/vsr/evolve", "-t"], ros.env)
    assert info.stdout.splitlines() == [
        "Action: /vsr/evolve",
        "Action clients: 0",
        "Action servers: 1",
        "    /vsr/evolution_node [vsr_interfaces/action/Evolve]",
    ]
    done = run_vsr(["ros", "action", "send_goal", "/vsr/evolve", "{gens: 1}", "--feedback",
                    "--json", "--timeout", str(WAIT_S)], ros.env, timeout=4 * WAIT_S)  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    assert [m["feedback"]["progress"]["generation"] for m in lines[:-1]] == [0, 1]
    assert lines[-1]["result"]["success"] is True
    assert lines[-1]["result"]["best_genome"] == str(tmp_path / "r" / "best.json")


def test_an_interrupted_send_goal_cancels_then_exits_130_or_143(ros, tmp_path: Path) -> None:
    """Ctrl-C or SIGTERM during ``vsr ros action send_goal``: the goal is cancelled (CANCELED,
    stopped), the result printed, then the exit code is 130 / 143 as every vsr command's."""
    import signal

    ros.start("vsr_evolution_pkg", "evolution_node", pop=4, duration=2.0, t_start=1.0)
    for sig, code in ((signal.SIGTERM, 143), (signal.SIGINT, 130)):
        out = tmp_path / f"run{code}"
        goal = subprocess.Popen([*VSR, "ros", "action", "send_goal", "/vsr/evolve",
                                 f"{{gens: 100000, out: {out}}}", "--feedback", "--json",
                                 "--timeout", str(WAIT_S)], cwd=ROOT, env=ros.env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
        try:
            first = goal.stdout.readline()  # the first feedback: the run is going
            assert "feedback" in first, first + goal.stderr.read()
            goal.send_signal(sig)
            rest, err = goal.communicate(timeout=2 * WAIT_S)
        finally:
            goal.kill()
        assert goal.returncode == code, err
        result = json.loads(rest.splitlines()[-1])["result"]
        assert result["stopped"] is True and not result["success"], result
        assert err.strip().splitlines()[-1] == ("vsr: terminated" if code == 143
                                                else "vsr: interrupted")  # fmt: skip


def test_a_goal_with_only_the_run_directory_resumes_the_run_as_configured(tmp_path: Path) -> None:
    """A goal ``{out: RUN, gens: N}`` (every other field unset, as after a cancel) takes the
    run's config.yaml under its fields, as ``vsr evolve --config RUN/config.yaml --resume``
    does: the same configuration, so the checkpoint is the run's; a given field still wins."""
    from vsr_evolution_pkg.cli import main
    from vsr_evolution_pkg.evolution.runs import EvolutionConfig
    from vsr_evolution_pkg.evolution.settings import RUN_SETTINGS, read_settings
    from vsr_evolution_pkg.graph.evolution_node import evolution_config

    out = tmp_path / "run"
    assert main(["evolve", *RUN, "--gens", "0", "--out", str(out)]) == 0
    unset = dict.fromkeys(RUN_SETTINGS)  # what the node's parameters hold when none is set
    config, where = evolution_config(unset | {"out": str(out), "gens": 3}, "")
    file = read_settings(out / "config.yaml") | {"gens": 3}
    assert where == out and config.es.n_pop == 4 and config.episode.duration_s == 2.0
    assert config.result_hash() == EvolutionConfig.from_settings(file).result_hash()
    config, _ = evolution_config(unset | {"out": str(out), "gens": 3, "seed": 9}, "")
    assert config.episode.seed == 9  # a field of the goal overrides the run's file
    fresh, _ = evolution_config(unset | {"out": str(tmp_path / "new"), "gens": 3}, "")
    assert fresh.es.n_pop == RUN_SETTINGS["pop"].default  # no run there: the defaults


def test_the_cores_flags_are_spelled_as_the_nodes_parameters() -> None:
    """The node reports the core's refusals with its parameters' names: a run setting's flag
    becomes the parameter (``--t-prune`` -> ``t_prune``), other flags and words stay."""
    from vsr_evolution_pkg.evolution.settings import as_parameters

    assert as_parameters("give either --gens or --evals, not both") == (
        "give either gens or evals, not both"
    )
    assert as_parameters("--t-prune 80 s is not before the end (--duration 60 s)") == (
        "t_prune 80 s is not before the end (duration 60 s)"
    )
    assert as_parameters("add --resume, or --no-such; a--pop, x --out y") == (
        "add --resume, or --no-such; a--pop, x out y"
    )
