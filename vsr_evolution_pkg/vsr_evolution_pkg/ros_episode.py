"""One episode through the ROS 2 graph: ``vsr episode --backend ros``.

The orchestrator starts ``vsr_sim_pkg sim_node`` and the controller nodes as processes, resolved
like ``ros2 run`` (:func:`resolve_node`): ``central_controller_node`` for ``centralized``; for
``homo-distributed`` / ``hetero-distributed`` the sim takes per-voxel actuation and one
``voxel_controller_node`` per voxel runs, either all in one ``voxel_controller_host`` process on
one EventsExecutor (``voxel_hosting="host"``, the default) or one process per voxel
(``"process"``). ``same_process`` runs the sim node inside the controller process (the ``with_sim``
parameter of ``central_controller_node`` / ``voxel_controller_host``): the same topics and
services, no second process to wake per lockstep step, the fastest. Everything runs in a private
ROS domain (``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, its own ``ROS_LOG_DIR``
and a Fast DDS profile that shortens discovery). The orchestrator waits until the graph is matched
(the sim's ``/vsr/events`` has a publisher, every service is ready, the voxel nodes report their
neighbours' channels matched, and ``/vsr/start`` accepts: the sim checks its own lockstep topics;
no fixed sleeps), runs the lockstep episode, and at t_p (``--prune``) holds the sim
(``hold_at_s``), calls every controller node's prune service and resumes, which is exactly when
``vsr simulate`` prunes (before the controller acts on the first step with t >= t_p). The summary
is computed from the sim's ``/vsr/trajectory`` (every step's time and centre, read once at the end)
with the same code as ``vsr simulate``, so v_x is identical. ``--record`` is the sim node's
``record`` parameter (the node writes the bag, with the run description of ``vsr simulate``). The
nodes are stopped with SIGINT, then killed after 5 s.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsr_evolution_pkg.episodes import EpisodeSpec, _summarize, _velocity, pruning_windows
from vsr_sim_pkg.episode import EpisodeResult
from vsr_sim_pkg.errors import VsrInputError

#: Namespace of the graph.
NAMESPACE = "/vsr"
#: Seconds to wait for a node to exit after SIGINT before killing it.
STOP_GRACE_S = 5.0
#: Seconds to wait for the answer of ``start`` before asking the sim's status whether it started
#: (an answer can be lost while discovery completes; asking ``start`` twice would refuse).
START_ANSWER_S = 2.0

#: Fast DDS profile: frequent initial announcements and short leases (ROS2-NOTES: the worst
#: cross-process discovery went from ~3 s to ~0.6 s).
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="vsr_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>20</count><period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""

NODE_MODULES = {
    ("vsr_sim_pkg", "sim_node"): "vsr_sim_pkg.sim_node",
    ("vsr_controller_pkg", "central_controller_node"): "vsr_controller_pkg.central_controller_node",
    ("vsr_controller_pkg", "voxel_controller_node"): "vsr_controller_pkg.voxel_controller_node",
    ("vsr_controller_pkg", "voxel_controller_host"):
        "vsr_controller_pkg.voxel_controller_node:host_main",
}


class RosEpisodeError(RuntimeError):
    """The episode through the graph failed (a node died, timed out, refused)."""


def resolve_node(package: str, executable: str) -> list[str]:
    """The command that runs ``executable`` of ``package``, like ``ros2 run``.

    ``get_package_prefix(package)`` then ``<prefix>/lib/<package>/<executable>``; only when the
    package is not in the ament index or that file is missing, ``python -m <module>`` with this
    interpreter (a source checkout without ``scripts/setup.sh``).
    """
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix

        try:
            path = Path(get_package_prefix(package)) / "lib" / package / executable
            if path.is_file() and os.access(path, os.X_OK):
                return [str(path)]
        except (PackageNotFoundError, ValueError, KeyError):
            pass
    except ImportError:
        pass
    module = NODE_MODULES.get((package, executable))
    if module is None:
        raise VsrInputError(f"no executable {executable!r} in package {package!r}")
    if ":" in module:  # an entry point that is not the module's main
        mod, func = module.split(":")
        return [sys.executable, "-c", f"from {mod} import {func}; {func}()"]
    return [sys.executable, "-m", module]


def ros_environment(domain_id: int, log_dir: Path, profile: Path | None) -> dict[str, str]:
    """The environment of the nodes: private domain, loopback discovery, logs in ``log_dir``."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONUNBUFFERED"] = "1"
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in prefixes:  # the PyPI wheels do not set it; the venv is an ament prefix
        prefixes.append(sys.prefix)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(prefixes)
    if profile is not None:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    return env


