"""Pruning (paper §4, Algorithm 1; docs/simulator.md §8): partitions, counts, criteria, statistics,
signal-variance compensation, seeding, timing and the 2D-VSR-Sim switches."""

from fractions import Fraction
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsr_controller_pkg.mlp import MLP, layer_slices, n_params, topology
from vsr_controller_pkg.pruning import (
    CRITERIA,
    SCOPES,
    PrunableMLP,
    PruneSpec,
    PruningStateError,
    RunningStats,
    connection_layout,
    n_pruned,
    parse_prune_spec,
    partition_ranks,
    select_pruned,
)
from vsr_sim_pkg.errors import VsrInputError


def sinusoids(n_in: int, n_steps: int, batch: int, seed: int = 0) -> np.ndarray:
    """[n_steps, batch, n_in] inputs in [0, 1], like sensor readings of a periodic gait."""
    rng = np.random.default_rng(seed)
    freq = rng.uniform(0.2, 3.0, (batch, n_in))
    phase = rng.uniform(0, 2 * np.pi, (batch, n_in))
    t = np.arange(n_steps)[:, None, None] / 60.0
    return (
        0.5
        + 0.4 * np.sin(2 * np.pi * freq * t + phase)
        + 0.05 * rng.standard_normal((n_steps, batch, n_in))
    )


def run(net: PrunableMLP, xs: np.ndarray, dt: float = 1 / 60) -> np.ndarray:
    return np.stack([net.step(x, (k + 1) * dt) for k, x in enumerate(xs)])


# ----------------------------------------------------------------------------- specs and parsing
def test_parse_prune_spec() -> None:
    assert parse_prune_spec("weight:0.5:neuron") == PruneSpec("weight", 0.5, "neuron")
    assert parse_prune_spec("abs-signal-mean:0.25") == PruneSpec("abs-signal-mean", 0.25, "network")
    assert parse_prune_spec("random:1") == PruneSpec("random", 1.0)
    assert parse_prune_spec("signal-variance:0:layer").rate == 0.0
    spec = parse_prune_spec("signal-mean:0.125:layer")
    assert parse_prune_spec(str(spec)) == spec
    with pytest.raises(AttributeError):
        spec.rate = 0.3  # type: ignore[misc]


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("wieght:0.5", "'wieght'"),
        ("weight:0.5:voxel", "'voxel'"),
        ("weight:1.5", "1.5"),
        ("weight:-0.1", "-0.1"),
        ("weight:abc", "'abc'"),
        ("weight:nan", "nan"),
        ("weight:inf", "inf"),
        ("weight", "'weight'"),
        ("weight:0.5:network:x", "weight:0.5:network:x"),
    ],
)
def test_bad_specs_raise_with_the_value(text: str, fragment: str) -> None:
    with pytest.raises(VsrInputError) as info:
        parse_prune_spec(text)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_bad_spec_objects_and_options() -> None:
    with pytest.raises(VsrInputError, match="True"):
        PruneSpec("weight", True)  # type: ignore[arg-type]
    with pytest.raises(VsrInputError, match=r"'0\.5'"):
        PruneSpec("weight", "0.5")  # type: ignore[arg-type]
    theta = np.zeros((2, 6))
    with pytest.raises(VsrInputError, match="ceil"):
        PrunableMLP((2, 2), theta, "weight:0.5", rounding="ceil")
    with pytest.raises(VsrInputError, match="3"):
        PrunableMLP((2, 2), theta, ["weight:0.5"] * 3)
    with pytest.raises(VsrInputError, match="-1"):
        PrunableMLP((2, 2), theta, "weight:0.5", t_prune_s=-1)
    with pytest.raises(VsrInputError, match="seed"):
        PrunableMLP((2, 2), theta, "random:0.5", seeds=[1, 2, 3])


# ------------------------------------------------------------------------------------- counts
def test_n_pruned_floor_and_round() -> None:
    assert n_pruned(11, 0.25) == 2  # 2.75
    assert n_pruned(11, 0.25, "round") == 3
    assert n_pruned(10, 0.25, "round") == 3  # Java Math.round: half up
    assert n_pruned(10, 0.0) == 0 and n_pruned(10, 1.0) == 10
    # 38 · (14·0.75/19) is 21 in exact arithmetic but 20.999999999999996 in floating point.
    rate = np.linspace(0, 0.75, 20)[14]
    assert 38 * rate < 21
    assert n_pruned(38, rate) == 21
    assert 100 * 0.29 < 29 and n_pruned(100, 0.29) == 29


