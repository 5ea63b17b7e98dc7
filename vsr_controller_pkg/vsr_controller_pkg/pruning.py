"""Synaptic pruning of batched MLPs during a robot's life (paper §4, Algorithm 1).

A pruning variant is a :class:`PruneSpec`: a *criterion* that ranks connections (ascending, lowest
pruned first), a *rate* ρ and a *scope* that partitions the connections; in every partition the
first ⌊|h|·ρ⌋ connections of the ranking are switched off. Connections include the biases (a bias
is a connection from a constant-1 source), exactly as in θ.

:class:`PrunableMLP` runs a batch of robots' networks step by step, gathers the statistics the
data-driven criteria need from t = 0 until the pruning time t_p, prunes at t_p and from then on
runs with the effective parameters ``θ·mask`` (plus, for signal-variance, the bias compensation).
θ itself is never modified: evolution is Darwinian with respect to pruning (§5.2).

Decisions where the paper is silent, or where 2D-VSR-Sim (docs/simulator.md §8) differs:

* Signal of a connection = source activation × current weight; a bias's source is 1, so its signal
  statistics are (w, |w|, 0) before pruning — the same values 2D-VSR-Sim keeps frozen for biases.
* Statistics are exact per-connection running mean, mean of |signal| and (population) variance,
  but computed cheaply: before pruning every weight is constant, so for the connection j → i,
  mean(w·a_j) = w·mean(a_j), mean|w·a_j| = |w|·mean|a_j| and var(w·a_j) = w²·var(a_j). Only the
  ``Σ n_{l−1}`` source activations go through Welford's update each step (for 35-35-10, 70 values
  per robot instead of 1 620). With ``reprune_every_step`` the weights change after t_p, so there
  the factored statistics are turned into per-connection ones at the first pruning and updated
  connection by connection from then on, as 2D-VSR-Sim does (biases too, with their current
  effective value as signal, where 2D-VSR-Sim keeps their statistics frozen).
* Signal-variance compensation (paper: "add the signal mean of the pruned connection to the bias
  of the neuron it goes to", i.e. the connection carries its mean as a constant). A bias is itself
  a connection of constant signal, variance 0, so signal-variance ranks the biases first. A pruned
  bias is zeroed and carries nothing (2D-VSR-Sim's ``PruningMultiLayerPerceptron.prune`` guards
  the compensation with ``k != 0``; compensating a bias by its own mean would leave it unchanged
  while counting it as pruned). In formulas, the effective bias of neuron i is
  ``w_bias·mask_bias + Σ_{j pruned, j not the bias} mean(s_ij)``. ``compensate_variance=False``
  drops the compensation altogether (every pruned connection simply zeroed).
* Number pruned per partition: ⌊|h|·ρ + 1e-9⌋ (``rounding="floor"``, the paper), so that a count
  that is an integer in exact arithmetic (100·0.29 = 29, 38·(14·0.75/19) = 21) is not lost to the
  rounding error of the product; ``rounding="round"`` is 2D-VSR-Sim's ``Math.round``,
  ⌊|h|·ρ + 0.5⌋.
* Ties in the ranking: lower θ index first (a stable sort on the connection index).
* Random criterion: each robot draws one uniform score per connection from
  ``numpy.random.default_rng(seed)``, once, at its first pruning; the same seed gives the same
  order, whatever the batch (2D-VSR-Sim seeds its order from θ, so it is also fixed per network).
* Timing, as in 2D-VSR-Sim: at the first step with t ≥ t_p the network is pruned *before* computing
  that step's output, so the statistics cover the steps with t < t_p. ``reprune_every_step``
  (2D-VSR-Sim's behaviour) prunes again before every later step, cumulatively, with statistics that
  keep accumulating from the pruned network's signals; compensation is applied once, to newly
  pruned connections only.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache
from itertools import pairwise

import numpy as np

from vsr_sim_pkg.arrays import aligned_copy, aligned_zeros
from vsr_sim_pkg.errors import VsrInputError

from .kernels import connection_welford, select_lowest, select_newly_lowest, welford_update
from .mlp import MLP, check_sizes, layer_slices, theta_batch

__all__ = [
    "CRITERIA",
    "DATA_DRIVEN_CRITERIA",
    "ROUNDINGS",
    "SCOPES",
    "ConnectionLayout",
    "PrunableMLP",
    "PruneSpec",
    "PruningStateError",
    "RunningStats",
    "connection_layout",
    "n_pruned",
    "parse_prune_spec",
    "partition_bounds",
    "partition_ranks",
    "select_pruned",
]

CRITERIA: tuple[str, ...] = (
    "weight",
    "signal-mean",
    "abs-signal-mean",
    "signal-variance",
    "random",
)
DATA_DRIVEN_CRITERIA: frozenset[str] = frozenset(
    {"signal-mean", "abs-signal-mean", "signal-variance"}
)
SCOPES: tuple[str, ...] = ("network", "layer", "neuron")
ROUNDINGS: tuple[str, ...] = ("floor", "round")
_FLOOR_SLACK = 1e-9


class PruningStateError(RuntimeError):
    """A pruning request that the network's current state cannot honour (no data yet, pruned)."""


