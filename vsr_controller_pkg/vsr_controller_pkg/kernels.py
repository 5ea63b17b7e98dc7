"""The controllers' compiled code: the network forward pass, the signal statistics, and the
in-process episode loop with the controller inside.

One forward pass and one statistics update exist, here, and every path runs them: the Python
step-by-step controllers (:class:`~vsr_controller_pkg.mlp.MLP`,
:class:`~vsr_controller_pkg.pruning.RunningStats`, hence the ROS controller nodes) call them once
per step, and :func:`episode_run` calls them inside its loop, many steps per call. The floats
of both paths are therefore the same by construction; ``tests/test_compiled_episode.py`` checks
it bit for bit on whole episodes anyway.

Why the hand-written loops give the same bits whatever the batch: every row (a robot's network)
is computed alone, neuron by neuron, summing its products in source order and adding the bias
last; no BLAS, no ``fastmath`` (LLVM may not reorder the additions), and tanh is
:func:`vsr_sim_pkg.numerics.tanh`, arithmetic only.

Layout, robot innermost as in the physics: ``theta[p, R]`` holds the effective parameters of
each row (a robot's network) in θ order (per neuron ``[bias, w from source 0, …]``), ``sources[S,
R]`` the source activations of every layer (inputs, possibly tanh-squashed, then each hidden
layer), the array the pruning statistics read; inputs ``x[R, n_in]`` and outputs ``out[R, n_out]``
are per robot. With the robot innermost a batch's inner loop runs over robots, so it vectorizes
(3.5× faster than row by row at R = 48) while every robot's sum keeps its own order; a single
robot runs neuron-innermost instead (a layer's sums side by side), the same operations in the same
order, reading its weights from a transposed copy (``wt``, kept by the network and by
:func:`reprune_step`), where a source's weights to a layer's neurons are contiguous.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from vsr_sim_pkg import (
    jit_cache,  # first: where the kernels are cached
    physics,
)
from vsr_sim_pkg.numerics import tanh
from vsr_sim_pkg.stepping import SENSE_CENTRE, apply_actuation, record_centre

#: Slack on ``t ≥ t_p`` (as :mod:`vsr_controller_pkg.controllers`: t accumulates 1/60 s).
T_SLACK_S = 1e-9
#: :func:`episode_run`'s outcomes (a value >= 0 is the flat index of a bad actuation).
RUN_DONE = -1
RUN_PRUNE_DUE = -2


@njit(cache=True, error_model="numpy", nogil=True, inline="always")
def n_weights(sizes):
    """A network's weights (its parameters less the biases): what ``wt`` holds."""
    total = 0
    for li in range(sizes.shape[0] - 1):
        total += sizes[li] * sizes[li + 1]
    return total


@njit(cache=True, error_model="numpy", nogil=True, inline="always")
def weight_slot(sizes, k):
    """Where θ entry ``k`` of one network sits in its transposed weights (:func:`mlp_forward`'s
    ``wt``), or -1 for a bias: layer by layer, the weights of source j to the layer's neurons
    side by side, ``wt[q_l + j·n_l + i]`` = the weight of neuron i from source j."""
    p0 = 0
    q0 = 0
    for li in range(sizes.shape[0] - 1):
        m = sizes[li]
        n = sizes[li + 1]
        if k < p0 + n * (m + 1):
            i, c = divmod(k - p0, m + 1)
            return -1 if c == 0 else q0 + (c - 1) * n + i
        p0 += n * (m + 1)
        q0 += n * m
    return -1


@njit(cache=True, error_model="numpy", nogil=True, **jit_cache.NO_REFCOUNTS)
def transpose_weights(theta, sizes, wt):
    """One network's θ (``theta[p]``) into its transposed weights ``wt``, laid out as
    :func:`weight_slot` says (the biases are not copied)."""
    for k in range(theta.shape[0]):
        q = weight_slot(sizes, k)
        if q >= 0:
            wt[q] = theta[k]


@njit(cache=True, error_model="numpy", nogil=True, **jit_cache.NO_ALIAS,
      **jit_cache.NO_REFCOUNTS)  # fmt: skip
