"""Process lifetime: children that die with their parent, and SIGTERM as an interruption.

A parent that starts helper processes (the episode orchestrator its node processes, a campaign
its workers) must take them with it however it ends. ``finally`` blocks cover an exception and
Ctrl-C; :func:`sigterm_interrupts` makes SIGTERM (``timeout``, ``kill``, a service manager) run
them too; and SIGKILL, which runs nothing, is covered by the kernel: a child that called
:func:`die_with_parent` gets ``PR_SET_PDEATHSIG`` when its parent dies.

A node process learns its parent from :data:`PARENT_ENV` (set by the one that starts it), so
that a node started by hand, or by ``ros2 launch``, is not bound to anything.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
from collections.abc import Iterator

#: The environment variable naming the pid a node process must not outlive.
PARENT_ENV = "VSR_PARENT_PID"
_PR_SET_PDEATHSIG = 1


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: unwind like Ctrl-C (``finally`` blocks stop what was started)."""

    exit_code = 128 + signal.SIGTERM


def die_with_parent(parent_pid: int | None = None, sig: int = signal.SIGTERM) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux only).

    ``parent_pid`` (default: :data:`PARENT_ENV`, if set; else nothing is done) is checked after
    the request: a parent that died before it was made leaves this process an orphan, which
    then exits at once.
    """
    if parent_pid is None:
        # popped: it names *this* process's parent, not that of anything this one starts
        given = os.environ.pop(PARENT_ENV, "")
        if not given.isdigit():
            return
        parent_pid = int(given)
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(128 + int(sig))


def child_environment(env: dict[str, str]) -> dict[str, str]:
    """``env`` for a child that must die with this process (see :func:`die_with_parent`)."""
    return dict(env, **{PARENT_ENV: str(os.getpid())})


@contextlib.contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """While inside, SIGTERM raises :class:`Terminated` in the main thread (elsewhere: no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise Terminated("terminated by SIGTERM")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