@dataclass(frozen=True)
class PruneSpec:
    """One pruning variant: ``criterion`` (see :data:`CRITERIA`), ``rate`` ρ ∈ [0, 1], ``scope``."""

    criterion: str
    rate: float
    scope: str = "network"

    def __post_init__(self) -> None:
        if self.criterion not in CRITERIA:
            raise VsrInputError(
                f"unknown pruning criterion {self.criterion!r}: allowed {', '.join(CRITERIA)}"
            )
        if self.scope not in SCOPES:
            raise VsrInputError(
                f"unknown pruning scope {self.scope!r}: allowed {', '.join(SCOPES)}"
            )
        rate = self.rate
        if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)):
            raise VsrInputError(f"pruning rate must be a number in [0, 1]: got {rate!r}")
        rate = float(rate)
        if not 0.0 <= rate <= 1.0:  # also rejects NaN
            raise VsrInputError(f"pruning rate must be in [0, 1]: got {rate!r}")
        object.__setattr__(self, "rate", rate)

    @property
    def data_driven(self) -> bool:
        """Whether the criterion needs signal statistics (the paper's "data-driven" heuristics)."""
        return self.criterion in DATA_DRIVEN_CRITERIA

    def __str__(self) -> str:
        return f"{self.criterion}:{self.rate!r}:{self.scope}"


def parse_prune_spec(text: str) -> PruneSpec:
    """``"CRITERION:RATE[:SCOPE]"`` (the CLI's ``--prune``) as a :class:`PruneSpec`.

    >>> parse_prune_spec("weight:0.5:neuron")
    PruneSpec(criterion='weight', rate=0.5, scope='neuron')
    """
    if not isinstance(text, str):
        raise VsrInputError(f"pruning spec must be a string CRITERION:RATE[:SCOPE]: got {text!r}")
    parts = text.strip().split(":")
    if len(parts) not in (2, 3):
        raise VsrInputError(
            f"pruning spec {text!r} must be CRITERION:RATE[:SCOPE], e.g. weight:0.5:network"
        )
    try:
        rate = float(parts[1])
    except ValueError:
        raise VsrInputError(
            f"pruning rate {parts[1]!r} in {text!r} is not a number: allowed a number in [0, 1]"
        ) from None
    return PruneSpec(parts[0].strip(), rate, parts[2].strip() if len(parts) == 3 else "network")


def n_pruned(
    size: int | np.ndarray, rate: float | np.ndarray, rounding: str = "floor"
) -> np.ndarray:
    """How many of a partition's ``size`` connections ρ prunes: ⌊size·ρ⌋ (or Java's round)."""
    if rounding not in ROUNDINGS:
        raise VsrInputError(f"unknown rounding {rounding!r}: allowed {', '.join(ROUNDINGS)}")
    size_a = np.asarray(size, dtype=np.int64)
    x = size_a * np.asarray(rate, dtype=np.float64)
    n = np.floor(x + (_FLOOR_SLACK if rounding == "floor" else 0.5)).astype(np.int64)
    return np.clip(n, 0, size_a)


