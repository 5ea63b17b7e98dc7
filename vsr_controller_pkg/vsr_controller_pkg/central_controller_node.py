"""``central_controller_node``: one MLP for all voxels, as a ROS 2 node (a thin adapter).

Subscribes ``/vsr/readings`` (``vsr_interfaces/SensorReadings``: all of a robot's readings at
control step k) and publishes ``/vsr/actuation`` (``vsr_interfaces/Actuation``: one value per
voxel, answering step k, stamped with its time), computed by the
core :class:`~vsr_controller_pkg.controllers.CentralizedController` built by
:func:`~vsr_controller_pkg.controllers.build_controller` from the parameters ``morphology``,
``sensors``, ``layers``, ``genome`` (a genome JSON file or ``random:SEED``) and ``seed``.

Pruning happens only on a call of the ``/vsr/prune`` service (``vsr_interfaces/srv/Prune``),
with the request's criterion (``weight``, ``signal-mean``, ``abs-signal-mean``,
``signal-variance``, ``random``), rate (0..1) and scope (``network``, ``layer``, ``neuron``), or
with the node parameters ``prune_criterion``, ``prune_rate``, ``prune_scope`` when the request
names none; the parameters also choose which statistics are collected. The service's rules are
those of :class:`~vsr_controller_pkg.controller_node.ControllerNode`.
``/vsr/controller_status`` is a ``vsr_interfaces/srv/GetStatus``. With ``with_sim:=true`` the
process runs the sim node too (:func:`~vsr_controller_pkg.controller_node.with_sim`).
"""

from __future__ import annotations

from vsr_controller_pkg.controller_node import ControllerNode, with_sim
from vsr_controller_pkg.controllers import build_controller
from vsr_interfaces.msg import Actuation, SensorReadings
from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.ros_runtime import lockstep_qos, publish, spin_nodes


class CentralControllerNode(ControllerNode):
    """The centralized controller: all readings in, one actuation per voxel out."""

    def __init__(self) -> None:
        super().__init__("central_controller_node")
        ns = self.get_namespace()
        self._setup_controller("centralized", rm.topic("prune", ns),
                               rm.topic("controller_status", ns))  # fmt: skip
        self.n_readings = self.sensors.n_readings
        qos = lockstep_qos()
        self.pub = self.create_publisher(Actuation, rm.topic("actuation", ns), qos)
        self.sub = self.create_subscription(SensorReadings, rm.topic("readings", ns),
                                            self._on_readings, qos, raw=True)  # fmt: skip
        # The codecs load the rosbags typestore (~0.3 s): now, not in step 1.
        self._readings = rm.readings_codec(rm.readings_labels(self.sensors))
        self._actuation = rm.actuation_codec(self.morphology.n_voxels)

    def _status_extra(self, response) -> None:
        # Both ends of both lockstep topics, as seen from here: the sim checks its own ends.
        response.matched = (
            self.pub.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1
        )

    def _build(self, spec):
        # No pruning schedule (t_prune_s=None): here pruning happens on the service call only.
        return build_controller(
            "centralized",
            self.morphology,
            self.sensors,
            self.layers,
            0,
            self.genome.theta,
            prune=spec,
            t_prune_s=None,
            seed=self.seed,
            **self.network_options,
        )

    def _on_readings(self, raw: bytes) -> None:
        got = self._decode(self._readings, raw, "readings")
        if got is None:
            return
        step, t, (values,) = got
        actuation = self.controller(t, values.reshape(1, -1))
        self.last_t = t
        self.steps += 1
        data = self._actuation.encode(t, step, actuation[0])
        self.answered = (step, [(self.pub, data)])
        publish(self, self.pub, data)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run vsr_controller_pkg central_controller_node``."""

    def nodes() -> list:
        node = CentralControllerNode()
        return with_sim(node, [node])

    spin_nodes(nodes, args)


if __name__ == "__main__":
    main()
