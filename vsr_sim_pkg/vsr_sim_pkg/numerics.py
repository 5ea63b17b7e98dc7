"""Vectorizable elementary functions for the compiled kernels (sensing and networks).

libm's ``tanh`` is an opaque scalar call, so a loop over robots that calls it cannot be
vectorized (it was a fifth of the sensing time). This one is written out in arithmetic that LLVM
can vectorize, and it gives the same bits whatever the batch size, which keeps batched and
single-robot runs identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from vsr_sim_pkg import jit_cache  # noqa: F401  (first: where the kernels are cached)

# Range reduction exp(y) = 2^k·exp(r), |r| <= ln2/2, and a degree-13 Taylor polynomial:
# |relative error| < 3e-16 (tests compare with math.tanh).
_LOG2E = 1.4426950408889634
_LN2_HI = 0.6931471803691238
_LN2_LO = 1.9082149292705877e-10
_POW2 = 2.0 ** np.arange(0, 64, dtype=np.float64)
_INV_FACT = np.array([1.0 / math.factorial(n) for n in range(14)])


@njit(cache=True, error_model="numpy", inline="always")
def _exp_nonneg(y):
    """exp(y) for 0 <= y <= 44 (what tanh needs)."""
    k = math.floor(y * _LOG2E + 0.5)
    r = (y - k * _LN2_HI) - k * _LN2_LO
    p = _INV_FACT[13]
    for n in range(12, -1, -1):
        p = p * r + _INV_FACT[n]
    return p * _POW2[int(k)]


@njit(cache=True, error_model="numpy", inline="always")
def tanh(x):
    """tanh(x) to within 2.3e-16 absolute, vectorizable (no libm call)."""
    a = min(abs(x), 22.0)  # tanh(22) == 1.0 in double precision
    t = 1.0 - 2.0 / (_exp_nonneg(2.0 * a) + 1.0)
    return t if x >= 0.0 else -t