@dataclass(frozen=True)
class ConnectionLayout:
    """Where every θ entry sits in the network; all arrays have length p, in θ order."""

    sizes: tuple[int, ...]
    #: destination layer of each connection (0 = first layer after the inputs)
    layer: np.ndarray
    #: destination neuron, numbered over all non-input neurons in θ order
    neuron: np.ndarray
    #: True for biases
    is_bias: np.ndarray
    #: column of the source activation in :attr:`MLP.sources`; biases point one past the end,
    #: where callers put the constant-1 source
    source: np.ndarray
    #: θ index of the bias of each non-input neuron
    bias_index: np.ndarray

    @property
    def n_params(self) -> int:
        """Number of connections (= length of θ)."""
        return int(self.layer.size)

    def partition(self, scope: str) -> np.ndarray:
        """Partition id of each connection under ``scope`` (Algorithm 1's ``partition``)."""
        if scope == "network":
            return np.zeros(self.n_params, dtype=np.int64)
        if scope == "layer":
            return self.layer.copy()
        if scope == "neuron":
            return self.neuron.copy()
        raise VsrInputError(f"unknown pruning scope {scope!r}: allowed {', '.join(SCOPES)}")


def connection_layout(sizes: Sequence[int]) -> ConnectionLayout:
    """Build the :class:`ConnectionLayout` of a topology."""
    s = check_sizes(sizes)
    layer, neuron, is_bias, source = [], [], [], []
    n_sources = sum(s[:-1])
    src_start = 0
    neuron_start = 0
    for li, (m, n) in enumerate(pairwise(s)):
        cols = np.arange(m + 1)
        layer.append(np.full(n * (m + 1), li))
        neuron.append(np.repeat(np.arange(neuron_start, neuron_start + n), m + 1))
        is_bias.append(np.tile(cols == 0, n))
        source.append(np.tile(np.where(cols == 0, n_sources, src_start + cols - 1), n))
        src_start += m
        neuron_start += n
    is_b = np.concatenate(is_bias)
    return ConnectionLayout(
        sizes=s,
        layer=np.concatenate(layer).astype(np.int64),
        neuron=np.concatenate(neuron).astype(np.int64),
        is_bias=is_b,
        source=np.concatenate(source).astype(np.int64),
        bias_index=np.flatnonzero(is_b),
    )


def _stable_argsort(x: np.ndarray) -> np.ndarray:
    """``argsort`` along the last axis with ties in index order, at introsort speed.

    A stable float sort (timsort) is ~4× slower than introsort; introsort orders rows without
    ties exactly as a stable sort would, so only rows that have ties are sorted again stably.
    """
    order = np.argsort(x, axis=-1)
    xs = np.take_along_axis(x, order, axis=-1)
    tied = (np.diff(xs, axis=-1) == 0).any(axis=-1) | np.isnan(xs).any(axis=-1)
    if tied.any():
        order[tied] = np.argsort(x[tied], axis=-1, kind="stable")
    return order


def _segments(sizes: tuple[int, ...], scope: str) -> list[tuple[slice, int, int]]:
    """Scope as (θ slice, number of partitions, partition size): partitions are contiguous in θ."""
    slices = layer_slices(sizes)
    if scope == "network":
        p = slices[-1].stop
        return [(slice(0, p), 1, p)]
    if scope == "layer":
        return [(sl, 1, sl.stop - sl.start) for sl in slices]
    if scope == "neuron":
        return [(sl, n, m + 1) for sl, (m, n) in zip(slices, pairwise(sizes))]
    raise VsrInputError(f"unknown pruning scope {scope!r}: allowed {', '.join(SCOPES)}")


def _segment_ranks(
    scores: np.ndarray, sizes: Sequence[int], scope: str
) -> Iterator[tuple[slice, np.ndarray]]:
    """Per contiguous run of θ: its slice and the ranks ``[B, n_parts, |h|]`` within partitions."""
    s = check_sizes(sizes)
    sc = np.asarray(scores, dtype=np.float64)
    p = layer_slices(s)[-1].stop
    if sc.ndim != 2 or sc.shape[1] != p:
        raise VsrInputError(f"scores must have shape [B, {p}]: got {list(sc.shape)}")
    b = sc.shape[0]
    for sl, n_parts, size in _segments(s, scope):
        order = _stable_argsort(sc[:, sl].reshape(b, n_parts, size))
        rank = np.empty_like(order)
        np.put_along_axis(rank, order, np.broadcast_to(np.arange(size), order.shape), axis=-1)
        yield sl, rank


