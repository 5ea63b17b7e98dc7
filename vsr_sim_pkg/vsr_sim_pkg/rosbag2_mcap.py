"""rosbag2 bags on MCAP as Jazzy's rosbag2 writes them, every checksum included, and their check.

Why not rosbags' writer: it stores every MCAP CRC as 0 (so a flipped bit in a bag went unnoticed
by every reader), every message's sequence as 0, no offered QoS, and ``ros_distro: rosbags``.
Here the MCAP file is written by the ``mcap`` library (the format's reference Python writer) with
chunk, data-section and summary CRCs; the rosbag2 parts (``metadata.yaml``, the ``rosbag2``
metadata record, the ``offered_qos_profiles`` and ``topic_type_hash`` of each channel, the
``ros2msg`` schemas) are written as rosbag2 on Jazzy writes them, so rosbags, ``mcap`` +
``mcap-ros2-support`` and ``pymcap-cli doctor`` read the bags as their own.

* :class:`Rosbag2Writer` writes one bag directory *atomically*: everything goes into
  ``<bag>.partial/`` and the directory is renamed to ``<bag>`` once the MCAP summary and
  ``metadata.yaml`` are on disk. A bag path therefore always names a whole bag; a run killed
  hard (SIGKILL, power) leaves ``<bag>.partial`` with the complete chunks so far, which the
  readers salvage.
* :func:`check_mcap` verifies an MCAP file's every CRC and says *where* it is damaged;
  :func:`salvage_mcap` returns the messages of its undamaged chunks.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any

#: What ``metadata.yaml`` says wrote the bag (rosbag2 writes its distro there).
ROS_DISTRO = "jazzy"
#: rosbag2's bag format version of Jazzy.
BAG_VERSION = 9
#: Suffix of the directory a bag is written into before it is complete.
PARTIAL_SUFFIX = ".partial"
#: rmw's "infinite" duration as rosbag2 stores it in QoS profiles.
INFINITE = {"sec": 9223372036, "nsec": 854775807}
#: Uncompressed bytes per MCAP chunk (rosbag2's default for MCAP).
CHUNK_SIZE = 1 << 20
#: A chunk claiming more uncompressed bytes than this is damaged (ours hold about CHUNK_SIZE).
MAX_CHUNK_BYTES = 1 << 30

_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc
_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class TopicQos:
    """The QoS a topic's publisher offered, in the terms of rosbag2's ``offered_qos_profiles``."""

    reliability: str = "reliable"  # reliable | best_effort
    durability: str = "volatile"  # volatile | transient_local
    history: str = "keep_last"
    depth: int = 1000

    def to_rosbag2(self) -> dict[str, Any]:
        """One entry of metadata.yaml's ``offered_qos_profiles`` (bag version 9)."""
        return {
            "history": self.history,
            "depth": int(self.depth),
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": dict(INFINITE),
            "lifespan": dict(INFINITE),
            "liveliness": "automatic",
            "liveliness_lease_duration": dict(INFINITE),
            "avoid_ros_namespace_conventions": False,
        }

    @classmethod
    def from_rosbag2(cls, entry: Any) -> TopicQos:
        """Back from one ``offered_qos_profiles`` entry (a rosbags ``Qos`` or its YAML dict)."""
        if isinstance(entry, dict):
            get = entry.get
        else:

            def get(name: str, default: Any = None) -> Any:
                value = getattr(entry, name, default)
                return getattr(value, "name", value)

        return cls(
            reliability=str(get("reliability", "reliable")).lower(),
            durability=str(get("durability", "volatile")).lower(),
            history=str(get("history", "keep_last")).lower(),
            depth=int(get("depth", 0) or 0),
        )

    @property
    def latched(self) -> bool:
        """Whether a late subscriber still gets the last messages (transient local)."""
        return self.durability == "transient_local"


def _yaml(data: Any) -> str:
    import yaml

    stream = StringIO()
    yaml.safe_dump(data, stream, default_flow_style=False, sort_keys=False)
    return stream.getvalue()


@dataclass
class _Topic:
    channel_id: int
    topic: str
    msgtype: str
    digest: str
    qos: list[TopicQos]
    count: int = 0


