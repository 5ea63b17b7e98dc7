"""The ``vsr`` command line.

Every subcommand lives in its own module ``vsr_evolution_pkg.cli.<name>`` that exposes

* ``register(subparsers) -> None``: adds its parser (``subparsers.add_parser(...)``) and sets
  ``func=run`` on it (``parser.set_defaults(func=run)``; nested subcommands set their own ``func``);
* ``run(args) -> int``: does the work and returns the exit code.

Adding a subcommand is a one-line change: append its module name to :data:`SUBCOMMANDS`.
Subcommand modules are imported each time ``vsr`` starts, so keep their top level light (argparse
only) and import heavy modules (numba kernels, rclpy, matplotlib, dask) inside ``run``.

Errors: bad user input raises :class:`vsr_sim_pkg.errors.VsrInputError`; it, missing/unreadable
files and broken JSON become one line ``vsr: error: <message>`` on stderr and exit code 2, like
argparse's own usage errors. Ctrl-C exits with 130.
"""

from __future__ import annotations

import argparse
import importlib
import io
import json
import sys
import typing
from collections.abc import Sequence

PROG = "vsr"

#: Module names (under ``vsr_evolution_pkg.cli``) of the subcommands, in ``--help`` order.
SUBCOMMANDS: list[str] = [
    "demo",
    "info",
    "simulate",
    "static",
    "render",
    "analyze",
    "bag",
    "bench",
    "warmup",
    "evolve",
    "campaign",
    "episode",
    "ros",
]

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("vsr_evolution_pkg")
    except Exception:  # not installed as a distribution (plain source checkout)
        return "unknown"


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (naming the value) instead of usage + error."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {_one_line(message)} (see: {self.prog} -h)\n")

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        """As argparse's, with two differences for what is left over: positionals after an
        option (``vsr bag play BAG -r 50 /vsr/centre``) go to the subcommand's list positional
        (``nargs`` ``*`` or ``+``) where it has one, as a user expects, instead of being refused;
        and what is still refused is refused by the subcommand's parser, so that the message
        points to its ``-h``, not to ``vsr -h``."""
        namespace, extras = self.parse_known_args(args, namespace)
        if extras:
            parser = _deepest_parser(self, namespace)
            lists = [a for a in parser._actions if not a.option_strings and a.nargs in ("*", "+")]
            if lists and not any(e.startswith("-") for e in extras):
                dest = lists[-1].dest
                setattr(namespace, dest, [*(getattr(namespace, dest, None) or []), *extras])
                return namespace
            parser.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace


def _deepest_parser(parser: argparse.ArgumentParser, namespace: argparse.Namespace):
    """The (sub)parser that parsed the last subcommand named in ``namespace``."""
    while True:
        sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
        if sub is None or getattr(namespace, sub.dest, None) not in sub.choices:
            return parser
        parser = sub.choices[getattr(namespace, sub.dest)]


