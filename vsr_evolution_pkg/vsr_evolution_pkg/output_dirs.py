"""Output directories, checked up front: a long run never fails at its first write (the files
in them are written atomically by :mod:`vsr_sim_pkg.files`)."""

from __future__ import annotations

from pathlib import Path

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