def mlp_forward(theta, sizes, tanh_inputs, x, sources, out, acc, wt):
    """``out[R, n_out]`` = the networks' outputs for inputs ``x[R, n_in]``; fills ``sources``.

    ``acc`` is scratch of at least max(R, n_in, the widest layer) floats. Each robot's neuron sums
    ``Σ_j w_j·s_j`` in source order from 0, adds the bias, then tanh: the same floats for R = 1
    and any R. R > 1 runs robot-innermost; R = 1 runs neuron-innermost (``acc[i]``: neuron i's
    sum), so that a layer's neurons are independent chains of additions that the CPU overlaps
    and its tanh are one loop that vectorizes (one 35-35-10 network 2.7× faster than neuron by
    neuron, where each sum waits on the one before). For R = 1 the weights come from ``wt``,
    θ's weights transposed (:func:`weight_slot`; the biases stay in θ), so that a source's
    weights to a layer's neurons are contiguous and their products vectorize; R > 1 ignores it.
    Its arrays must not overlap (:data:`vsr_sim_pkg.jit_cache.NO_ALIAS`: the loops over robots
    vectorize without overlap checks; a 48-robot pass took 0.89 of its time, 8 robots 0.77).
    """
    n_rows = theta.shape[1]
    n_layers = sizes.shape[0] - 1
    for li in range(n_layers + 1):
        if acc.shape[0] < max(n_rows, sizes[li]):
            raise ValueError("mlp_forward: acc holds fewer floats than max(R, widest layer)")
    if n_rows == 1 and wt.shape[0] != n_weights(sizes):
        raise ValueError("mlp_forward: one network's pass needs its transposed weights wt")
    if n_rows == 1:  # through acc: a contiguous loop of tanh vectorizes
        for j in range(sizes[0]):
            acc[j] = x[0, j]
        if tanh_inputs:
            for j in range(sizes[0]):
                acc[j] = tanh(acc[j])
        for j in range(sizes[0]):
            sources[j, 0] = acc[j]
    else:
        for r in range(n_rows):  # the transposition first, then tanh over contiguous rows
            for j in range(sizes[0]):
                sources[j, r] = x[r, j]
        if tanh_inputs:
            for j in range(sizes[0]):
                src = sources[j]
                for r in range(n_rows):
                    src[r] = tanh(src[r])
    p0 = 0
    s0 = 0
    q0 = 0
    for li in range(n_layers):
        m = sizes[li]
        n = sizes[li + 1]
        stride = m + 1  # a neuron's parameters: [bias, w from source 0, ...]
        last = li == n_layers - 1
        if n_rows == 1:
            for i in range(n):
                acc[i] = 0.0
            for j in range(m):
                sj = sources[s0 + j, 0]
                w = wt[q0 + j * n : q0 + (j + 1) * n]
                for i in range(n):
                    acc[i] += w[i] * sj
            for i in range(n):
                acc[i] = acc[i] + theta[p0 + i * stride, 0]
            for i in range(n):
                acc[i] = tanh(acc[i])
            for i in range(n):
                if last:
                    out[0, i] = acc[i]
                else:
                    sources[s0 + m + i, 0] = acc[i]
        else:  # through row views: no 2-D index arithmetic in the loops over robots
            a = acc[:n_rows]
            for i in range(n):
                base = p0 + i * stride
                a[:] = 0.0
                j = 0
                while j + 4 <= m:  # four sources per pass: a[r] loaded and stored once per
                    w0 = theta[base + 1 + j]  # four products, still added one by one in order
                    w1 = theta[base + 2 + j]
                    w2 = theta[base + 3 + j]
                    w3 = theta[base + 4 + j]
                    x0 = sources[s0 + j]
                    x1 = sources[s0 + j + 1]
                    x2 = sources[s0 + j + 2]
                    x3 = sources[s0 + j + 3]
                    for r in range(n_rows):
                        t = a[r] + w0[r] * x0[r]
                        t = t + w1[r] * x1[r]
                        t = t + w2[r] * x2[r]
                        a[r] = t + w3[r] * x3[r]
                    j += 4
                while j < m:
                    w = theta[base + 1 + j]
                    src = sources[s0 + j]
                    for r in range(n_rows):
                        a[r] += w[r] * src[r]
                    j += 1
                bias = theta[base]
                if last:
                    for r in range(n_rows):
                        out[r, i] = tanh(a[r] + bias[r])
                else:
                    dst = sources[s0 + m + i]
                    for r in range(n_rows):
                        dst[r] = tanh(a[r] + bias[r])
        p0 += n * stride
        s0 += m
        q0 += n * m


