"""rosbag2 bags of runs: reading back into a Recording, summarising (writing: bag_writer).

A bag is a rosbag2 directory (``metadata.yaml`` + ``<name>.mcap``, docs/ros2-wheels.md "Bags")
holding the topics of :mod:`vsr_sim_pkg.ros_messages`, written by :mod:`vsr_sim_pkg.bag_writer`
(MCAP storage, zstd chunk compression: ~4× smaller than the raw CDR of these float64 messages) from
in-process runs, from the simulator node, or by ``vsr bag record`` from the live graph. Why bags
rather than only ``.npz``: any ROS 2 tool (Foxglove, ``ros2 bag``, ``mcap`` + ``mcap-ros2-support``)
can open them, and the same layout comes from in-process runs and from the live graph.

* :func:`read_bag` rebuilds the :class:`~vsr_sim_pkg.recording.Recording` exactly (float64 values
  travel in the messages, and each message's control ``step`` gives back the simulator's float
  sim time), so analysis and rendering read bags and ``.npz`` alike; ``salvage=True`` recovers
  the complete chunks of a truncated MCAP. Bags of format 1 (``Float64MultiArray`` topics with
  the time in ``data[0]``, before ``vsr_interfaces``) read the same.
* :func:`bag_info` is ``vsr bag info``.
* The writer's names (:class:`BagWriter`, :class:`StepWriter`, :class:`BagRecorder`,
  :func:`run_metadata`, :func:`write_recording`) are re-exported here, so callers that read and
  write bags need one import.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator
from contextlib import suppress
from pathlib import Path
from typing import Any

import numpy as np

from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.bag_writer import (
    BAG_FORMAT,
    CUSTOM_PREFIX,
    BagRecorder,
    BagWriter,
    StepWriter,
    run_metadata,
    write_recording,
)
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.limits import format_size
from vsr_sim_pkg.morphology import Morphology, parse_morphology
from vsr_sim_pkg.recording import Recording
from vsr_sim_pkg.rosbag2_mcap import (
    PARTIAL_SUFFIX,
    Integrity,
    TopicQos,
    check_mcap,
    salvage_mcap,
)
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import Terrain, build_terrain
from vsr_sim_pkg.world import step_time

__all__ = [
    "BAG_FORMAT",
    "CUSTOM_PREFIX",
    "BagRecorder",
    "BagWriter",
    "StepWriter",
    "bag_info",
    "bag_messages",
    "bag_topic_qos",
    "is_npz",
    "load_source",
    "read_bag",
    "run_metadata",
    "write_recording",
]


def is_npz(path: str | Path) -> bool:
    """Whether ``path`` names a ``.npz`` Recording file (anything else is a bag directory)."""
    return Path(path).suffix.lower() == ".npz"


# ------------------------------------------------------------------------------------------------
# Reading


def _mcap_files(path: Path) -> list[Path]:
    return sorted(path.glob("*.mcap")) if path.is_dir() else [path]


def _bag_dir(path: str | Path) -> Path:
    """The bag directory named by ``path`` (the directory or its ``.mcap`` file)."""
    p = Path(path)
    if not p.exists():
        partial = p.with_name(p.name + PARTIAL_SUFFIX)
        if partial.is_dir():
            raise VsrInputError(
                f"bag {str(p)!r} was never closed (its run was killed); what it recorded is in "
                f"{str(partial)!r}, which `vsr render` and `vsr analyze` salvage"
            )
        raise FileNotFoundError(2, "No such file or directory", str(p))
    if p.is_file() and p.suffix == ".mcap" and (p.parent / "metadata.yaml").exists():
        return p.parent
    return p


def _damaged(path: Path, exc: BaseException) -> VsrInputError:
    files = [f for f in _mcap_files(path) if f.exists()]
    where = str(files[0]) if files else str(path)
    detail = " ".join(str(exc).split()) or type(exc).__name__
    return VsrInputError(f"cannot read bag {where!r}: damaged or not a rosbag2 MCAP bag ({detail})")


def _custom_data(stored: dict[str, Any]) -> dict[str, str]:
    """The rosbag2 ``custom_data`` of a bag's :func:`_bagfile_information` (empty when there is
    none, or when it is not the mapping rosbag2 writes: a damaged metadata.yaml loses only this)."""
    custom = stored.get("custom_data")
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def _chunk_compression(files: list[Path]) -> str:
    """Compression of the MCAP chunks (rosbag2 ``STORAGE`` mode leaves metadata.yaml's empty)."""
    from mcap.reader import make_reader
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    kinds: set[str] = set()
    for file in files:
        with suppress(Exception), file.open("rb") as f:
            summary = make_reader(f).get_summary()
            if summary is not None:
                kinds |= {c.compression or "none" for c in summary.chunk_indexes}
                continue
        with suppress(Exception), file.open("rb") as f:  # no summary (cut short): the chunks
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    kinds.add(record.compression or "none")
    return ",".join(sorted(kinds)) or "none"


def _integrity(path: Path) -> list[Integrity]:
    """The CRC check of every MCAP file of a bag (a sqlite3 bag has none to check)."""
    return [check_mcap(f) for f in _mcap_files(path) if f.suffix == ".mcap" and f.is_file()]


def _crc_damage(checks: list[Integrity]) -> VsrInputError | None:
    """One line naming each damaged file and where it is damaged, or None when all are intact."""
    bad = [f"{str(c.file)!r}: {c.describe()}" for c in checks if not c.ok]
    return VsrInputError(f"damaged bag {'; '.join(bad)}") if bad else None


def _messages_anyreader(path: Path) -> tuple[list[tuple[str, str, int, bytes]], dict[str, str]]:
    """All (topic, msgtype, timestamp, raw) of a bag in time order, and its custom_data."""
    from rosbags.highlevel import AnyReader

    out = []
    with AnyReader([path], default_typestore=rm.typestore()) as reader:
        custom = _custom_data(_bagfile_information(path))
        for conn, ts, raw in reader.messages():
            out.append((conn.topic, conn.msgtype, int(ts), bytes(raw)))
    return out, custom


Messages = list[tuple[str, str, int, bytes]]


def _messages(path: Path, salvage: bool) -> tuple[Messages, dict[str, str], VsrInputError | None]:
    """A bag's messages and custom_data after checking every CRC, and the damage found.

    An intact bag is read by rosbags; a damaged one raises, or with ``salvage`` gives the
    messages of its undamaged MCAP chunks (and the damage, for the caller's warning).
    """
    damage = _crc_damage(_integrity(path))
    if damage is None:
        try:
            return (*_messages_anyreader(path), None)
        except Exception as exc:  # e.g. no or a damaged metadata.yaml, an unknown storage
            damage = _damaged(path, exc)
    if not salvage:
        raise damage
    messages: list[tuple[str, str, int, bytes]] = []
    for file in _mcap_files(path):
        if file.suffix == ".mcap" and file.is_file():
            messages += salvage_mcap(file)[0]
    messages.sort(key=lambda m: m[2])
    return messages, _custom_data(_bagfile_information(path)), damage


def bag_topic_qos(path: str | Path) -> dict[str, list[TopicQos]]:
    """The QoS each topic's publishers offered, as recorded in the bag (empty lists for bags
    written before the QoS was stored)."""
    from rosbags.highlevel import AnyReader

    p = _bag_dir(path)
    out: dict[str, list[TopicQos]] = {}
    try:
        with AnyReader([p], default_typestore=rm.typestore()) as reader:
            for conn in reader.connections:
                profiles = getattr(conn.ext, "offered_qos_profiles", None) or []
                out.setdefault(conn.topic, []).extend(TopicQos.from_rosbag2(q) for q in profiles)
    except Exception as exc:
        raise _damaged(p, exc) from exc
    return out


def bag_messages(path: str | Path) -> list[tuple[str, str, int, bytes]]:
    """Every message of a bag as (topic, type, log time ns, raw CDR), in time order (what
    ``vsr bag play`` publishes); a damaged bag is a one-line :class:`VsrInputError`."""
    return _messages(_bag_dir(path), salvage=False)[0]


def read_bag(path: str | Path, *, salvage: bool = False) -> Recording:
    """The :class:`Recording` stored in a bag directory (or its ``.mcap``), rebuilt exactly.

    Steps are the ``/vsr/state`` messages (format 1: ``/vsr/snapshot``); a step missing any
    per-step topic (the cut-off tail of an interrupted recording) is dropped. Every CRC of the
    bag is checked first: a damaged bag raises a one-line :class:`VsrInputError` naming the file
    and the damaged chunks, unless ``salvage`` is set: then the messages of its undamaged MCAP
    chunks are used (with a warning on stderr) when there are any.
    """
    p = _bag_dir(path)
    messages, custom, damage = _messages(p, salvage)
    try:
        rec = _recording_from_messages(messages, custom)
    except Exception as exc:  # any decode error of a message or of the run description
        if damage is not None:
            raise damage from exc
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise VsrInputError(f"{str(p)!r} is not a complete vsr bag: {detail}") from exc
    if damage is not None:
        print(f"vsr: warning: {damage}; using its {rec.n_steps} readable steps", file=sys.stderr)
    return rec


def _stamped_time(msg: Any) -> float:
    """The exact sim time of a ``vsr_interfaces`` message (its step, checked by its stamp)."""
    return step_time(int(msg.step), rm.stamp_to_ns(msg.header.stamp))


def _recording_from_messages(
    messages: list[tuple[str, str, int, bytes]], custom: dict[str, str]
) -> Recording:
    meta: dict[str, Any] = {}
    # A live recording (vsr bag record) holds the controllers' commands on the actuation topics,
    # stamped with the state they answer: they act during the *next* step (live_recorder.py).
    # Format 2 has the applied actuation in /vsr/state; format-1 bags are rebuilt from those.
    live = custom.get(f"{CUSTOM_PREFIX}source") == "live"
    per_step: dict[str, dict[float, np.ndarray]] = {
        k: {} for k in ("snapshot", "area_ratio", "touch", "actuation")
    }
    commands: dict[float, np.ndarray] = {}
    voxel_commands: dict[tuple[int, int], dict[float, float]] = {}
    centres: dict[int, np.ndarray] = {}
    sensors_by_pos: dict[tuple[int, int], dict[float, np.ndarray]] = {}
    terrain_points: np.ndarray | None = None
    raw_events: list[tuple[int, str]] = []
    format1_topics = {rm.topic(k): k for k in ("snapshot", "area_ratio", "touch", "actuation")}
    for name, msgtype, ts, raw in messages:
        if msgtype == rm.ROBOT_STATE and name == rm.topic("state"):
            msg = rm.deserialize(raw, msgtype)
            t, state = _stamped_time(msg), rm.state_from_msg(msg)
            per_step["snapshot"][t] = state["corners"]
            per_step["area_ratio"][t] = state["area_ratio"]
            per_step["touch"][t] = state["touch"]
            per_step["actuation"][t] = state["actuation"]
        elif msgtype == rm.ACTUATION:
            pass  # a live bag's commands: the applied actuation is in /vsr/state
        elif name in format1_topics and not (live and format1_topics[name] == "actuation"):
            t, values = rm.array_from_msg(rm.deserialize(raw, msgtype))
            per_step[format1_topics[name]][t] = values
        elif live and name == rm.topic("actuation"):
            t, values = rm.array_from_msg(rm.deserialize(raw, msgtype))
            commands[t] = values
        elif live and (pos := _voxel_actuation_topic(name)) is not None:
            t, values = rm.array_from_msg(rm.deserialize(raw, msgtype))
            voxel_commands.setdefault(pos, {})[t] = float(values.reshape(-1)[0])
        elif name == rm.topic("centre"):
            msg = rm.deserialize(raw, msgtype)
            centres[rm.stamp_to_ns(msg.header.stamp)] = np.array([msg.point.x, msg.point.y])
        elif (pos := rm.parse_voxel_sensor_topic(name)) is not None:
            msg = rm.deserialize(raw, msgtype)
            if msgtype == rm.VOXEL_SENSORS:
                t, values = _stamped_time(msg), np.asarray(msg.values, dtype=np.float64)
            else:
                t, values = rm.array_from_msg(msg)
            sensors_by_pos.setdefault(pos, {})[t] = values
        elif name == rm.topic("metadata") and not meta:
            meta = json.loads(rm.deserialize(raw, msgtype).data)
        elif name == rm.topic("events"):
            raw_events.append((ts, str(rm.deserialize(raw, msgtype).data)))
        elif name in (rm.topic("terrain"), rm.topic("markers")) and terrain_points is None:
            for marker in rm.deserialize(raw, msgtype).markers:
                if marker.ns == rm.MARKER_NS_TERRAIN:
                    terrain_points = rm.marker_points(marker)
    applied = not live or bool(per_step["actuation"])  # else: format-1 live, from commands
    if not meta:
        meta = {k[len(CUSTOM_PREFIX):]: v for k, v in custom.items()
                if k.startswith(CUSTOM_PREFIX)}  # fmt: skip
    if "morphology" not in meta:
        raise KeyError("no run description (/vsr/metadata or custom_data vsr.morphology)")
    morphology = Morphology(meta.get("morphology_name", meta["morphology"]),
                            parse_morphology(meta["morphology"]).grid)  # fmt: skip
    sensors = parse_sensor_config(meta["sensors"], morphology)
    if terrain_points is None:
        terrain = build_terrain(meta["terrain"])
    else:
        terrain = Terrain(meta["terrain"], terrain_points)
    sensor_steps = [sensors_by_pos.get(pos, {}) for pos in sensors.voxels]
    # A live graph sends no readings before the first controlled step: there they are NaN.
    needed = [k for k in per_step if k != "actuation" or applied]
    times = [
        t
        for t in sorted(per_step["snapshot"])
        if all(t in per_step[k] for k in needed)
        and rm.time_ns(t) in centres
        and (
            live or all(t in s or n == 0 for s, n in zip(sensor_steps, sensors.readings_per_voxel))
        )
    ]
    if not times:
        raise ValueError("it holds no complete step")
    n_v = morphology.n_voxels
    readings = np.array([
        np.concatenate([s.get(t, np.full(n, np.nan)) if n else np.zeros(0) for s, n in
                        zip(sensor_steps, sensors.readings_per_voxel)] or [np.zeros(0)])
        for t in times
    ]).reshape(len(times), sensors.n_readings)  # fmt: skip
    by_ns = {rm.time_ns(t): t for t in times}
    events = [(by_ns.get(ts, ts / 1e9), name) for ts, name in raw_events]
    rec_meta = custom.get(f"{CUSTOM_PREFIX}recording_metadata")
    return Recording(
        morphology=morphology,
        terrain=terrain,
        sensor_config=sensors.name,
        t=np.array(times, dtype=np.float64),
        centre=np.array([centres[rm.time_ns(t)] for t in times]),
        corners=np.array([per_step["snapshot"][t] for t in times]).reshape(len(times), n_v, 4, 2),
        area_ratio=np.array([per_step["area_ratio"][t] for t in times]).reshape(len(times), n_v),
        touch=np.array([per_step["touch"][t] for t in times]).reshape(len(times), n_v),
        readings=readings,
        actuation=(
            np.array([per_step["actuation"][t] for t in times]).reshape(len(times), n_v)
            if applied
            else _applied_commands(times, commands, voxel_commands, sensors.voxels)
        ),
        events=events,
        metadata=json.loads(rec_meta) if rec_meta else {},
    )


def _voxel_actuation_topic(name: str) -> tuple[int, int] | None:
    """Grid position of a per-voxel command topic ``/vsr/voxel_X_Y/actuation``, else None."""
    if not name.endswith("/actuation"):
        return None
    return rm.parse_voxel_sensor_topic(name[: -len("/actuation")] + "/sensors")


def _applied_commands(
    times: list[float],
    commands: dict[float, np.ndarray],
    voxel_commands: dict[tuple[int, int], dict[float, float]],
    voxels: list[tuple[int, int]],
) -> np.ndarray:
    """Live bags: the actuation applied during the step ending at ``times[k]`` is the command
    answering the state of ``times[k - 1]`` (0 for the first step and where none was heard)."""
    out = np.zeros((len(times), len(voxels)))
    for k in range(1, len(times)):
        prev = times[k - 1]
        if prev in commands:
            out[k] = commands[prev]
        for i, pos in enumerate(voxels):
            value = voxel_commands.get(pos, {}).get(prev)
            if value is not None:
                out[k, i] = value
    return out


def _typed_custom(custom: dict[str, str], known: dict[str, Any]) -> dict[str, Any]:
    """The ``vsr.*`` custom_data with this module's own keys typed back (the rest as strings).

    custom_data is string → string; the typed copy of the run description is ``/vsr/metadata``
    (``known``), so only what is not there, or only known at close, is taken from here.
    """
    out: dict[str, Any] = {}
    for key, value in custom.items():
        if not key.startswith(CUSTOM_PREFIX):
            continue
        k = key[len(CUSTOM_PREFIX) :]
        if k == "complete":
            out[k] = value == "true"
        elif k == "steps" and value.isdigit():
            out[k] = int(value)
        elif k == "recording_metadata":
            with suppress(json.JSONDecodeError):
                out[k] = json.loads(value)
        elif k not in known:
            out[k] = value
    return out


def load_source(path: str | Path, *, salvage: bool = False) -> Recording:
    """A Recording from a ``.npz`` file or a bag directory (what ``vsr render`` reads)."""
    return Recording.load(path) if is_npz(path) else read_bag(path, salvage=salvage)


def bag_info(path: str | Path) -> dict[str, Any]:
    """``vsr bag info``: topics (type, count), totals, time span, storage, size, run metadata,
    and ``integrity``: ``"intact"`` or where the CRC check found damage. A bag whose chunks are
    damaged reads from its summary; one without a readable summary (cut short: a copy that
    stopped, a full disk) from the messages of its undamaged chunks, as ``vsr render`` and
    ``vsr analyze`` salvage them; a bag with neither raises."""
    p = _bag_dir(path)
    damage = _crc_damage(_integrity(p))
    stored = _bagfile_information(p)
    messages = custom = None
    try:
        counts, types, formats, start, end, meta_raw = _summary(p)
    except Exception as exc:
        cause = damage or _damaged(p, exc)
        messages, custom, salvaged = _messages(p, salvage=True)
        if not messages:
            raise cause from exc
        if damage is None:  # the MCAP is whole: what rosbags refused is the rest of the bag
            detail = " ".join(str(exc).split()) or type(exc).__name__
            salvaged = VsrInputError(f"damaged bag {str(p)!r}: {detail} (its MCAP files pass "
                                     "their CRC checks; read without metadata.yaml)")  # fmt: skip
        damage = salvaged or cause
        counts, types, formats = {}, {}, {}
        for topic, msgtype, _, _ in messages:
            counts[topic] = counts.get(topic, 0) + 1
            types[topic] = msgtype
            formats[topic] = "cdr"
        start, end = messages[0][2], messages[-1][2]
        meta_raw = next((rm.deserialize(raw, msgtype).data for topic, msgtype, _, raw in messages
                         if topic == rm.topic("metadata")), None)  # fmt: skip
    try:
        metadata: dict[str, Any] = json.loads(meta_raw) if meta_raw else {}
    except json.JSONDecodeError as exc:
        raise (damage or _damaged(p, exc)) from exc
    metadata |= _typed_custom(_custom_data(stored), metadata)
    files = _bag_files(p, stored)
    storage = str(stored.get("storage_identifier") or "")
    if not storage:
        storage = "mcap" if files and all(f.suffix == ".mcap" for f in files) else "sqlite3"
    mcaps = [f for f in files if f.suffix == ".mcap"]
    readable = None  # a damaged bag's steps that vsr render/analyze can still read
    if damage is not None:
        if messages is None:
            messages, custom, _ = _messages(p, salvage=True)
        try:
            readable = _recording_from_messages(messages, custom).n_steps
        except Exception:  # nothing of the run can be rebuilt from what is left
            readable = 0
    return {
        "path": str(p),
        "files": [str(f) for f in files],
        "size_bytes": sum(f.stat().st_size for f in files),
        "storage": storage,
        "ros_distro": str(stored.get("ros_distro") or ""),
        "compression": _chunk_compression(mcaps) if mcaps else "none",
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) / 1e9 if end >= start else 0.0,
        "message_count": sum(counts.values()),
        "topics": [
            {
                "name": n,
                "type": types[n],
                "count": counts[n],
                "serialization_format": formats.get(n, "cdr"),
            }
            for n in sorted(counts)
        ],
        "metadata": metadata,
        "integrity": "intact" if damage is None else str(damage),
        "readable_steps": readable,
    }


