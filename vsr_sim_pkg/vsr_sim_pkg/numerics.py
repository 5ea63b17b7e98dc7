"""Vectorizable elementary functions for the compiled kernels (sensing and networks).

libm's ``tanh`` is an opaque scalar call, so a loop over robots that calls it cannot be
vectorized (it was a fifth of the sensing time). This one is written out in arithmetic that LLVM
can vectorize, and it gives the same bits whatever the batch size, which keeps batched and
single-robot runs identical.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from vsr_sim_pkg import jit_cache  # noqa: F401  (first: where the kernels are cached)

# Range reduction exp(y) = 2^k·exp(r), |r| <= ln2/2, and a degree-13 Taylor polynomial:
# |relative error| < 3e-16 (tests compare with math.tanh).
_LOG2E = 1.4426950408889634
_LN2_HI = 0.6931471803691238
_LN2_LO = 1.9082149292705877e-10
_INV_FACT = np.array([1.0 / math.factorial(n) for n in range(14)])
# 2^52 + 1023: added to an integral k in [-1022, 1023], it leaves k + 1023 in the low mantissa bits
_EXPONENT_MAGIC = 2.0**52 + 1023.0


@intrinsic
def _exp2_integral(typingctx, k):
    """2^k, exactly, for an integral float64 ``k`` in [-1022, 1023]: k + 1023 shifted into the
    exponent field. Arithmetic on the float's bits, so a loop of them vectorizes; an int
    conversion and a table lookup (what ``2.0 ** int(k)`` needs) are scalar on AVX2."""
    if not isinstance(k, types.Float):
        return None

    def codegen(context, builder, signature, args):
        word = ir.IntType(64)
        biased = builder.fadd(args[0], ir.Constant(ir.DoubleType(), _EXPONENT_MAGIC))
        exponent = builder.shl(builder.bitcast(biased, word), ir.Constant(word, 52))
        return builder.bitcast(exponent, ir.DoubleType())

    return types.float64(types.float64), codegen


@njit(cache=True, error_model="numpy", inline="always")
def _exp_nonneg(y):
    """exp(y) for 0 <= y <= 44 (what tanh needs)."""
    k = np.floor(y * _LOG2E + 0.5)  # a float: no int conversion in the loop
    r = (y - k * _LN2_HI) - k * _LN2_LO
    p = _INV_FACT[13]
    for n in range(12, -1, -1):
        p = p * r + _INV_FACT[n]
    return p * _exp2_integral(k)


@njit(cache=True, error_model="numpy", inline="always")
def tanh(x):
    """tanh(x) to within 2.3e-16 absolute, vectorizable (no libm call)."""
    a = min(abs(x), 22.0)  # tanh(22) == 1.0 in double precision
    t = 1.0 - 2.0 / (_exp_nonneg(2.0 * a) + 1.0)
    return t if x >= 0.0 else -t