def load_step_kernels() -> None:
    """Load (from the cache; compile if it is cold) the kernels a step-by-step controller calls.

    A controller node calls this at start-up: loading takes a few tenths of a second (seconds
    under load), which must not fall into the first control step's actuation timeout.
    """
    theta = np.zeros((2, 1))
    sources = np.zeros((1, 1))
    mlp_forward(theta, np.array([1, 1], dtype=np.int64), False, np.zeros((1, 1)), sources,
                np.zeros((1, 1)), np.zeros(1), np.zeros(1))  # fmt: skip
    welford_update(1, sources, np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)))


@njit(cache=True, nogil=True, **jit_cache.WITH_REFCOUNTS)
def _kth_lowest(a, n, k):
    """The ``k``-th lowest (0-based) of ``a[:n]`` (no NaN), reordering ``a`` in place:
    Hoare's selection with a median-of-three pivot (numba's ``np.partition`` was 4× slower)."""
    lo, hi = 0, n - 1
    while lo < hi:
        mid = (lo + hi) // 2
        x, y, z = a[lo], a[mid], a[hi]
        pivot = max(min(x, y), min(max(x, y), z))
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return a[k]
    return a[k]


@njit(cache=True, nogil=True, **jit_cache.WITH_REFCOUNTS)
def _mark_lowest(seg, k, work, row, lo):
    """``row[lo + j] = True`` for the ``k`` lowest of ``seg`` (0 < k < len), equal values in
    index order, NaN last: the first ``k`` of a stable sort, in linear time (the k-th lowest
    value by selection, then every value below it and the first ones equal to it)."""
    n = seg.size
    if np.isnan(seg).any():
        order = np.argsort(seg, kind="mergesort")
        for i in range(k):
            row[lo + order[i]] = True
        return
    work[:n] = seg
    v = _kth_lowest(work, n, k - 1)
    left = k
    for j in range(n):
        if seg[j] < v:
            row[lo + j] = True
            left -= 1
    for j in range(n):
        if left == 0:
            break
        if seg[j] == v:
            row[lo + j] = True
            left -= 1


@njit(cache=True, nogil=True, **jit_cache.WITH_REFCOUNTS)
def select_lowest(scores, bounds, budget, chosen):
    """Algorithm 1's choice: in every partition ``[bounds[s], bounds[s + 1])`` of every row
    ``b`` of ``scores`` ``[B, p]``, mark in ``chosen`` the ``budget[b, s]`` lowest scores, equal
    scores in index order (the first ``k`` of a stable sort; NaN last)."""
    work = np.empty(scores.shape[1])
    for b in range(scores.shape[0]):
        for s in range(bounds.size - 1):
            lo, hi = bounds[s], bounds[s + 1]
            k = budget[b, s]
            for j in range(lo, hi):
                chosen[b, j] = k >= hi - lo
            if 0 < k < hi - lo:
                _mark_lowest(scores[b, lo:hi], k, work, chosen[b], lo)


#: Scores as ordered integers (:func:`_score_key`): the float bits' magnitude mask, the key of
#: +inf (a NaN's key is above it: NaN rows take the exact path anyway).
_MAGNITUDE = np.int64(0x7FFFFFFFFFFFFFFF)
_KEY_INF = np.int64(0x7FF0000000000000)


@njit(cache=True, nogil=True, inline="always")
def _score_key(bits):
    """A float's bits as an int64 that orders as the floats compare (not NaN): negative floats'
    magnitude bits flipped, and -0.0 (then -1) made +0.0's 0, as ``-0.0 == 0.0``. Integer
    minima and counts vectorize without fast-math; float minima do not."""
    k = bits ^ ((bits >> 63) & _MAGNITUDE)
    return k + (k == -1)


