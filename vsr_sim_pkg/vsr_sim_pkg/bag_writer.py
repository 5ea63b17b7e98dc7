"""Writing rosbag2 bags of runs (MCAP + zstd): the one writer of every vsr bag.

It lives beside the simulator (not with the readers in ``vsr_evolution_pkg.analysis.bags``)
because the simulator node records bags itself (its ``record`` parameter) and ``vsr_sim_pkg``
must not depend on the evolution package. Layout: the topics of :mod:`vsr_sim_pkg.ros_messages`.

* :class:`BagWriter` streams messages into a :class:`~vsr_sim_pkg.rosbag2_mcap.Rosbag2Writer`
  (MCAP with every CRC, written in ``<bag>.partial`` and renamed to ``<bag>`` when whole); it is
  a context manager that *closes* the bag on every exit, ``KeyboardInterrupt`` / SIGTERM
  included: an interrupted run leaves a valid bag of the steps so far, marked
  ``vsr.complete: "false"``.
* ``BagWriter(path, hold=(signal.SIGINT, …))`` turns those signals into a ``KeyboardInterrupt``
  raised *between* two messages, never inside the MCAP writer or its close: a signal landing
  mid-record would leave a half-written record in front of the summary, i.e. a bag no reader can
  open. The CLI holds SIGINT and SIGTERM; the sim node holds SIGINT only (rclpy's own SIGINT
  handler passes it on to Python as a ``KeyboardInterrupt``, while its SIGTERM handler just shuts
  the context down, which is safe). Handlers belong to the main thread: elsewhere nothing is held.
* :class:`StepWriter` writes one robot's steps; :class:`BagRecorder` is a
  :class:`~vsr_sim_pkg.recording.Recorder` that also streams each step;
  :func:`write_recording` converts a finished :class:`~vsr_sim_pkg.recording.Recording`.

Run description: the rosbag2 v9 ``custom_data`` of ``metadata.yaml`` (string → string, keys
``vsr.*``; written at close) and, for bags whose metadata never got written (a crash) and for MCAP
tools, the same JSON once on ``/vsr/metadata`` at t = 0.
"""

from __future__ import annotations

import json
import os
import signal
import tempfile
import threading
from collections.abc import Sequence
from contextlib import suppress
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.files import TMP_MARK
from vsr_sim_pkg.morphology import Morphology
from vsr_sim_pkg.recording import Recorder, Recording
from vsr_sim_pkg.rosbag2_mcap import PARTIAL_SUFFIX, Rosbag2Writer, TopicQos
from vsr_sim_pkg.sensors import SensorLayout, parse_sensor_config
from vsr_sim_pkg.terrain import Terrain
from vsr_sim_pkg.world import control_step

#: 2: the vsr_interfaces types (RobotState on /vsr/state, VoxelSensors); 1: Float64MultiArray.
BAG_FORMAT = "2"
#: Prefix of the custom_data keys this module writes.
CUSTOM_PREFIX = "vsr."