def default_domain_id() -> int:
    """A domain for this run: ``ROS_DOMAIN_ID`` if set, else one derived from the pid (1..200)."""
    given = os.environ.get("ROS_DOMAIN_ID")
    if given:
        return int(given)
    return 1 + os.getpid() % 200


def _params(values: dict[str, object]) -> list[str]:
    out = ["--ros-args"]
    for key, value in values.items():
        text = repr(float(value)) if isinstance(value, float) else str(value)
        out += ["-p", f"{key}:={text}"]
    return out


@dataclass
class NodeProcess:
    name: str
    proc: subprocess.Popen
    log: Path

    def tail(self, n: int = 5) -> str:
        try:
            lines = self.log.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(lines[-n:])

    def stop(self) -> None:
        if self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def start_node(package: str, executable: str, params: dict[str, object], env: dict[str, str],
               log_dir: Path, remap: dict[str, str] | None = None) -> NodeProcess:  # fmt: skip
    """Start ``package executable`` with ``params`` (``--ros-args -p``); output to a log file.

    ``remap`` adds ``-r FROM:=TO`` rules (``__node`` renames the node: one voxel node each).
    """
    argv = resolve_node(package, executable) + _params(params)
    for old, new in (remap or {}).items():
        argv += ["-r", f"{old}:={new}"]
    name = (remap or {}).get("__node", executable)
    log = log_dir / f"{name}.out"
    with open(log, "wb") as out:
        proc = subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)  # fmt: skip
    return NodeProcess(name, proc, log)


#: How ``vsr episode --backend ros`` runs the voxel controllers of a distributed controller:
#: ``host``: all voxel nodes in one process on one EventsExecutor (``voxel_controller_host``,
#: the default: faster, ROS2-NOTES ~1,030 lockstep steps/s), ``process``: one
#: ``voxel_controller_node`` process per voxel (~600-710 steps/s, closest to a robot's layout).
VOXEL_HOSTING = ("host", "process")
DISTRIBUTED = ("homo-distributed", "hetero-distributed")


