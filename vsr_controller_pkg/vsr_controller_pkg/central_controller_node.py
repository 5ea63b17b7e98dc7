"""``central_controller_node``: one MLP for all voxels, as a ROS 2 node (a thin adapter).

Subscribes ``/vsr/readings`` (all of a robot's readings; ``data[0]`` = sim time t) and publishes
``/vsr/actuation`` for the same t (``data[0]`` = t, then one value per voxel), computed by the
core :class:`~vsr_controller_pkg.controllers.CentralizedController` built by
:func:`~vsr_controller_pkg.controllers.build_controller` from the parameters ``morphology``,
``sensors``, ``layers``, ``genome`` (a genome JSON file or ``random:SEED``) and ``seed``.

Pruning happens only on a call of the ``/vsr/prune`` service (``std_srvs/Trigger``), with the
node parameters ``prune_criterion`` (``weight``, ``signal-mean``, ``abs-signal-mean``,
``signal-variance``, ``random``; empty: none), ``prune_rate`` (0..1) and ``prune_scope``
(``network``, ``layer``, ``neuron``), read at the call (so changeable at run time with a
parameter set). The call answers ``success: false`` with a message, and the node keeps running,
when the parameters are invalid, when no data has been seen yet, when the controller is already
pruned, or when a data-driven criterion is asked for after the episode started with another one
(its signal statistics were not collected). ``status`` (Trigger) answers JSON.
"""

from __future__ import annotations

import json

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from vsr_controller_pkg.controllers import build_controller
from vsr_controller_pkg.genome import ControllerConfig, resolve_genome
from vsr_controller_pkg.pruning import PruningStateError, parse_prune_spec
from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.ros_runtime import spin_node
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.sim_node import parse_array_cdr

QOS_DEPTH = 1000


class CentralControllerNode(Node):
    def __init__(self) -> None:
        super().__init__("central_controller_node", namespace="/vsr")
        dyn = ParameterDescriptor(dynamic_typing=True)
        self.declare_parameter("morphology", "biped-4x3")
        self.declare_parameter("sensors", "spined-touch-sighted")
        self.declare_parameter("layers", 1, dyn)
        self.declare_parameter("genome", "random:0")
        self.declare_parameter("seed", 0, dyn)
        self.declare_parameter("prune_criterion", "", dyn)
        self.declare_parameter("prune_rate", 0.0, dyn)
        self.declare_parameter("prune_scope", "network", dyn)
        p = self.get_parameter
        self.morphology = parse_morphology(p("morphology").value)
        self.sensors = parse_sensor_config(p("sensors").value, self.morphology)
        self.layers = int(p("layers").value)
        self.seed = int(p("seed").value)
        try:
            spec = self._prune_spec()
        except VsrInputError as exc:  # answered at the prune call; the node still runs
            self.get_logger().warning(f"invalid pruning parameters: {exc}")
            spec = None
        config = ControllerConfig(
            architecture="centralized", morphology=self.morphology, sensors=self.sensors.name,
            layers=self.layers, nc=0, prune=spec,
        )
        self.genome = resolve_genome(str(p("genome").value), config)
        self.controller = self._build(spec)
        self.n_readings = self.sensors.n_readings
        self.last_t: float | None = None
        self.steps = 0
        qos = QoSProfile(depth=QOS_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        ns = self.get_namespace()
        self.pub = self.create_publisher(Float64MultiArray, rm.topic("actuation", ns), qos)
        self.create_subscription(Float64MultiArray, rm.topic("readings", ns), self._on_readings,
                                 qos, raw=True)  # fmt: skip
        self.create_service(Trigger, rm.topic("prune", ns), self._on_prune)
        self.create_service(Trigger, rm.topic("controller_status", ns), self._on_status)

    def _prune_spec(self):
        """The PruneSpec the pruning parameters name now (None: no pruning)."""
        p = self.get_parameter
        criterion = str(p("prune_criterion").value).strip()
        if criterion in ("", "none"):
            return None
        try:
            rate = float(p("prune_rate").value)
        except (TypeError, ValueError):
            raise VsrInputError(
                f"prune_rate must be a number: got {p('prune_rate').value!r}") from None
        return parse_prune_spec(f"{criterion}:{rate!r}:{p('prune_scope').value}")

    def _build(self, spec):
        # No pruning schedule (t_prune_s=None): here pruning happens on the service call only.
        return build_controller("centralized", self.morphology, self.sensors, self.layers, 0,
                                self.genome.theta, prune=spec, t_prune_s=None, seed=self.seed)

    def _on_readings(self, raw: bytes) -> None:
        try:
            data, offset = parse_array_cdr(raw)
        except ValueError as exc:
            self.get_logger().warning(f"ignored malformed readings message: {exc}")
            return
        values = data[max(offset, 1):]
        if data.size < 1 or values.size != self.n_readings:
            self.get_logger().warning(
                f"ignored readings with {values.size} values (allowed: {self.n_readings})")
            return
        t = float(data[0])
        actuation = self.controller(t, values.reshape(1, -1))
        self.last_t = t
        self.steps += 1
        self.pub.publish(rm.array_cdr(t, actuation[0], ("voxel",)))

    def _on_prune(self, request, response):
        response.success = False
        try:
            spec = self._prune_spec()
        except VsrInputError as exc:
            response.message = f"invalid pruning parameters: {exc}"
            return response
        if spec is None:
            response.message = "no pruning configured: set prune_criterion (and prune_rate)"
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
                    f"episode, but it ran with {self.controller.prune_spec}")
                return response
            self.controller = self._build(spec)  # weight/random need no history
        try:
            self.controller.prune(self.last_t)
        except PruningStateError as exc:
            response.message = str(exc)
            return response
        eff = {k: int(v) for k, v in self.controller.efficiency(0).items()}
        response.success = True
        response.message = json.dumps({"pruned": str(spec), "t": self.last_t, **eff})
        self.get_logger().info(f"pruned {spec} after t={self.last_t:.4f} s")
        return response

    def _on_status(self, request, response):
        response.success = True
        response.message = json.dumps({
            "steps": self.steps, "last_t": self.last_t, "params": self.controller.n_params,
            "pruned": self.controller.pruned,
            **{k: int(v) for k, v in self.controller.efficiency(0).items()}})
        return response


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run vsr_controller_pkg central_controller_node``."""
    spin_node(CentralControllerNode, args)


if __name__ == "__main__":
    main()