@njit(cache=True, nogil=True, **jit_cache.WITH_REFCOUNTS)
def select_newly_lowest(scores, bounds, budget, active, new):
    """Re-pruning: mark in ``new`` the ``active`` connections that :func:`select_lowest` would
    choose now (``new`` all False where none would), row by row (:func:`newly_lowest_row`)."""
    for b in range(scores.shape[0]):
        newly_lowest_row(scores, bounds, budget, active, new, b)


@njit(cache=True, nogil=True, **jit_cache.WITH_REFCOUNTS)
def newly_lowest_row(scores, bounds, budget, active, new, b):
    """:func:`select_newly_lowest` for row ``b`` (``scores`` C-contiguous).

    2D-VSR-Sim ranks every connection again before every step after t_p, but the choice rarely
    changes: the lowest active connection (lowest score, then lowest index) is chosen iff fewer
    than k connections rank before it, and if it is not, no other active one is. So a
    partition first takes two branch-free passes over ordered integer keys
    (:func:`_score_key`): the lowest active key, then how many scores are below it; k or more
    below, and nothing is chosen (ties at the lowest score only add to those before it). Else,
    or with a NaN or no finite active score, the exact ranking decides, and a selection runs
    only where something does change. (Passes over the floats, branching on ``active``, took
    ~4.5 ns a connection; the keys ~1.2.)
    """
    keys = scores.view(np.int64)
    for j in range(scores.shape[1]):
        new[b, j] = False
    for s in range(bounds.size - 1):
        lo, hi = bounds[s], bounds[s + 1]
        k = budget[b, s]
        if k <= 0:
            continue
        lowest = _MAGNITUDE
        nan = 0
        for j in range(lo, hi):
            x = scores[b, j]
            nan += x != x
            lowest = min(lowest, _score_key(keys[b, j]) if active[b, j] else _MAGNITUDE)
        if nan == 0 and lowest < _KEY_INF:
            below = 0
            for j in range(lo, hi):
                below += _score_key(keys[b, j]) < lowest
            if below >= k:
                continue
        first, u, has_nan = -1, np.inf, False
        for j in range(lo, hi):  # the lowest active (first of equals)
            x = scores[b, j]
            if x != x:
                has_nan = True
            elif active[b, j] and x < u:
                first, u = j, x
        if first >= 0 and not has_nan:  # (else: the whole selection decides)
            before = 0
            for j in range(lo, hi):
                if scores[b, j] < u or (scores[b, j] == u and j < first):
                    before += 1
            if before >= k:
                continue  # not even the lowest active one is chosen
        chosen = np.full(hi - lo, k >= hi - lo)
        if k < hi - lo:
            _mark_lowest(scores[b, lo:hi], k, np.empty(hi - lo), chosen, 0)
        for j in range(lo, hi):
            new[b, j] = chosen[j - lo] and active[b, j]


