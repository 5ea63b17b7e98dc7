"""The bounds of every size a user can ask for, and the memory the machine has for them.

A size that cannot fit is refused *before* any work starts, with the estimate and the limit in
one line (a run that dies of a ``MemoryError`` after an hour, or swaps the machine to a halt, is
the bug this prevents). The estimates are deliberately simple upper bounds, measured on this
project's own data structures (README, "Errors and limits"):

* :data:`BYTES_PER_ROBOT` per simulated robot (world state, sensing, bookkeeping);
* :data:`BYTES_PER_PARAM` per network parameter per robot (θ, masks, the signal statistics of
  the pruning criteria, the compiled forward pass's tables);
* :data:`BYTES_PER_RECORDED_STEP_VOXEL` per recorded control step and voxel.

The limit is 80 % of the memory the kernel reports available (``MemAvailable``), or the
``VSR_MEMORY_LIMIT`` environment variable (``vsr --memory-limit SIZE``): e.g. ``64G``.
Fixed ranges (duration, substeps, ROS domain ids, network depth) are here too, so the CLI, the
configs and the nodes' parameters check the same numbers.
"""

from __future__ import annotations

import os
import re

from vsr_sim_pkg.errors import VsrInputError

#: Simulated time of one episode, s: one control step to about 11.6 days.
DURATION_S = (1.0 / 60.0, 1e6)
#: Physics substeps per control step. One diverges: at h = 1/60 s the explicit voxel springs
#: are unstable (the biped and the worm reach NaN within 2 s), so it is refused up front.
SUBSTEPS = (2, 64)
#: ROS 2 domain ids (the range Fast DDS maps to ports on Linux).
DOMAIN_ID = (0, 232)
#: Hidden layers per network (the paper uses 0-2); beyond this a network is a typo.
MAX_LAYERS = 1024
#: Communication channels per side of a distributed controller's voxel.
MAX_NC = 1024

#: Measured bytes per simulated robot (biped-4x3 batch of 1000: 64 KiB each, controller included).
BYTES_PER_ROBOT = 64 * 1024
#: Measured bytes per network parameter and robot (a 100,800-parameter MLP: 64 B each).
BYTES_PER_PARAM = 64
#: Bytes per recorded control step and voxel (corners, areas, touch, actuation, readings, copies).
BYTES_PER_RECORDED_STEP_VOXEL = 512

#: Environment variable overriding the memory limit (bytes, or with a K/M/G/T suffix).
MEMORY_ENV = "VSR_MEMORY_LIMIT"
#: Share of the available memory a command may plan to use.
MEMORY_FRACTION = 0.8

_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def parse_size(text: str) -> int:
    """Bytes of a size such as ``512M``, ``64G`` or ``1000000`` (binary units)."""
    match = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([KMGT]?)i?B?\s*", str(text), re.IGNORECASE)
    if match is None or float(match.group(1)) <= 0:
        raise VsrInputError(
            f"bad memory size {text!r}: allowed is a number > 0 of bytes, optionally with K, M, G "
            "or T (e.g. 64G)"
        )
    return int(float(match.group(1)) * _UNITS[match.group(2).upper()])


def format_size(n: float) -> str:
    """``n`` bytes for people: ``1.5 GiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"


def available_memory() -> int:
    """Bytes the kernel says a new allocation can get without swapping (``MemAvailable``)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def memory_limit() -> tuple[int, str]:
    """The memory a command may plan to use, and where that limit comes from."""
    given = os.environ.get(MEMORY_ENV)
    if given:
        return parse_size(given), f"vsr --memory-limit or ${MEMORY_ENV}: {given}"
    return int(MEMORY_FRACTION * available_memory()), "80 % of the memory available now"


def check_memory(what: str, estimate: float) -> None:
    """Refuse ``what`` when its estimated memory exceeds the limit (both said, and how to raise
    the limit)."""
    limit, source = memory_limit()
    if estimate > limit:
        raise VsrInputError(
            f"{what} needs about {format_size(estimate)} of memory, more than the "
            f"{format_size(limit)} allowed ({source}); ask for less, or raise the limit with "
            "vsr --memory-limit SIZE"
        )


def check_range(name: str, value: float, bounds: tuple[float, float]) -> None:
    """A one-line refusal of ``value`` outside ``[lo, hi]`` (NaN included)."""
    lo, hi = bounds
    if not lo <= value <= hi:
        kind = "an integer" if isinstance(lo, int) and isinstance(hi, int) else "a number"
        raise VsrInputError(f"bad {name} {value!r}: allowed is {kind} in [{lo:g}, {hi:g}]")


def domain_id(value: object, source: str = "--domain-id") -> int:
    """A checked ROS domain id from an int or a string (e.g. ``$ROS_DOMAIN_ID``)."""
    try:
        number = int(str(value).strip())
    except ValueError:
        raise VsrInputError(
            f"bad {source} {value!r}: allowed is an integer in [{DOMAIN_ID[0]}, {DOMAIN_ID[1]}]"
        ) from None
    check_range(source, number, DOMAIN_ID)
    return number
