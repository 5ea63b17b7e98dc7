"""Arrays for the compiled kernels, their first element on a cache-line boundary.

numpy's allocator aligns a large array to 16 bytes only, so where an array starts within a
64-byte cache line is left to chance, and with it whether the kernels' vector loads (AVX-512:
64 bytes, one line) each touch one line or two. Rows of a batch of 8·k robots are whole lines,
so an array that starts on a line keeps every row on lines. Measured on batch-48 episodes
alternated in one process: 3–13 % faster with the world's, the physics scratch's and the
networks' arrays aligned, the same bits (only where the data lies changes, not the arithmetic).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

#: Bytes of one cache line (and of one AVX-512 vector).
ALIGNMENT = 64


def aligned_zeros(shape: int | tuple[int, ...], dtype: DTypeLike = np.float64) -> np.ndarray:
    """A C-contiguous array of zeros like ``np.zeros(shape, dtype)`` whose data starts on an
    :data:`ALIGNMENT`-byte boundary (a view into a slightly larger buffer)."""
    dt = np.dtype(dtype)
    dims = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    n = int(np.prod(dims, dtype=np.int64))
    spare = ALIGNMENT // dt.itemsize
    buffer = np.zeros(n + spare, dtype=dt)
    start = (-buffer.ctypes.data % ALIGNMENT) // dt.itemsize
    return buffer[start : start + n].reshape(dims)


def aligned_copy(a: ArrayLike, dtype: DTypeLike | None = None) -> np.ndarray:
    """A C-contiguous, writeable, aligned copy of ``a`` (as ``np.array(a, dtype)``)."""
    src = np.asarray(a, dtype=dtype)
    out = aligned_zeros(src.shape, src.dtype)
    out[...] = src
    return out


__all__ = ["ALIGNMENT", "aligned_copy", "aligned_zeros"]
