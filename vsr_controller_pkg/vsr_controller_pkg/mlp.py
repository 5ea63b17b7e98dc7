"""Batched multilayer perceptrons: the networks inside the paper's controllers (§3.2).

Layout of θ (paper §3.2.1, 2D-VSR-Sim's ``MultiLayerPerceptron``): layer by layer, neuron by
neuron, each neuron ``[bias, w from source 0, w from source 1, …]``, so a network of layer sizes
``[n_0, …, n_L]`` has ``Σ_l n_l·(n_{l−1}+1)`` parameters. Every neuron, the output ones included,
applies tanh.

Everything takes a leading batch axis ``B``: controllers evaluate a whole ES population (B = 48) in
lockstep at 60 Hz, so the per-step path is one compiled call (:func:`.kernels.mlp_forward`), with
no Python loop over robots or connections. The compiled episode loop runs the same function, so a
controller stepped from Python and one run inside the loop give the same bits.

A robot's actions must not depend on the batch it is simulated in, or re-evaluating the best
individual alone would not reproduce its fitness. BLAS (``np.matmul``) chooses its blocking, hence
the order of the floating-point additions, from the matrix shapes, so it is not used: the kernel
computes each robot's row alone, summing each neuron's products in source order, and the tests
check batch-versus-single bit-identity directly.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np

from vsr_sim_pkg.arrays import aligned_zeros
from vsr_sim_pkg.errors import VsrInputError

from .kernels import mlp_forward, n_weights, transpose_weights

__all__ = [
    "MLP",
    "check_sizes",
    "forward",
    "layer_slices",
    "n_params",
    "pack",
    "theta_batch",
    "topology",
    "unpack",
]


def topology(n_in: int, n_out: int, n_layers: int) -> tuple[int, ...]:
    """Layer sizes of the paper's networks: ``n_layers`` hidden layers as wide as the input (§5.2).

    >>> topology(35, 10, 1)
    (35, 35, 10)
    """
    for name, value, low in (("n_in", n_in, 1), ("n_out", n_out, 1), ("n_layers", n_layers, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise VsrInputError(f"{name} must be an integer >= {low}: got {value!r}")
    return (int(n_in),) + (int(n_in),) * int(n_layers) + (int(n_out),)


def check_sizes(sizes: Sequence[int]) -> tuple[int, ...]:
    """Validate layer sizes ``[n_in, hidden…, n_out]`` and return them as a tuple of ints."""
    try:
        values = tuple(sizes)
    except TypeError:
        raise VsrInputError(f"layer sizes must be a sequence of integers: got {sizes!r}") from None
    if len(values) < 2:
        raise VsrInputError(
            f"layer sizes need at least an input and an output layer: got {list(values)!r}"
        )
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise VsrInputError(f"layer sizes must be integers >= 1: got {list(values)!r}")
    return tuple(int(v) for v in values)


def n_params(sizes: Sequence[int]) -> int:
    """Length of θ, ``Σ_l n_l·(n_{l−1}+1)`` (the +1 is each neuron's bias).

    >>> n_params((6, 5, 3))   # the worked example of §3.2.1
    53
    """
    s = check_sizes(sizes)
    return sum(n * (m + 1) for m, n in pairwise(s))


def layer_slices(sizes: Sequence[int]) -> tuple[slice, ...]:
    """The slice of θ holding each layer's ``n_l·(n_{l−1}+1)`` parameters, in θ order."""
    s = check_sizes(sizes)
    out: list[slice] = []
    start = 0
    for m, n in pairwise(s):
        out.append(slice(start, start + n * (m + 1)))
        start += n * (m + 1)
    return tuple(out)


def theta_batch(theta: np.ndarray | Sequence[float], sizes: Sequence[int]) -> np.ndarray:
    """θ as a float64 array ``[B, p]``; a 1-D θ is one robot (B = 1). Never aliases the input."""
    p = n_params(sizes)
    arr = np.array(theta, dtype=np.float64, copy=True)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != p or arr.shape[0] < 1:
        raise VsrInputError(
            f"theta must have shape [B, {p}] (or [{p}]) for layer sizes {list(sizes)}: "
            f"got shape {list(np.shape(theta))}"
        )
    if not np.all(np.isfinite(arr)):
        raise VsrInputError("theta must be finite: got NaN or infinite entries")
    return np.ascontiguousarray(arr)


def unpack(theta: np.ndarray | Sequence[float], sizes: Sequence[int]) -> list[np.ndarray]:
    """Per-layer weights ``W_l`` ``[B, n_l, n_{l−1}+1]`` (column 0 = bias), copied from θ."""
    s = check_sizes(sizes)
    th = theta_batch(theta, s)
    return [
        th[:, sl].reshape(th.shape[0], n, m + 1).copy()
        for sl, m, n in zip(layer_slices(s), s[:-1], s[1:])
    ]


def pack(weights: Sequence[np.ndarray]) -> np.ndarray:
    """Inverse of :func:`unpack`: θ ``[B, p]`` from per-layer ``[B, n_l, n_{l−1}+1]`` arrays."""
    if len(weights) < 1:
        raise VsrInputError("pack needs at least one layer of weights: got none")
    ws = [np.asarray(w, dtype=np.float64) for w in weights]
    b = ws[0].shape[0] if ws[0].ndim == 3 else -1
    for i, w in enumerate(ws):
        if w.ndim != 3 or w.shape[0] != b:
            raise VsrInputError(
                f"layer {i} weights must have shape [B={b}, n_l, n_(l-1)+1]: got {list(w.shape)}"
            )
        if i > 0 and w.shape[2] != ws[i - 1].shape[1] + 1:
            raise VsrInputError(
                f"layer {i} weights have {w.shape[2]} columns; the previous layer has "
                f"{ws[i - 1].shape[1]} neurons, so {ws[i - 1].shape[1] + 1} are needed"
            )
    return np.concatenate([w.reshape(b, -1) for w in ws], axis=1)


class MLP:
    """A batch of ``B`` same-topology MLPs with preallocated buffers for a fast per-step forward.

    The source activations of every layer (the possibly tanh-squashed inputs, then each hidden
    layer) live side by side in one ``[Σ_l n_{l−1}, B]`` array, :attr:`source_table` (robot
    innermost, as the kernel computes them; :attr:`sources` is its ``[B, Σ_l n_{l−1}]`` view),
    so pruning can update its running statistics of all layers with one elementwise update.
    """

    def __init__(
        self,
        sizes: Sequence[int],
        theta: np.ndarray | Sequence[float],
        *,
        tanh_inputs: bool = False,
    ) -> None:
        self.sizes: tuple[int, ...] = check_sizes(sizes)
        self.n_params: int = n_params(self.sizes)
        self.tanh_inputs: bool = bool(tanh_inputs)
        th = theta_batch(theta, self.sizes)
        self.batch_size: int = th.shape[0]
        starts = np.cumsum((0, *self.sizes[:-1]))
        #: Column range of each layer's source activations inside :attr:`sources`.
        self.source_slices: tuple[slice, ...] = tuple(
            slice(int(a), int(b)) for a, b in pairwise(starts)
        )
        #: ``[Σ_l n_{l−1}, B]`` source activations of the last forward pass (robot innermost).
        self.source_table: np.ndarray = aligned_zeros((int(starts[-1]), self.batch_size))
        self._out = aligned_zeros((self.batch_size, self.sizes[-1]))
        # the forward pass's scratch: a sum per robot, or per neuron for one robot
        self._acc = aligned_zeros(max(self.batch_size, *self.sizes))
        self._sizes = np.array(self.sizes, dtype=np.int64)
        self._theta = aligned_zeros((self.n_params, self.batch_size))  # robot innermost
        # one network's weights transposed, as its forward pass reads them (none for a batch)
        self._wt = aligned_zeros(n_weights(self._sizes) if self.batch_size == 1 else 0)
        self.set_theta(th)

    @property
    def sources(self) -> np.ndarray:
        """``[B, Σ_l n_{l−1}]`` view of :attr:`source_table`: each robot's source activations."""
        return self.source_table.T

    def set_theta(self, theta: np.ndarray | Sequence[float]) -> None:
        """Install new parameters ``[B, p]`` (same B); pruning uses it for the effective θ."""
        th = theta_batch(theta, self.sizes)
        if th.shape[0] != self.batch_size:
            raise VsrInputError(
                f"theta must keep the batch size {self.batch_size}: got {th.shape[0]} rows"
            )
        self._theta[...] = th.T
        if self._wt.size:
            transpose_weights(th[0], self._sizes, self._wt)

    @property
    def kernel_arguments(self) -> tuple[np.ndarray, ...]:
        """``(theta, sizes, sources, acc, wt)`` as :func:`.kernels.mlp_forward` takes them, with
        :attr:`tanh_inputs` (the network's own arrays: a compiled loop that runs it updates
        :attr:`source_table`, and sees a new θ installed by :meth:`set_theta`)."""
        return self._theta, self._sizes, self.source_table, self._acc, self._wt

    def forward(self, x: np.ndarray) -> np.ndarray:
        """Outputs ``[B, n_out]`` in (−1, 1) for inputs ``[B, n_in]``; fills :attr:`sources`."""
        xa = np.asarray(x, dtype=np.float64)
        if xa.shape != (self.batch_size, self.sizes[0]):
            raise VsrInputError(
                f"inputs must have shape [{self.batch_size}, {self.sizes[0]}]: "
                f"got {list(np.shape(x))}"
            )
        own = (self.source_table, self._out, self._acc)
        if not (xa.flags.c_contiguous and xa.flags.writeable) or any(
            np.may_share_memory(xa, a) for a in own
        ):  # one kernel signature (C-contiguous, writeable), and no input in the pass's output
            xa = np.array(xa, order="C")  # (the kernel's arrays must not overlap: NO_ALIAS)
        mlp_forward(self._theta, self._sizes, self.tanh_inputs, xa, self.source_table, self._out,
                    self._acc, self._wt)  # fmt: skip
        return self._out.copy()

    __call__ = forward


def forward(
    weights: Sequence[np.ndarray], x: np.ndarray, *, tanh_inputs: bool = False
) -> np.ndarray:
    """Stateless forward pass: per-layer ``W_l [B, n_l, n_{l−1}+1]`` and inputs ``[B, n_in]``.

    Runs the same kernel as :class:`MLP` (it builds one), so both give identical bits.
    """
    theta = pack(weights)
    sizes = [int(weights[0].shape[2]) - 1] + [int(w.shape[1]) for w in weights]
    return MLP(sizes, theta, tanh_inputs=tanh_inputs).forward(x)
