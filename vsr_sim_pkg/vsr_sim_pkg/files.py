"""Every file the project writes goes through here: atomically, and with one-line errors.

Atomic: the bytes go to ``<stem>.tmp<suffix>`` beside the target (the suffix kept, since some
writers choose the format by it), are flushed and fsynced, and replace
the target in one ``os.replace``; so a reader (or a resumed run) sees the old file or the new
one, never half of one. A write that fails (a full disk, a read-only directory) removes its
``.tmp`` and raises :class:`VsrInputError` naming the file and the reason, so no command ends in
a traceback or leaves debris. Bags are directories and are made atomic the same way by
:mod:`vsr_sim_pkg.rosbag2_mcap` (``<bag>.partial`` renamed when whole).

It lives in the simulator package because every package writes files (recordings here, genomes
and static tables in the controller package, runs and figures in the evolution package).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from vsr_sim_pkg.errors import VsrInputError

#: Inserted before the suffix of a target to name its temporary file while it is written.
TMP_MARK = ".tmp"


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write (for writers that need a name, e.g. ffmpeg);
    it replaces ``path`` when the block ends without error and is removed when it does not."""
    target = Path(path)
    tmp = target.with_name(f"{target.stem}{TMP_MARK}{target.suffix}")
    try:
        yield tmp
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise VsrInputError(f"cannot write {str(target)!r}: {exc.strerror or exc}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write(path: str | Path, write: Callable[[IO[Any]], object], mode: str = "w",
                 newline: str | None = None) -> Path:  # fmt: skip
    """Write ``path`` by ``write(fh)`` into a temporary file, synced, then ``os.replace`` it."""
    encoding = None if "b" in mode else "utf-8"
    with atomic_path(path) as tmp, open(tmp, mode, newline=newline, encoding=encoding) as fh:
        write(fh)
        fh.flush()
        os.fsync(fh.fileno())
    return Path(path)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """``data`` as the whole content of ``path``, atomically."""
    return atomic_write(path, lambda fh: fh.write(data), mode="wb")


def atomic_write_text(path: str | Path, text: str) -> Path:
    """``text`` (UTF-8) as the whole content of ``path``, atomically."""
    return atomic_write(path, lambda fh: fh.write(text))


def finite(obj: Any) -> Any:
    """NaN/inf -> None, recursively (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    return obj


def write_json(path: str | Path, data: Any, indent: int | None = 1) -> Path:
    """``data`` as strict JSON (NaN/inf as null, unknown types as text), atomically."""
    text = json.dumps(finite(data), indent=indent, default=str) + "\n"
    return atomic_write_text(path, text)


def save_figure(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """A matplotlib figure saved atomically, in the format its suffix names (``.png``, …)."""
    target = Path(path)
    fmt = target.suffix.lstrip(".").lower() or "png"
    buffer = io.BytesIO()
    fig.savefig(buffer, format=fmt, **kwargs)
    return atomic_write_bytes(target, buffer.getvalue())