class Rosbag2Writer:
    """A rosbag2 v9 MCAP bag being written (``open``, ``add_connection``, ``write``, ``close``).

    ``custom_data`` (string → string) goes into ``metadata.yaml`` at close.
    """

    def __init__(self, path: str | Path, typestore: Any, *, library: str = "vsr") -> None:
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self.file = self.partial / f"{self.path.name}.mcap"
        self.custom_data: dict[str, str] = {}
        self._typestore = typestore
        self._library = library
        self._schemas: dict[str, int] = {}
        self._topics: dict[int, _Topic] = {}
        self._stream: Any = None
        self._mcap: Any = None
        self._start = 2**63 - 1
        self._end = 0

    def open(self) -> None:
        """Create ``<bag>.partial/`` and start the MCAP file (refused if either path exists)."""
        from mcap.writer import CompressionType, IndexType, Writer

        for p in (self.path, self.partial):
            if p.exists():
                raise FileExistsError(17, "exists already", str(p))
        self.partial.mkdir(parents=True)
        self._stream = self.file.open("xb")
        # no attachment index: the library would point a summary offset at an empty group,
        # which `pymcap-cli doctor` reports as an error
        indexes = IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA
        self._mcap = Writer(
            self._stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD,
            index_types=indexes, enable_crcs=True, enable_data_crcs=True,
        )  # fmt: skip
        self._mcap.start(profile="ros2", library=self._library)

    def add_connection(self, topic: str, msgtype: str, qos: Sequence[TopicQos] = ()) -> int:
        """Register ``topic`` of ``msgtype`` (schema once per type); returns its channel id."""
        import yaml

        if msgtype not in self._schemas:
            msgdef, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
            self._schemas[msgtype] = self._mcap.register_schema(
                name=msgtype, encoding="ros2msg", data=msgdef.encode()
            )
        digest = self._typestore.hash_rihs01(msgtype)
        profiles = [q.to_rosbag2() for q in qos]
        metadata = {
            "offered_qos_profiles": yaml.safe_dump(profiles, sort_keys=False).strip()
            if profiles
            else "",
            "topic_type_hash": digest,
        }
        cid = self._mcap.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[msgtype],
            metadata=metadata,
        )  # fmt: skip
        self._topics[cid] = _Topic(cid, topic, msgtype, digest, list(qos))
        return cid

    def write(self, channel_id: int, timestamp: int, data: bytes | memoryview) -> None:
        """Store one message; its sequence is its number on the channel (1, 2, …)."""
        topic = self._topics[channel_id]
        topic.count += 1
        self._mcap.add_message(channel_id=channel_id, log_time=timestamp, data=bytes(data),
                               publish_time=timestamp, sequence=topic.count)  # fmt: skip
        self._start = min(self._start, timestamp)
        self._end = max(self._end, timestamp)

    def metadata(self) -> dict[str, Any]:
        """``rosbag2_bagfile_information`` of the bag as written so far."""
        count = sum(t.count for t in self._topics.values())
        start = self._start if count else 0
        duration = max(0, self._end - self._start) if count else 0
        return {
            "version": BAG_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.topic,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": [q.to_rosbag2() for q in t.qos],
                        "type_description_hash": t.digest,
                    },
                    "message_count": t.count,
                }
                for t in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file.name],
            "files": [
                {
                    "path": self.file.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": ROS_DISTRO,
        }

    def close(self) -> None:
        """Write the summary and metadata.yaml, sync, and rename ``<bag>.partial`` to ``<bag>``."""
        info = self.metadata()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _yaml(info).strip()})
        self._mcap.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        meta = self.partial / "metadata.yaml"
        meta.write_text(_yaml({"rosbag2_bagfile_information": info}), encoding="utf-8")
        os.replace(self.partial, self.path)
        _fsync_dir(self.path.parent)

    def abort(self) -> None:
        """Close the file without a summary; ``<bag>.partial`` stays for salvage."""
        if self._stream is not None and not self._stream.closed:
            self._stream.close()


