"""A bit-exact port of ``java.util.Random``.

2D-VSR-Sim draws its random terrains (``hilly-H-W-SEED``, ``steppy-H-W-SEED``) from Java's RNG, so
reproducing it exactly is what makes ``hilly-1-10-0`` here the very terrain of the paper's
validator. The generator is the 48-bit linear congruential one documented in the Java API
(Knuth, TAOCP vol. 2, §3.2.1); ``next_gaussian`` is Marsaglia's polar method with Java's cached
second value. ``math.sqrt`` is correctly rounded, as ``StrictMath.sqrt`` is; ``math.log`` (the C
library's) and ``StrictMath.log`` (fdlibm) could differ by one ulp in rare cases, far below what
any terrain or test vector resolves.

The generator's step and the polar method are compiled (:func:`_lcg`, :func:`_polar_pairs`): an
evolution builds a fresh random terrain for every robot of every generation, about 400
Gaussians each, and Python's big-integer arithmetic made that 0.9 ms a terrain (7 % of a
generation on two threads). numba's ``int64`` product wraps modulo 2^64, which keeps the low 48
bits of ``seed·multiplier`` exact; ``math.log`` and ``math.sqrt`` there are the same C library
calls as Python's.
"""

from __future__ import annotations

import math
from numbers import Integral

import numpy as np
from numba import njit

from vsr_sim_pkg import jit_cache  # first: where the kernels are cached
from vsr_sim_pkg.errors import VsrInputError

_MULTIPLIER = 0x5DEECE66D
_ADDEND = 0xB
_MASK = (1 << 48) - 1
_DOUBLE_UNIT = 2.0**-53
_INT_MAX = 2**31 - 1
_LONG_MIN = -(2**63)
_LONG_MAX = 2**63 - 1
#: The largest seed a run takes: the largest Java long (a random terrain's generator takes the
#: run's seed as one).
SEED_MAX = _LONG_MAX

#: What :meth:`JavaRandom.get_state` returns: the 48-bit seed and the cached Gaussian (or None).
JavaRandomState = tuple[int, float | None]


@njit(cache=True, **jit_cache.WITH_REFCOUNTS)
def _lcg(seed):
    """The generator's next 48-bit seed (``seed`` in [0, 2^48))."""
    return (seed * _MULTIPLIER + _ADDEND) & _MASK


@njit(cache=True, **jit_cache.WITH_REFCOUNTS)
def _next_double(seed):
    """``nextDouble()`` from ``seed``: (the seed after its two draws, the value)."""
    seed = _lcg(seed)
    hi = seed >> 22  # next(26)
    seed = _lcg(seed)
    return seed, ((hi << 27) + (seed >> 21)) * _DOUBLE_UNIT  # next(27)


@njit(cache=True, **jit_cache.WITH_REFCOUNTS)
def _polar_pairs(seed, out):
    """Fill ``out`` (even length) with pairs of ``nextGaussian()`` values as Java draws them,
    each pair from one accepted polar-method point (the first value returned, the second the
    one Java caches); return the seed after the last draw."""
    for i in range(0, out.size, 2):
        while True:
            seed, u1 = _next_double(seed)
            seed, u2 = _next_double(seed)
            v1 = 2 * u1 - 1
            v2 = 2 * u2 - 1
            s = v1 * v1 + v2 * v2
            if 0 < s < 1:
                break
        multiplier = math.sqrt(-2 * math.log(s) / s)
        out[i] = v1 * multiplier
        out[i + 1] = v2 * multiplier
    return seed


def _to_int32(value: int) -> int:
    """Wrap an integer to Java's signed 32-bit ``int`` (two's complement overflow)."""
    value &= 0xFFFFFFFF
    return value - (1 << 32) if value >= 1 << 31 else value


def _to_int64(value: int) -> int:
    """Wrap an integer to Java's signed 64-bit ``long`` (two's complement overflow)."""
    value &= 0xFFFFFFFFFFFFFFFF
    return value - (1 << 64) if value >= 1 << 63 else value


def check_java_long(seed: object, what: str = "seed") -> int:
    """Return ``seed`` if it is an int in Java's ``long`` range, else raise VsrInputError.

    Seeds come from the user (terrain names, ``--seed``); a Java program could not have used a seed
    outside this range, so accepting one would silently alias another seed's stream.
    """
    # numbers.Integral: numpy integers too (a researcher's seeds often come from a Generator)
    if (
        isinstance(seed, bool | np.bool_)
        or not isinstance(seed, Integral)
        or not (_LONG_MIN <= int(seed) <= _LONG_MAX)
    ):
        raise VsrInputError(
            f"bad {what} {seed!r}: allowed are integers from {_LONG_MIN} to {_LONG_MAX} "
            "(a Java long)"
        )
    return int(seed)


