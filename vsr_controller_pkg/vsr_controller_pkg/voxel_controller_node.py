"""``voxel_controller_node``: one voxel's network of a distributed controller, as a ROS 2 node.

One node per voxel, at grid position (``x``, ``y``) of ``morphology`` (namespace ``/vsr``):

* subscribes ``/vsr/voxel_X_Y/sensors`` (``vsr_interfaces/VoxelSensors``: its own readings at
  control step k) and the ``/vsr/voxel_X'_Y'/channels`` of its (up to four) neighbours;
* publishes ``/vsr/voxel_X_Y/channels`` (``vsr_interfaces/ChannelMessage``: ``north``, ``east``,
  ``south``, ``west``, n_c values each) and ``/vsr/voxel_X_Y/actuation``
  (``vsr_interfaces/Actuation``, one value) for each step k;
* services ``/vsr/voxel_X_Y/prune`` (``vsr_interfaces/srv/Prune``) and
  ``/vsr/voxel_X_Y/controller_status`` (``GetStatus``; the rules of
  :class:`~vsr_controller_pkg.controller_node.ControllerNode`; status also says
  ``channels_matched`` and ``x``, ``y``; an orchestrator waits for ``matched``).

Parameters: ``architecture`` (``homo-distributed``: one θ cloned into every voxel;
``hetero-distributed``: this voxel's slice of θ), ``x``, ``y``, and those of the central node
(``morphology``, ``sensors`` (default ``uniform``), ``layers``, ``nc``, ``genome``, ``seed``,
``prune_criterion``, ``prune_rate``, ``prune_scope``). The network is a
:class:`~vsr_controller_pkg.controllers.VoxelNetworkController`: the same θ slice, pruning
seed and per-voxel statistics as in-process, so the graph's floats equal ``vsr simulate``'s.

One-step delay (the paper, ``signal_update="delayed"``): the readings of step t_k are combined
with the neighbours' channel outputs of the previous control step t_{k-1} (zeros at the first
step). Topics are not ordered with respect to each other, so the node buffers: it computes step
k once it holds its readings for k and every neighbour's channels of its own previous step.
Readings of a step before the previous one start a new episode (a reset sim), as in the central
node: a fresh, unpruned network, and the buffers cleared but for the neighbours' channels of
that first step (a co-hosted neighbour may have computed it first and handed them over already).

``voxel_controller_host`` runs one such node per voxel of ``morphology`` in a single process on
one EventsExecutor (node names ``voxel_controller_X_Y``): fewer processes, faster lockstep. The
co-hosted nodes hand their channel outputs to each other by a direct call (what rclcpp's
intra-process communication does; rclpy has none), and publish ``channels`` only while someone
else subscribes: a DDS round trip per neighbour pair per step was a third of the step. With
``with_sim:=true`` the host runs the sim node too
(:func:`~vsr_controller_pkg.controller_node.with_sim`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter

from vsr_controller_pkg.controller_node import ControllerNode, with_sim
from vsr_controller_pkg.controllers import VoxelNetworkController
from vsr_interfaces.msg import Actuation, ChannelMessage, VoxelSensors
from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.ros_params import NodeParam
from vsr_sim_pkg.ros_runtime import lockstep_qos, publish, spin_node, spin_nodes, steady_clock

DISTRIBUTED = ("homo-distributed", "hetero-distributed")
OPPOSITE = {"N": "S", "E": "W", "S": "N", "W": "E"}
#: A voxel node's own parameters (besides :func:`controller_parameters`).
VOXEL_PARAMETERS = (
    NodeParam("architecture", "homo-distributed", "homo- (one θ cloned into every voxel) or "
              "hetero-distributed (this voxel's slice of θ)", choices=DISTRIBUTED,
              read_only=True),
    NodeParam("x", -1, "the voxel's grid column", -1, 1_000_000, read_only=True),
    NodeParam("y", -1, "the voxel's grid row", -1, 1_000_000, read_only=True),
    NodeParam("signal_update", "delayed", "the paper's one-step delay of the channels (the "
              "graph supports delayed only)", choices=("delayed",), read_only=True),
)  # fmt: skip


class VoxelControllerNode(ControllerNode):
    """One voxel's controller; ``voxel=(x, y)`` overrides the ``x``/``y`` parameters (host).

    ``cohosted``: grid positions of voxel nodes in this same process (the host). Their channels
    are handed over by a direct call (:meth:`link`) instead of a DDS round trip, as rclcpp's
    intra-process communication would; the ``channels`` topic is still published whenever
    anyone else subscribes (checked every 0.1 s).
    """

    def __init__(self, name: str = "voxel_controller_node", voxel: tuple[int, int] | None = None,
                 cohosted: frozenset[tuple[int, int]] = frozenset()) -> None:  # fmt: skip
        overrides = None
        if voxel is not None:
            overrides = [Parameter("x", value=int(voxel[0])), Parameter("y", value=int(voxel[1]))]
        super().__init__(name, default_sensors="uniform", parameter_overrides=overrides,
                         extra_params=VOXEL_PARAMETERS)  # fmt: skip
        p = self.get_parameter
        self.architecture = str(p("architecture").value)
        self.x, self.y = int(p("x").value), int(p("y").value)
        self.voxel = self.morphology.index_of(self.x, self.y)
        if self.voxel < 0:
            raise VsrInputError(f"no voxel at x={self.x}, y={self.y} in {self.morphology.name}: "
                                f"allowed {list(self.morphology.voxels)}")  # fmt: skip
        ns = self.get_namespace()
        self._setup_controller(
            self.architecture,
            rm.voxel_service(self.x, self.y, "prune", ns),
            rm.voxel_service(self.x, self.y, "controller_status", ns),
        )
        ctrl = self.controller
        self.n_readings = ctrl.n_readings
        self.n_out = 4 * self.nc
        qos = lockstep_qos()
        self.pub_channels = self.create_publisher(
            ChannelMessage, rm.voxel_channels_topic(self.x, self.y, ns), qos
        )
        self.pub_actuation = self.create_publisher(
            Actuation, rm.voxel_actuation_topic(self.x, self.y, ns), qos
        )
        self.sub_sensors = self.create_subscription(
            VoxelSensors,
            rm.voxel_sensor_topic(self.x, self.y, ns),
            self._on_sensors,
            qos,
            raw=True,
        )
        #: Per existing neighbour direction: its channel outputs by step.
        self._inbox: dict[str, dict[int, np.ndarray]] = {}
        #: The codecs of the neighbours' channels, by direction.
        self._peer_codecs: dict[str, Any] = {}
        self._channel_subs = []
        #: Co-hosted neighbours to hand this node's channels to: (node, direction from them).
        self._local_peers: list[tuple[VoxelControllerNode, str]] = []
        for direction, j in ctrl.neighbours.items():
            if j < 0:
                continue
            nx, ny = self.morphology.voxels[j]
            self._inbox[direction] = {}
            self._peer_codecs[direction] = rm.channels_codec(nx, ny, self.nc)
            if (nx, ny) in cohosted:
                continue  # linked in-process by the host
            self._channel_subs.append(
                self.create_subscription(
                    ChannelMessage,
                    rm.voxel_channels_topic(nx, ny, ns),
                    lambda raw, d=direction: self._on_channels(d, raw),
                    qos,
                    raw=True,
                )
            )
        self._pending: tuple[int, float, np.ndarray] | None = None
        self._prev_step: int | None = None
        self._n_remote_peers = len(self._channel_subs)
        self._publish_channels = True
        self.create_timer(0.1, self._refresh_channel_subscribers, clock=steady_clock())
        # Built now: the first codec loads the rosbags typestore (~0.3 s), not in step 1.
        labels = self.sensors.voxel_labels(self.voxel)
        self._sensors_codec = rm.voxel_sensors_codec(self.x, self.y, labels)
        self._channels_codec = rm.channels_codec(self.x, self.y, self.nc)
        self._actuation_codec = rm.actuation_codec(1)

    def _build(self, spec):
        return VoxelNetworkController(self.architecture, self.morphology, self.sensors,
                                      self.layers, self.nc, self.genome.theta, self.voxel,
                                      spec, seed=self.seed,
                                      **self.network_options)  # fmt: skip

    def link(self, peer: VoxelControllerNode, direction: str) -> None:
        """Hand this node's channels to co-hosted ``peer``, its neighbour in ``direction``
        as seen from the peer."""
        self._local_peers.append((peer, direction))

    def _refresh_channel_subscribers(self) -> None:
        self._publish_channels = (
            not self._local_peers or self.pub_channels.get_subscription_count() > 0
        )

    def channels_matched(self) -> bool:
        """Whether every neighbour's channels reach this node and this node's reach them."""
        return self.pub_channels.get_subscription_count() >= self._n_remote_peers and all(
            s.get_publisher_count() >= 1 for s in self._channel_subs
        )

    def sim_matched(self) -> bool:
        """Whether this node's sensors and actuation topics are matched, seen from here."""
        return (
            self.pub_actuation.get_subscription_count() >= 1
            and self.sub_sensors.get_publisher_count() >= 1
        )

    def _status_extra(self, response) -> None:
        response.x, response.y = self.x, self.y
        response.channels_matched = self.channels_matched()
        response.matched = self.sim_matched()

    # ------------------------------------------------------------------ lockstep
    def _on_sensors(self, raw: bytes) -> None:
        got = self._decode(self._sensors_codec, raw, "sensors")
        if got is None:
            return
        step, t, (values,) = got
        self._pending = (step, t, values.copy())
        self._try_step()

    def _begin_episode(self, step: int) -> None:
        super()._begin_episode(step)
        self._pending = None
        self._prev_step = None  # the first step takes zeros from every neighbour
        # The old episode's channels are of its last steps, all after ``step``. A neighbour
        # that began the new episode first can only have sent its own first step's (its next
        # one waits for this node's), which is kept: dropping it would stall the lockstep.
        for box in self._inbox.values():
            for old in [k for k in box if k != step]:
                del box[old]

    def _on_channels(self, direction: str, raw: bytes) -> None:
        got = self._decode(self._peer_codecs[direction], raw, "channels", readings=False)
        if got is not None:
            self._receive(direction, got[0], np.concatenate(got[2]))

    def _receive(self, direction: str, step: int, values: np.ndarray) -> None:
        self._inbox[direction][step] = values
        self._try_step()

    def _try_step(self) -> None:
        """Compute the pending step once the neighbours' outputs of the previous one are in."""
        if self._pending is None:
            return
        outputs: dict[str, np.ndarray | None] = {}
        if self._prev_step is not None:
            for direction, box in self._inbox.items():
                out = box.get(self._prev_step)
                if out is None:
                    return  # wait for that neighbour
                outputs[direction] = out
        step, t, readings = self._pending
        self._pending = None
        y = self.controller.step_from(t, readings, outputs)
        actuation = self._actuation_codec.encode(t, step, y[:1])
        publish(self, self.pub_actuation, actuation)
        answer = [(self.pub_actuation, actuation)]
        for box in self._inbox.values():
            box.pop(self._prev_step, None)  # the outputs just used
            if len(box) > 1:  # anything else older than this step (a neighbour's restart)
                for old in [k for k in box if k < step]:
                    del box[old]
        self._prev_step = step
        self.last_t = t
        self.steps += 1
        out = y[1:]
        if self._publish_channels:
            channels = self._channels_codec.encode(t, step, *out.reshape(4, self.nc))
            publish(self, self.pub_channels, channels)
            answer.append((self.pub_channels, channels))
        self.answered = (step, answer)
        for peer, direction in self._local_peers:
            peer._receive(direction, step, out)


def _host_nodes() -> list[Node]:
    """One voxel node per voxel of the ``morphology`` parameter (read by a small host node),
    and the simulator node too when ``with_sim`` is set."""
    host = Node("voxel_controller_host", namespace="/vsr")
    host.declare_parameter("morphology", "biped-4x3")
    morphology = parse_morphology(host.get_parameter("morphology").value)
    here = frozenset(morphology.voxels)
    voxels = [VoxelControllerNode(f"voxel_controller_{x}_{y}", voxel=(x, y), cohosted=here)
              for x, y in morphology.voxels]  # fmt: skip
    for node in voxels:  # node -> its neighbour j, which sees node in the opposite direction
        for direction, j in node.controller.neighbours.items():
            if j >= 0:
                node.link(voxels[j], OPPOSITE[direction])
    return with_sim(host, [host, *voxels])


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run vsr_controller_pkg voxel_controller_node``."""
    spin_node(VoxelControllerNode, args)


def host_main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run vsr_controller_pkg voxel_controller_host``: all voxels."""
    spin_nodes(_host_nodes, args)


if __name__ == "__main__":
    main()