def _fsync_dir(path: Path) -> None:
    """Make a rename inside ``path`` durable (where the OS allows a directory fsync)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# ------------------------------------------------------------------------------------------------
# Checking


@dataclass
class Integrity:
    """What :func:`check_mcap` found in one MCAP file: its chunks and every damage, located."""

    file: Path
    chunks: int = 0
    damaged_chunks: list[int] = field(default_factory=list)  # 1-based, in file order
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def describe(self) -> str:
        """One line: what is damaged where (``"intact"`` when nothing is)."""
        return "intact" if self.ok else "; ".join(self.problems)


def _chunk_ok(chunk: Any) -> str | None:
    """None when a chunk decompresses to its size and CRC, else what is wrong with it."""
    from mcap.stream_reader import get_chunk_data_stream

    if chunk.uncompressed_size > MAX_CHUNK_BYTES:  # a flipped size: do not allocate it
        return f"claims {chunk.uncompressed_size} bytes uncompressed"
    try:
        _, size = get_chunk_data_stream(chunk, validate_crc=True)
    except Exception as exc:  # CRC mismatch, or zstd refusing the flipped bytes
        return " ".join(str(exc).split()) or type(exc).__name__
    if size != chunk.uncompressed_size:
        return f"{size} bytes uncompressed, {chunk.uncompressed_size} expected"
    return None


def _records(file: Path, integrity: Integrity):
    """The top-level records of ``file`` (chunks whole) with their byte offsets; a record the
    stream cannot parse ends the walk with a problem noted in ``integrity``."""
    from mcap.stream_reader import StreamReader

    with file.open("rb") as f:
        reader = StreamReader(f, emit_chunks=True, validate_crcs=True,
                              record_size_limit=max(1, file.stat().st_size))  # fmt: skip
        records = reader.records
        while True:
            offset = f.tell()
            try:
                record = next(records)
            except StopIteration:
                return
            except Exception as exc:
                detail = " ".join(str(exc).split()) or type(exc).__name__
                if type(exc).__name__ == "CRCValidationError":
                    if not integrity.damaged_chunks:  # else: implied by the chunk's damage
                        integrity.problems.append(
                            "data section CRC mismatch (outside the chunks: an index or "
                            "metadata record)"
                        )
                elif type(exc).__name__ in ("EndOfFile", "InvalidMagic") or not detail:
                    integrity.problems.append(f"cut or unreadable from byte {offset} on")
                else:
                    integrity.problems.append(f"unreadable from byte {offset} on ({detail})")
                return
            yield offset, record


def _summary_problem(file: Path) -> str | None:
    """None when the footer's summary CRC matches the summary section, else why not."""
    data_len = file.stat().st_size
    if data_len < len(_MAGIC) * 2 + _FOOTER.size:
        return "too short for an MCAP file"
    with file.open("rb") as f:
        f.seek(data_len - len(_MAGIC) - _FOOTER.size)
        tail = f.read()
        opcode, length, start, _offsets, crc = _FOOTER.unpack(tail[: _FOOTER.size])
        if tail[_FOOTER.size :] != _MAGIC or opcode != 0x02 or length != 20:
            return "no footer (the file was cut, or its end is damaged)"
        footer_at = data_len - len(_MAGIC) - _FOOTER.size
        if crc == 0 or start == 0:
            return None
        if not 0 < start <= footer_at:
            return f"footer points at a summary outside the file (byte {start})"
        f.seek(start)
        summary = f.read(footer_at - start)
    if zlib.crc32(tail[: _FOOTER.size - 4], zlib.crc32(summary)) != crc:
        return f"summary CRC mismatch (bytes {start}–{footer_at})"
    return None


def check_mcap(file: str | Path) -> Integrity:
    """Verify every CRC of an MCAP file: each chunk's, the data section's and the summary's."""
    return _scan(Path(file), collect=False)[1]


def salvage_mcap(file: str | Path) -> tuple[list[tuple[str, str, int, bytes]], Integrity]:
    """(topic, msgtype, log time, CDR) of every message in the undamaged chunks of ``file``, in
    time order, and the file's :class:`Integrity` (what was left out and why)."""
    return _scan(Path(file), collect=True)


def _scan(path: Path, collect: bool) -> tuple[list[tuple[str, str, int, bytes]], Integrity]:
    """One pass over the file: every chunk decompressed and CRC-checked, the data section's and
    the summary's CRCs checked; with ``collect``, the messages of the undamaged chunks too."""
    from mcap.records import Channel, Chunk, Footer, Message, Schema
    from mcap.stream_reader import breakup_chunk

    integrity = Integrity(path)
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    out: list[tuple[str, str, int, bytes]] = []

    def take(record: Any) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
        elif isinstance(record, Message) and record.channel_id in channels:
            topic, msgtype = channels[record.channel_id]
            out.append((topic, msgtype, int(record.log_time), bytes(record.data)))

    def damaged(offset: int, problem: object) -> None:
        integrity.damaged_chunks.append(integrity.chunks)
        integrity.problems.append(f"chunk {integrity.chunks} (at byte {offset}): {problem}")

    walked_to_end = False
    for offset, record in _records(path, integrity):
        if isinstance(record, Chunk):
            integrity.chunks += 1
            problem = _chunk_ok(record)
            if problem is not None:
                damaged(offset, problem)
            elif collect:
                try:
                    inner = breakup_chunk(record)
                except Exception as exc:  # the CRC matched, yet the records do not parse
                    damaged(offset, exc)
                    continue
                for r in inner:
                    take(r)
        else:
            walked_to_end = walked_to_end or isinstance(record, Footer)
            if collect:
                take(record)
    if walked_to_end and (problem := _summary_problem(path)) is not None:
        integrity.problems.append(problem)
    out.sort(key=lambda m: m[2])
    return out, integrity