def build_parser() -> argparse.ArgumentParser:
    """The ``vsr`` parser with every registered subcommand."""
    parser = _OneLineParser(
        prog=PROG,
        description=(
            "Voxel-based soft robots: simulation, neural controllers with synaptic pruning, "
            "neuroevolution and the ROS 2 graph."
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument(
        "--memory-limit",
        metavar="SIZE",
        type=_memory_limit,
        default=None,
        help="the most memory a command may plan to use, e.g. 64G (default: 80%% of the memory "
        "available now; also $VSR_MEMORY_LIMIT): sizes estimated above it are refused up front",
    )
    subparsers = parser.add_subparsers(
        dest="command", metavar="COMMAND", title="commands", required=True
    )
    for name in SUBCOMMANDS:
        module = importlib.import_module(f"{__name__}.{name}")
        module.register(subparsers)
    return parser


def _memory_limit(text: str) -> str:
    """``--memory-limit``: checked, then given to this process and its children."""
    import os

    from vsr_sim_pkg.errors import VsrInputError
    from vsr_sim_pkg.limits import MEMORY_ENV, parse_size

    try:
        parse_size(text)
    except VsrInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    os.environ[MEMORY_ENV] = text
    return text


def _one_line(message: object) -> str:
    return " ".join(str(message).split()) or "unknown error"


def _os_error_message(exc: OSError) -> str:
    if exc.filename is not None and exc.strerror:
        return f"{exc.strerror}: {exc.filename}"
    return str(exc)


def _fail(message: str) -> int:
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)
    return EXIT_USAGE


def _default_ament_prefix() -> None:
    """Let the ament index find this environment's packages when nobody set it up.

    The ROS wheels do not set ``AMENT_PREFIX_PATH`` (docs/ros2-wheels.md) while the venv holds a
    full ament index under ``share/``: default to it, so ``vsr ros run``, ``vsr episode --backend
    ros`` and ``vsr demo`` work from a bare ``.venv/bin/vsr`` (a sourced workspace still wins).
    """
    import os

    if not os.environ.get("AMENT_PREFIX_PATH") and os.path.isdir(
        os.path.join(sys.prefix, "share", "ament_index")
    ):
        os.environ["AMENT_PREFIX_PATH"] = sys.prefix


def _start_up_quickly() -> None:
    """Process settings that make a short command start (and the machine stay) fast.

    * Garbage collection: importing numba creates some 10⁵ container objects, and the default
      thresholds run a full collection over them again and again while they load (a fifth of a
      cold ``vsr simulate``, measured with perf). The generation-0 threshold is raised; nothing
      in the hot loops makes reference cycles.
    * BLAS threads: numpy's and scipy's OpenBLAS each start a spinning thread pool, yet nothing
      here does large linear algebra; the episodes have their own threads (``--threads``). One
      BLAS thread unless the user chose otherwise (must happen before numpy loads).
    """
    import gc
    import os

    gc.set_threshold(50_000, 20, 100)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _exit_quickly() -> None:
    """Spare the interpreter's last garbage collection over numba's objects (0.3 s of a 1.7 s
    cold ``vsr simulate``, measured): everything alive when the command has returned is frozen
    out of it. The command has closed what it wrote by then (every writer is a context
    manager), and objects are still deallocated when the modules are torn down; only garbage in
    reference cycles is left to the process's end."""
    import gc

    gc.freeze()


def console_main() -> int:
    """The ``vsr`` console script: :func:`main` in a process of its own, started and ended
    quickly (process-wide settings, so not in :func:`main`, which tests and tools call)."""
    _start_up_quickly()
    code = main()
    _exit_quickly()
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``vsr`` command line ``argv`` (default: ``sys.argv[1:]``); the exit code."""
    from vsr_sim_pkg.errors import VsrInputError
    from vsr_sim_pkg.processes import sigterm_interrupts

    _default_ament_prefix()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)  # argparse errors: SystemExit(2) with its usage message
        func = getattr(args, "func", None)
        if func is None:  # a command group without a required subcommand
            parser.error(f"'{args.command}' needs a subcommand (see: vsr {args.command} --help)")
        with sigterm_interrupts():  # SIGTERM unwinds like Ctrl-C: what was started is stopped
            code = func(args)
        sys.stdout.flush()
        return int(code or 0)
    except VsrInputError as exc:
        return _fail(str(exc))
    except json.JSONDecodeError as exc:
        return _fail(f"invalid JSON: {exc}")
    except BrokenPipeError:  # before OSError, which it is
        # The reader went away (``vsr ... | head``): stop quietly, without a second error when
        # the interpreter flushes stdout at exit.
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except OSError as exc:  # missing, unwritable, a full disk, a name too long, ...
        if isinstance(exc, io.UnsupportedOperation):  # a programming error, not the machine's
            raise
        return _fail(_os_error_message(exc))
    except UnicodeDecodeError as exc:  # a file that should be text is not (every reader names it)
        return _fail(f"a file is not UTF-8 text ({exc.reason} at byte {exc.start})")
    except RecursionError:
        return _fail("input nested too deeply to read (a JSON or YAML file of thousands of levels)")
    except MemoryError as exc:
        return _fail(f"out of memory ({exc or 'an allocation failed'}): ask for a smaller size, "
                     "see 'vsr --help' on --memory-limit")  # fmt: skip
    except KeyboardInterrupt as exc:
        code = getattr(exc, "exit_code", EXIT_INTERRUPTED)  # Terminated: 143
        print(f"{PROG}: {'terminated' if code != EXIT_INTERRUPTED else 'interrupted'}",
              file=sys.stderr)  # fmt: skip
        return code


__all__ = ["PROG", "SUBCOMMANDS", "build_parser", "console_main", "main"]