@njit(cache=True, error_model="numpy", nogil=True, **jit_cache.NO_REFCOUNTS)
def reprune_step(nets, reprune):
    """2D-VSR-Sim's re-pruning before a step, inside the loop: each network's statistics take
    the last step's connection signals (:func:`connection_welford`), :func:`newly_lowest_row`
    says which active connections its criterion now chooses, and those are zeroed in the
    effective θ (the caller's ``[B, p]`` and the forward pass's ``[p, B]``) and the mask.

    ``reprune[g]`` = ``(eff, source, mean, abs_mean, m2, count, criterion, bounds, budget,
    active, new, scores)`` for the network of ``nets[g]``: ``count[0]`` the statistics' sample
    count, ``criterion[b]`` 1 signal-mean, 2 abs-signal-mean or 3 signal-variance (indices of
    ``pruning.CRITERIA``; the variance is M2/n, as :attr:`RunningStats.variance`, in
    ``scores``; the means are ranked where they are). Nothing is compensated: a network whose
    pruning compensates re-prunes in Python.

    Row by row (each robot's network): its statistics, its selection and its zeroing while its
    rows are in cache. The three passes over the whole batch streamed ~260 kB a robot and step
    from L3 for a 35-35-35-10 network and took ~20 µs a robot-step, more than the physics.
    """
    for g in range(len(reprune)):
        eff, source, mean, abs_mean, m2, count, criterion, bounds, budget, active, new, scores = (
            reprune[g]
        )
        theta = nets[g][0]
        wt = nets[g][4]
        count[0] += 1
        fn = float(count[0])
        for b in range(eff.shape[0]):
            _welford_row(fn, nets[g][2], source, eff, mean, abs_mean, m2, b)
            c = criterion[b]
            if c == 1:
                newly_lowest_row(mean, bounds, budget, active, new, b)
            elif c == 2:
                newly_lowest_row(abs_mean, bounds, budget, active, new, b)
            else:
                for j in range(eff.shape[1]):
                    scores[b, j] = m2[b, j] / fn
                newly_lowest_row(scores, bounds, budget, active, new, b)
            for j in range(eff.shape[1]):
                if new[b, j]:
                    eff[b, j] = 0.0
                    theta[j, b] = 0.0
                    active[b, j] = False
                    k = weight_slot(nets[g][1], j) if wt.shape[0] else -1
                    if k >= 0:  # one network: its transposed weights too
                        wt[k] = 0.0


@njit(cache=True, error_model="numpy", nogil=True, inline="always")
def _welford_row(fn, source_table, source, eff, mean, abs_mean, m2, b):
    """Row ``b`` of :func:`connection_welford` (``fn`` the sample number, a float)."""
    n_src = source_table.shape[0]
    for j in range(eff.shape[1]):
        sj = source[j]
        v = eff[b, j] if sj >= n_src else eff[b, j] * source_table[sj, b]
        d = v - mean[b, j]
        mean[b, j] += d / fn
        m2[b, j] += (v - mean[b, j]) * d
        abs_mean[b, j] += (abs(v) - abs_mean[b, j]) / fn


@njit(cache=True, error_model="numpy", nogil=True, **jit_cache.NO_REFCOUNTS)
def connection_welford(n, source_table, source, eff, mean, abs_mean, m2):
    """Add sample number ``n`` of every connection's signal to its running statistics (as
    :func:`welford_update`): the signal of connection j of row b is ``eff[b, j]`` times its
    source's activation ``source_table[source[j], b]``, or times 1 for a bias (``source[j]``
    past the table's end). After a first pruning under re-pruning, the weights change, so the
    statistics are kept per connection; this is the one update of both the Python steps and
    the compiled loop (:func:`reprune_step` runs it a row at a time)."""
    fn = float(n)
    for b in range(eff.shape[0]):
        _welford_row(fn, source_table, source, eff, mean, abs_mean, m2, b)


@njit(cache=True, error_model="numpy", nogil=True, **jit_cache.NO_REFCOUNTS)
def welford_update(n, x, mean, abs_mean, m2):
    """Add sample number ``n`` (1-based) ``x`` to the running mean, mean of |x| and M2, in place.

    Welford's update, element by element: d = x − mean; mean += d/n; M2 += (x − mean)·d;
    abs_mean += (|x| − abs_mean)/n.
    """
    fn = float(n)
    for r in range(x.shape[0]):
        for j in range(x.shape[1]):
            v = x[r, j]
            d = v - mean[r, j]
            mean[r, j] += d / fn
            m2[r, j] += (v - mean[r, j]) * d
            abs_mean[r, j] += (abs(v) - abs_mean[r, j]) / fn


