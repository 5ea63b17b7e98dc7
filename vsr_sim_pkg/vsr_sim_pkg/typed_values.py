"""Typed values with bounds, described and checked one way wherever a user gives one.

The run settings (``vsr evolve`` flags, config files, the evolution node) and the nodes'
parameters both take a bool, an int, a float or a string, with bounds or a list of choices;
both say what is allowed in the same words. An int is taken for a float (``duration: 30``);
a bool is never a number; numbers must be finite.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = ["describe_allowed", "is_allowed"]


def describe_allowed(
    kind: type,
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    exclusive_min: bool = False,
    choices: Sequence[str] = (),
) -> str:
    """What is allowed, in words, e.g. ``an integer >= 4``, ``a number in [0, 1]`` (an empty
    choice reads ``''``: a bare one vanished between the commas)."""
    if choices:
        return "one of " + ", ".join(c if c else "''" for c in choices)
    what = {bool: "true or false", int: "an integer", float: "a number"}.get(kind, "text")

    def bound(v: float) -> str:  # an integer's bounds in full (a seed's is 2^63 - 1)
        return str(int(v)) if kind is int else f"{v:g}"

    if minimum is not None and maximum is not None:
        what += f" in [{bound(minimum)}, {bound(maximum)}]"
    elif minimum is not None:
        what += f" {'>' if exclusive_min else '>='} {bound(minimum)}"
    return what


def counted(n: int, noun: str) -> str:
    """``n`` and ``noun``, plural unless one: "1 generation", "15 generations"."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def is_allowed(
    kind: type,
    value: Any,
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    exclusive_min: bool = False,
    choices: Sequence[str] = (),
) -> bool:
    """Whether ``value`` is a ``kind`` within the bounds (or one of ``choices``)."""
    if kind is bool:
        return isinstance(value, bool)
    if kind is str:
        return isinstance(value, str) and (not choices or value in choices)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    # a Python int is whole and finite, however large (float() of 10**400 would overflow)
    if isinstance(value, float) and not (
        math.isfinite(value) and (kind is float or value.is_integer())
    ):
        return False
    if minimum is not None and (value < minimum or (exclusive_min and value == minimum)):
        return False
    return maximum is None or value <= maximum