def run_ros_episode(
    spec: EpisodeSpec,
    *,
    actuation_timeout_s: float = 5.0,
    graph_timeout_s: float = 20.0,
    domain_id: int | None = None,
    log_dir: str | Path | None = None,
    voxel_hosting: str = "host",
    same_process: bool = False,
) -> dict:
    """Run ``spec`` through the graph; return the ``vsr simulate`` JSON (same floats).

    ``centralized``: sim_node + central_controller_node. ``homo-distributed`` /
    ``hetero-distributed``: sim_node with per-voxel actuation and one voxel controller node per
    voxel (``voxel_hosting``, :data:`VOXEL_HOSTING`). ``same_process``: the sim node runs in the
    controller process (not with one process per voxel). ``spec.record``: the sim node writes
    the bag.
    """
    if spec.controller not in ("centralized", *DISTRIBUTED):
        raise VsrInputError(
            "--backend ros runs the neural controllers (centralized, homo-distributed, "
            f"hetero-distributed): got {spec.controller!r}"
        )
    if voxel_hosting not in VOXEL_HOSTING:
        raise VsrInputError(f"voxel hosting {voxel_hosting!r}: allowed {', '.join(VOXEL_HOSTING)}")
    if same_process and spec.controller in DISTRIBUTED and voxel_hosting == "process":
        raise VsrInputError("the sim node can share a process with the controllers only when "
                            "they are in one process: not with one process per voxel")
    if spec.controller in DISTRIBUTED and spec.signal_update != "delayed":
        raise VsrInputError("--backend ros supports the delayed signal update only")
    from vsr_evolution_pkg.episodes import bag_run_metadata, build_neural_controller
    from vsr_sim_pkg.morphology import parse_morphology
    from vsr_sim_pkg.sensors import parse_sensor_config
    from vsr_sim_pkg.terrain import build_terrain

    morphology = parse_morphology(spec.morphology)  # input errors before any process starts
    sensors = parse_sensor_config(spec.sensors, morphology)
    terrain = build_terrain(spec.terrain, seed=spec.seed)
    _, genome = build_neural_controller(spec, morphology, sensors)  # θ checks, as in-process
    prune = None
    if spec.prune is not None:
        from vsr_controller_pkg.pruning import parse_prune_spec

        prune = parse_prune_spec(spec.prune)
    if spec.record is not None:
        from vsr_evolution_pkg.bags import is_npz

        if is_npz(spec.record):
            raise VsrInputError("--backend ros records bags only (a directory, not .npz)")
        if Path(spec.record).exists():
            raise VsrInputError(f"cannot record to {spec.record!r}: it exists already")
    distributed = spec.controller in DISTRIBUTED
    domain = default_domain_id() if domain_id is None else int(domain_id)
    with tempfile.TemporaryDirectory(prefix="vsr-ros-episode-") as tmp:
        run_dir = Path(tmp)
        logs = Path(log_dir) if log_dir is not None else run_dir / "log"
        logs.mkdir(parents=True, exist_ok=True)
        profile = run_dir / "fastdds.xml"
        profile.write_text(FASTDDS_PROFILE)
        env = ros_environment(domain, logs, profile)
        sim_params: dict[str, object] = {
            "morphology": spec.morphology, "sensors": spec.sensors, "terrain": spec.terrain,
            "duration": float(spec.duration_s), "seed": spec.seed,
            "substeps": spec.substeps or 0, "actuation_timeout_s": float(actuation_timeout_s),
            "hold_at_s": float(spec.t_prune_s) if prune is not None else -1.0,
            "actuation_input": "voxels" if distributed else "array",
            "publish_voxel_topics": distributed,
        }
        if spec.record is not None:
            meta = run_dir / "metadata.json"
            meta.write_text(json.dumps(bag_run_metadata(spec, genome)))
            sim_params |= {"record": str(Path(spec.record).resolve()), "metadata_file": str(meta)}
        ctrl_params: dict[str, object] = {
            "morphology": spec.morphology, "sensors": spec.sensors, "layers": spec.layers,
            "genome": spec.genome or f"random:{spec.seed}", "seed": spec.seed,
        }
        if distributed:
            ctrl_params |= {"architecture": spec.controller, "nc": spec.nc}
        if prune is not None:
            ctrl_params |= {"prune_criterion": prune.criterion, "prune_rate": float(prune.rate),
                            "prune_scope": prune.scope}  # fmt: skip
        voxels = list(morphology.voxels) if distributed else []
        nodes: list[NodeProcess] = []
        if same_process:  # one command line: each node in the process reads its own keys
            ctrl_params |= sim_params | {"with_sim": True}
        try:
            if not same_process:
                nodes.append(start_node("vsr_sim_pkg", "sim_node", sim_params, env, logs))
            if not distributed:
                nodes.append(start_node("vsr_controller_pkg", "central_controller_node",
                                        ctrl_params, env, logs))  # fmt: skip
            elif voxel_hosting == "host":
                nodes.append(start_node("vsr_controller_pkg", "voxel_controller_host",
                                        ctrl_params, env, logs))  # fmt: skip
            else:
                for x, y in voxels:
                    nodes.append(start_node(
                        "vsr_controller_pkg", "voxel_controller_node",
                        ctrl_params | {"x": x, "y": y}, env, logs,
                        remap={"__node": f"voxel_controller_{x}_{y}"}))
            run = _Orchestrator(domain, profile, nodes, actuation_timeout_s, graph_timeout_s,
                                voxels)  # fmt: skip
            try:
                raw = run.run(prune is not None)
            finally:
                run.close()
        finally:
            for node in nodes:
                node.stop()
    summary = _summary(spec, morphology, sensors.name, terrain.name, raw)
    if spec.record is not None:
        summary["record"] = str(spec.record)
    return summary