@njit(cache=True, error_model="numpy", nogil=True, **jit_cache.NO_REFCOUNTS)
def control(obs, actuation, signals, comm_index, groups, nets, tanh_inputs, collect, stats):
    """One control step of any of the paper's controllers, as groups of same-topology networks.

    Group g (``groups[g]`` = ``(readings, act_map, comm_voxel)``, ``nets[g]`` = ``(theta,
    sizes, sources, acc, wt, x, out, mean, abs_mean, m2)``) has ``V_g`` networks per robot, rows
    ``b·V_g + j``. Network j reads the readings ``obs[b, readings[j]]`` and then, from the flat
    signals ``signals[b, (V+1)·w]`` (w = 4·n_c values per voxel), ``comm_index[comm_voxel[j]]``;
    its outputs are ``len(act_map[j])`` actuations (to voxels ``act_map[j]``) and then w signals
    of voxel ``comm_voxel[j]``. Centralized: one group, one network per robot reading everything
    and actuating every voxel, w = 0. Distributed: a network per voxel. Every input is gathered
    before any signal is written (the one-step delay). Returns the statistics' sample count.
    """
    n_robots = obs.shape[0]
    width = comm_index.shape[1]
    for g in range(len(nets)):
        readings, act_map, comm_voxel = groups[g]
        theta, sizes, sources, acc, wt, x, out, mean, abs_mean, m2 = nets[g]
        n_v = readings.shape[0]
        n_r = readings.shape[1]
        for b in range(n_robots):
            for j in range(n_v):
                row = b * n_v + j
                for k in range(n_r):
                    x[row, k] = obs[b, readings[j, k]]
                v = comm_voxel[j]
                for k in range(width):
                    x[row, n_r + k] = signals[b, comm_index[v, k]]
        mlp_forward(theta, sizes, tanh_inputs, x, sources, out, acc, wt)
        if collect:
            welford_update(stats + 1, sources, mean, abs_mean, m2)
    for g in range(len(nets)):
        readings, act_map, comm_voxel = groups[g]
        out = nets[g][6]
        n_v = act_map.shape[0]
        n_a = act_map.shape[1]
        for b in range(n_robots):
            for j in range(n_v):
                row = b * n_v + j
                for k in range(n_a):
                    actuation[b, act_map[j, k]] = out[row, k]
                base = comm_voxel[j] * width
                for k in range(width):
                    signals[b, base + k] = out[row, n_a + k]
    return stats + 1 if collect else stats


@njit(cache=True, error_model="numpy", nogil=True, **jit_cache.NO_REFCOUNTS)
def episode_run(
    state, seg, touched, model, sensing, obs_index, obs,
    step, n_steps, t, dt, t_prune, compute_first, actuation, applied, centres,
    signals, comm_index, groups, nets, tanh_inputs, collect, stats, reprune_now, reprune,
):  # fmt: skip
    """Run robots from control step ``step`` (time ``t``) to ``n_steps`` under a controller.

    The loop of :func:`vsr_sim_pkg.episode.run_episode`: advance under ``actuation`` (copied into
    ``applied``, what acted during the last step), sense into ``obs``, record the centres
    (``centres[k, B, 2]`` after step k), then compute the next actuation with :func:`control`
    (while ``collect``, adding each step's sources to the statistics, ``stats`` samples so far).
    It returns before computing an actuation at the first step with t ≥ ``t_prune`` − slack
    (``t_prune < 0``: never) so that the caller can prune in Python; ``compute_first`` starts
    with that computation. With ``reprune_now`` (after the first pruning, under re-pruning) it
    re-prunes at every such step itself instead (:func:`reprune_step`). Returns ``(outcome,
    step, t, stats)``: outcome :data:`RUN_DONE`, :data:`RUN_PRUNE_DUE`, or the flat index of a
    non-finite actuation value (not stepped).
    """
    if compute_first:
        stats = control(obs, actuation, signals, comm_index, groups, nets, tanh_inputs, collect,
                        stats)  # fmt: skip
    centre = sensing[SENSE_CENTRE]
    while step < n_steps:
        apply_actuation(applied, actuation)
        bad = physics.advance(state, seg, touched, applied, *model)
        if bad >= 0:
            return bad, step, t, stats
        physics.sense(state, seg, touched, sensing, step + 1, obs_index, obs)
        record_centre(centre, centres, step + 1)
        step += 1
        t += dt
        if t_prune >= 0.0 and t + T_SLACK_S >= t_prune:
            if not reprune_now:
                return RUN_PRUNE_DUE, step, t, stats
            reprune_step(nets, reprune)
        stats = control(obs, actuation, signals, comm_index, groups, nets, tanh_inputs, collect,
                        stats)  # fmt: skip
    return RUN_DONE, step, t, stats