@settings(max_examples=60, deadline=None)
@given(
    n_in=st.integers(1, 12),
    n_out=st.integers(1, 5),
    n_layers=st.integers(0, 2),
    num=st.integers(0, 40),
    den=st.integers(1, 40),
    scope=st.sampled_from(SCOPES),
    criterion=st.sampled_from(CRITERIA),
    rounding=st.sampled_from(("floor", "round")),
    seed=st.integers(0, 1000),
)
def test_pruned_per_partition(n_in, n_out, n_layers, num, den, scope, criterion, rounding, seed):
    rate = Fraction(min(num, den), den)
    sizes = topology(n_in, n_out, n_layers)
    p = n_params(sizes)
    rng = np.random.default_rng(seed)
    net = PrunableMLP(
        sizes, rng.uniform(-1, 1, (3, p)), PruneSpec(criterion, float(rate), scope), seeds=seed
    )
    for x in rng.uniform(0, 1, (5, 3, n_in)):
        net.step(x, 0.0)
    net.prune()
    part = connection_layout(sizes).partition(scope)
    for h in np.unique(part):
        size = int(np.sum(part == h))
        exact = size * rate
        expected = exact.numerator // exact.denominator
        if rounding == "round":
            expected = (exact + Fraction(1, 2)).__floor__()
            net2 = PrunableMLP(
                sizes,
                net.theta,
                PruneSpec(criterion, float(rate), scope),
                seeds=seed,
                rounding="round",
            )
            for x in rng.uniform(0, 1, (5, 3, n_in)):
                net2.step(x, 0.0)
            net2.prune()
            counts = (~net2.mask[:, part == h]).sum(axis=1)
        else:
            counts = (~net.mask[:, part == h]).sum(axis=1)
        assert np.all(counts == expected), (size, rate, counts, expected)
    assert np.all(net.active_connections == net.mask.sum(axis=1))
    assert net.total_connections == p


def test_partitions_by_scope() -> None:
    layout = connection_layout((3, 2, 1))  # 2·4 + 1·3 = 11 connections
    np.testing.assert_array_equal(layout.partition("network"), np.zeros(11))
    np.testing.assert_array_equal(layout.partition("layer"), [0] * 8 + [1] * 3)
    np.testing.assert_array_equal(layout.partition("neuron"), [0] * 4 + [1] * 4 + [2] * 3)
    np.testing.assert_array_equal(layout.bias_index, [0, 4, 8])
    # Sources: inputs are columns 0-2 of MLP.sources, hidden 3-4, bias = one past the end (5).
    np.testing.assert_array_equal(layout.source, [5, 0, 1, 2, 5, 0, 1, 2, 5, 3, 4])
    _, size = partition_ranks(np.zeros((1, 11)), (3, 2, 1), "neuron")
    np.testing.assert_array_equal(size, [4] * 8 + [3] * 3)


def test_ties_are_broken_by_theta_index() -> None:
    sizes = (3, 2, 1)
    scores = np.ones((1, 11))
    chosen = select_pruned(scores, sizes, "network", 0.5)
    np.testing.assert_array_equal(np.flatnonzero(chosen[0]), [0, 1, 2, 3, 4])
    chosen = select_pruned(scores, sizes, "neuron", 0.5)
    np.testing.assert_array_equal(np.flatnonzero(chosen[0]), [0, 1, 4, 5, 8])
    scores = np.array([[3.0, 1, 1, 2, 0, 5, 5, 5, -1, 2, 2]])
    rank, _ = partition_ranks(scores, sizes, "layer")
    np.testing.assert_array_equal(rank[0], [4, 1, 2, 3, 0, 5, 6, 7, 0, 1, 2])


def test_select_pruned_lowest_first_per_robot_rate() -> None:
    scores = np.array([[5.0, 4, 3, 2, 1, 0], [0.0, 1, 2, 3, 4, 5]])
    chosen = select_pruned(scores, (2, 2), "network", np.array([0.5, 1 / 3]))
    np.testing.assert_array_equal(chosen, [[0, 0, 0, 1, 1, 1], [1, 1, 0, 0, 0, 0]])


