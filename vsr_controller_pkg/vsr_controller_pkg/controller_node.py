"""What the central and the voxel controller nodes share: parameters, genome, prune and status.

Both nodes are thin adapters over a core controller object with the same pruning interface
(``prune_spec``, ``pruned``, ``pruned_at_s``, ``prune(t)``, ``efficiency(0)``, ``n_params``):
:class:`~vsr_controller_pkg.controllers.CentralizedController` for the central node,
:class:`~vsr_controller_pkg.controllers.VoxelNetworkController` for a voxel node. So the prune
service (one per node, ``vsr_interfaces/srv/Prune``) behaves the same everywhere: it prunes with
the request's ``criterion``, ``rate`` and ``scope`` (an empty criterion: the node parameters
``prune_criterion``, ``prune_rate``, ``prune_scope``, which also say which signal statistics the
node collects from the start of an episode), and answers ``success: false`` with a message (the
node keeps running) when the variant is invalid, when the request names another run or episode
than the node's (a stale request), when the sim has reported the node's episode ended
(``done``, ``failed: …`` or ``stopped t=…: …`` on ``/vsr/events``), when no data has been seen
yet, when already pruned, or when a data-driven criterion is asked for after the episode ran
with another one (its statistics were not collected). weight/random need no history: the
controller is rebuilt for them. The answer counts the connections removed and those left. The
status service (``vsr_interfaces/srv/GetStatus``) says what the node has seen and whether it is
matched.

An episode, for a controller node, begins with the first readings and again whenever a step
before the previous one arrives (a reset sim): ``episode`` counts them. Readings of the step
just answered again are a *repeat* (the sim sends a step again when no answer came in time): the
node publishes its cached answer once more and computes nothing, so the signals and the pruning
statistics see every step exactly once. (So two consecutive one-step episodes look like a
repeat: an episode is at least two steps for a controller node.)

Every episode starts as the node's first one did: from a controller newly built from the genome
for the pruning parameters read at its first readings (unpruned, no statistics, the pruning
seed's first draws), with the step count, ``t`` and the cached answer cleared (a voxel node also
drops its neighbours' channels of the old episode). So a second episode gives the floats of the
first for the same readings, as in-process episodes do, and is pruned only at its own t_p.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import String

from vsr_controller_pkg.genome import ControllerConfig, Genome, resolve_genome
from vsr_controller_pkg.kernels import load_step_kernels
from vsr_controller_pkg.pruning import (
    CRITERIA,
    SCOPES,
    PruneSpec,
    PruningStateError,
    parse_prune_spec,
)
from vsr_interfaces.srv import GetStatus, Prune
from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import DEFAULT as DEFAULT_FIDELITY
from vsr_sim_pkg.fidelity import FIDELITIES, fidelity
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.ros_params import NodeParam, declare_params
from vsr_sim_pkg.ros_runtime import lockstep_qos, node_clock_s, publish
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.world import control_time


def controller_parameters(default_sensors: str) -> tuple[NodeParam, ...]:
    """The parameters every controller node has (the voxel node adds its own)."""
    return (
        NodeParam("morphology", "biped-4x3", "robot shape: a named shape or a grid string",
                  read_only=True),
        NodeParam("sensors", default_sensors, "sensor configuration", read_only=True),
        NodeParam("layers", 1, "hidden layers of the MLP", 0, 16, read_only=True),
        NodeParam("nc", 2, "communication channels per side (distributed)", 0, 64,
                  read_only=True),
        NodeParam("genome", "random:0", "a genome JSON file or random:SEED", read_only=True),
        NodeParam("seed", 0, "seed of the random pruning criterion", 0, read_only=True),
        NodeParam("prune_criterion", "", "pruning criterion of an empty Prune request, and the "
                  "statistics gathered from an episode's start (empty: none)",
                  choices=("", "none", *CRITERIA)),
        NodeParam("prune_rate", 0.0, "fraction of the connections pruned", 0.0, 1.0),
        NodeParam("prune_scope", "network", "where the rate applies", choices=SCOPES),
        NodeParam("run_id", "", "an orchestrator's run id, echoed in status answers",
                  read_only=True),
        NodeParam("fidelity", DEFAULT_FIDELITY, "the networks' switches: described (the "
                  "paper's text) or 2d-vsr-sim (its code: tanh on inputs, round, re-pruning "
                  "every step, no variance compensation)", choices=FIDELITIES, read_only=True),
    )  # fmt: skip


class ControllerNode(Node):
    """Base of the controller nodes: common parameters, the genome, prune/status services.

    Subclasses call :meth:`_setup_controller` once they know what to build, and implement
    :meth:`_build` (the core controller for a PruneSpec or None).
    """

    def __init__(self, name: str, *, default_sensors: str = "spined-touch-sighted",
                 extra_params: tuple[NodeParam, ...] = (), **node_kwargs: Any) -> None:  # fmt: skip
        node_kwargs.setdefault("namespace", "/vsr")
        super().__init__(name, **node_kwargs)
        v = declare_params(self, controller_parameters(default_sensors) + tuple(extra_params))
        self.params = v
        self.run_id = str(v["run_id"])
        self.morphology = parse_morphology(v["morphology"])
        self.sensors = parse_sensor_config(v["sensors"], self.morphology)
        self.layers = int(v["layers"])
        self.nc = int(v["nc"])
        self.seed = int(v["seed"])
        #: The networks' switches of the ``fidelity`` profile, for :meth:`_build`.
        self.network_options = fidelity(str(v["fidelity"])).network_options()
        self.last_t: float | None = None
        self.last_step: int | None = None
        #: The last step answered and what was published for it: ``(step, [(pub, bytes), …])``.
        self.answered: tuple[int, list[tuple[Any, bytes]]] | None = None
        self.repeats = 0
        #: Lockstep messages refused (malformed, or non-finite values), and the kinds warned of.
        self.rejected = 0
        self._warned: set[str] = set()
        self.episode = 0
        #: Why the node's episode has ended, as the sim said on ``events`` ("done", "failed:
        #: …", "stopped t=…: …"); empty while it runs. A prune request then is refused: it
        #: would prune a controller that no episode runs any more.
        self.ended = ""
        self.steps = 0
        self.controller: Any = None
        self.genome: Genome | None = None

    def _setup_controller(self, architecture: str, prune_service: str,
                          status_service: str) -> None:  # fmt: skip
        """Resolve the genome, build the controller, offer the prune and status services."""
        spec = self._episode_spec()
        config = ControllerConfig(
            architecture=architecture,
            morphology=self.morphology,
            sensors=self.sensors.name,
            layers=self.layers,
            nc=0 if architecture == "centralized" else self.nc,
            prune=spec,
            fidelity=str(self.params["fidelity"]),
        )
        self.genome = resolve_genome(str(self.params["genome"]), config)
        self.controller = self._build(spec)
        load_step_kernels()  # now, not inside the first control step's actuation timeout
        self.create_service(Prune, prune_service, self._on_prune)
        self.create_service(GetStatus, status_service, self._on_status)
        # the sim's episode events: how the node learns that its episode has ended
        self.create_subscription(String, rm.topic("events", self.get_namespace()),
                                 self._on_event, lockstep_qos())  # fmt: skip

    def _episode_spec(self) -> PruneSpec | None:
        """The PruneSpec of the pruning parameters an episode starts with (None: invalid ones,
        answered at the prune call; the node still runs)."""
        try:
            return self._prune_spec()
        except VsrInputError as exc:
            self.get_logger().warning(f"invalid pruning parameters: {exc}")
            return None

    def _on_event(self, msg: String) -> None:
        text = str(msg.data)
        if text == "done" or text.startswith(("failed", "stopped")):
            self.ended = text

    def _begin_episode(self, step: int) -> None:
        """Start the next episode, whose first readings are of ``step``, as the first one
        started: a fresh controller (episode 1 still has the untouched one built at start-up,
        unless the pruning parameters changed since), no steps, no answer cached. Subclasses
        reset their own lockstep state too."""
        self.episode += 1
        self.ended = ""
        self.last_t = None
        self.steps = 0
        self.answered = None
        spec = self._episode_spec()
        if self.episode > 1 or spec != self.controller.prune_spec:
            self.controller = self._build(spec)

    def _build(self, spec: PruneSpec | None) -> Any:
        raise NotImplementedError

    def _prune_spec(self, request: Any = None) -> PruneSpec | None:
        """The PruneSpec a Prune request names, or the pruning parameters when it names no
        criterion (None: no pruning)."""
        if request is not None and str(request.criterion).strip():
            scope = str(request.scope).strip() or "network"
            return parse_prune_spec(f"{request.criterion.strip()}:{request.rate!r}:{scope}")
        p = self.get_parameter  # read at the call: the pruning parameters change at run time
        criterion = str(p("prune_criterion").value).strip()
        if criterion in ("", "none"):
            return None
        rate = float(p("prune_rate").value)
        return parse_prune_spec(f"{criterion}:{rate!r}:{p('prune_scope').value}")

    def _decode(self, codec: Any, raw: bytes, what: str,
                readings: bool = True) -> tuple[int, float, list] | None:  # fmt: skip
        """``(step, t, payload)`` of a lockstep message; None (and a warning line) for one of
        another shape: a bad message never stops the node. ``t`` is the simulator's exact
        float time of the step (:func:`~vsr_sim_pkg.world.control_time`). The node's own
        ``readings`` count the episodes (a step before the last one begins a new one, reset by
        :meth:`_begin_episode` before it is computed); a repeat of the last step is answered
        here from :attr:`answered` and gives None."""
        try:
            step, payload = codec.decode(raw)
            t = control_time(step)  # a step no episode has is refused too
        except ValueError as exc:
            self._refuse(f"{what}, malformed", f"ignored {what} message: {exc}")
            return None
        if _non_finite(payload):
            # never computed on: one NaN would poison the signal statistics, hence the pruning
            self._refuse(
                f"{what}, non-finite",
                f"refused {what} message of step {step}: NaN or infinite values",
            )
            return None
        if readings:
            if step == self.last_step:
                self.repeats += 1
                if self.answered is not None and self.answered[0] == step:
                    for pub, data in self.answered[1]:
                        publish(self, pub, data)
                return None
            if self.last_step is None or step < self.last_step:
                self._begin_episode(step)
            self.last_step = step
        return step, t, payload

    def _refuse(self, kind: str, message: str) -> None:
        """Count a refused message; warn once per kind (a flood stays one line)."""
        self.rejected += 1
        if kind not in self._warned:
            self._warned.add(kind)
            self.get_logger().warning(f"{message} (further ones only counted: "
                                      "status.rejected_messages)")  # fmt: skip

    def _efficiency(self) -> dict[str, int]:
        return {k: int(v) for k, v in self.controller.efficiency(0).items()}

    def _on_prune(self, request: Any, response: Any) -> Any:
        response.success = False
        before = self._efficiency()
        response.active_connections = before["active_connections"]
        response.total_connections = before["total_connections"]
        if request.run_id and request.run_id != self.run_id:
            response.message = (f"a request for run {request.run_id!r}: this node serves run "
                                f"{self.run_id!r}")  # fmt: skip
            return response
        if request.episode and request.episode != self.episode:
            response.message = (f"a request for episode {request.episode}: this node is in "
                                f"episode {self.episode}")  # fmt: skip
            return response
        try:  # a bad request is named as such whatever the episode's state
            spec = self._prune_spec(request)
        except VsrInputError as exc:
            response.message = f"invalid pruning parameters: {exc}"
            return response
        if self.ended:
            response.message = (f"episode {self.episode} has ended (the sim reported "
                                f"{self.ended!r}): nothing to prune until the next episode, "
                                "which starts unpruned")  # fmt: skip
            return response
        if spec is None:
            response.message = ("no pruning asked: give criterion (and rate, scope) in the "
                                "request, or set the prune_criterion parameter")  # fmt: skip
            return response
        if self.last_t is None:
            response.message = "no readings seen yet: pruning needs at least one control step"
            return response
        if self.controller.pruned:
            response.message = f"already pruned at t={self.controller.pruned_at_s:g} s (once)"
            return response
        if spec != self.controller.prune_spec:
            if spec.data_driven:
                response.message = (
                    f"criterion {spec.criterion!r} needs signal statistics from the start of the "
                    f"episode, but it ran with {self.controller.prune_spec}"
                )
                return response
            self.controller = self._build(spec)  # weight/random need no history
        try:
            self.controller.prune(self.last_t)
        except PruningStateError as exc:
            response.message = str(exc)
            return response
        after = self._efficiency()
        response.success = True
        response.pruned = before["active_connections"] - after["active_connections"]
        response.active_connections = after["active_connections"]
        response.total_connections = after["total_connections"]
        # the step computed last is the one before the hold (t_p - 1/60 s): say which runs pruned
        response.message = (f"pruned {spec} after the step at t={self.last_t!r} s: from the "
                            f"next, t={control_time(self.last_step + 1)!r} s, on")  # fmt: skip
        self.get_logger().info(response.message)
        return response

    def _on_status(self, request: Any, response: Any) -> Any:
        response.run_id = self.run_id
        response.episode = self.episode
        if self.ended:  # the sim said so on /vsr/events: until the next episode's readings
            response.state = self.ended.split(":")[0].split(" ")[0]  # done, failed, stopped
        else:
            response.state = "waiting" if self.last_t is None else "running"
        response.t = 0.0 if self.last_t is None else self.last_t
        response.step = self.steps
        response.pruned = bool(self.controller.pruned)
        response.params = int(self.controller.n_params)
        for key, value in self._efficiency().items():
            setattr(response, key, value)
        response.x = response.y = -1
        response.rejected_messages = self.rejected
        response.clock_s = node_clock_s(self)
        self._status_extra(response)
        return response

    def _status_extra(self, response: Any) -> None:
        """Fill the node's own status fields (whether its lockstep topics are matched, …)."""


def _non_finite(payload: list) -> bool:
    """Whether any numeric field of a decoded message holds NaN or an infinity."""
    for field in payload:
        values = np.asarray(field)
        if values.dtype.kind == "f" and not np.all(np.isfinite(values)):
            return True
    return False


def with_sim(host: Any, nodes: list[Any]) -> list[Any]:
    """``nodes``, led by the simulator node when ``host``'s ``with_sim`` parameter is true.

    One process then runs the sim and the controller(s) on one executor (what an rclcpp
    component container does): every topic, service and message is the same, but no lockstep
    step waits for another process to be scheduled, most of a step's cost on a machine with
    fewer cores than processes. The sim node reads its own parameters (``sim_node.yaml``) from
    the same command line.
    """

    host.declare_parameter("with_sim", False, ParameterDescriptor(
        description="also run vsr_sim_pkg's sim node in this process"))  # fmt: skip
    if not host.get_parameter("with_sim").value:
        return nodes
    from vsr_sim_pkg.sim_node import SimNode

    return [SimNode(), *nodes]