def _summary(p: Path) -> tuple[dict[str, int], dict[str, str], dict[str, str], int, int, Any]:
    """Per topic the message count, type and serialization format, the time span and the raw
    run metadata, from a bag's summary (rosbags)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([p], default_typestore=rm.typestore()) as reader:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        formats: dict[str, str] = {}
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + int(conn.msgcount)
            types[conn.topic] = conn.msgtype
            formats[conn.topic] = getattr(conn.ext, "serialization_format", "cdr")
        meta_raw = None
        meta_conns = [c for c in reader.connections if c.topic == rm.topic("metadata")]
        # (an empty connection list would mean *every* connection to AnyReader.messages)
        for conn, _, raw in reader.messages(meta_conns) if meta_conns else ():
            meta_raw = rm.deserialize(raw, conn.msgtype).data
            break
        return counts, types, formats, int(reader.start_time), int(reader.end_time), meta_raw


def _bagfile_information(path: Path) -> dict[str, Any]:
    """metadata.yaml's ``rosbag2_bagfile_information`` (empty when it is missing or damaged)."""
    import yaml

    meta = path / "metadata.yaml"
    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8")) if meta.is_file() else {}
        out = info.get("rosbag2_bagfile_information") or {}
        return out if isinstance(out, dict) else {}
    except (yaml.YAMLError, UnicodeDecodeError, AttributeError, OSError):
        return {}