def partition_ranks(
    scores: np.ndarray, sizes: Sequence[int], scope: str
) -> tuple[np.ndarray, np.ndarray]:
    """Rank of every connection within its partition (0 = lowest score; ties in θ order).

    Returns ``rank`` ``[B, p]`` and the size ``|h|`` of each connection's partition ``[p]``.
    Every scope's partitions are contiguous runs of θ (a layer, a neuron's bias and weights),
    so each run is a reshape and one sort along the last axis: no loop over robots or partitions.
    """
    sc = np.asarray(scores, dtype=np.float64)
    rank = np.empty(sc.shape, dtype=np.int64)
    part_size = np.empty(sc.shape[-1], dtype=np.int64)
    for sl, r in _segment_ranks(sc, sizes, scope):
        rank[:, sl] = r.reshape(sc.shape[0], -1)
        part_size[sl] = r.shape[-1]
    return rank, part_size


def select_pruned(
    scores: np.ndarray,
    sizes: Sequence[int],
    scope: str,
    rates: float | np.ndarray,
    rounding: str = "floor",
) -> np.ndarray:
    """Algorithm 1 for a batch: ``[B, p]`` True for the connections the variant prunes.

    ``scores`` ``[B, p]`` (θ order), ``rates`` a scalar or ``[B]``: in every partition h of robot
    b, the ``n_pruned(|h|, ρ_b)`` connections of lowest score; equal scores in θ order (the
    connections :func:`partition_ranks` ranks below the count, found without sorting).
    """
    sc, bounds, budget = _selection(scores, sizes, scope, rates, rounding)
    chosen = np.empty(sc.shape, dtype=bool)
    select_lowest(sc, bounds, budget, chosen)
    return chosen


def select_newly_pruned(
    scores: np.ndarray,
    sizes: Sequence[int],
    scope: str,
    rates: float | np.ndarray,
    rounding: str,
    active: np.ndarray,
) -> np.ndarray:
    """``select_pruned(...) & active``, for re-pruning: the still ``active`` connections that
    the variant chooses now, in two passes per partition where nothing changes (the usual case;
    :func:`.kernels.select_newly_lowest`)."""
    sc, bounds, budget = _selection(scores, sizes, scope, rates, rounding)
    new = np.empty(sc.shape, dtype=bool)
    select_newly_lowest(sc, bounds, budget, np.ascontiguousarray(active, dtype=bool), new)
    return new


