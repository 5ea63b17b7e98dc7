"""Topic names and ROS 2 Jazzy messages of a robot's state: one definition for bags and nodes.

Bags (``vsr simulate --record``) and the nodes publish the same topics with the same types, so
that one reader (``vsr_evolution_pkg.analysis.bags.read_bag``) and any ROS tool understand both.
Everything here is pure Python over the rosbags typestore (``Stores.ROS2_JAZZY`` plus the
``vsr_interfaces`` messages, read from their ``.msg`` files): importable and testable without
rclpy, and the CDR bytes it makes are what ``rclpy`` would publish.

Topics (namespace default ``/vsr``):

* ``/clock`` (``rosgraph_msgs/msg/Clock``): sim time of the step;
* ``/vsr/centre`` (``geometry_msgs/msg/PointStamped``): robot centre (x, y; z = 0);
* ``/vsr/state`` (``vsr_interfaces/msg/RobotState``): centre, voxel corners, area ratios, touch
  and the actuation that acted during the step;
* ``/vsr/readings`` (``vsr_interfaces/msg/SensorReadings``): every reading, for a central
  controller; ``/vsr/voxel_X_Y/sensors`` (``vsr_interfaces/msg/VoxelSensors``): one voxel's;
* ``/vsr/actuation`` (``vsr_interfaces/msg/Actuation``): one value per voxel, from a central
  controller; ``/vsr/voxel_X_Y/actuation`` (``Actuation``, one value) from a voxel controller;
* ``/vsr/voxel_X_Y/channels`` (``vsr_interfaces/msg/ChannelMessage``): a voxel controller's
  outputs towards its four neighbours;
* ``/vsr/markers`` (``visualization_msgs/msg/MarkerArray``): voxels coloured by area ratio, and
  the terrain once;
* ``/vsr/terrain`` (``MarkerArray``, latched): the terrain alone, at t = 0 and, in bags, again
  every :data:`KEYFRAME_STEPS` steps;
* ``/vsr/events`` (``std_msgs/msg/String``): moments such as ``pruning``;
* ``/vsr/metadata`` (``std_msgs/msg/String``): the JSON run description, once at t = 0.

Why these choices:

* Every stamped message carries a ``std_msgs/Header`` (stamp = sim time, frame ``world``) and the
  integer control ``step``. The stamp is what ROS tools read; the step is what the graph keys its
  lockstep on and what turns back into the simulator's exact float time
  (:func:`vsr_sim_pkg.world.control_time`; the stamp's integer nanoseconds are not exact).
* Labels travel in every message (``labels``: ``area``, ``touch``, ``velocity.x``, …; for the
  central readings ``voxel_X_Y/area`` …), so a subscriber needs no side channel to interpret
  them; per-voxel topics are named by grid position and carry it (``x``, ``y``).
* Marker voxels are ``TRIANGLE_LIST`` markers (two triangles per quadrilateral, so RViz fills
  them) coloured like :func:`vsr_sim_pkg.render.area_colour`; the terrain is one ``LINE_STRIP``
  (namespace ``terrain``), published at t = 0 since it never changes. It has its own latched
  topic too: a viewer that seeks in a bag (Foxglove keeps the latest message of each topic)
  or joins late gets it from there, and a bag repeats it every second of sim time, so a play
  that starts late (``--start-offset``) or a reader of any window of the bag has it too.
* Stamps and bag timestamps are the step's sim time in nanoseconds (:func:`time_ns`).
* The hot topics are written and read through :class:`StampedCodec` (fixed template bytes,
  :mod:`vsr_sim_pkg.cdr`): a hundred times cheaper than the generic serializer.

Bags written before these types (format 1: ``std_msgs/Float64MultiArray`` with the sim time in
``data[0]`` on ``/vsr/snapshot``, ``/vsr/area_ratio``, ``/vsr/touch``, ``/vsr/actuation`` and the
voxel sensor topics) still read: :func:`array_from_msg` and :func:`sensor_labels` decode them.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from vsr_sim_pkg.cdr import Field, TemplateCodec
from vsr_sim_pkg.rosbag2_mcap import TopicQos

#: Default namespace of every vsr topic (``/clock`` is global, as ``use_sim_time`` expects).
NAMESPACE = "/vsr"
#: Frame of every stamped message: the 2D world, x along the terrain, y up.
FRAME_ID = "world"

CLOCK = "rosgraph_msgs/msg/Clock"
POINT_STAMPED = "geometry_msgs/msg/PointStamped"
FLOAT64_ARRAY = "std_msgs/msg/Float64MultiArray"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
STRING = "std_msgs/msg/String"
ROBOT_STATE = "vsr_interfaces/msg/RobotState"
SENSOR_READINGS = "vsr_interfaces/msg/SensorReadings"
VOXEL_SENSORS = "vsr_interfaces/msg/VoxelSensors"
ACTUATION = "vsr_interfaces/msg/Actuation"
CHANNEL_MESSAGE = "vsr_interfaces/msg/ChannelMessage"

#: Leaf topic names (below the namespace) and their message types; sensors are per voxel.
TOPIC_TYPES: dict[str, str] = {
    "centre": POINT_STAMPED,
    "state": ROBOT_STATE,
    "readings": SENSOR_READINGS,
    "actuation": ACTUATION,
    "markers": MARKER_ARRAY,
    "terrain": MARKER_ARRAY,
    "events": STRING,
    "metadata": STRING,
}
#: Dim labels of format-1 bags' snapshot array (``[voxel, corner, xy]``, corners BL, BR, TR, TL).
SNAPSHOT_DIMS = ("voxel", "corner", "xy")
#: The four neighbour directions of a ChannelMessage, in the controllers' output order.
CHANNEL_DIRECTIONS = ("north", "east", "south", "west")
#: Where the ``vsr_interfaces`` message definitions live (a link into ``vsr_interfaces/msg``).
MSG_DIR = Path(__file__).resolve().parent / "msg"
#: Marker namespaces on ``/vsr/markers``.
MARKER_NS_VOXELS = "voxels"
MARKER_NS_TERRAIN = "terrain"


#: History depth of every lockstep topic (reliable, keep last): the sim node's and the bags'.
QOS_DEPTH = 1000


#: Topics (leaf names) the sim node latches: transient local, the last message kept.
LATCHED_TOPICS = ("metadata", "terrain")
#: Steps between two copies of the terrain on ``/vsr/terrain`` in a bag (one sim second).
KEYFRAME_STEPS = 60


def topic_qos(name: str) -> list[TopicQos]:
    """The QoS the simulator node offers on topic ``name``, as a bag stores it: the run
    description and the terrain are latched (transient local, the last one), everything else
    lockstep."""
    if name.rsplit("/", 1)[-1] in LATCHED_TOPICS:
        return [TopicQos(durability="transient_local", depth=1)]
    return [TopicQos(depth=QOS_DEPTH)]


def topic(name: str, namespace: str = NAMESPACE) -> str:
    """The full name of a vsr topic, e.g. ``/vsr/centre`` (``/clock`` stays global)."""
    if name == "clock":
        return "/clock"
    return f"{namespace.rstrip('/')}/{name}"


def voxel_sensor_topic(x: int, y: int, namespace: str = NAMESPACE) -> str:
    """``/vsr/voxel_X_Y/sensors``: the sensor topic of the voxel at grid column x, row y."""
    return topic(f"voxel_{x}_{y}/sensors", namespace)


def voxel_actuation_topic(x: int, y: int, namespace: str = NAMESPACE) -> str:
    """``/vsr/voxel_X_Y/actuation``: one voxel controller's actuation (``data = [t, a]``)."""
    return topic(f"voxel_{x}_{y}/actuation", namespace)