def _bag_files(path: Path, stored: dict[str, Any]) -> list[Path]:
    """The storage files of a bag: metadata.yaml's ``relative_file_paths`` where they exist, else
    the MCAP or sqlite3 files in the directory (a bag converted by ``rosbags-convert`` holds
    ``.db3``)."""
    if not path.is_dir():
        return [path]
    listed = [path / str(name) for name in stored.get("relative_file_paths") or []]
    if listed and all(f.is_file() for f in listed):
        return listed
    return sorted([*path.glob("*.mcap"), *path.glob("*.db3")])


def ros2_bag_info_lines(info: dict[str, Any]) -> Iterator[str]:
    """The lines ``ros2 bag info`` prints for a bag, from a :func:`bag_info` result."""
    import datetime

    def when(ns: int) -> str:
        stamp = datetime.datetime.fromtimestamp(ns // 10**9, datetime.UTC)
        return f"{stamp:%b} {stamp.day:2d} {stamp:%Y %H:%M:%S}.{ns % 10**9:09d} ({ns / 1e9:.9f})"

    files = ", ".join(Path(f).name for f in info["files"])
    yield f"{'Files:':<19}{files}"
    yield f"{'Bag size:':<19}{format_size(info['size_bytes'])}"
    yield f"{'Storage id:':<19}{info['storage']}"
    yield f"{'ROS Distro:':<19}{info['ros_distro'] or 'unknown'}"
    yield f"{'Duration:':<19}{info['duration_s']:.9f}s"
    yield f"{'Start:':<19}{when(info['start_ns'])}"
    yield f"{'End:':<19}{when(info['end_ns'])}"
    yield f"{'Messages:':<19}{info['message_count']}"
    for i, t in enumerate(info["topics"]):
        head = "Topic information: " if i == 0 else " " * 19
        yield (f"{head}Topic: {t['name']} | Type: {t['type']} | Count: {t['count']} | "
               f"Serialization Format: {t['serialization_format']}")  # fmt: skip
    if not info["topics"]:
        yield "Topic information: "
    yield f"{'Service:':<19}0"
    yield "Service information: "
