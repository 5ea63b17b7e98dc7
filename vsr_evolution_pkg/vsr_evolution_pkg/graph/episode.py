"""One episode through the ROS 2 graph: ``vsr episode --backend ros``.

The orchestrator starts ``vsr_sim_pkg sim_node`` and the controller nodes as processes, resolved
like ``ros2 run`` (:func:`resolve_node`): ``central_controller_node`` for ``centralized``; for
``homo-distributed`` / ``hetero-distributed`` the sim takes per-voxel actuation and one
``voxel_controller_node`` per voxel runs, either all in one ``voxel_controller_host`` process on
one EventsExecutor (``voxel_hosting="host"``, the default) or one process per voxel
(``"process"``). ``same_process`` runs the sim node inside the controller process (the ``with_sim``
parameter of ``central_controller_node`` / ``voxel_controller_host``): the same topics and
services, no second process to wake per lockstep step, the fastest.

**A private graph.** Every run has a random ``run_id``; its nodes live in the namespace
``/vsr/run_<run_id>`` (``/clock`` remapped into it too) and answer every status with that id,
which the orchestrator checks. So two runs on one machine, in one ``ROS_DOMAIN_ID``, can never
drive or hear each other's nodes. Discovery stays on the machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a Fast DDS profile that shortens discovery), logs
go to the run's ``ROS_LOG_DIR``. The nodes die with the orchestrator, however it ends: SIGINT and
SIGTERM unwind it (nodes stopped with SIGINT, killed after 5 s), and on SIGKILL the kernel sends
them SIGTERM (:func:`~vsr_sim_pkg.processes.die_with_parent`).

**Decided by state.** The orchestrator waits until the graph is matched (the sim's ``events``
has a publisher, every service is ready, the controller nodes report their lockstep topics, and
a voxel node its neighbours' channels, matched; no fixed sleeps), drives the sim's lifecycle
(configure builds its world and topics, activate starts the episode), and at t_p
(``--prune``) the sim holds (``hold_at_s``); the orchestrator calls every controller node's prune
service and resumes, which is exactly when ``vsr simulate`` prunes. Each of those requests is
confirmed by the nodes' status, so a lost, late or duplicated answer never fails an episode that
is in fact running or done (:class:`_Orchestrator`). Every wait derives from one setting,
``$VSR_ROS_WAIT_S`` (default 60 s, :func:`~vsr_sim_pkg.ros_runtime.ros_wait_s`). The summary is
computed from the sim's ``trajectory`` (every step's time and centre, read once at the end) with
the same code as ``vsr simulate``, so v_x is identical. ``--record`` is the sim node's ``record``
parameter (the node writes the bag, with the run description of ``vsr simulate``).
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsr_evolution_pkg.evolution.episodes import EpisodeSpec, _summarize, _velocity, pruning_windows
from vsr_sim_pkg import limits
from vsr_sim_pkg.bag_writer import check_record_path
from vsr_sim_pkg.episode import EpisodeResult
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.processes import child_environment
from vsr_sim_pkg.ros_runtime import NODE_PROFILE, WAIT_ENV, ros_wait_s

#: Namespace of the graph's nodes when they are started by hand; a run's own is below it.
NAMESPACE = "/vsr"
#: Seconds to wait for a node to exit after SIGINT before killing it.
STOP_GRACE_S = 5.0
#: Seconds to wait for the answer of a state-changing request (a lifecycle transition, prune,
#: resume) before asking the state whether it took effect (then, if not, it is sent again).
REQUEST_ANSWER_S = 2.0
#: Seconds between two looks at the sim's status during the episode (events wake it sooner).
STATUS_POLL_S = 1.0
#: The sim node's services the orchestrator uses (its lifecycle's ``change_state`` too).
SIM_SERVICES = ("sim_node/change_state", "resume", "status", "trajectory")


def run_namespace(run_id: str) -> str:
    """The private namespace of one run's nodes."""
    return f"{NAMESPACE}/run_{run_id}"


def check_namespace(namespace: str) -> str:
    """``namespace`` if it is a valid absolute ROS 2 namespace, else a one-line error."""
    import re

    if not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", namespace):
        raise VsrInputError(f"namespace {namespace!r}: allowed is an absolute ROS 2 namespace "
                            "such as /vsr or /lab/robot_1 (tokens of letters, digits and _, "
                            "not starting with a digit)")  # fmt: skip
    return namespace