def _summary(spec: EpisodeSpec, morphology, sensors_name: str, terrain_name: str,
             raw: dict) -> dict:  # fmt: skip
    """The ``vsr simulate`` summary of the recorded centres (same code, same floats)."""
    from vsr_sim_pkg.world import CONTROL_DT_S

    times = [0.0]
    while len(times) < len(raw["times"]):
        times.append(times[-1] + CONTROL_DT_S)  # the simulator's own accumulation of t
    if times != raw["times"]:
        raise RosEpisodeError("the sim's trajectory times are not the steps 0, 1/60, 2/60, …")
    centres = np.array(raw["centres"], dtype=np.float64)[:, None, :]
    result = EpisodeResult(np.array(times), centres, raw["wall_s"])
    summary, _ = _summarize(spec, result, None, None, None, morphology, sensors_name, terrain_name)
    summary |= {"backend": "ros", "layers": spec.layers, "nc": spec.nc, "genome": spec.genome
                or f"random:{spec.seed}", "steps_per_s": result.steps / max(raw["wall_s"], 1e-9)}
    if spec.controller != "centralized":
        summary["signal_update"] = spec.signal_update
    summary |= raw.get("controller", {})
    if spec.prune is not None:
        from vsr_controller_pkg.pruning import parse_prune_spec

        t_end = float(result.t[-1])
        pre, post = pruning_windows(spec.t_prune_s, t_end)
        summary |= {
            "prune": str(parse_prune_spec(spec.prune)), "t_prune": spec.t_prune_s,
            "pruned_at": raw.get("pruned_at"),
            "vx_pre": _velocity(result, *pre), "vx_pre_window": pre,
            "vx_post": _velocity(result, *post) if spec.t_prune_s < t_end else None,
            "vx_post_window": post,
        }
    return summary