def test_shallow_single_output_scopes_prune_identically() -> None:
    sizes = topology(10, 1, 0)
    rng = np.random.default_rng(5)
    theta = rng.uniform(-1, 1, (4, n_params(sizes)))
    xs = sinusoids(10, 30, 4)
    for criterion in CRITERIA:
        for rate in (0.1, 0.37, 0.75):
            masks, outputs = [], []
            for scope in SCOPES:
                net = PrunableMLP(
                    sizes, theta, PruneSpec(criterion, rate, scope), t_prune_s=0.25, seeds=9
                )
                outputs.append(run(net, xs))
                masks.append(net.mask)
            assert np.array_equal(masks[0], masks[1]) and np.array_equal(masks[0], masks[2])
            assert np.array_equal(outputs[0], outputs[1])
            assert np.array_equal(outputs[0], outputs[2])


# ---------------------------------------------------------------------------------- statistics
def test_running_stats_match_numpy() -> None:
    rng = np.random.default_rng(1)
    samples = rng.normal(3.0, 2.0, (500, 4, 7))
    stats = RunningStats((4, 7))
    for s in samples:
        stats.update(s)
    assert stats.n == 500
    np.testing.assert_allclose(stats.mean, samples.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(stats.abs_mean, np.abs(samples).mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(stats.variance, samples.var(axis=0), rtol=1e-10)


@pytest.mark.parametrize("tanh_inputs", [False, True])
def test_signal_statistics_match_direct_computation(tanh_inputs: bool) -> None:
    sizes = topology(6, 3, 2)
    rng = np.random.default_rng(2)
    theta = rng.uniform(-1, 1, (5, n_params(sizes)))
    net = PrunableMLP(sizes, theta, "signal-variance:0.5", tanh_inputs=tanh_inputs)
    layout = net.layout
    recorded = []
    for x in sinusoids(6, 200, 5):
        net.step(x, 0.0)
        ext = np.concatenate([net.mlp.sources, np.ones((5, 1))], axis=1)
        recorded.append(theta * ext[:, layout.source])  # signal = source activation × weight
    signals = np.stack(recorded)
    mean, abs_mean, variance = net.signal_statistics()
    assert net.n_observed == 200
    np.testing.assert_allclose(mean, signals.mean(axis=0), rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(abs_mean, np.abs(signals).mean(axis=0), rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(variance, signals.var(axis=0), rtol=1e-8, atol=1e-13)
    # Biases: constant signal equal to the weight.
    np.testing.assert_array_equal(mean[:, layout.bias_index], theta[:, layout.bias_index])
    np.testing.assert_array_equal(variance[:, layout.bias_index], 0.0)


def test_statistics_stop_at_the_pruning_time() -> None:
    sizes = topology(4, 2, 1)
    theta = np.random.default_rng(0).uniform(-1, 1, (2, n_params(sizes)))
    net = PrunableMLP(sizes, theta, "abs-signal-mean:0.3", t_prune_s=0.5)
    xs = sinusoids(4, 60, 2)
    for k, x in enumerate(xs):
        net.step(x, k * 0.1)  # t = 0, 0.1, …: pruning before the step at t = 0.5
    assert net.pruned and net.n_observed == 5


# ------------------------------------------------------------------------------------ criteria
def _pruned_net(criterion: str, rate: float, scope: str = "network", seed: int = 0, **kw):
    sizes = topology(5, 3, 1)
    theta = np.random.default_rng(11).uniform(-1, 1, (4, n_params(sizes)))
    net = PrunableMLP(sizes, theta, PruneSpec(criterion, rate, scope), seeds=seed, **kw)
    run(net, sinusoids(5, 100, 4))
    return net, net.prune()


def test_criteria_prune_the_lowest_scores() -> None:
    for criterion in ("weight", "signal-mean", "abs-signal-mean", "signal-variance"):
        net, pruned = _pruned_net(criterion, 0.4)
        if criterion == "weight":
            score = np.abs(net.theta)
        else:
            mean, abs_mean, variance = net.signal_statistics()
            score = {"signal-mean": mean, "abs-signal-mean": abs_mean}.get(criterion, variance)
        for b in range(4):
            assert score[b][pruned[b]].max() <= score[b][~pruned[b]].min()
            assert pruned[b].sum() == int(n_params(net.sizes) * 0.4)


def test_signal_variance_compensation_adds_the_mean_to_the_bias() -> None:
    net, pruned = _pruned_net("signal-variance", 0.5)
    mean, _, _ = net.signal_statistics()
    theta, eff, layout = net.theta, net.effective_theta, net.layout
    for n, bias in enumerate(layout.bias_index):
        into = layout.neuron == n
        carried = (mean * (pruned & into[None, :] & ~layout.is_bias[None, :])).sum(axis=1)
        # A pruned bias is zeroed (the k != 0 guard); the others' means go into it.
        kept = np.where(pruned[:, bias], 0.0, theta[:, bias])
        np.testing.assert_allclose(eff[:, bias], kept + carried, rtol=1e-12, atol=1e-14)
    non_bias = ~layout.is_bias
    assert np.all(eff[:, non_bias][pruned[:, non_bias]] == 0.0)
    assert np.all(pruned[:, layout.bias_index])  # variance 0: biases are ranked first
    # Without the compensation the same connections are simply zeroed.
    plain, plain_pruned = _pruned_net("signal-variance", 0.5, compensate_variance=False)
    assert np.array_equal(plain_pruned, pruned)
    np.testing.assert_array_equal(plain.effective_theta, theta * net.mask)


def test_a_pruned_bias_is_zeroed_and_counted_once() -> None:
    """The k != 0 guard: pruning only the biases under signal-variance zeroes them (before, each
    was compensated by its own mean, i.e. kept, while counted as pruned)."""
    sizes = topology(5, 3, 1)
    # One connection per neuron (6 in each hidden partition, 6 in each output one): the bias.
    net, pruned = _pruned_net("signal-variance", 1 / 6 + 1e-6, "neuron")
    bias = net.layout.is_bias
    assert np.array_equal(pruned, np.broadcast_to(bias, pruned.shape))
    assert np.all(net.effective_theta[:, bias] == 0.0)
    np.testing.assert_array_equal(net.effective_theta[:, ~bias], net.theta[:, ~bias])
    assert np.all(net.active_connections == n_params(sizes) - 8)  # 8 biases, each once
    assert np.all(net.multiply_adds == n_params(sizes) - 8)


def test_random_pruning_is_reproducible_from_its_seed() -> None:
    a, pa = _pruned_net("random", 0.5, seed=42)
    _, pb = _pruned_net("random", 0.5, seed=42)
    _, pc = _pruned_net("random", 0.5, seed=43)
    assert np.array_equal(pa, pb)
    assert not np.array_equal(pa, pc)
    # Per-robot seeds: a robot's order depends on its seed only, not on the batch.
    sizes = a.sizes
    theta = a.theta
    batch = PrunableMLP(sizes, theta, "random:0.5", seeds=[5, 6, 7, 8])
    batch.step(np.zeros((4, 5)), 0.0)
    pr = batch.prune()
    single = PrunableMLP(sizes, theta[2], "random:0.5", seeds=7)
    single.step(np.zeros((1, 5)), 0.0)
    assert np.array_equal(single.prune()[0], pr[2])


def test_random_pruning_sets_grow_with_the_rate() -> None:
    _, small = _pruned_net("random", 0.2, seed=3)
    _, large = _pruned_net("random", 0.6, seed=3)
    assert np.all(large[small])


# ------------------------------------------------------------------------------ life and timing
@pytest.mark.parametrize("criterion", CRITERIA)
def test_identical_to_unpruned_twin_before_t_p(criterion: str) -> None:
    sizes = topology(35, 10, 1)
    rng = np.random.default_rng(4)
    theta = rng.uniform(-1, 1, (6, n_params(sizes)))
    theta_before = theta.copy()
    xs = sinusoids(35, 90, 6)
    net = PrunableMLP(sizes, theta, PruneSpec(criterion, 0.5), t_prune_s=1.0, seeds=1)
    twin = MLP(sizes, theta)
    for k, x in enumerate(xs):
        t = (k + 1) / 60
        y, y_twin = net.step(x, t), twin.forward(x)
        if t < 1.0:
            assert np.array_equal(y, y_twin) and not net.pruned
        else:
            assert net.pruned
    assert not np.array_equal(y, y_twin)
    # Darwinian: the genotype (and the caller's array) is never modified.
    np.testing.assert_array_equal(theta, theta_before)
    np.testing.assert_array_equal(net.theta, theta_before)
    assert not net.theta.flags.writeable


def test_batch_of_mixed_specs_equals_separate_runs() -> None:
    sizes = topology(6, 2, 1)
    rng = np.random.default_rng(8)
    theta = rng.uniform(-1, 1, (1, n_params(sizes)))
    specs = [PruneSpec(c, r, s) for s in SCOPES for c in CRITERIA for r in (0.0, 0.3, 0.7)]
    xs = sinusoids(6, 40, 1)
    batch = PrunableMLP(sizes, np.repeat(theta, len(specs), 0), specs, t_prune_s=0.3, seeds=12)
    y_batch = run(batch, np.repeat(xs, len(specs), axis=1))
    for i, spec in enumerate(specs):
        alone = PrunableMLP(sizes, theta, spec, t_prune_s=0.3, seeds=12)
        y = run(alone, xs)
        assert np.array_equal(y[:, 0], y_batch[:, i]), spec
        assert np.array_equal(alone.mask[0], batch.mask[i])


def test_rate_zero_changes_nothing() -> None:
    for criterion in CRITERIA:
        net, pruned = _pruned_net(criterion, 0.0)
        assert not pruned.any()
        assert np.array_equal(net.effective_theta, net.theta)


def test_operation_counts() -> None:
    net, _ = _pruned_net("weight", 0.5)
    p = n_params(net.sizes)
    assert net.total_connections == net.dense_multiply_adds == p
    assert np.all(net.active_connections == p - p // 2)
    assert np.all(net.multiply_adds == net.active_connections)


def test_prune_state_errors() -> None:
    sizes = (3, 2)
    theta = np.zeros((1, 8))
    with pytest.raises(PruningStateError, match="no pruning"):
        PrunableMLP(sizes, theta).prune()
    with pytest.raises(PruningStateError, match="statistics"):
        PrunableMLP(sizes, theta, "abs-signal-mean:0.5").prune()
    net = PrunableMLP(sizes, theta, "weight:0.5")
    net.prune()  # data-free: allowed before any step
    with pytest.raises(PruningStateError, match="already"):
        net.prune()
    net.reset()
    assert not net.pruned and net.mask.all()
    net.prune()


# ----------------------------------------------------------------------------------- switches
def test_reprune_every_step_weight_is_idempotent() -> None:
    sizes = topology(5, 3, 1)
    theta = np.random.default_rng(0).uniform(-1, 1, (3, n_params(sizes)))
    once = PrunableMLP(sizes, theta, "weight:0.5", t_prune_s=0.5)
    every = PrunableMLP(sizes, theta, "weight:0.5", t_prune_s=0.5, reprune_every_step=True)
    xs = sinusoids(5, 90, 3)
    assert np.array_equal(run(once, xs), run(every, xs))
    assert np.array_equal(once.mask, every.mask)


def test_reprune_every_step_is_cumulative_and_compensates_once() -> None:
    sizes = topology(5, 3, 1)
    theta = np.random.default_rng(1).uniform(-1, 1, (3, n_params(sizes)))
    xs = sinusoids(5, 120, 3)
    for criterion in ("signal-mean", "signal-variance", "abs-signal-mean"):
        net = PrunableMLP(
            sizes, theta, PruneSpec(criterion, 0.3), t_prune_s=0.5, reprune_every_step=True
        )
        masks, effs = [], []
        for k, x in enumerate(xs):
            net.step(x, (k + 1) / 60)
            if net.pruned:
                masks.append(net.mask)
                effs.append(net.effective_theta)
        for before, after in pairwise(masks):
            assert np.all(before >= after)  # once pruned, always pruned
        # Compensation is not re-applied to connections that were already pruned.
        for (m0, e0), (m1, e1) in pairwise(zip(masks, effs)):
            if np.array_equal(m0, m1):
                assert np.array_equal(e0, e1)
        assert net.n_observed == len(xs)  # statistics keep accumulating after t_p


def test_round_switch_prunes_more() -> None:
    sizes = (3, 1)  # 4 connections
    theta = np.array([[0.1, 0.2, 0.3, 0.4]])
    floor_net = PrunableMLP(sizes, theta, "weight:0.375")  # 1.5 connections
    round_net = PrunableMLP(sizes, theta, "weight:0.375", rounding="round")
    assert floor_net.prune().sum() == 1
    assert round_net.prune().sum() == 2
    np.testing.assert_array_equal(round_net.effective_theta, [[0, 0, 0.3, 0.4]])


def test_layer_slices_and_layout_agree() -> None:
    sizes = topology(4, 2, 2)
    layout = connection_layout(sizes)
    for li, sl in enumerate(layer_slices(sizes)):
        assert np.all(layout.layer[sl] == li)


def test_no_compensation_switch_zeroes_like_2d_vsr_sim() -> None:
    net, pruned = _pruned_net("signal-variance", 0.5, compensate_variance=False)
    np.testing.assert_array_equal(net.effective_theta, net.theta * ~pruned)
    assert np.all(net.effective_theta[:, net.layout.bias_index] == 0.0)  # biases ranked first
    assert np.all(net.multiply_adds == net.active_connections)


def test_re_pruning_selection_equals_the_full_selection_of_active_connections() -> None:
    """select_newly_pruned (two passes where nothing changes) is select_pruned & active, ties,
    NaN and infinite scores included, for every scope and rounding."""
    from vsr_controller_pkg.pruning import select_newly_pruned

    rng = np.random.default_rng(0)
    sizes, p = (4, 3, 2), 4 * 3 + 3 + 3 * 2 + 2
    for trial in range(200):
        x = rng.integers(0, 4, (3, p)).astype(float) if trial % 2 else rng.normal(size=(3, p))
        if trial % 7 == 0:
            x[0, rng.integers(0, p, 3)] = np.nan
        if trial % 11 == 0:
            x[1, :] = np.inf
        active = rng.random((3, p)) > 0.4
        rates = rng.uniform(0, 1, 3)
        for scope in SCOPES:
            for rounding in ("floor", "round"):
                want = select_pruned(x, sizes, scope, rates, rounding) & active
                got = select_newly_pruned(x, sizes, scope, rates, rounding, active)
                assert np.array_equal(got, want), (trial, scope, rounding)


def test_re_pruning_keys_order_as_the_floats_compare() -> None:
    """The re-pruning's integer keys (kernels._score_key) decide "nothing changes" as the float
    comparisons do: signed zeros equal, denormals, infinities, ties; on rows where the pruned
    are the lowest (the fast path's case) and where they are not (the exact path's)."""
    from vsr_controller_pkg.pruning import select_newly_pruned

    rng = np.random.default_rng(5)
    sizes = (6, 5, 3)
    p = n_params(sizes)
    special = np.array([0.0, -0.0, 5e-324, -5e-324, np.inf, -np.inf, 1.0, -1.0, 2.2e-308])
    for trial in range(300):
        x = rng.choice(special, (4, p)) if trial % 2 else rng.normal(size=(4, p))
        x[:, rng.random(p) < 0.3] = rng.choice(special)
        rates = rng.uniform(0, 1, 4)
        for scope in SCOPES:
            for rounding in ("floor", "round"):
                full = select_pruned(x, sizes, scope, rates, rounding)
                lowest = ~full if trial % 3 == 0 else rng.random((4, p)) > 0.5
                for active in (~full, lowest):  # nothing new, or the exact path decides
                    want = full & active
                    got = select_newly_pruned(x, sizes, scope, rates, rounding, active)
                    assert np.array_equal(got, want), (trial, scope, rounding)


def test_select_pruned_equals_the_ranks_below_the_count() -> None:
    """The linear-time selection is the stable sort's first n_pruned (ties in θ order, NaN
    last), on the real topology's sizes."""
    rng = np.random.default_rng(1)
    sizes = (35, 35, 10)
    for trial in range(12):
        x = rng.integers(0, 5, (4, 1620)).astype(float) if trial % 2 else rng.normal(size=(4, 1620))
        if trial % 3 == 0:
            x[0, rng.integers(0, 1620, 20)] = np.nan
        rates = rng.uniform(0, 1, 4)
        for scope in SCOPES:
            rank, size = partition_ranks(x, sizes, scope)
            for rounding in ("floor", "round"):
                want = rank < n_pruned(size[None, :], rates[:, None], rounding)
                assert np.array_equal(select_pruned(x, sizes, scope, rates, rounding), want)