#: The Fast DDS profiles of the orchestrated graphs (and the tests'): the nodes' own
#: (:data:`~vsr_sim_pkg.ros_runtime.NODE_PROFILE`: fast discovery, and the servers' wait for a
#: new client's reply reader), written to the run's folder and named in its environment.
FASTDDS_PROFILE = NODE_PROFILE

NODE_MODULES = {
    ("vsr_sim_pkg", "sim_node"): "vsr_sim_pkg.sim_node",
    ("vsr_controller_pkg", "central_controller_node"): "vsr_controller_pkg.central_controller_node",
    ("vsr_controller_pkg", "voxel_controller_node"): "vsr_controller_pkg.voxel_controller_node",
    (
        "vsr_controller_pkg",
        "voxel_controller_host",
    ): "vsr_controller_pkg.voxel_controller_node:host_main",
}


class RosEpisodeError(RuntimeError):
    """The episode through the graph failed (a node died, timed out, refused)."""


def resolve_node(package: str, executable: str) -> list[str]:
    """The command that runs ``executable`` of ``package``, like ``ros2 run``.

    ``get_package_prefix(package)`` then ``<prefix>/lib/<package>/<executable>``; only when the
    package is not in the ament index or that file is missing, ``python -m <module>`` with this
    interpreter (a source checkout without ``scripts/setup.sh``).
    """
    indexed = False
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix

        try:
            path = Path(get_package_prefix(package)) / "lib" / package / executable
            indexed = True
            if path.is_file() and os.access(path, os.X_OK):
                return [str(path)]
        except (PackageNotFoundError, ValueError, KeyError):
            pass
    except ImportError:
        pass
    module = NODE_MODULES.get((package, executable))
    if module is None:
        if not indexed and package not in {p for p, _ in NODE_MODULES}:
            raise VsrInputError(f"package {package!r} not found (see: vsr ros pkg list)")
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
        return limits.domain_id(given, "ROS_DOMAIN_ID")
    return 1 + os.getpid() % 200


def _params(values: dict[str, object]) -> list[str]:
    """``--ros-args -p key:=value …``; the values are YAML, so a string is quoted (a run id
    or a one-row grid such as ``111`` would otherwise arrive as an integer)."""
    out = ["--ros-args"]
    for key, value in values.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, float):
            text = repr(value)
        elif isinstance(value, int):
            text = str(value)
        else:
            text = "'" + str(value).replace("'", "''") + "'"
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
               log_dir: Path, remap: dict[str, str] | None = None,
               namespace: str | None = None) -> NodeProcess:  # fmt: skip
    """Start ``package executable`` with ``params`` (``--ros-args -p``); output to a log file.

    ``remap`` adds ``-r FROM:=TO`` rules (``__node`` renames the node: one voxel node each);
    ``namespace`` moves every node of the process (``__ns``) and ``/clock`` below it. The
    process dies with this one (:func:`~vsr_sim_pkg.processes.child_environment`).
    """
    argv = resolve_node(package, executable) + _params(params)
    rules = dict(remap or {})
    if namespace is not None:
        rules |= {"__ns": namespace, "/clock": f"{namespace}/clock"}
    for old, new in rules.items():
        argv += ["-r", f"{old}:={new}"]
    name = rules.get("__node", executable)
    log = log_dir / f"{name}.out"
    with open(log, "wb") as out:
        proc = subprocess.Popen(argv, env=child_environment(env), stdout=out,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)  # fmt: skip
    return NodeProcess(name, proc, log)


#: How ``vsr episode --backend ros`` runs the voxel controllers of a distributed controller:
#: ``host``: all voxel nodes in one process on one EventsExecutor (``voxel_controller_host``,
#: the default: faster, ~1,030 lockstep steps/s measured, docs/ros2-wheels.md), ``process``: one
#: ``voxel_controller_node`` process per voxel (~600-710 steps/s, closest to a robot's layout).
VOXEL_HOSTING = ("host", "process")
DISTRIBUTED = ("homo-distributed", "hetero-distributed")


