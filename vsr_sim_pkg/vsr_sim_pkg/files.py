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
    except BaseException as exc:  # whatever stopped the write, no half file is left behind
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError):
            raise VsrInputError(f"cannot write {str(target)!r}: {exc.strerror or exc}") from None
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


# ------------------------------------------------------------------------------------------------
# Reading: the file named, and what is wrong with it, in one line


def _article(noun: str) -> str:
    """The article before ``noun``, "a" or "an" (by its first letter: plain words here)."""
    return "an" if noun[:1].lower() in "aeiou" else "a"


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of ``path`` (``what`` names it in errors: "genome", "config", …)."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise VsrInputError(
            f"{what} {str(p)!r} is not UTF-8 text (byte {exc.start}: {exc.reason})"
        ) from None
    except IsADirectoryError:
        raise VsrInputError(f"{what} {str(p)!r} is a directory, not a file") from None


def load_json(path: str | Path, what: str) -> Any:
    """The JSON value in ``path``; a one-line error naming the file for anything unreadable."""
    p = Path(path)
    text = read_text(p, what)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise VsrInputError(
            f"{what} {str(p)!r} is not valid JSON (line {exc.lineno}, column {exc.colno}: "
            f"{exc.msg})"
        ) from None
    except RecursionError:
        raise VsrInputError(f"{what} {str(p)!r} is nested too deeply to be read") from None


def load_yaml(path: str | Path, what: str) -> Any:
    """The YAML value in ``path`` (safe loader); a one-line error naming the file otherwise."""
    import yaml

    p = Path(path)
    text = read_text(p, what)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise VsrInputError(f"{what} {str(p)!r} is not valid YAML{where}: {problem}") from None
    except RecursionError:
        raise VsrInputError(f"{what} {str(p)!r} is nested too deeply to be read") from None


# ------------------------------------------------------------------------------------------------
# Output directories: checked up front (a long run never fails at its first write), never clobbered

#: The file that marks a directory as written by vsr (what command, for the error messages).
MARKER = ".vsr-output"


def reject_file(out: Path) -> None:
    """A one-line error when ``out`` exists as a file."""
    if out.exists() and not out.is_dir():
        raise VsrInputError(f"--out {str(out)!r} is a file, not a directory")


def claim_output_dir(out: str | Path, what: str, *, force: bool = False) -> Path:
    """Create ``out`` (or take it again) as the ``what`` directory of a command, proven writable.

    Never clobber: a non-empty directory without vsr's :data:`MARKER` holds someone else's files,
    and is refused unless ``force``; one marked by another command (its ``what``: e.g. a static
    experiment given to ``vsr evolve``) too. A directory vsr made is marked, so the same command
    can resume in it (each command then checks that the directory holds *its* run).
    """
    out = Path(out)
    reject_file(out)
    marker = out / MARKER
    if marker.is_file() and not force:  # vsr's, but another command's: not this one to resume
        try:
            made = json.loads(marker.read_text()).get("what")
        except (OSError, ValueError, AttributeError):
            made = None  # an unreadable mark says nothing: the command's own checks decide
        if isinstance(made, str) and made != what:
            raise VsrInputError(
                f"--out {str(out)!r} is a vsr {made}, not {_article(what)} {what}: choose a new or "
                "empty directory (nothing was changed)"
            )
    if out.is_dir() and not marker.exists() and not force:
        foreign = sorted(p.name for p in out.iterdir())
        if foreign:
            shown = ", ".join(foreign[:3]) + (", …" if len(foreign) > 3 else "")
            raise VsrInputError(
                f"--out {str(out)!r} holds files vsr did not write ({shown}): choose a new or "
                "empty directory, or add --force to write into it (nothing was changed)"
            )
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not marker.exists():
            atomic_write_text(marker, json.dumps({"written_by": "vsr", "what": what}) + "\n")
    except (OSError, VsrInputError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else str(exc)
        raise VsrInputError(f"cannot write the {what} --out {str(out)!r}: {reason}") from None
    return out