def _selection(scores: np.ndarray, sizes: Sequence[int], scope: str, rates: float | np.ndarray,
               rounding: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Checked scores ``[B, p]``, the partitions' bounds in θ and each row's count per
    partition."""
    s = check_sizes(sizes)
    sc = np.ascontiguousarray(scores, dtype=np.float64)
    p = layer_slices(s)[-1].stop
    if sc.ndim != 2 or sc.shape[1] != p:
        raise VsrInputError(f"scores must have shape [B, {p}]: got {list(sc.shape)}")
    bounds = partition_bounds(s, scope)
    rate = np.broadcast_to(np.asarray(rates, dtype=np.float64), (sc.shape[0],))
    budget = np.ascontiguousarray(n_pruned(np.diff(bounds)[None, :], rate[:, None], rounding))
    return sc, bounds, budget


@lru_cache(maxsize=64)
def partition_bounds(sizes: tuple[int, ...], scope: str) -> np.ndarray:
    """Where each partition of ``scope`` starts in θ, and θ's end (they are contiguous)."""
    starts = [sl.start + i * size for sl, n_parts, size in _segments(sizes, scope)
              for i in range(n_parts)]  # fmt: skip
    bounds = np.array([*starts, layer_slices(sizes)[-1].stop], dtype=np.int64)
    bounds.setflags(write=False)
    return bounds


class RunningStats:
    """Welford's running mean and variance, plus the running mean of |x|, of a fixed-shape signal.

    Welford's update is used (rather than sums of x and x²) because it is numerically stable over
    thousands of steps of signals with a large mean; everything is updated in place.
    """

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.n: int = 0
        self.mean = aligned_zeros(shape)
        self.abs_mean = aligned_zeros(shape)
        self.m2 = aligned_zeros(shape)

    def update(self, x: np.ndarray) -> None:
        """Add one sample ``x`` (same shape, 2-D) with the compiled update the episode loop uses."""
        self.n += 1
        welford_update(self.n, np.ascontiguousarray(x, dtype=np.float64), self.mean,
                       self.abs_mean, self.m2)  # fmt: skip

    @property
    def variance(self) -> np.ndarray:
        """Population variance M2/n (zeros before any sample); only the ranking uses it."""
        return self.m2 / self.n if self.n else np.zeros_like(self.m2)


def _as_specs(spec: object, batch: int) -> tuple[PruneSpec, ...] | None:
    if spec is None:
        return None
    if isinstance(spec, (PruneSpec, str)):
        spec = [spec] * batch
    try:
        items = list(spec)  # type: ignore[call-overload]
    except TypeError:
        raise VsrInputError(
            f"pruning spec must be a PruneSpec, a string or a list: got {spec!r}"
        ) from None
    if len(items) != batch:
        raise VsrInputError(f"need one pruning spec per robot ({batch}): got {len(items)}")
    out = []
    for s in items:
        if isinstance(s, str):
            s = parse_prune_spec(s)
        if not isinstance(s, PruneSpec):
            raise VsrInputError(f"pruning spec must be a PruneSpec or a string: got {s!r}")
        out.append(s)
    return tuple(out)


def per_robot_seeds(seeds: int | Sequence[int] | np.ndarray, batch: int) -> list[int]:
    """One non-negative seed per robot: an int for all of them, or ``batch`` ints."""
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        values = [int(seeds)] * batch
    else:
        try:
            values = [int(s) for s in seeds]  # type: ignore[union-attr]
        except (TypeError, ValueError):
            raise VsrInputError(
                f"seeds must be an integer or {batch} integers: got {seeds!r}"
            ) from None
        if len(values) != batch:
            raise VsrInputError(f"need one seed per robot ({batch}): got {len(values)}")
    if any(v < 0 for v in values):
        raise VsrInputError(f"seeds must be non-negative integers: got {seeds!r}")
    return values


class PrunableMLP:
    """A batch of B MLPs that gather signal statistics and prune themselves at ``t_prune_s``.

    ``spec`` is one :class:`PruneSpec` (or ``"CRITERION:RATE[:SCOPE]"``) for all robots, a
    sequence of B of them (robots may differ in criterion, scope and rate — the static experiment
    runs all 300 variants of a network as one batch), or None for no pruning. ``t_prune_s=None``
    never prunes by itself: call :meth:`prune` (the ROS service does). ``seeds`` (one int for all,
    or B ints) seed the random criterion. Switches for 2D-VSR-Sim's behaviour: ``rounding="round"``,
    ``reprune_every_step=True``, ``compensate_variance=False`` (its compensation is a no-op, so a
    pruned connection, a bias included, is simply zeroed). Per step, :meth:`step` is one forward
    pass plus, while statistics are being gathered, one Welford update of the ``[B, Σ n_{l−1}]``
    source activations.
    """

    def __init__(
        self,
        sizes: Sequence[int],
        theta: np.ndarray | Sequence[float],
        spec: PruneSpec | str | Sequence[PruneSpec | str] | None = None,
        *,
        t_prune_s: float | None = None,
        seeds: int | Sequence[int] | np.ndarray = 0,
        tanh_inputs: bool = False,
        rounding: str = "floor",
        reprune_every_step: bool = False,
        compensate_variance: bool = True,
    ) -> None:
        self.sizes = check_sizes(sizes)
        self._theta = theta_batch(theta, self.sizes)  # the genotype: read, never written
        self._theta.setflags(write=False)
        self.mlp = MLP(self.sizes, self._theta, tanh_inputs=tanh_inputs)
        self.batch_size = self.mlp.batch_size
        self.layout = connection_layout(self.sizes)
        self.specs = _as_specs(spec, self.batch_size)
        if rounding not in ROUNDINGS:
            raise VsrInputError(f"unknown rounding {rounding!r}: allowed {', '.join(ROUNDINGS)}")
        self.rounding = rounding
        if t_prune_s is not None:
            if isinstance(t_prune_s, bool) or not isinstance(t_prune_s, (int, float, np.number)):
                raise VsrInputError(
                    f"t_prune_s must be a number of seconds >= 0: got {t_prune_s!r}"
                )
            if not (math.isfinite(float(t_prune_s)) and float(t_prune_s) >= 0.0):
                raise VsrInputError(f"t_prune_s must be a finite number >= 0: got {t_prune_s!r}")
            t_prune_s = float(t_prune_s)
        self.t_prune_s = t_prune_s
        self.compensate_variance = bool(compensate_variance)
        self._seeds = per_robot_seeds(seeds, self.batch_size)
        if self.specs is not None:
            self._criterion = np.array([CRITERIA.index(s.criterion) for s in self.specs])
            self._rates = np.array([s.rate for s in self.specs])
            self._scope = np.array([SCOPES.index(s.scope) for s in self.specs])
            self._needs_stats = any(s.data_driven for s in self.specs)
        else:
            self._needs_stats = False
        # Re-pruning moves nothing unless signal statistics move the ranking: under weight the
        # pruned connections are the zeros, exactly as many as the count, so they are chosen
        # again; random draws its scores once per life. So only a data-driven criterion
        # re-prunes, and the others keep the once-pruned network (and the compiled loop).
        self.reprune_every_step = bool(reprune_every_step) and self._needs_stats
        self.reset()

    # ----------------------------------------------------------------------------------- state
    def reset(self) -> None:
        """Start a new life: all connections active, no statistics, not pruned."""
        b, p = self.batch_size, self.layout.n_params
        self._mask = np.ones((b, p), dtype=bool)
        self._eff = aligned_copy(self._theta)
        self.mlp.set_theta(self._eff)
        self._src_stats = RunningStats(self.mlp.source_table.shape) if self._needs_stats else None
        self._conn_stats: RunningStats | None = None
        self._random_scores: np.ndarray | None = None
        self._pruned = False

    @property
    def pruned(self) -> bool:
        """Whether :meth:`prune` has run in this life."""
        return self._pruned

    @property
    def collecting(self) -> bool:
        """Whether the next step will update the signal statistics."""
        return self._needs_stats and (self.reprune_every_step or not self._pruned)

    @property
    def source_statistics(self) -> RunningStats | None:
        """The per-source statistics the next step updates (None: it updates none, or it updates
        per-connection ones), for a compiled loop that runs this network's steps."""
        if not self.collecting or self._conn_stats is not None:
            return None
        return self._src_stats

    @property
    def n_observed(self) -> int:
        """Steps that went into the signal statistics so far."""
        stats = self._conn_stats or self._src_stats
        return stats.n if stats is not None else 0

    @property
    def theta(self) -> np.ndarray:
        """The genotype θ ``[B, p]`` (read-only view; pruning never changes it)."""
        return self._theta

    @property
    def mask(self) -> np.ndarray:
        """``[B, p]`` True where a connection is still active (θ order)."""
        return self._mask.copy()

    @property
    def effective_theta(self) -> np.ndarray:
        """The parameters the network runs with: θ·mask, plus signal-variance compensation."""
        return self._eff.copy()

    @property
    def total_connections(self) -> int:
        """Connections of the dense network, biases included (= p)."""
        return self.layout.n_params

    @property
    def active_connections(self) -> np.ndarray:
        """``[B]`` connections not pruned."""
        return self._mask.sum(axis=1)

    @property
    def dense_multiply_adds(self) -> int:
        """Operations per step of the dense network: one multiply-add per connection (= p)."""
        return self.layout.n_params

    @property
    def multiply_adds(self) -> np.ndarray:
        """``[B]`` operations per step of a sparse evaluation of the pruned network.

        One per non-zero effective parameter (a weight costs a multiply-add, a bias an add; both
        count one). It can exceed :attr:`active_connections` under signal-variance, whose pruned
        biases keep a constant term.
        """
        return np.count_nonzero(self._eff, axis=1)

    # -------------------------------------------------------------------------------- stepping
    def step(self, x: np.ndarray, t_s: float) -> np.ndarray:
        """Outputs ``[B, n_out]`` for inputs ``[B, n_in]`` at life time ``t_s``.

        Prunes first if ``t_s ≥ t_prune_s`` (once, or every step with ``reprune_every_step``);
        then computes the outputs and, while collecting, updates the statistics. A data-driven
        criterion with ``t_prune_s`` at or before the first step raises
        :class:`PruningStateError` (there is nothing to rank by).
        """
        if (
            self.t_prune_s is not None
            and self.specs is not None
            and t_s >= self.t_prune_s
            and (self.reprune_every_step or not self._pruned)
        ):
            self.prune()
        y = self.mlp.forward(x)
        if self.collecting:
            if self._conn_stats is not None:
                self.observe_last_step()
            elif self._src_stats is not None:
                self._src_stats.update(self.mlp.source_table)
        return y

    def kernel_repruning(self) -> tuple[np.ndarray, ...] | None:
        """The arrays :func:`.kernels.reprune_step` re-prunes this network with inside a
        compiled loop (the statistics' count in a 1-element array: read it back with
        :meth:`kernel_repruned`), or None where that does not apply: not re-pruning, before
        the first pruning, a batch whose criteria are not all data-driven or whose scopes
        differ, or signal-variance with compensation (those re-prune in Python)."""
        st = self._conn_stats
        names = {CRITERIA[c] for c in self._criterion}
        if (
            st is None
            or not self.reprune_every_step
            or not names <= DATA_DRIVEN_CRITERIA
            or (self.compensate_variance and "signal-variance" in names)
            or len(np.unique(self._scope)) != 1
        ):
            return None
        bounds = partition_bounds(self.sizes, SCOPES[int(self._scope[0])])
        budget = n_pruned(np.diff(bounds)[None, :], self._rates[:, None], self.rounding)
        return (self._eff, self.layout.source, st.mean, st.abs_mean, st.m2,
                np.array([st.n], dtype=np.int64), self._criterion.astype(np.int64), bounds,
                np.ascontiguousarray(budget), self._mask, np.zeros_like(self._mask),
                np.empty_like(self._eff))  # fmt: skip

    def kernel_repruned(self, arrays: tuple[np.ndarray, ...]) -> None:
        """Take back the statistics' count after a compiled loop re-pruned with ``arrays``
        (:meth:`kernel_repruning`); the statistics themselves were updated in place."""
        assert self._conn_stats is not None
        self._conn_stats.n = int(arrays[5][0])

    def observe_last_step(self) -> None:
        """Add the last forward pass's connection signals to the per-connection statistics
        (kept after a first pruning under ``reprune_every_step``; a compiled loop that runs this
        network's steps calls it after each of them)."""
        st = self._conn_stats
        if st is None:
            raise PruningStateError("no per-connection statistics: not re-pruning")
        st.n += 1
        connection_welford(st.n, self.mlp.source_table, self.layout.source, self._eff,
                           st.mean, st.abs_mean, st.m2)  # fmt: skip

    def forward(self, x: np.ndarray) -> np.ndarray:
        """Outputs with the current (possibly pruned) parameters, touching no statistics."""
        return self.mlp.forward(x)

    # --------------------------------------------------------------------------------- pruning
    def signal_statistics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-connection signal (mean, mean of |·|, variance), each ``[B, p]`` in θ order."""
        if self._conn_stats is not None:
            st = self._conn_stats
            return st.mean.copy(), st.abs_mean.copy(), st.variance
        if self._src_stats is None:
            raise PruningStateError(
                "this network gathers no signal statistics (no data-driven criterion in its specs)"
            )
        if self._src_stats.n == 0:
            raise PruningStateError("no signal statistics yet: the network has not run a step")
        st = self._src_stats
        # The statistics describe the steps before the first pruning, when the weights were θ
        # throughout, so each statistic factors (module docs).
        w = self._theta
        return (  # the statistics are [source, robot], as MLP.source_table
            self._times_source(w, st.mean.T, 1.0),
            self._times_source(np.abs(w), st.abs_mean.T, 1.0),
            self._times_source(np.square(w), st.variance.T, 0.0),
        )

    def _times_source(self, w: np.ndarray, per_source: np.ndarray, bias_value: float) -> np.ndarray:
        """``[B, p]``: each connection's ``w`` times its source's value (``bias_value`` for biases).

        Layer by layer with broadcasting over the neurons: no gather of a ``[B, p]`` index array.
        """
        b = self.batch_size
        out = np.empty_like(w)
        for sl, src, (m, n) in zip(
            layer_slices(self.sizes), self.mlp.source_slices, pairwise(self.sizes)
        ):
            ext = np.empty((b, 1, m + 1))
            ext[:, 0, 0] = bias_value  # θ order within a neuron: [bias, w from source 0, …]
            ext[:, 0, 1:] = per_source[:, src]
            out[:, sl] = (w[:, sl].reshape(b, n, m + 1) * ext).reshape(b, -1)
        return out

    def _random(self) -> np.ndarray:
        if self._random_scores is None:
            p = self.layout.n_params
            cache: dict[int, np.ndarray] = {}
            rows = []
            for seed, crit in zip(self._seeds, self._criterion, strict=True):
                if CRITERIA[crit] != "random":
                    rows.append(np.zeros(p))
                    continue
                if seed not in cache:  # prune time only: a loop over robots costs nothing here
                    cache[seed] = np.random.default_rng(seed).random(p)
                rows.append(cache[seed])
            self._random_scores = np.stack(rows)
        return self._random_scores

    def prune(self) -> np.ndarray:
        """Apply Algorithm 1 now; returns ``[B, p]`` True for the connections pruned by this call.

        Raises :class:`PruningStateError` when no pruning is configured, when the network was
        already pruned (unless ``reprune_every_step``), or when a data-driven criterion has no
        statistics yet.
        """
        if self.specs is None:
            raise PruningStateError("no pruning configured for this network")
        if self._pruned and not self.reprune_every_step:
            raise PruningStateError("the network is already pruned (pruning happens once)")
        if self._needs_stats and self.n_observed == 0:
            raise PruningStateError(
                "no signal statistics yet: a data-driven criterion needs at least one step"
            )
        crit = self._criterion
        used = {CRITERIA[c] for c in np.unique(crit)}
        mean = abs_mean = variance = None
        if used & DATA_DRIVEN_CRITERIA:
            mean, abs_mean, variance = self.signal_statistics()
        by_criterion = {
            "weight": lambda: np.abs(self._eff),
            "signal-mean": lambda: mean,
            "abs-signal-mean": lambda: abs_mean,
            "signal-variance": lambda: variance,
            "random": self._random,
        }
        if len(used) == 1:  # the usual case: one criterion for the whole batch
            scores = by_criterion[next(iter(used))]()
        else:
            scores = np.empty_like(self._eff)
            for name in used:
                rows = crit == CRITERIA.index(name)
                scores[rows] = by_criterion[name]()[rows]

        repruning = self._pruned  # then only still active connections can be new
        new = np.zeros_like(self._mask)
        for si in np.unique(self._scope):  # at most three groups of robots
            rows = slice(None) if (self._scope == si).all() else self._scope == si
            args = (scores[rows], self.sizes, SCOPES[si], self._rates[rows], self.rounding)
            if repruning:
                new[rows] = select_newly_pruned(*args, self._mask[rows])
            else:
                new[rows] = select_pruned(*args) & self._mask[rows]
        if repruning and not new.any():
            return new  # the usual re-pruning: nothing moved, nothing to install
        if self.reprune_every_step and mean is not None and self._conn_stats is None:
            # From now on weights change, so per-connection statistics take over from here.
            conn = RunningStats(self._eff.shape)
            conn.n = self.n_observed
            conn.mean[...], conn.abs_mean[...] = mean, abs_mean
            conn.m2[...] = variance * conn.n
            self._conn_stats = conn

        eff = self._eff
        compensation = None
        if self.compensate_variance and mean is not None and "signal-variance" in used:
            rows = (crit == CRITERIA.index("signal-variance"))[:, None]
            # the k != 0 guard: a pruned bias is zeroed, it carries nothing into itself
            carried = np.where(new & rows & ~self.layout.is_bias[None, :], mean, 0.0)
            compensation = np.zeros((self.batch_size, self.layout.bias_index.size))
            n0 = 0
            for sl, n in zip(layer_slices(self.sizes), self.sizes[1:]):
                per_neuron = carried[:, sl].reshape(self.batch_size, n, -1)
                compensation[:, n0 : n0 + n] = per_neuron.sum(axis=2)
                n0 += n
        eff[new] = 0.0
        if compensation is not None:
            eff[:, self.layout.bias_index] += compensation
        self._mask &= ~new
        self.mlp.set_theta(eff)
        self._pruned = True
        return new
