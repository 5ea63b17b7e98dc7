"""Output files and directories: checked up front (a long run never fails at its first write)
and written atomically (an interrupted write never leaves half a file)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from vsr_sim_pkg.errors import VsrInputError


def reject_file(out: Path) -> None:
    """A one-line error when ``out`` exists as a file."""
    if out.exists() and not out.is_dir():
        raise VsrInputError(f"--out {str(out)!r} is a file, not a directory")


def ensure_writable_dir(out: Path, what: str) -> None:
    """Create ``out`` if needed and prove it writable; ``what`` names it in the error."""
    reject_file(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise VsrInputError(
            f"cannot write the {what} --out {str(out)!r}: {exc.strerror or exc}"
        ) from None


def atomic_write(path: Path, write: Callable[[IO[Any]], object], mode: str = "w",
                 newline: str | None = None) -> None:  # fmt: skip
    """Write ``path`` through a temporary file and ``os.replace``: never half a file."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, mode, newline=newline) as fh:
        write(fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def finite(obj: Any) -> Any:
    """NaN/inf -> None, recursively (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    return obj


def write_json(path: Path, data: Any, indent: int = 1) -> None:
    """``data`` as strict JSON (NaN/inf as null, unknown types as text), atomically."""
    text = json.dumps(finite(data), indent=indent, default=str) + "\n"
    atomic_write(path, lambda fh: fh.write(text))