def voxel_channels_topic(x: int, y: int, namespace: str = NAMESPACE) -> str:
    """``/vsr/voxel_X_Y/channels``: a voxel controller's outputs ``[o_N, o_E, o_S, o_W]``.

    ``data = [t, *outputs]`` with dims (``direction`` 4, ``channel`` n_c): what the neighbours
    read at the next control step (the paper's one-step delay).
    """
    return topic(f"voxel_{x}_{y}/channels", namespace)


def voxel_service(x: int, y: int, name: str, namespace: str = NAMESPACE) -> str:
    """``/vsr/voxel_X_Y/NAME``: a voxel controller node's service (``prune``, ``status``)."""
    return topic(f"voxel_{x}_{y}/{name}", namespace)


def parse_voxel_sensor_topic(name: str, namespace: str = NAMESPACE) -> tuple[int, int] | None:
    """Grid position (x, y) of a voxel sensor topic, or None for other topics."""
    prefix = topic("voxel_", namespace)
    if not (name.startswith(prefix) and name.endswith("/sensors")):
        return None
    parts = name[len(prefix) : -len("/sensors")].split("_")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        return None
    return int(parts[0]), int(parts[1])


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The ROS 2 Jazzy typestore of rosbags with the ``vsr_interfaces`` messages (cached).

    The messages are registered from the very ``.msg`` files ``vsr_interfaces`` is generated
    from, so bags written without ROS carry the same definitions as the graph's topics.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    found: dict[str, Any] = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        found |= get_types_from_msg(path.read_text(), f"vsr_interfaces/msg/{path.stem}")
    if not found:
        raise RuntimeError(f"no vsr_interfaces message definitions in {MSG_DIR}")
    store.register(found)
    return store


