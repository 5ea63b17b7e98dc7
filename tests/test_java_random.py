"""java.util.Random must be reproduced bit for bit: the paper's terrains depend on it."""

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.java_random import JavaRandom

JAVA_LONGS = st.integers(min_value=-(2**63), max_value=2**63 - 1)


def test_next_gaussian_matches_java() -> None:
    rng = JavaRandom(0)
    expected = [0.802533063739, -0.901546088418, 2.080920790428]
    assert [rng.next_gaussian() for _ in expected] == pytest.approx(expected, abs=1e-12)


def test_next_double_matches_java() -> None:
    rng = JavaRandom(0)
    expected = [0.730967787377, 0.240536415671]
    assert [rng.next_double() for _ in expected] == pytest.approx(expected, abs=1e-12)


def test_next_int_matches_java() -> None:
    assert JavaRandom(42).next_int() == -1170105035
    assert JavaRandom(42).next_int(10) == 0
    rng = JavaRandom(0)
    assert [rng.next_int(), rng.next_int()] == [-1155484576, -723955400]


def test_next_long_combines_two_signed_ints() -> None:
    assert JavaRandom(0).next_long() == -4962768465676381896
    assert JavaRandom(0).next_long() == (-1155484576 << 32) + -723955400


def test_next_int_power_of_two_takes_high_bits() -> None:
    a, b = JavaRandom(7), JavaRandom(7)
    assert a.next_int(16) == b.next(31) >> 27


def test_next_int_rejection_loop_skips_the_incomplete_bucket() -> None:
    # With bound = 1.5 * 2**30, every draw u >= bound overflows u - r + m and is rejected.
    bound = 3 * 2**29
    for seed in range(50):
        reference = JavaRandom(seed)
        u = reference.next(31)
        while u >= bound:
            u = reference.next(31)
        rng = JavaRandom(seed)
        assert rng.next_int(bound) == u
        assert rng.get_state() == reference.get_state()


@given(seed=JAVA_LONGS, bound=st.integers(min_value=1, max_value=2**31 - 1))
def test_next_int_bound_is_in_range(seed: int, bound: int) -> None:
    assert 0 <= JavaRandom(seed).next_int(bound) < bound


@given(seed=JAVA_LONGS)
def test_seed_uses_only_low_48_bits(seed: int) -> None:
    other = seed ^ (1 << 50) if seed ^ (1 << 50) < 2**63 else seed
    assert JavaRandom(seed).next_long() == JavaRandom(other).next_long()


@given(seed=JAVA_LONGS, skip=st.integers(min_value=0, max_value=5))
def test_state_round_trip_includes_gaussian_cache(seed: int, skip: int) -> None:
    rng = JavaRandom(seed)
    for _ in range(skip):
        rng.next_gaussian()
    state = json.loads(json.dumps(rng.get_state()))  # as a checkpoint would store it
    expected = [rng.next_gaussian() for _ in range(4)]
    restored = JavaRandom(1)
    restored.set_state(state)
    assert [restored.next_gaussian() for _ in range(4)] == expected


def test_set_seed_drops_gaussian_cache() -> None:
    rng = JavaRandom(0)
    rng.next_gaussian()
    rng.set_seed(0)
    assert rng.next_gaussian() == JavaRandom(0).next_gaussian()


@pytest.mark.parametrize("seed", [2**63, -(2**63) - 1, 1.5, "3", True])
def test_bad_seed_is_rejected(seed: object) -> None:
    with pytest.raises(VsrInputError, match="Java long"):
        JavaRandom(seed)  # type: ignore[arg-type]


@pytest.mark.parametrize("bound", [0, -3, 2**31])
def test_bad_bound_is_rejected(bound: int) -> None:
    with pytest.raises(VsrInputError, match=str(bound)):
        JavaRandom(0).next_int(bound)


@pytest.mark.parametrize("state", [None, (1,), (-1, None), (2**48, None), (5, "x")])
def test_bad_state_is_rejected(state: object) -> None:
    with pytest.raises(VsrInputError):
        JavaRandom(0).set_state(state)  # type: ignore[arg-type]


def _java_gaussians(seed: int, n: int) -> list[float]:
    """The Java API's documented ``nextGaussian`` in plain Python integers: the oracle of the
    compiled generator (``new Random(seed)``, then ``n`` calls)."""
    import math

    state = (seed ^ 0x5DEECE66D) & ((1 << 48) - 1)

    def bits(k: int) -> int:
        nonlocal state
        state = (state * 0x5DEECE66D + 0xB) & ((1 << 48) - 1)
        return state >> (48 - k)

    out: list[float] = []
    while len(out) < n:
        while True:
            v1 = 2 * (((bits(26) << 27) + bits(27)) * 2.0**-53) - 1
            v2 = 2 * (((bits(26) << 27) + bits(27)) * 2.0**-53) - 1
            s = v1 * v1 + v2 * v2
            if 0 < s < 1:
                break
        multiplier = math.sqrt(-2 * math.log(s) / s)
        out += [v1 * multiplier, v2 * multiplier]
    return out[:n]


@given(seed=JAVA_LONGS, chunks=st.lists(st.integers(min_value=0, max_value=7), max_size=6))
def test_gaussians_in_chunks_are_javas_stream(seed: int, chunks: list[int]) -> None:
    """Drawn in any chunks (the cached second value carried across them), the compiled
    Gaussians are Java's, bit for bit, and a single draw afterwards continues the stream."""
    rng = JavaRandom(seed)
    drawn = [g for n in chunks for g in rng.next_gaussians(n).tolist()]
    drawn.append(rng.next_gaussian())
    assert drawn == _java_gaussians(seed, sum(chunks) + 1)


@pytest.mark.parametrize("count", [-1, 1.5, True, "3"])
def test_bad_gaussian_count_is_rejected(count: object) -> None:
    with pytest.raises(VsrInputError, match="bad count"):
        JavaRandom(0).next_gaussians(count)  # type: ignore[arg-type]