class _Orchestrator:
    """The orchestrating node (own rclpy context) that drives one lockstep episode.

    It subscribes only ``/vsr/events`` (a handful of messages per episode): the centres come
    once at the end from the sim's ``/vsr/trajectory`` service, so the orchestrator costs the
    lockstep loop nothing (a ``/vsr/centre`` subscription in the hot loop cost a publish and a
    deserialisation per step, on a machine with fewer cores than processes).
    """

    def __init__(self, domain: int, profile: Path, nodes: list[NodeProcess],
                 actuation_timeout_s: float, graph_timeout_s: float,
                 voxels: list[tuple[int, int]] | None = None) -> None:  # fmt: skip
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        from vsr_evolution_pkg.graph_tools import GraphSession
        from vsr_sim_pkg import ros_messages as rm

        self.nodes = nodes
        self.actuation_timeout_s = actuation_timeout_s
        self.graph_timeout_s = graph_timeout_s
        self.session = GraphSession("episode_orchestrator", namespace=NAMESPACE,
                                    domain_id=domain, signal_handlers=False)  # fmt: skip
        self.node, self.executor = self.session.node, self.session.executor
        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        self.events: list[str] = []
        self.sub_events = self.node.create_subscription(
            String, f"{NAMESPACE}/events", lambda m: self.events.append(m.data), qos)
        self.trigger = Trigger
        names = ["start", "resume", "status", "trajectory"]
        if voxels:  # one prune / status service per voxel node
            self.prune_services = [rm.voxel_service(x, y, "prune", NAMESPACE) for x, y in voxels]
            self.status_services = [rm.voxel_service(x, y, "controller_status", NAMESPACE)
                                    for x, y in voxels]  # fmt: skip
        else:
            self.prune_services = [f"{NAMESPACE}/prune"]
            self.status_services = [f"{NAMESPACE}/controller_status"]
        self.clients = {name: self.node.create_client(Trigger, f"{NAMESPACE}/{name}")
                        for name in names}  # fmt: skip
        for name in self.prune_services + self.status_services:
            self.clients[name] = self.node.create_client(Trigger, name)
        self.distributed = bool(voxels)

    def _check_nodes(self) -> None:
        for node in self.nodes:
            code = node.proc.poll()
            if code is not None:
                raise RosEpisodeError(
                    f"{node.name} exited with code {code} during the episode"
                    + (f": {node.tail()}" if node.tail() else ""))

    def _spin_until(self, done, timeout_s: float, what: str) -> None:
        if not self.session.spin_for(timeout_s, done, self._check_nodes):
            raise RosEpisodeError(f"timed out after {timeout_s:g} s waiting for {what}")

    def call(self, name: str, timeout_s: float = 10.0):
        return self.call_all([name], timeout_s)[0]

    def call_all(self, names: list[str], timeout_s: float = 10.0) -> list:
        """Call several Trigger services at once (the voxel nodes answer in parallel); a lost
        answer of a read-only one is asked for again (:meth:`GraphSession.call_triggers`)."""
        answers = self.session.call_triggers([self.clients[n] for n in names], timeout_s,
                                             self._check_nodes)  # fmt: skip
        missing = [n for n, a in zip(names, answers) if a is None]
        if missing:
            raise RosEpisodeError(f"timed out after {timeout_s:g} s waiting for the answer of "
                                  f"{', '.join(missing)}")
        return answers

    def _controller_statuses(self) -> list[dict]:
        return [json.loads(a.message) for a in self.call_all(self.status_services)]

    def run(self, prune: bool) -> dict:
        g = self.graph_timeout_s
        self._spin_until(lambda: self.sub_events.get_publisher_count() >= 1, g,
                         "the sim node's topics")  # fmt: skip
        for name, client in self.clients.items():
            self._spin_until(client.service_is_ready, g, f"the service {name}")
        # Discovery is not symmetric: the sim checks its ends of the lockstep topics, each
        # controller node its own (and a voxel node its neighbours' channels); a first message
        # written before its writer has matched the reader would be lost.
        deadline = time.monotonic() + g
        while not all(s.get("matched", True) for s in self._controller_statuses()):
            if time.monotonic() > deadline:
                raise RosEpisodeError("the controller nodes did not match the sim (and their "
                                      f"neighbours' channels) within {g:g} s")  # fmt: skip
            self._pause(0.05)
        deadline = time.monotonic() + g
        while True:  # the sim accepts once it has matched the controllers itself
            (answer,) = self.session.call_triggers([self.clients["start"]], START_ANSWER_S,
                                                   self._check_nodes)  # fmt: skip
            if answer is None:  # lost (see call_triggers), or not sent: the sim's state tells
                if json.loads(self.call("status").message)["state"] != "idle":
                    break
                message = "no answer to start"
            elif answer.success:
                break
            else:
                message = answer.message
            if time.monotonic() > deadline:
                raise RosEpisodeError(f"the sim node did not start: {message}")
            self._pause(0.05)
        start = time.perf_counter()
        pruned_at = None
        seen = 0
        last_poll, last_steps = time.monotonic(), -1
        last_progress = time.monotonic()
        stall_s = self.actuation_timeout_s + 5.0
        while True:
            self.executor.spin_once(timeout_sec=0.05)
            self._check_nodes()
            while seen < len(self.events):
                event = self.events[seen]
                seen += 1
                if event.startswith("failed"):
                    raise RosEpisodeError(f"the sim node reports: {event}")
                if event.startswith("held"):
                    pruned_at = float(event.split("t=", 1)[1])
                    if prune:
                        for name, answer in zip(self.prune_services,
                                                self.call_all(self.prune_services)):
                            if not answer.success:
                                raise RosEpisodeError(
                                    f"pruning at t_p failed ({name}): {answer.message}")
                    if not self.call("resume").success:
                        raise RosEpisodeError("the sim node did not resume after pruning")
            if "done" in self.events:
                break
            if time.monotonic() - last_poll > 2.0:  # progress check without a per-step topic
                last_poll = time.monotonic()
                steps = json.loads(self.call("status").message)["steps"]
                if steps != last_steps:
                    last_steps, last_progress = steps, time.monotonic()
                elif time.monotonic() - last_progress > stall_s:
                    raise RosEpisodeError(f"no progress of the sim node for {stall_s:g} s")
        wall_s = time.perf_counter() - start
        status = json.loads(self.call("status").message)
        trajectory = json.loads(self.call("trajectory").message)
        statuses = self._controller_statuses()
        controller: dict = {}
        if all(k in statuses[0] for k in ("params", "active_connections")):
            controller["params"] = statuses[0]["params"]
            for key in ("active_connections", "total_connections", "multiply_adds",
                        "dense_multiply_adds"):  # fmt: skip
                controller[key] = sum(int(s[key]) for s in statuses)
        return {"times": trajectory["t"], "centres": trajectory["centre"], "wall_s": wall_s,
                "sim_wall_s": status.get("wall_s"), "pruned_at": pruned_at,
                "controller": controller}

    def _pause(self, seconds: float) -> None:
        self.session.spin_for(seconds, on_wait=self._check_nodes)

    def close(self) -> None:
        self.session.close()