class JavaRandom:
    """``java.util.Random`` with Java's method semantics, in snake_case.

    The whole state is ``(seed, cached gaussian)``; :meth:`get_state` / :meth:`set_state` expose it
    so that an evolutionary run can checkpoint and resume bit-identically.
    """

    __slots__ = ("_next_gaussian", "_seed")

    def __init__(self, seed: int) -> None:
        """Seed like ``new Random(seed)``: the seed is scrambled with the multiplier."""
        self._seed = (check_java_long(seed) ^ _MULTIPLIER) & _MASK
        self._next_gaussian: float | None = None

    def set_seed(self, seed: int) -> None:
        """Re-seed like ``Random.setSeed``, which also drops the cached Gaussian."""
        self._seed = (check_java_long(seed) ^ _MULTIPLIER) & _MASK
        self._next_gaussian = None

    def get_state(self) -> JavaRandomState:
        """Return the full state (48-bit seed, cached Gaussian or None); JSON-friendly."""
        return (self._seed, self._next_gaussian)

    def set_state(self, state: JavaRandomState | list[object]) -> None:
        """Restore a state from :meth:`get_state` (a list, as read back from JSON, is fine too)."""
        try:
            seed, gaussian = state
        except (TypeError, ValueError):
            raise VsrInputError(
                f"bad JavaRandom state {state!r}: allowed is a pair (seed, cached gaussian or None)"
            ) from None
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= _MASK:
            raise VsrInputError(
                f"bad JavaRandom state seed {seed!r}: allowed are integers from 0 to {_MASK}"
            )
        if isinstance(gaussian, bool) or not isinstance(gaussian, int | float | None):
            raise VsrInputError(
                f"bad JavaRandom cached gaussian {gaussian!r}: allowed are a float or None"
            )
        self._seed = seed
        self._next_gaussian = None if gaussian is None else float(gaussian)

    def next(self, bits: int) -> int:
        """Advance the LCG and return its top ``bits`` bits as Java's ``(int)`` cast would.

        For ``bits`` ≤ 31 the result is non-negative; for 32 the 32-bit sign bit applies.
        """
        if not 1 <= bits <= 32:
            raise VsrInputError(f"bad bit count {bits!r}: allowed are 1 to 32")
        self._seed = int(_lcg(self._seed))
        return _to_int32(self._seed >> (48 - bits))

    def next_int(self, bound: int | None = None) -> int:
        """``nextInt()`` (any int) or ``nextInt(bound)`` (uniform in [0, bound), Java's way)."""
        if bound is None:
            return self.next(32)
        if isinstance(bound, bool) or not isinstance(bound, int) or not 0 < bound <= _INT_MAX:
            raise VsrInputError(f"bad bound {bound!r}: allowed are integers from 1 to {_INT_MAX}")
        r = self.next(31)
        m = bound - 1
        if bound & m == 0:  # a power of two: take the high bits, which are the more random ones
            return (bound * r) >> 31
        u = r
        r = u % bound
        # Java rejects the draws that fall in the incomplete last bucket; the test relies on
        # 32-bit overflow of u - r + m, reproduced here by the wrap.
        while _to_int32(u - r + m) < 0:
            u = self.next(31)
            r = u % bound
        return r

    def next_long(self) -> int:
        """``nextLong()``: two 32-bit draws combined with Java's signed arithmetic."""
        return _to_int64((self.next(32) << 32) + self.next(32))

    def next_boolean(self) -> bool:
        """``nextBoolean()``: one bit."""
        return self.next(1) != 0

    def next_float(self) -> float:
        """``nextFloat()``: 24 random bits scaled to [0, 1) (exact as a float32 value)."""
        return self.next(24) / float(1 << 24)

    def next_double(self) -> float:
        """``nextDouble()``: 53 random bits scaled to [0, 1)."""
        seed, value = _next_double(self._seed)
        self._seed = int(seed)
        return float(value)

    def next_gaussian(self) -> float:
        """``nextGaussian()``: Marsaglia's polar method; every other call returns the cached one."""
        return float(self.next_gaussians(1)[0])

    def next_gaussians(self, n: int) -> np.ndarray:
        """``n`` successive ``nextGaussian()`` values (the cache used and left as Java would)."""
        if isinstance(n, bool) or not isinstance(n, Integral) or n < 0:
            raise VsrInputError(f"bad count {n!r}: allowed are integers >= 0")
        out = np.empty(int(n))
        done = 0
        if n and self._next_gaussian is not None:
            out[0], self._next_gaussian, done = self._next_gaussian, None, 1
        pairs = np.empty(2 * ((n - done + 1) // 2))
        self._seed = int(_polar_pairs(self._seed, pairs))
        out[done:] = pairs[: n - done]
        if (n - done) % 2:
            self._next_gaussian = float(pairs[-1])
        return out
