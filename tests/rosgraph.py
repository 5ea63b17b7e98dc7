"""What the ROS 2 tests share: paths, the ``vsr`` command, a private ``ROS_DOMAIN_ID`` per test,
and :class:`RosHarness` behind the ``ros`` fixture of ``conftest.py``.

Domains are *reserved* (an exclusive ``flock`` on a file per id in the temp dir, held until the
test ends), so two test processes on one machine (``pytest -n 2``, or two people's runs) never
share a domain: a shared one lets one test's nodes answer another's.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import IO, Any

from vsr_sim_pkg.ros_runtime import ros_wait_s

#: Every wait of the tests on the graph: the one setting the orchestrator uses too
#: ($VSR_ROS_WAIT_S, default 60 s; nothing waits this long when the graph is healthy).
WAIT_S = ros_wait_s()
ROOT = Path(__file__).resolve().parents[1]
VSR = [sys.executable, "-m", "vsr_evolution_pkg.cli"]
#: Domain ids handed out (Fast DDS allows 0-232; 0 is everyone's default, so never used).
DOMAINS = range(1, 201)
_counter = itertools.count()
_held: dict[int, IO[str]] = {}


def reserve_domain() -> int:
    """A ``ROS_DOMAIN_ID`` no other process on this machine holds; :func:`release_domain` it."""
    lock_dir = Path(tempfile.gettempdir()) / "vsr-test-ros-domains"
    lock_dir.mkdir(exist_ok=True)
    start = os.getpid() * 13 + next(_counter) * 37
    for k in range(len(DOMAINS)):
        domain = DOMAINS[(start + k) % len(DOMAINS)]
        if domain in _held:
            continue
        fh = (lock_dir / f"{domain}.lock").open("w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _held[domain] = fh
        return domain
    raise RuntimeError(f"every ROS domain in {DOMAINS} is held by another test process")


def release_domain(domain: int) -> None:
    fh = _held.pop(domain, None)
    if fh is not None:
        fh.close()


def run_vsr(args: list[str], env: dict[str, str] | None = None, timeout: float = 60.0
            ) -> subprocess.CompletedProcess:  # fmt: skip
    """``vsr ARGS`` as a subprocess in the repository root."""
    return subprocess.run([*VSR, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT, env=env)  # fmt: skip


#: The state each lifecycle transition leads to (what a lost answer is confirmed by).
TRANSITION_GOAL = {"configure": "inactive", "activate": "active", "deactivate": "inactive",
                   "cleanup": "unconfigured", "shutdown": "finalized"}  # fmt: skip
#: Seconds a transition's answer is waited for before the node's state is asked.
TRANSITION_ANSWER_S = 15.0


class RosHarness:
    """A private domain: the env for node processes, and a test node in its own context."""

    def __init__(self, tmp_path: Path) -> None:
        from vsr_evolution_pkg.graph.episode import FASTDDS_PROFILE, ros_environment
        from vsr_evolution_pkg.graph.tools import GraphSession

        self.domain = reserve_domain()
        profile = tmp_path / "fastdds.xml"
        profile.write_text(FASTDDS_PROFILE)
        self.logs = tmp_path / "log"
        self.logs.mkdir()
        self.env = ros_environment(self.domain, self.logs, profile)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
        self.session = GraphSession("test_node", namespace="/vsr", domain_id=self.domain,
                                    signal_handlers=False)  # fmt: skip
        self.node, self.executor = self.session.node, self.session.executor
        self.procs: list[Any] = []
        self._clients: dict[tuple[str, str], Any] = {}

    def start(self, package: str, exe: str, **params: Any) -> Any:
        """Start ``PKG EXE`` with ``params`` as a node process in this domain."""
        from vsr_evolution_pkg.graph.episode import start_node

        p = start_node(package, exe, params, self.env, self.logs)
        self.procs.append(p)
        return p

    def spin_until(self, done: Any, timeout_s: float = WAIT_S) -> bool:
        return self.session.spin_for(timeout_s, done)

    def call(self, name: str, timeout_s: float = WAIT_S, *, again: bool = False,
             lost_ok: bool = False, **request: Any) -> Any:  # fmt: skip
        """Call the service ``/vsr/<name>`` (of the type its server offers, with the request's
        fields from ``request``) and return its answer (a lost answer of a read-only service, or
        with ``again`` of any, is asked for again: ``GraphSession.call_services``; with
        ``lost_ok`` None when none came in ``timeout_s``)."""
        from vsr_evolution_pkg.graph.tools import fill, service_class

        full = f"/vsr/{name}"
        kind = self.session.service_type(full, timeout_s)
        srv = service_class(kind)
        # One client per service for the whole test: a server drops the answer to a reply
        # reader it has not matched yet, so only a service's first call is exposed to that.
        client = self._clients.get((full, kind))
        if client is None:
            client = self._clients[full, kind] = self.node.create_client(srv, full)
        assert self.spin_until(client.service_is_ready, timeout_s), f"no service {name}"
        (answer,) = self.session.call_services([client], timeout_s, requests=[
            fill(srv.Request(), request)], resend_all=again)  # fmt: skip
        assert answer is not None or lost_ok, f"no answer from {name}"
        return answer

    def transition(self, label: str, node: str = "sim_node") -> bool:
        """Drive ``/vsr/<node>``'s lifecycle through ``label`` (configure, activate, …) and say
        whether it succeeded. A state change is not asked for again blindly (a duplicate would
        be refused): when its answer is lost, the node's state says whether it happened."""
        import time

        deadline = time.monotonic() + WAIT_S
        while True:
            answer = self.call(f"{node}/change_state", TRANSITION_ANSWER_S, lost_ok=True,
                               transition={"label": label})  # fmt: skip
            if answer is not None:
                return answer.success
            if self.call(f"{node}/get_state").current_state.label == TRANSITION_GOAL[label]:
                return True
            assert time.monotonic() < deadline, f"no answer from {node}/change_state ({label})"

    def start_episode(self, node: str = "sim_node") -> None:
        """Configure the sim (unless it is), then activate it once it has matched its
        controllers (activation is refused until then)."""
        import time

        if self.call(f"{node}/get_state").current_state.label == "unconfigured":
            assert self.transition("configure", node), "configure failed (see the node's log)"
        deadline = time.monotonic() + WAIT_S
        while not self.transition("activate", node):
            assert time.monotonic() < deadline, "the sim node never matched its controllers"
            self.spin_until(lambda: False, 0.1)

    def reset_episode(self, node: str = "sim_node") -> bool:
        """End the sim's episode and reset its world: deactivate, then clean up."""
        return self.transition("deactivate", node) and self.transition("cleanup", node)

    def close(self) -> None:
        for p in self.procs:
            p.stop()
        try:
            self.session.close()
        finally:
            release_domain(self.domain)