def run_ros_episode(
    spec: EpisodeSpec,
    *,
    actuation_timeout_s: float | None = None,
    graph_timeout_s: float | None = None,
    domain_id: int | None = None,
    log_dir: str | Path | None = None,
    voxel_hosting: str = "host",
    same_process: bool = False,
    namespace: str | None = None,
) -> dict:
    """Run ``spec`` through the graph; return the ``vsr simulate`` JSON (same floats).

    ``centralized``: sim_node + central_controller_node. ``homo-distributed`` /
    ``hetero-distributed``: sim_node with per-voxel actuation and one voxel controller node per
    voxel (``voxel_hosting``, :data:`VOXEL_HOSTING`). ``same_process``: the sim node runs in the
    controller process (not with one process per voxel). ``spec.record``: the sim node writes
    the bag. ``graph_timeout_s`` (default ``$VSR_ROS_WAIT_S``, 60 s) bounds every wait for the
    graph; ``actuation_timeout_s`` (default half of it) is the sim's wait for an actuation.
    ``namespace``: where the nodes live (default: this run's own, :func:`run_namespace`).
    """
    if spec.controller not in ("centralized", *DISTRIBUTED):
        raise VsrInputError(
            "--backend ros runs the neural controllers (centralized, homo-distributed, "
            f"hetero-distributed): got {spec.controller!r}"
        )
    if voxel_hosting not in VOXEL_HOSTING:
        raise VsrInputError(f"voxel hosting {voxel_hosting!r}: allowed {', '.join(VOXEL_HOSTING)}")
    if same_process and spec.controller in DISTRIBUTED and voxel_hosting == "process":
        raise VsrInputError(
            "the sim node can share a process with the controllers only when "
            "they are in one process: not with one process per voxel"
        )
    if spec.controller in DISTRIBUTED and spec.signal_update != "delayed":
        raise VsrInputError("--backend ros supports the delayed signal update only")
    if namespace is not None:
        check_namespace(namespace)
    from vsr_evolution_pkg.evolution.episodes import bag_run_metadata, build_neural_controller
    from vsr_sim_pkg.morphology import parse_morphology
    from vsr_sim_pkg.sensors import parse_sensor_config
    from vsr_sim_pkg.terrain import build_terrain

    spec.check_size(recorded=spec.record is not None)  # before anything is built
    morphology = parse_morphology(spec.morphology)  # input errors before any process starts
    sensors = parse_sensor_config(spec.sensors, morphology)
    terrain = build_terrain(spec.terrain, seed=spec.seed)
    _, genome = build_neural_controller(spec, morphology, sensors)  # θ checks, as in-process
    prune = None
    if spec.prune is not None:
        from vsr_controller_pkg.pruning import parse_prune_spec

        prune = parse_prune_spec(spec.prune)
    if spec.record is not None:
        from vsr_evolution_pkg.analysis.bags import is_npz

        if is_npz(spec.record):
            raise VsrInputError("--backend ros records bags only (a directory, not .npz)")
        check_record_path(spec.record)
    spec.sim_options()  # the simulator's own checks (substeps), before any node starts
    if log_dir is not None and Path(log_dir).exists() and not Path(log_dir).is_dir():
        raise VsrInputError(f"--log-dir {str(log_dir)!r} is a file, not a directory")
    distributed = spec.controller in DISTRIBUTED
    domain = default_domain_id() if domain_id is None else limits.domain_id(domain_id)
    wait_s = ros_wait_s() if graph_timeout_s is None else float(graph_timeout_s)
    if actuation_timeout_s is None:
        actuation_timeout_s = max(5.0, wait_s / 2)
    run_id = secrets.token_hex(4)
    ns = run_namespace(run_id) if namespace is None else namespace
    with tempfile.TemporaryDirectory(prefix="vsr-ros-episode-") as tmp:
        run_dir = Path(tmp)
        logs = Path(log_dir) if log_dir is not None else run_dir / "log"
        logs.mkdir(parents=True, exist_ok=True)
        profile = run_dir / "fastdds.xml"
        profile.write_text(FASTDDS_PROFILE)
        env = ros_environment(domain, logs, profile)
        sim_params: dict[str, object] = {
            "morphology": spec.morphology,
            "sensors": spec.sensors,
            "terrain": spec.terrain,
            "duration": float(spec.duration_s),
            "seed": spec.seed,
            "substeps": spec.substeps or 0,
            "springs": spec.springs or "",
            "bodies": spec.bodies,
            "fidelity": spec.fidelity,
            "actuation_timeout_s": float(actuation_timeout_s),
            "hold_at_s": float(spec.t_prune_s) if prune is not None else -1.0,
            "actuation_input": "voxels" if distributed else "array",
            "publish_voxel_topics": distributed,
            "run_id": run_id,
        }
        if spec.record is not None:
            meta = run_dir / "metadata.json"
            meta.write_text(json.dumps(bag_run_metadata(spec, genome)))
            sim_params |= {"record": str(Path(spec.record).resolve()), "metadata_file": str(meta)}
        ctrl_params: dict[str, object] = {
            "morphology": spec.morphology,
            "sensors": spec.sensors,
            "layers": spec.layers,
            "genome": spec.genome or f"random:{spec.seed}",
            "seed": spec.seed,
            "run_id": run_id,
            "fidelity": spec.fidelity,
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
                nodes.append(start_node("vsr_sim_pkg", "sim_node", sim_params, env, logs,
                                        namespace=ns))  # fmt: skip
            if not distributed:
                nodes.append(start_node("vsr_controller_pkg", "central_controller_node",
                                        ctrl_params, env, logs, namespace=ns))  # fmt: skip
            elif voxel_hosting == "host":
                nodes.append(start_node("vsr_controller_pkg", "voxel_controller_host",
                                        ctrl_params, env, logs, namespace=ns))  # fmt: skip
            else:
                for x, y in voxels:
                    nodes.append(
                        start_node(
                            "vsr_controller_pkg",
                            "voxel_controller_node",
                            ctrl_params | {"x": x, "y": y},
                            env,
                            logs,
                            remap={"__node": f"voxel_controller_{x}_{y}"},
                            namespace=ns,
                        )
                    )
            run = _Orchestrator(domain, profile, nodes, namespace=ns, run_id=run_id,
                                wait_s=wait_s, stall_s=float(actuation_timeout_s) + 5.0,
                                voxels=voxels)  # fmt: skip
            try:
                raw = run.run(prune)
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
    summary |= {
        "backend": "ros",
        "layers": spec.layers,
        "nc": spec.nc,
        "genome": spec.genome or f"random:{spec.seed}",
        "steps_per_s": result.steps / max(raw["wall_s"], 1e-9),
    }
    if spec.controller != "centralized":
        summary["signal_update"] = spec.signal_update
    summary |= raw.get("controller", {})
    if spec.prune is not None:
        from vsr_controller_pkg.pruning import parse_prune_spec

        t_end = float(result.t[-1])
        pre, post = pruning_windows(spec.t_prune_s, t_end)
        summary |= {
            "prune": str(parse_prune_spec(spec.prune)),
            "t_prune": spec.t_prune_s,
            "pruned_at": raw.get("pruned_at"),
            "vx_pre": _velocity(result, *pre),
            "vx_pre_window": pre,
            "vx_post": _velocity(result, *post) if spec.t_prune_s < t_end else None,
            "vx_post_window": post,
        }
    return summary


class _Orchestrator:
    """The orchestrating node (own rclpy context) that drives one lockstep episode.

    It decides from the nodes' *state*, never from one answer: the sim's lifecycle transitions
    (configure, activate), ``prune`` and ``resume`` are requests whose answer may be lost, late
    or (after a resend) a refusal of the duplicate, so each is confirmed by asking the state
    (:meth:`_request`): the sim's status says whether it left ``unconfigured``, ``idle`` or
    ``held``, a controller's status whether it pruned. The
    nodes answer with their ``run_id`` and every answer is checked against this run's, and they
    live in this run's own namespace, so another graph on the same ``ROS_DOMAIN_ID`` can neither
    be driven nor be heard.

    It subscribes only ``events`` (a handful of messages per episode, which wake it up; the
    status decides): the centres come once at the end from the sim's ``trajectory`` service,
    so the orchestrator costs the lockstep loop nothing.
    """

    def __init__(self, domain: int, profile: Path, nodes: list[NodeProcess], *,
                 namespace: str, run_id: str, wait_s: float, stall_s: float,
                 voxels: list[tuple[int, int]] | None = None) -> None:  # fmt: skip
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
        from lifecycle_msgs.srv import ChangeState
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        from vsr_evolution_pkg.graph.tools import GraphSession
        from vsr_interfaces.srv import GetStatus, GetTrajectory, Prune
        from vsr_sim_pkg import ros_messages as rm

        self.nodes = nodes
        self.run_id = run_id
        self.wait_s = wait_s
        self.stall_s = stall_s
        self.session = GraphSession("episode_orchestrator", namespace=namespace,
                                    domain_id=domain, signal_handlers=False)  # fmt: skip
        self.node, self.executor = self.session.node, self.session.executor
        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        self.events: list[str] = []
        self.sub_events = self.node.create_subscription(
            String, rm.topic("events", namespace), lambda m: self.events.append(m.data), qos
        )
        if voxels:  # one prune / status service per voxel node
            self.prune_services = [rm.voxel_service(x, y, "prune", namespace) for x, y in voxels]
            self.status_services = [rm.voxel_service(x, y, "controller_status", namespace)
                                    for x, y in voxels]  # fmt: skip
        else:
            self.prune_services = [rm.topic("prune", namespace)]
            self.status_services = [rm.topic("controller_status", namespace)]
        self.sim_services = {name: rm.topic(name, namespace) for name in SIM_SERVICES}
        types = {"status": GetStatus, "trajectory": GetTrajectory,
                 "sim_node/change_state": ChangeState}  # fmt: skip
        self.clients = {full: self.node.create_client(types.get(name, Trigger), full)
                        for name, full in self.sim_services.items()}  # fmt: skip
        self.clients |= {name: self.node.create_client(Prune, name)
                         for name in self.prune_services}  # fmt: skip
        self.clients |= {name: self.node.create_client(GetStatus, name)
                         for name in self.status_services}  # fmt: skip

    # ------------------------------------------------------------------ asking
    def _check_nodes(self) -> None:
        for node in self.nodes:
            code = node.proc.poll()
            if code is not None:
                raise RosEpisodeError(
                    f"{node.name} exited with code {code} during the episode"
                    + (f": {node.tail()}" if node.tail() else "")
                )

    def _spin_until(self, done, what: str) -> None:
        if not self.session.spin_for(self.wait_s, done, self._check_nodes):
            raise RosEpisodeError(f"timed out after {self.wait_s:g} s waiting for {what} "
                                  f"(raise {WAIT_ENV} on a loaded machine)")  # fmt: skip

    def _pause(self, seconds: float) -> None:
        self.session.spin_for(seconds, on_wait=self._check_nodes)

    def _ours(self, service: str, answer) -> dict:
        """The fields of a read-only ``answer``, checked to come from this run's node."""
        from vsr_evolution_pkg.graph.tools import to_plain

        data = to_plain(answer)
        if data.get("run_id") != self.run_id:
            raise RosEpisodeError(
                f"{service} answered for run {data.get('run_id')!r}, not for "
                f"this run {self.run_id!r}: another graph uses these names"
            )
        return data

    def _read(self, services: list[str]) -> list[dict]:
        """The answers of read-only services (asked again while lost: ``call_services``)."""
        answers = self.session.call_services([self.clients[s] for s in services], self.wait_s,
                                             self._check_nodes)  # fmt: skip
        missing = [s for s, a in zip(services, answers) if a is None]
        if missing:
            raise RosEpisodeError(f"no answer from {', '.join(missing)} within {self.wait_s:g} s "
                                  f"(raise {WAIT_ENV} on a loaded machine)")  # fmt: skip
        return [self._ours(s, a) for s, a in zip(services, answers)]

    def status(self) -> dict:
        return self._read([self.sim_services["status"]])[0]

    def _request(self, service: str, happened, *, retry_refused: bool,
                 request=None) -> None:  # fmt: skip
        """Ask ``service`` (a state-changing service) until ``happened()`` says it took effect.

        A success answer is enough. A lost or late answer, or the refusal of a resent duplicate
        (``not idle``, ``already pruned``, ``not held``), is settled by ``happened()``; a
        refusal while it has not happened is an error, or (``retry_refused``: e.g. ``start``
        before the sim has matched its controllers) asked again until :attr:`wait_s` passes.
        """
        deadline = time.monotonic() + self.wait_s
        requests = None if request is None else [request]
        while True:
            (answer,) = self.session.call_services([self.clients[service]], REQUEST_ANSWER_S,
                                                   self._check_nodes, requests)  # fmt: skip
            if answer is not None and answer.success:
                return
            if happened():
                return
            message = "no answer" if answer is None else self._refusal(answer)
            if answer is not None and not retry_refused:
                raise RosEpisodeError(f"{service} refused: {message}")
            if time.monotonic() > deadline:
                raise RosEpisodeError(f"{service} did not take effect within {self.wait_s:g} s: "
                                      f"{message}")  # fmt: skip
            self._pause(0.05)

    def _refusal(self, answer) -> str:
        """Why ``answer`` refused: its message, or (a lifecycle transition, which has none)
        the reason in the sim's status."""
        message = getattr(answer, "message", "")
        return message or self.status().get("error") or "refused (see the sim node's log)"

    def _transition(self, transition: str, happened, *, retry_refused: bool) -> None:
        """Drive the sim's lifecycle through ``transition`` (e.g. ``configure``)."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        request = ChangeState.Request(transition=Transition(label=transition))
        self._request(self.sim_services["sim_node/change_state"], happened,
                      retry_refused=retry_refused, request=request)  # fmt: skip

    # ------------------------------------------------------------------ the episode
    def _wait_for_graph(self) -> None:
        for name, client in self.clients.items():
            self._spin_until(client.service_is_ready, f"the service {name}")
        self._transition("configure", lambda: self.status()["state"] != "unconfigured",
                         retry_refused=False)  # fmt: skip
        self._spin_until(lambda: self.sub_events.get_publisher_count() >= 1,
                         "the sim node's topics")  # fmt: skip
        # Discovery is not symmetric: the sim checks its ends of the lockstep topics (activate
        # refuses until then), each controller node its own (and a voxel node its neighbours'
        # channels); a first message written before its writer matched the reader is lost.
        deadline = time.monotonic() + self.wait_s

        def matched(s: dict) -> bool:  # a voxel node (x >= 0) also needs its neighbours
            return s["matched"] and (s["x"] < 0 or s["channels_matched"])

        while not all(matched(s) for s in self._read(self.status_services)):
            if time.monotonic() > deadline:
                raise RosEpisodeError(
                    "the controller nodes did not match the sim (and their "
                    f"neighbours' channels) within {self.wait_s:g} s"
                )
            self._pause(0.05)

    def _prune_and_resume(self, prune) -> None:
        if prune is not None:
            from vsr_interfaces.srv import Prune

            request = Prune.Request(run_id=self.run_id, episode=1, criterion=prune.criterion,
                                    rate=float(prune.rate), scope=prune.scope)  # fmt: skip
            for prune_service, status_service in zip(self.prune_services, self.status_services):
                self._request(prune_service,
                              lambda s=status_service: self._read([s])[0]["pruned"],
                              retry_refused=False, request=request)  # fmt: skip
        self._request(self.sim_services["resume"], lambda: self.status()["state"] != "held",
                      retry_refused=False)  # fmt: skip

    def run(self, prune) -> dict:
        """The episode, pruned with the PruneSpec ``prune`` at the hold (None: not pruned)."""
        self._wait_for_graph()
        self._transition("activate", lambda: self.status()["state"] != "idle",
                         retry_refused=True)  # fmt: skip
        start = time.perf_counter()
        pruned_at = None
        seen = 0
        next_poll = 0.0
        last_steps, last_progress = -1, time.monotonic()
        while True:
            self.executor.spin_once(timeout_sec=0.05)
            self._check_nodes()
            woken = seen < len(self.events)  # an event: look at the state now
            seen = len(self.events)
            if not woken and time.monotonic() < next_poll:
                continue
            status = self.status()
            next_poll = time.monotonic() + STATUS_POLL_S
            state = status["state"]
            if state == "failed":
                raise RosEpisodeError(f"the sim node reports: failed: {status['error']}")
            if state in ("idle", "unconfigured"):
                raise RosEpisodeError("the sim node was cleaned up during the episode")
            if status.get("episode") != 1:
                raise RosEpisodeError(f"the sim node ran episode {status.get('episode')}, not "
                                      "the one episode of this run")  # fmt: skip
            if state == "done":
                break
            if state == "held":
                pruned_at = float(status["t"])
                self._prune_and_resume(prune)
                continue
            if status["step"] != last_steps:
                last_steps, last_progress = status["step"], time.monotonic()
            elif time.monotonic() - last_progress > self.stall_s:
                raise RosEpisodeError(f"no progress of the sim node for {self.stall_s:g} s")
        wall_s = time.perf_counter() - start
        status, trajectory = self._read([self.sim_services["status"],
                                         self.sim_services["trajectory"]])  # fmt: skip
        if trajectory.get("episode") != 1:
            raise RosEpisodeError(f"the trajectory is of episode {trajectory.get('episode')}")
        statuses = self._read(self.status_services)
        controller: dict = {}
        if statuses[0]["params"]:
            controller["params"] = statuses[0]["params"]
            for key in ("active_connections", "total_connections", "multiply_adds",
                        "dense_multiply_adds"):  # fmt: skip
                controller[key] = sum(int(s[key]) for s in statuses)
        return {
            "times": trajectory["t"],
            "centres": [list(c) for c in zip(trajectory["x"], trajectory["y"])],
            "wall_s": wall_s,
            "sim_wall_s": status.get("wall_s"),
            "pruned_at": pruned_at,
            "controller": controller,
        }

    def close(self) -> None:
        self.session.close()
