"""One check and one wording for every typed value a user gives (run settings, node params)."""

from __future__ import annotations

import math

import pytest

from vsr_sim_pkg.typed_values import describe_allowed, is_allowed


@pytest.mark.parametrize(("kind", "value", "bounds", "ok"), [
    (float, 30, {}, True),                      # an int is taken for a float
    (float, True, {}, False),                   # a bool is never a number
    (float, math.nan, {}, False),
    (int, 2.0, {}, True),
    (int, 2.5, {}, False),
    (float, 0.0, {"minimum": 0.0, "exclusive_min": True}, False),
    (float, 0.0, {"minimum": 0.0}, True),
    (int, 7, {"minimum": 1, "maximum": 6}, False),
    (str, "fast", {"choices": ("lockstep", "realtime")}, False),
    (str, 3, {}, False),
    (bool, 1, {}, False),
])  # fmt: skip
def test_is_allowed(kind: type, value: object, bounds: dict, ok: bool) -> None:
    assert is_allowed(kind, value, **bounds) is ok


def test_describe_allowed() -> None:
    assert describe_allowed(int, 4) == "an integer >= 4"
    assert describe_allowed(float, 0.0, exclusive_min=True) == "a number > 0"
    assert describe_allowed(int, 1, 64) == "an integer in [1, 64]"
    assert describe_allowed(str, choices=("a", "b")) == "one of a, b"
    # an empty choice (a parameter's "not set") is shown, not lost between commas
    assert describe_allowed(str, choices=("", "none", "a")) == "one of '', none, a"
    assert describe_allowed(bool) == "true or false"


def test_an_integers_bounds_in_full() -> None:
    """A seed's range is 0 .. 2^63 - 1 (a Java long): written out, and any Python int checked
    against it (float() of 10**400 would overflow)."""
    top = 2**63 - 1
    assert describe_allowed(int, 0, top) == "an integer in [0, 9223372036854775807]"
    assert is_allowed(int, top, 0, top) and not is_allowed(int, top + 1, 0, top)
    assert is_allowed(int, 10**400, 0) and not is_allowed(int, 10**400, 0, top)
    assert not is_allowed(int, 2.5, 0) and is_allowed(int, 2.0, 0)
    assert not is_allowed(float, math.inf, 0) and not is_allowed(int, math.nan)