def _types() -> Any:
    return typestore().types


def time_ns(t: float) -> int:
    """Sim time in integer nanoseconds (bag timestamps and stamps), rounded to the nearest."""
    return round(float(t) * 1e9)


def stamp(t: float) -> Any:
    """``builtin_interfaces/msg/Time`` of sim time ``t``."""
    ns = time_ns(t)
    sec, nanosec = divmod(ns, 1_000_000_000)
    return _types()["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def stamp_to_ns(time_msg: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/msg/Time``."""
    return int(time_msg.sec) * 1_000_000_000 + int(time_msg.nanosec)


def header(t: float) -> Any:
    """``std_msgs/msg/Header`` stamped with sim time ``t`` in :data:`FRAME_ID`."""
    return _types()["std_msgs/msg/Header"](stamp=stamp(t), frame_id=FRAME_ID)


def serialize(msg: Any) -> bytes:
    """CDR bytes of a typestore message (what a publisher sends and a bag stores)."""
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """The message of type ``msgtype`` in CDR bytes ``data``."""
    return typestore().deserialize_cdr(data, msgtype)


# ------------------------------------------------------------------------------------------------
# Builders (sim state -> messages)


def clock_msg(t: float) -> Any:
    """``/clock`` for sim time ``t``."""
    return _types()[CLOCK](clock=stamp(t))


def centre_msg(t: float, centre: Sequence[float] | np.ndarray) -> Any:
    """``/vsr/centre``: the robot centre at ``t`` as a point (z = 0: the world is 2D)."""
    types = _types()
    c = np.asarray(centre, dtype=np.float64)
    point = types["geometry_msgs/msg/Point"](x=float(c[0]), y=float(c[1]), z=0.0)
    return types[POINT_STAMPED](header=header(t), point=point)


def array_msg(
    t: float, values: np.ndarray, labels: Sequence[str], *, dim_labels: Sequence[str] | None = None
) -> Any:
    """A stamped ``Float64MultiArray``: ``data = [t, *values.ravel()]``, ``data_offset = 1``.

    ``labels`` names the dims of ``values`` (one per axis) unless ``dim_labels`` overrides them;
    strides follow the ``std_msgs/MultiArrayLayout`` convention (``dim[i].stride`` = product of
    the sizes of dims i and after).
    """
    types = _types()
    v = np.asarray(values, dtype=np.float64)
    names = list(dim_labels if dim_labels is not None else labels)
    if len(names) != v.ndim:
        raise ValueError(f"{len(names)} dim labels for an array of {v.ndim} dims")
    dims, stride = [], 1
    for size, label in reversed(list(zip(v.shape, names))):
        stride *= int(size)
        dims.append(
            types["std_msgs/msg/MultiArrayDimension"](label=label, size=int(size), stride=stride)
        )
    layout = types["std_msgs/msg/MultiArrayLayout"](dim=dims[::-1], data_offset=1)
    data = np.concatenate([[float(t)], v.ravel()])
    return types[FLOAT64_ARRAY](layout=layout, data=data)


@lru_cache(maxsize=256)
def _array_prefix(dim_labels: tuple[str, ...], shape: tuple[int, ...]) -> bytes:
    """CDR bytes of an :func:`array_msg` of this layout up to its first float of data.

    Everything before the data depends only on the labels and the shape, and the data is plain
    little-endian float64 after it (the prefix already holds the 8-byte alignment), so the bytes
    of every message of a topic are ``prefix + data.tobytes()``: a hundred times cheaper than the
    generic serializer, which matters at 60 steps/s × a dozen topics.
    """
    n = 1 + int(np.prod(shape, dtype=np.int64))
    raw = serialize(array_msg(0.0, np.zeros(shape), dim_labels))
    return raw[: len(raw) - 8 * n]


def array_cdr_prefix(dim_labels: Sequence[str], shape: Sequence[int]) -> bytes:
    """The fixed first bytes of every :func:`array_cdr` message of this layout.

    A hot loop that publishes one layout can append ``struct.pack("<d…", t, *values)`` to it
    itself (the same bytes as :func:`array_cdr`, without the numpy temporaries).
    """
    return _array_prefix(tuple(dim_labels), tuple(int(d) for d in shape))


def array_cdr(t: float, values: np.ndarray, dim_labels: Sequence[str]) -> bytes:
    """The CDR bytes of ``serialize(array_msg(t, values, dim_labels))``, quickly."""
    v = np.asarray(values, dtype=np.float64)
    prefix = _array_prefix(tuple(dim_labels), tuple(int(d) for d in v.shape))
    data = np.empty(v.size + 1, dtype="<f8")
    data[0] = t
    data[1:] = v.ravel()
    return prefix + data.tobytes()


def snapshot_msg(t: float, corners: np.ndarray) -> Any:
    """``/vsr/snapshot``: every voxel's four outer corners, ``[voxel, corner, xy]``."""
    return array_msg(t, corners, SNAPSHOT_DIMS)


def voxel_array_msg(t: float, values: np.ndarray) -> Any:
    """``/vsr/area_ratio``, ``/vsr/touch``, ``/vsr/actuation``: one value per voxel."""
    return array_msg(t, values, ("voxel",))


# ------------------------------------------------------------------------------------------------
# The vsr_interfaces topics


def stamped_msg(msgtype: str, t: float, step: int, **fields: Any) -> Any:
    """A ``vsr_interfaces`` message with ``header`` (sim time ``t``, :data:`FRAME_ID`), ``step``
    and ``fields``; arrays as numpy arrays (what the typestore serializes)."""
    return _types()[msgtype](header=header(t), step=int(step), **fields)


def _stamped_from_ns(msgtype: str, fixed: dict[str, Any], values: dict[str, Any]) -> Any:
    types = _types()
    values = dict(values)
    time_msg = types["builtin_interfaces/msg/Time"](
        sec=values.pop("header.stamp.sec"), nanosec=values.pop("header.stamp.nanosec")
    )
    head = types["std_msgs/msg/Header"](stamp=time_msg, frame_id=FRAME_ID)
    return types[msgtype](header=head, **fixed, **values)


_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")


class StampedCodec:
    """The bytes of one topic's messages: a ``vsr_interfaces`` type of fixed shape.

    ``fixed`` are the fields that never change on the topic (labels, grid position), ``payload``
    the ones that do besides the stamp and the step. ``encode(t, step, *payload)`` gives the CDR
    bytes; ``decode(raw)`` gives ``(step, payload)`` and raises ValueError (naming the field)
    for a message of another shape.
    """

    def __init__(self, msgtype: str, payload: Sequence[Field], **fixed: Any) -> None:
        self.msgtype = msgtype
        fields = (Field("header.stamp.sec", "<i4"), Field("header.stamp.nanosec", "<u4"),
                  Field("step", "<u4"), *payload)  # fmt: skip
        self._codec = TemplateCodec(
            lambda values: _stamped_from_ns(msgtype, fixed, values),
            fields,
            serialize,
            lambda raw: deserialize(raw, msgtype),
        )

        # The lockstep shape (stamp, step, one float64 array, in that byte order): written and
        # read by one join / three comparisons, ~1 µs instead of ~3 (tens of messages a step).
        c = self._codec
        self._lockstep = None
        if len(payload) == 1 and payload[0].count is not None and payload[0].dtype == "<f8":
            sec, nsec, step, values = c.offsets
            at_end = values + c.fields[3].size == len(c.template)
            if nsec == sec + 4 and sec < step < values and at_end:
                self._lockstep = (c.template[:sec], c.template[sec + 8 : step],
                                  c.template[step + 4 : values], step, values,
                                  c.fields[3].count)  # fmt: skip

    def encode(self, t: float, step: int, *payload: Any) -> bytes:
        sec, nanosec = divmod(round(t * 1e9), 1_000_000_000)  # time_ns, inlined (hot)
        fast = self._lockstep
        if fast is None:
            return self._codec.encode(sec, nanosec, step, *payload)
        data = np.asarray(payload[0], dtype="<f8").tobytes()
        if len(data) != 8 * fast[5]:
            raise ValueError(f"values: {len(data) // 8} values, the topic carries {fast[5]}")
        return b"".join((fast[0], _STAMP.pack(sec, nanosec), fast[1], _U32.pack(step), fast[2],
                         data))  # fmt: skip

    def decode(self, raw: bytes) -> tuple[int, list[Any]]:
        fast = self._lockstep
        if fast is not None and len(raw) == fast[4] + 8 * fast[5]:
            pre, mid, mid2, step_at, values_at, n = fast
            if (raw[: len(pre)] == pre and raw[step_at - len(mid) : step_at] == mid
                    and raw[step_at + 4 : values_at] == mid2):  # fmt: skip
                step = _U32.unpack_from(raw, step_at)[0]
                return step, [np.frombuffer(raw, "<f8", n, values_at)]
        values = self._codec.decode(raw)
        return int(values[2]), values[3:]


def readings_labels(layout: Any) -> tuple[str, ...]:
    """Labels of ``/vsr/readings`` for a SensorLayout: ``voxel_X_Y/<sensor>``, input order."""
    return tuple(f"voxel_{x}_{y}/{label}" for i, (x, y) in enumerate(layout.voxels)
                 for label in layout.voxel_labels(i))  # fmt: skip


@lru_cache(maxsize=64)
def readings_codec(labels: tuple[str, ...]) -> StampedCodec:
    """``/vsr/readings`` (SensorReadings) with these labels, one value each."""
    values = Field("values", "<f8", len(labels))
    return StampedCodec(SENSOR_READINGS, [values], labels=list(labels))


@lru_cache(maxsize=1024)
def voxel_sensors_codec(x: int, y: int, labels: tuple[str, ...]) -> StampedCodec:
    """``/vsr/voxel_X_Y/sensors`` (VoxelSensors) of the voxel at (x, y) with these labels."""
    values = Field("values", "<f8", len(labels))
    return StampedCodec(VOXEL_SENSORS, [values], x=int(x), y=int(y), labels=list(labels))


@lru_cache(maxsize=64)
def actuation_codec(n: int) -> StampedCodec:
    """``/vsr/actuation`` (``n`` voxels) or ``/vsr/voxel_X_Y/actuation`` (n = 1)."""
    return StampedCodec(ACTUATION, [Field("values", "<f8", int(n))])


@lru_cache(maxsize=1024)
def channels_codec(x: int, y: int, nc: int) -> StampedCodec:
    """``/vsr/voxel_X_Y/channels`` (ChannelMessage): ``nc`` values towards each neighbour."""
    fields = [Field(d, "<f8", int(nc)) for d in CHANNEL_DIRECTIONS]
    return StampedCodec(CHANNEL_MESSAGE, fields, x=int(x), y=int(y))


@lru_cache(maxsize=64)
def state_codec(n_voxels: int) -> StampedCodec:
    """``/vsr/state`` (RobotState) of a robot of ``n_voxels``."""
    n = int(n_voxels)
    fields = [Field("centre_x", "<f8"), Field("centre_y", "<f8"), Field("corners", "<f8", 8 * n),
              Field("area_ratios", "<f8", n), Field("touch", "?", n),
              Field("actuation", "<f8", n)]  # fmt: skip
    return StampedCodec(ROBOT_STATE, fields)


def state_cdr(
    t: float,
    step: int,
    centre: np.ndarray,
    corners: np.ndarray,
    area_ratio: np.ndarray,
    touch: np.ndarray,
    actuation: np.ndarray,
) -> bytes:
    """The CDR bytes of one ``/vsr/state`` message (``corners`` ``[voxel, corner, xy]``)."""
    c = np.asarray(corners, dtype=np.float64)
    x, y = float(centre[0]), float(centre[1])
    touching = np.asarray(touch) > 0.5
    return state_codec(c.shape[0]).encode(t, step, x, y, c, area_ratio, touching, actuation)


def state_from_msg(msg: Any) -> dict[str, Any]:
    """The fields of a deserialized RobotState as arrays (corners ``[voxel, corner, xy]``)."""
    n = len(msg.area_ratios)
    return {
        "step": int(msg.step),
        "centre": np.array([msg.centre_x, msg.centre_y], dtype=np.float64),
        "corners": np.asarray(msg.corners, dtype=np.float64).reshape(n, 4, 2),
        "area_ratio": np.asarray(msg.area_ratios, dtype=np.float64),
        "touch": np.asarray(msg.touch, dtype=np.float64),
        "actuation": np.asarray(msg.actuation, dtype=np.float64),
    }


# ------------------------------------------------------------------------------------------------
# Format-1 bags (std_msgs/Float64MultiArray with the sim time in data[0]): still read


def sensors_msg(t: float, values: np.ndarray, labels: Sequence[str]) -> Any:
    """``/vsr/voxel_X_Y/sensors``: one voxel's readings, labelled by ``dim[0].label``."""
    return array_msg(t, values, (",".join(labels),))


def sensor_labels(msg: Any) -> tuple[str, ...]:
    """The sensor labels a :func:`sensors_msg` carries."""
    label = msg.layout.dim[0].label if msg.layout.dim else ""
    return tuple(label.split(",")) if label else ()


def array_from_msg(msg: Any) -> tuple[float, np.ndarray]:
    """``(t, values)`` of a stamped ``Float64MultiArray``, ``values`` shaped by its dims."""
    data = np.asarray(msg.data, dtype=np.float64)
    offset = int(msg.layout.data_offset)
    if offset < 1 or data.size < offset:
        raise ValueError("Float64MultiArray without the sim time in data[0] (data_offset < 1)")
    shape = tuple(int(d.size) for d in msg.layout.dim)
    return float(data[0]), data[offset:].reshape(shape)


def string_msg(text: str) -> Any:
    """A ``std_msgs/msg/String``."""
    return _types()[STRING](data=text)


def metadata_msg(metadata: dict[str, Any]) -> Any:
    """``/vsr/metadata``: the run description as one JSON string (self-describing bags)."""
    return string_msg(json.dumps(metadata, sort_keys=True))


def _colour(rgba: np.ndarray) -> Any:
    return _types()["std_msgs/msg/ColorRGBA"](
        r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3])
    )