def check_record_path(path: str | Path, *, file: bool = False) -> Path:
    """``path`` if a new bag can be written there, else a one-line :class:`VsrInputError`: it
    (or its ``.partial``) exists, its name is too long, or no directory on the way is writable.
    Checked before a run starts, so a recording never fails after the work.

    ``file``: a Recording file (``.npz``) instead, written atomically beside its name (its
    temporary name ends in :data:`~vsr_sim_pkg.files.TMP_MARK` + suffix, and its folder is not
    made for it): it exists, its name is too long, or its folder is missing or not writable."""
    p = Path(path)
    existing = p.absolute().parent
    if file:
        kind, extra, taken = "a recording file's", len(TMP_MARK), (p,)
        if not existing.is_dir():
            raise VsrInputError(
                f"cannot record to {str(p)!r}: its folder {str(existing)!r} does not exist (a "
                "recording file's folder is not made for it)"
            )
    else:
        kind, extra = "a bag's", len(PARTIAL_SUFFIX)
        taken = (p, p.with_name(p.name + PARTIAL_SUFFIX))
        while not existing.exists():
            existing = existing.parent
    try:
        name_max = os.pathconf(existing, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    if len(os.fsencode(p.name)) + extra > name_max:
        raise VsrInputError(
            f"cannot record to {str(p)!r}: the name is {len(os.fsencode(p.name))} bytes long; "
            f"this file system allows {name_max - extra} for {kind} name"
        )
    for q in taken:
        if q.exists():
            what = "a recording is a new file" if file else "a bag is a new directory"
            raise VsrInputError(
                f"cannot record to {str(p)!r}: {str(q)!r} exists already ({what}; remove it or "
                "choose another path)"
            )
    try:  # a real probe: permissions alone do not tell (root, read-only mounts, /proc)
        os.rmdir(tempfile.mkdtemp(prefix=".vsr-probe-", dir=existing))
    except OSError as exc:
        raise VsrInputError(
            f"cannot record to {str(p)!r}: cannot create a "
            f"{'file' if file else 'directory'} in {str(existing)!r} ({exc.strerror or exc})"
        ) from None
    return p


class BagWriter:
    """A rosbag2 MCAP+zstd bag being written; use as a context manager (closes on any exit).

    ``write(topic_name, msg, t)`` adds a connection on first use of a topic, serialises the
    message and stores it with timestamp = sim time in ns.
    """

    def __init__(self, path: str | Path, *, hold: tuple[int, ...] = ()) -> None:
        self.path = Path(path)
        check_record_path(self.path)
        self._writer = Rosbag2Writer(self.path, rm.typestore(), library=f"vsr_sim_pkg {BAG_FORMAT}")
        self._connections: dict[str, int] = {}
        self._open = False
        self._writing = False
        self._pending: int | None = None  # a signal that arrived during a write
        self._hold = tuple(hold)
        self._previous_handlers: dict[int, Any] = {}
        self.messages = 0

    def open(self) -> BagWriter:
        """Create the bag's partial directory and its MCAP file (and hold the ``hold`` signals);
        an unwritable path is a one-line :class:`VsrInputError`."""
        try:
            self._writer.open()
        except OSError as exc:
            raise VsrInputError(
                f"cannot record to {str(self.path)!r}: {exc.strerror or exc}"
            ) from None
        self._open = True
        self._hold_signals()
        return self

    def write(self, topic_name: str, msg: Any, t: float) -> None:
        """Store ``msg`` on ``topic_name`` at sim time ``t``."""
        self.write_raw(topic_name, msg.__msgtype__, rm.serialize(msg), t)

    def write_raw(self, topic_name: str, msgtype: str, data: bytes, t: float,
                  qos: Sequence[TopicQos] | None = None) -> None:  # fmt: skip
        """Store already serialised CDR bytes (the live recorder's ``raw=True`` messages).

        ``qos``: what the topic's publishers offered, stored with the topic on its first message
        (default: what the simulator node offers on that topic, :func:`rm.topic_qos`).
        """
        self._writing = True
        try:
            conn = self._connections.get(topic_name)
            if conn is None:
                offered = rm.topic_qos(topic_name) if qos is None else list(qos)
                conn = self._writer.add_connection(topic_name, msgtype, offered)
                self._connections[topic_name] = conn
            self._writer.write(conn, rm.time_ns(t), data)
            self.messages += 1
        finally:
            self._writing = False
        self._raise_pending()

    def _raise_pending(self) -> None:
        """Raise the signal held back during a write, now that the bag is consistent again."""
        if self._pending is not None:
            signum, self._pending = self._pending, None
            raise KeyboardInterrupt(f"signal {signum}")

    def _hold_signals(self) -> None:
        """Install the handler that raises SIGINT/SIGTERM between writes (main thread only)."""
        if not self._hold or threading.current_thread() is not threading.main_thread():
            return

        def handler(signum: int, _frame: object) -> None:
            if self._writing:
                self._pending = signum
            else:
                raise KeyboardInterrupt(f"signal {signum}")

        for s in self._hold:
            self._previous_handlers[s] = signal.signal(s, handler)

    def _release_signals(self) -> None:
        for s, previous in self._previous_handlers.items():
            signal.signal(s, previous)
        self._previous_handlers.clear()

    def set_custom_data(self, data: dict[str, Any]) -> None:
        """Put ``data`` in metadata.yaml's custom_data (non-strings as JSON), keys ``vsr.*``."""
        for key, value in data.items():
            text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
            self._writer.custom_data[f"{CUSTOM_PREFIX}{key}"] = text

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml, move the bag to its path, give the signals
        back; idempotent."""
        if self._open:
            self._open = False
            self._writing = True  # a signal now waits until the summary is written
            try:
                self._writer.close()
            finally:
                self._writing = False
                self._release_signals()
            self._raise_pending()

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close cleanly whatever happened, so the steps so far stay readable."""
        if exc_type is not None:
            self._writer.custom_data[f"{CUSTOM_PREFIX}complete"] = "false"
        try:
            self.close()
        except Exception:
            with suppress(Exception):
                self._writer.abort()
            if exc_type is None:
                raise


def run_metadata(
    morphology: Morphology, sensors: SensorLayout, terrain: Terrain, extra: dict[str, Any]
) -> dict[str, Any]:
    """The run description stored in a bag (JSON-able): what :func:`read_bag` needs, and more."""
    return {
        "format": BAG_FORMAT,
        "morphology": morphology.to_grid_string(),
        "morphology_name": morphology.name,
        "sensors": sensors.name,
        "terrain": terrain.name,
        **extra,
    }


class StepWriter:
    """Writes one robot's steps to a :class:`BagWriter` in the ros_messages layout."""

    def __init__(self, bag: BagWriter, sensors: SensorLayout, terrain: Terrain,
                 metadata: dict[str, Any], *, marker_every: int = 1) -> None:  # fmt: skip
        self.bag = bag
        self.marker_every = max(1, int(marker_every))
        self.sensors = sensors
        self.terrain = terrain
        self.metadata = metadata
        self._voxels = [
            (rm.voxel_sensor_topic(x, y), rm.voxel_sensors_codec(x, y, sensors.voxel_labels(i)),
             slice(o, o + n))
            for i, ((x, y), o, n) in enumerate(
                zip(sensors.voxels, sensors.offsets, sensors.readings_per_voxel))
        ]  # fmt: skip
        self.steps = 0
        self._terrain = b""  # the terrain's MarkerArray, serialized at the first step
        bag.set_custom_data(metadata | {"complete": "false"})

    def step(self, t: float, centre: np.ndarray, corners: np.ndarray, area_ratio: np.ndarray,
             touch: np.ndarray, readings: np.ndarray, actuation: np.ndarray) -> None:  # fmt: skip
        """Write every topic of one step (the description and the terrain before the first).

        The messages' ``step`` is the control step of ``t`` (:func:`control_step`), from which a
        reader gets ``t`` back exactly.
        """
        bag = self.bag
        k = control_step(t)
        if self.steps == 0:
            bag.write(rm.topic("metadata"), rm.metadata_msg(self.metadata), t)
            self._terrain = rm.serialize(rm.terrain_marker_msg(t, self.terrain.points))
            bag.write_raw(rm.topic("markers"), rm.MARKER_ARRAY, self._terrain, t)
        if self.steps == 0 or k % rm.KEYFRAME_STEPS == 0:  # a keyframe: the terrain again
            bag.write_raw(rm.topic("terrain"), rm.MARKER_ARRAY, self._terrain, t)
        bag.write(rm.topic("clock"), rm.clock_msg(t), t)
        bag.write(rm.topic("centre"), rm.centre_msg(t, centre), t)
        state = rm.state_cdr(t, k, centre, corners, area_ratio, touch, actuation)
        bag.write_raw(rm.topic("state"), rm.ROBOT_STATE, state, t)
        readings = np.asarray(readings, dtype=np.float64)
        for name, codec, sl in self._voxels:
            bag.write_raw(name, rm.VOXEL_SENSORS, codec.encode(t, k, readings[sl]), t)
        if self.steps % self.marker_every == 0:
            bag.write_raw(rm.topic("markers"), rm.MARKER_ARRAY,
                          rm.voxel_markers_cdr(t, corners, area_ratio), t)  # fmt: skip
        self.steps += 1
        bag.set_custom_data({"steps": str(self.steps)})

    def event(self, t: float, name: str) -> None:
        """A moment of the episode (e.g. ``pruning``) on ``/vsr/events``."""
        self.bag.write(rm.topic("events"), rm.string_msg(name), t)

    def finish(self, recording_metadata: dict[str, Any] | None = None) -> None:
        """Mark the bag complete and store the Recording's metadata (e.g. the run summary)."""
        self.bag.set_custom_data(
            {"complete": "true", "recording_metadata": recording_metadata or {}}
        )


class BagRecorder(Recorder):
    """A :class:`Recorder` that also streams every captured step and event into a bag."""

    def __init__(self, world: Any, writer: StepWriter, robot: int = 0) -> None:
        super().__init__(world, robot)
        self.writer = writer

    def capture(self, readings: np.ndarray) -> None:
        """Record the step in memory (for the summary/return value) and in the bag."""
        super().capture(readings)
        r = self._rows
        self.writer.step(float(r["t"][-1]), r["centre"][-1], r["corners"][-1], r["area"][-1],
                         r["touch"][-1], r["readings"][-1], r["actuation"][-1])  # fmt: skip

    def event(self, name: str) -> None:
        super().event(name)
        self.writer.event(*self.events[-1])


def write_recording(rec: Recording, path: str | Path, extra: dict[str, Any] | None = None) -> Path:
    """Write a finished :class:`Recording` as a bag at ``path`` (e.g. to convert a ``.npz``)."""
    sensors = parse_sensor_config(rec.sensor_config, rec.morphology)
    meta = run_metadata(rec.morphology, sensors, rec.terrain, extra or {})
    events = sorted(rec.events)
    with BagWriter(path) as bag:
        writer = StepWriter(bag, sensors, rec.terrain, meta)
        for k in range(rec.n_steps):
            t = float(rec.t[k])
            writer.step(t, rec.centre[k], rec.corners[k], rec.area_ratio[k], rec.touch[k],
                        rec.readings[k], rec.actuation[k])  # fmt: skip
            while events and events[0][0] <= t:
                writer.event(*events.pop(0))
        for event in events:
            writer.event(*event)
        writer.finish(rec.metadata)
    return Path(path)
