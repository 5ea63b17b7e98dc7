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
parameter set); the service's rules are those of
:class:`~vsr_controller_pkg.controller_node.ControllerNode`. ``/vsr/controller_status``
(Trigger) answers JSON. With ``with_sim:=true`` the process runs the sim node too
(:func:`~vsr_controller_pkg.controller_node.with_sim`).
"""

from __future__ import annotations

import numpy as np
from std_msgs.msg import Float64MultiArray

from vsr_controller_pkg.controller_node import ControllerNode, with_sim
from vsr_controller_pkg.controllers import build_controller
from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.ros_runtime import lockstep_qos, spin_nodes


class CentralControllerNode(ControllerNode):
    """The centralized controller: all readings in, one actuation per voxel out."""

    def __init__(self) -> None:
        super().__init__("central_controller_node")
        ns = self.get_namespace()
        self._setup_controller("centralized", rm.topic("prune", ns),
                               rm.topic("controller_status", ns))  # fmt: skip
        self.n_readings = self.sensors.n_readings
        qos = lockstep_qos()
        self.pub = self.create_publisher(Float64MultiArray, rm.topic("actuation", ns), qos)
        self.sub = self.create_subscription(Float64MultiArray, rm.topic("readings", ns),
                                            self._on_readings, qos, raw=True)  # fmt: skip
        # The first array_cdr of a layout loads the rosbags typestore (~0.3 s): not in step 1.
        rm.array_cdr(0.0, np.zeros(self.morphology.n_voxels), ("voxel",))

    def _status_extra(self) -> dict:
        # Both ends of both lockstep topics, as seen from here: the sim checks its own ends.
        return {
            "matched": (
                self.pub.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1
            )
        }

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
        )

    def _on_readings(self, raw: bytes) -> None:
        got = self._stamped_values(raw, self.n_readings, "readings")
        if got is None:
            return
        t, values = got
        actuation = self.controller(t, values.reshape(1, -1))
        self.last_t = t
        self.steps += 1
        self.pub.publish(rm.array_cdr(t, actuation[0], ("voxel",)))


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run vsr_controller_pkg central_controller_node``."""

    def nodes() -> list:
        node = CentralControllerNode()
        return with_sim(node, [node])

    spin_nodes(nodes, args)


if __name__ == "__main__":
    main()
