"""Faults and concurrency of ``vsr episode --backend ros``: the graph of a run is private, the
protocol is decided by state, and the nodes never outlive the orchestrator.

* Two and four runs at once, in **one** ``ROS_DOMAIN_ID``, each give exactly the floats of ``vsr
  simulate`` (different genomes: a run that heard another's nodes would get other floats).
* The orchestrator killed with SIGTERM or SIGKILL takes its node processes with it.
* Lost, late and duplicated answers to start / prune / resume are settled by the nodes' state
  (the orchestrator against fake clients that lose or refuse).
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip("rclpy")
psutil = pytest.importorskip("psutil")

from rosgraph import ROOT, VSR, WAIT_S, run_vsr  # noqa: E402

from vsr_evolution_pkg.graph.episode import ros_environment  # noqa: E402

FLAGS = ["--controller", "centralized", "--duration", "2", "--t-start", "0.5",
         "--terrain", "hilly-1-10-0"]  # fmt: skip


def _flags(k: int) -> list[str]:
    """Run k: its own genome, and pruning (hold, prune service, resume) on every other run."""
    extra = ["--prune", "abs-signal-mean:0.5", "--t-prune", "1"] if k % 2 else []
    return [*FLAGS, "--genome", f"random:{k + 1}", *extra]


@pytest.mark.slow
@pytest.mark.parametrize("n", [2, 4])
def test_concurrent_episodes_in_one_domain_never_meet(n: int, tmp_path: Path,
                                                      ros_domain: int) -> None:  # fmt: skip
    env = ros_environment(ros_domain, tmp_path, None)
    procs = [subprocess.Popen([*VSR, "episode", "--backend", "ros", *_flags(k), "--json",
                               "--log-dir", str(tmp_path / f"log{k}")], cwd=ROOT, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k in range(n)]  # fmt: skip
    outs = [p.communicate(timeout=600) for p in procs]
    for k, (p, (out, err)) in enumerate(zip(procs, outs)):
        assert p.returncode == 0, f"run {k}: {err}"
        sim = run_vsr(["simulate", *_flags(k), "--json"])
        assert sim.returncode == 0, sim.stderr
        a, b = json.loads(sim.stdout), json.loads(out)
        for key in ("vx", "centre", "centres", "steps") + (("vx_pre", "vx_post") if k % 2 else ()):
            assert b[key] == a[key], (k, key)
    assert len({json.loads(o)["vx"] for o, _ in outs}) == n  # the runs really differ


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_orchestrator_takes_its_nodes_with_it(sig: int, tmp_path: Path,
                                                       ros_domain: int) -> None:  # fmt: skip
    logs = tmp_path / "log"
    proc = _long_episode(ros_environment(ros_domain, tmp_path, None), logs)
    try:
        kids = _node_children(proc, 2)  # sim + controller node processes
        time.sleep(1.0)  # let them get into their spin loops (or not: both must end)
        proc.send_signal(sig)
        _, alive = psutil.wait_procs(kids, timeout=10)
        assert not alive, f"left running after {signal.Signals(sig).name}: {alive}"
        code = proc.wait(timeout=10)
        assert code == (-signal.SIGKILL if sig == signal.SIGKILL else 143), code
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _long_episode(env: dict[str, str], logs: Path) -> subprocess.Popen:
    """A ``vsr episode`` that runs until something stops it (600 s)."""
    return subprocess.Popen(
        [
            *VSR,
            "episode",
            "--backend",
            "ros",
            "--controller",
            "centralized",
            "--duration",
            "600",
            "--log-dir",
            str(logs),
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _node_children(proc: subprocess.Popen, n: int) -> list:
    deadline = time.monotonic() + WAIT_S
    kids: list = []
    while len(kids) < n:
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else proc.returncode
        assert time.monotonic() < deadline, "the nodes never started"
        kids = psutil.Process(proc.pid).children(recursive=True)
        time.sleep(0.2)
    return kids


@pytest.mark.slow
@pytest.mark.parametrize("victim", ["sim_node", "central_controller_node"])
def test_a_node_killed_mid_episode_fails_it_in_one_line_and_leaves_nothing(
        victim: str, tmp_path: Path, ros_domain: int) -> None:  # fmt: skip
    logs = tmp_path / "log"
    proc = _long_episode(ros_environment(ros_domain, tmp_path, None), logs)
    try:
        kids = _node_children(proc, 2)
        deadline = time.monotonic() + WAIT_S  # until the episode runs (the sim logs it)
        while "episode 1 started" not in (logs / "sim_node.out").read_text(errors="replace"):
            assert time.monotonic() < deadline, "the episode never started"
            time.sleep(0.2)
        target = next(k for k in kids if any(victim in part for part in k.cmdline()))
        target.kill()
        _, err = proc.communicate(timeout=WAIT_S)
        assert proc.returncode == 1, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and f"{victim} exited with code -9" in lines[0], err
        _, alive = psutil.wait_procs(kids, timeout=10)
        assert not alive, alive
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# --------------------------------------------------------------------------- protocol by state
class _Answer:
    def __init__(self, success: bool, message: str = "") -> None:
        self.success, self.message = success, message


class _ScriptedSession:
    """Stands in for GraphSession: each call of a service gets the next scripted answer."""

    def __init__(self, answers: dict[str, list]) -> None:
        self.answers = answers
        self.sent: list[str] = []

    def call_services(self, clients, timeout_s, on_wait=None, requests=None):
        self.sent += clients
        return [self.answers[c].pop(0) if self.answers[c] else None for c in clients]

    def spin_for(self, seconds, done=lambda: False, on_wait=lambda: None):
        return done()


def _orchestrator(session: _ScriptedSession):
    from vsr_evolution_pkg.graph.episode import _Orchestrator

    o = _Orchestrator.__new__(_Orchestrator)
    o.session, o.run_id, o.wait_s, o.nodes = session, "abc", 5.0, []
    o.clients = {name: name for name in session.answers}
    return o


def _status(state: str, run_id: str = "abc", **more):
    from vsr_interfaces.srv import GetStatus

    return GetStatus.Response(state=state, run_id=run_id, **more)


def test_a_lost_start_answer_then_a_refused_duplicate_is_a_started_episode() -> None:
    session = _ScriptedSession({
        "start": [None, _Answer(False, "not idle (state running): reset first")],
        "status": [_status("idle"), _status("running")],  # the first start was still queued
    })  # fmt: skip
    o = _orchestrator(session)
    o.sim_services = {"status": "status"}
    o._request("start", lambda: o.status()["state"] != "idle", retry_refused=True)
    assert session.sent.count("start") == 2  # resent once, and the refusal settled by state


def test_a_lost_prune_answer_is_settled_by_the_controller_status() -> None:
    session = _ScriptedSession({"prune": [None],
                                "controller_status": [_status("", pruned=True)]})  # fmt: skip
    o = _orchestrator(session)
    o._request("prune", lambda: o._read(["controller_status"])[0]["pruned"],
               retry_refused=False)  # fmt: skip
    assert session.sent.count("prune") == 1


def test_a_real_refusal_fails_with_its_reason() -> None:
    from vsr_evolution_pkg.graph.episode import RosEpisodeError

    session = _ScriptedSession({"prune": [_Answer(False, "no readings seen yet")],
                                "controller_status": [_status("", pruned=False)]})  # fmt: skip
    o = _orchestrator(session)
    with pytest.raises(RosEpisodeError, match="prune refused: no readings seen yet"):
        o._request("prune", lambda: o._read(["controller_status"])[0]["pruned"],
                   retry_refused=False)  # fmt: skip


def test_an_answer_from_another_run_is_an_error() -> None:
    from vsr_evolution_pkg.graph.episode import RosEpisodeError

    session = _ScriptedSession({"status": [_status("running", run_id="other")]})
    o = _orchestrator(session)
    o.sim_services = {"status": "status"}
    with pytest.raises(RosEpisodeError, match="not for this run 'abc'"):
        o.status()


def test_die_with_parent_binds_only_the_direct_child(tmp_path: Path) -> None:
    """A child started with VSR_PARENT_PID of its parent runs; a process that inherited the
    variable from further up (its parent is someone else) exits at once; neither passes it on."""
    import os
    import sys

    from vsr_sim_pkg.processes import PARENT_ENV, child_environment

    script = ("import os; from vsr_sim_pkg.processes import die_with_parent, PARENT_ENV; "
              "die_with_parent(); print(PARENT_ENV in os.environ)")  # fmt: skip
    ok = subprocess.run([sys.executable, "-c", script], env=child_environment(dict(os.environ)),
                        capture_output=True, text=True, timeout=60)  # fmt: skip
    assert ok.returncode == 0 and ok.stdout.strip() == "False", ok.stderr
    stray = dict(os.environ, **{PARENT_ENV: "1"})  # pid 1 is nobody's parent here
    orphan = subprocess.run([sys.executable, "-c", script], env=stray, capture_output=True,
                            text=True, timeout=60)  # fmt: skip
    assert orphan.returncode == 128 + signal.SIGTERM and orphan.stdout == ""


@pytest.mark.parametrize("namespace", ["vsr", "/vsr/", "/1robot", "/a b", ""])
def test_a_bad_namespace_is_refused_before_any_node_starts(namespace: str) -> None:
    proc = run_vsr(["episode", "--backend", "ros", "--duration", "1", "--namespace", namespace])
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "absolute ROS 2 namespace" in proc.stderr
