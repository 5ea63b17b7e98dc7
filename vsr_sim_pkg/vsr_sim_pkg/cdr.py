"""Fast CDR for the lockstep messages: template bytes with the varying fields patched in.

A lockstep topic carries messages of one fixed shape: the same labels, grid position and array
sizes every step; only the stamp, the step and the values change. Serialising each message
through a generic serializer (rosbags or rclpy's Python message classes) costs more than the
rest of a control step, so :class:`TemplateCodec` serialises the message once with the generic
serializer (:mod:`vsr_sim_pkg.ros_messages`' typestore: the bytes are what rclpy would
publish), finds where each varying field lives, and from then on writes and reads those bytes
directly. A message that does not fit the template (another publisher's labels, frame or
sizes) goes through the generic deserializer and is checked field by field, so nothing is
accepted that the template would not describe.

Offsets are found by difference, not by arithmetic on CDR alignment rules: the message is
serialised with every varying field zero, then with one field set to a value whose every byte
is non-zero; the bytes that changed are that field. So this module holds no copy of the CDR
layout rules and cannot drift from the serializer.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The bytes every varying field holds while its offset is located (all non-zero).
_PROBE = 0x5A


@dataclass(frozen=True)
class Field:
    """A varying field: its name (dots for nested ones), element dtype, count (None: scalar)."""

    name: str
    dtype: str
    count: int | None = None

    @property
    def size(self) -> int:
        return np.dtype(self.dtype).itemsize * (1 if self.count is None else self.count)

    def zero(self) -> Any:
        if self.count is None:
            return np.zeros(1, self.dtype)[0].item()
        return np.zeros(self.count, self.dtype)

    def probe(self) -> Any:
        if np.dtype(self.dtype) == np.bool_:
            values = np.ones(1 if self.count is None else self.count, dtype=bool)
        else:
            raw = bytes([_PROBE]) * self.size
            values = np.frombuffer(raw, dtype=self.dtype).copy()
        return values[0].item() if self.count is None else values


class TemplateCodec:
    """Bytes of one shape of a message type, both ways.

    ``build(values)`` makes the typestore message for a dict of every field of ``fields`` (the
    header stamp as ``header.stamp.sec`` / ``header.stamp.nanosec``); ``serialize`` and
    ``deserialize`` are the generic CDR functions. ``encode(*values)`` and ``decode(raw)`` take
    and give the fields in ``fields`` order.
    """

    def __init__(self, build: Callable[[dict[str, Any]], Any], fields: Sequence[Field],
                 serialize: Callable[[Any], bytes],
                 deserialize: Callable[[bytes], Any]) -> None:  # fmt: skip
        self.fields = tuple(fields)
        self._build = build
        self._deserialize = deserialize
        zeros = {f.name: f.zero() for f in self.fields}
        self.template = serialize(build(zeros))
        offsets = []
        for f in self.fields:
            changed = serialize(build(zeros | {f.name: f.probe()}))
            offsets.append(self._locate(f, changed))
        self.offsets = tuple(offsets)
        spans = sorted(zip(self.offsets, (f.size for f in self.fields)))
        fixed, pos = [], 0
        for start, size in spans:
            if start > pos:
                fixed.append((pos, self.template[pos:start]))
            pos = start + size
        fixed.append((pos, self.template[pos:]))
        self._fixed = tuple((start, start + len(chunk), chunk) for start, chunk in fixed if chunk)
        # Encoding joins the fixed chunks and the packed fields in byte order (a third of the
        # cost of patching a copy of the template); scalars through struct (a numpy scalar
        # round trip costs a microsecond each).
        order = sorted(range(len(self.fields)), key=lambda i: self.offsets[i])
        chunks, pos = [], 0
        for i in order:
            chunks.append(self.template[pos : self.offsets[i]])
            pos = self.offsets[i] + self.fields[i].size
        self._chunks = tuple(chunks)
        self._tail = self.template[pos:]
        self._slots = tuple(
            (i, self.fields[i],
             struct.Struct("<" + np.dtype(self.fields[i].dtype).char)
             if self.fields[i].count is None else None)
            for i in order
        )  # fmt: skip
        self._plan = tuple(
            (f, start, struct.Struct("<" + np.dtype(f.dtype).char) if f.count is None else None)
            for f, start in zip(self.fields, self.offsets)
        )

    def _locate(self, field: Field, changed: bytes) -> int:
        base = self.template
        if len(changed) != len(base):
            raise RuntimeError(f"field {field.name!r} changes the message length")
        diff = np.flatnonzero(np.frombuffer(changed, np.uint8) != np.frombuffer(base, np.uint8))
        if diff.size != field.size or diff[-1] - diff[0] + 1 != field.size:
            raise RuntimeError(f"cannot locate field {field.name!r} in the CDR bytes")
        return int(diff[0])

    def encode(self, *values: Any) -> bytes:
        """The CDR bytes of the message with these field values (``fields`` order)."""
        parts = []
        for chunk, (i, f, scalar) in zip(self._chunks, self._slots):
            parts.append(chunk)
            if scalar is not None:
                parts.append(scalar.pack(values[i]))
                continue
            data = np.asarray(values[i], dtype=f.dtype).tobytes()
            if len(data) != f.size:
                raise ValueError(f"{f.name}: {len(data) // np.dtype(f.dtype).itemsize} values, "
                                 f"the topic carries {f.count}")  # fmt: skip
            parts.append(data)
        parts.append(self._tail)
        return b"".join(parts)

    def fits(self, raw: bytes) -> bool:
        """Whether ``raw`` has this template's shape and fixed fields (the fast path)."""
        if len(raw) != len(self.template):
            return False
        return all(raw[s:e] == chunk for s, e, chunk in self._fixed)

    def decode(self, raw: bytes) -> list[Any]:
        """The field values of a message of this topic (arrays are read-only views of ``raw``).

        Raises ValueError naming what differs from the topic's shape when ``raw`` is another
        shape of the type (e.g. other labels or sizes) or not a message of the type at all.
        """
        if self.fits(raw):
            return [
                np.frombuffer(raw, f.dtype, f.count, start)
                if scalar is None
                else scalar.unpack_from(raw, start)[0]
                for f, start, scalar in self._plan
            ]
        return self._decode_generic(raw)

    def _decode_generic(self, raw: bytes) -> list[Any]:
        try:
            msg = self._deserialize(raw)
        except Exception as exc:  # rosbags raises several kinds on malformed bytes
            raise ValueError(f"not a message of this type: {exc}") from None
        expected = self._deserialize(self.template)
        values = {f.name: _get(msg, f.name) for f in self.fields}
        for f in self.fields:
            if f.count is not None and len(values[f.name]) != f.count:
                raise ValueError(f"{f.name} has {len(values[f.name])} values (allowed: {f.count})")
        # Everything not varying must be the topic's (labels, grid position), the frame aside.
        for name in _fixed_names(expected, {f.name for f in self.fields}):
            if name == "header.frame_id":
                continue
            got, want = _get(msg, name), _get(expected, name)
            if not _same(got, want):
                raise ValueError(f"{name} {_show(got)} (allowed: {_show(want)})")
        return [
            (values[f.name] if f.count is None else np.asarray(values[f.name], dtype=f.dtype))
            for f in self.fields
        ]


def _get(msg: Any, name: str) -> Any:
    for part in name.split("."):
        msg = getattr(msg, part)
    return msg


def _fixed_names(msg: Any, varying: set[str], prefix: str = "") -> list[str]:
    """Dotted names of every leaf field of ``msg`` not in ``varying``."""
    names = []
    for name in getattr(msg, "__dataclass_fields__", {}):
        if name == "__msgtype__":
            continue
        full = prefix + name
        value = getattr(msg, name)
        if full in varying:
            continue
        if hasattr(value, "__dataclass_fields__"):
            names += _fixed_names(value, varying, full + ".")
        else:
            names.append(full)
    return names


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    return list(a) == list(b) if isinstance(a, list | tuple) else a == b


def _show(value: Any) -> str:
    text = repr(list(value) if isinstance(value, np.ndarray) else value)
    return text if len(text) <= 80 else text[:77] + "..."