_NO_BYTES = np.zeros(0, dtype=np.uint8)


def _empty_header() -> Any:
    """The header of a marker's (unused) texture: constant, so marker bytes can be templated."""
    types = _types()
    return types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""
    )


def _marker(t: float, ns: str, marker_id: int, kind: int, points: np.ndarray, rgba: np.ndarray,
            width: float) -> Any:  # fmt: skip
    types = _types()
    point = types["geometry_msgs/msg/Point"]
    pose = types["geometry_msgs/msg/Pose"](
        position=point(x=0.0, y=0.0, z=0.0),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    marker = types["visualization_msgs/msg/Marker"]
    return marker(
        header=header(t), ns=ns, id=int(marker_id), type=kind, action=marker.ADD, pose=pose,
        scale=types["geometry_msgs/msg/Vector3"](x=width, y=width, z=width),
        color=_colour(rgba), lifetime=types["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
        frame_locked=False, points=[point(x=float(x), y=float(y), z=0.0) for x, y in points],
        colors=[], texture_resource="",
        texture=types["sensor_msgs/msg/CompressedImage"](header=_empty_header(), format="",
                                                         data=_NO_BYTES),
        uv_coordinates=[], text="", mesh_resource="",
        mesh_file=types["visualization_msgs/msg/MeshFile"](filename="", data=_NO_BYTES),
        mesh_use_embedded_materials=False,
    )  # fmt: skip


#: The two triangles (corner indices BL, BR, TR, TL) that fill a voxel quadrilateral.
_TRIANGLES = np.array([0, 1, 2, 0, 2, 3])


def voxel_markers_msg(t: float, corners: np.ndarray, area_ratio: np.ndarray) -> Any:
    """``/vsr/markers``: one filled ``TRIANGLE_LIST`` per voxel (id = voxel index)."""
    from vsr_sim_pkg.render import area_colour

    marker = _types()["visualization_msgs/msg/Marker"]
    colours = area_colour(np.asarray(area_ratio))
    markers = [
        _marker(t, MARKER_NS_VOXELS, i, marker.TRIANGLE_LIST, c[_TRIANGLES], colours[i], 1.0)
        for i, c in enumerate(np.asarray(corners))
    ]
    return _types()[MARKER_ARRAY](markers=markers)


def _sentinels(i: int) -> tuple[tuple[int, int], np.ndarray, np.ndarray]:
    """Distinct stamp, colour and points of voxel marker ``i`` in the byte template."""
    stamp_ = (0x5A5A0000 + i, 0x3C3C0000 + i)
    rgba = np.array([0.101, 0.202, 0.303, 0.404], dtype=np.float32) + np.float32(i * 1e-3)
    pts = 1.0e6 + 1000.0 * i + np.arange(6 * 3, dtype=np.float64).reshape(6, 3) + 0.123456789
    return stamp_, rgba, pts


@lru_cache(maxsize=16)
def _markers_template(n_voxels: int) -> tuple[bytes, np.ndarray]:
    """CDR bytes of a voxel MarkerArray of ``n_voxels`` and the offsets of what varies.

    Only stamps, colours and points change from step to step; the rest of the message (and so
    every offset) is fixed for a robot. The offsets are found by serialising sentinel values and
    locating their unique byte patterns; :func:`voxel_markers_cdr` then patches them in.
    """
    import struct

    types = _types()
    marker = types["visualization_msgs/msg/Marker"]
    markers = []
    for i in range(n_voxels):
        (sec, nsec), rgba, pts = _sentinels(i)
        m = _marker(0.0, MARKER_NS_VOXELS, i, marker.TRIANGLE_LIST, pts[:, :2], rgba, 1.0)
        m.header.stamp = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        for p, (_, _, z) in zip(m.points, pts):
            p.z = float(z)
        markers.append(m)
    raw = serialize(types[MARKER_ARRAY](markers=markers))
    offsets = []
    for i in range(n_voxels):
        (sec, nsec), rgba, pts = _sentinels(i)
        found = [raw.find(b) for b in (struct.pack("<iI", sec, nsec), rgba.astype("<f4").tobytes(),
                                       pts.astype("<f8").tobytes())]  # fmt: skip
        if min(found) < 0:
            raise RuntimeError("cannot template the voxel MarkerArray")  # a typestore change
        offsets.append(found)
    return raw, np.array(offsets, dtype=np.int64)


def voxel_markers_cdr(t: float, corners: np.ndarray, area_ratio: np.ndarray) -> bytes:
    """The CDR bytes of ``serialize(voxel_markers_msg(t, corners, area_ratio))``, quickly."""
    from vsr_sim_pkg.render import area_colour

    c = np.asarray(corners, dtype=np.float64)
    template, offsets = _markers_template(c.shape[0])
    buf = bytearray(template)
    sec, nsec = divmod(time_ns(t), 1_000_000_000)
    stamp_bytes = np.array([sec, nsec], dtype="<u4").tobytes()
    colours = area_colour(np.asarray(area_ratio)).astype("<f4")
    pts = np.zeros((c.shape[0], 6, 3), dtype="<f8")
    pts[:, :, :2] = c[:, _TRIANGLES]
    for i, (o_stamp, o_col, o_pts) in enumerate(offsets.tolist()):
        buf[o_stamp : o_stamp + 8] = stamp_bytes
        buf[o_col : o_col + 16] = colours[i].tobytes()
        buf[o_pts : o_pts + 144] = pts[i].tobytes()
    return bytes(buf)


def terrain_marker_msg(t: float, points: np.ndarray) -> Any:
    """``/vsr/terrain`` (and ``/vsr/markers`` once at the start): the terrain polyline as a
    grey ``LINE_STRIP``."""
    marker = _types()["visualization_msgs/msg/Marker"]
    grey = np.array([0.3, 0.3, 0.3, 1.0])
    line = _marker(t, MARKER_NS_TERRAIN, 0, marker.LINE_STRIP, np.asarray(points), grey, 0.1)
    return _types()[MARKER_ARRAY](markers=[line])


def marker_points(marker: Any) -> np.ndarray:
    """The (x, y) points of a marker as an ``[N, 2]`` float64 array."""
    return np.array([[p.x, p.y] for p in marker.points], dtype=np.float64).reshape(-1, 2)


__all__ = [
    "CLOCK",
    "FLOAT64_ARRAY",
    "FRAME_ID",
    "KEYFRAME_STEPS",
    "LATCHED_TOPICS",
    "MARKER_ARRAY",
    "MARKER_NS_TERRAIN",
    "MARKER_NS_VOXELS",
    "NAMESPACE",
    "POINT_STAMPED",
    "SNAPSHOT_DIMS",
    "STRING",
    "TOPIC_TYPES",
    "array_cdr",
    "array_cdr_prefix",
    "array_from_msg",
    "array_msg",
    "centre_msg",
    "clock_msg",
    "deserialize",
    "header",
    "marker_points",
    "metadata_msg",
    "parse_voxel_sensor_topic",
    "sensor_labels",
    "sensors_msg",
    "serialize",
    "snapshot_msg",
    "stamp",
    "stamp_to_ns",
    "string_msg",
    "terrain_marker_msg",
    "time_ns",
    "topic",
    "typestore",
    "voxel_actuation_topic",
    "voxel_array_msg",
    "voxel_channels_topic",
    "voxel_markers_cdr",
    "voxel_markers_msg",
    "voxel_sensor_topic",
    "voxel_service",
]
