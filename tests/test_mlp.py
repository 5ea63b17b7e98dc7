"""The MLP of the paper's controllers (§3.2, docs/simulator.md §8): layout of θ, tanh everywhere,
and bit-identical results whatever the batch a robot is evaluated in."""

import math
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vsr_controller_pkg import kernels
from vsr_controller_pkg.mlp import (
    MLP,
    check_sizes,
    forward,
    layer_slices,
    n_params,
    pack,
    theta_batch,
    topology,
    unpack,
)
from vsr_sim_pkg import numerics
from vsr_sim_pkg.errors import VsrInputError


def naive_forward(sizes, theta, x, tanh_inputs=False):
    """Straight from the θ layout: per neuron [bias, w0, w1, …], tanh at every layer."""
    a = [math.tanh(v) if tanh_inputs else float(v) for v in x]
    pos = 0
    for m, n in pairwise(sizes):
        out = []
        for _ in range(n):
            s = theta[pos]
            for j in range(m):
                s += theta[pos + 1 + j] * a[j]
            pos += m + 1
            out.append(math.tanh(s))
        a = out
    assert pos == len(theta)
    return np.array(a)


def test_worked_example_of_section_3_2_1() -> None:
    # 3x1 VSR, 2 sensors per voxel, one hidden layer of 5: (6+1)*5 + (5+1)*3 = 53.
    assert n_params((6, 5, 3)) == 53


def test_topology_hidden_layers_as_wide_as_input() -> None:
    assert topology(35, 10, 0) == (35, 10)
    assert topology(35, 10, 1) == (35, 35, 10)
    assert topology(35, 10, 2) == (35, 35, 35, 10)
    assert topology(10, 1, 2) == (10, 10, 10, 1)


def test_table_1_parameter_counts() -> None:
    # Centralized: 35 readings (spined-touch-sighted biped), 10 voxels.
    assert [n_params(topology(35, 10, n)) for n in (0, 1, 2)] == [360, 1620, 2880]
    # Homo-distributed: 4 readings per voxel + 4*n_c inputs, 1 + 4*n_c outputs, n_c = 2.
    assert [n_params(topology(4 + 8, 9, n)) for n in (0, 1, 2)] == [117, 273, 429]
    # Hetero-distributed: readings per voxel of the spined-touch-sighted biped, voxel order.
    readings = [2, 7, 1, 1, 1, 6, 3, 3, 3, 8]
    assert sum(readings) == 35
    hetero = [sum(n_params(topology(r + 8, 9, n)) for r in readings) for n in (0, 1, 2)]
    assert hetero == [1125, 2623, 4121]
    # The static experiment's extremes (§5.1).
    assert n_params(topology(10, 1, 0)) == 11
    assert n_params(topology(50, 1, 2)) == 51 * 50 * 2 + 51


def test_theta_layout_unpack_pack() -> None:
    sizes = (3, 2, 1)
    theta = np.arange(n_params(sizes), dtype=float)  # 2*(3+1) + 1*(2+1) = 11
    w = unpack(theta, sizes)
    assert [x.shape for x in w] == [(1, 2, 4), (1, 1, 3)]
    np.testing.assert_array_equal(w[0][0], [[0, 1, 2, 3], [4, 5, 6, 7]])  # [bias, w0, w1, w2]
    np.testing.assert_array_equal(w[1][0], [[8, 9, 10]])
    np.testing.assert_array_equal(pack(w), theta[None, :])
    assert layer_slices(sizes) == (slice(0, 8), slice(8, 11))
    w[0][0, 0, 0] = 99.0  # unpack copies: θ is untouched
    assert theta[0] == 0.0


def test_forward_matches_naive_computation() -> None:
    rng = np.random.default_rng(3)
    for sizes in [(6, 5, 3), (35, 35, 10), (4, 1), (10, 10, 10, 1)]:
        theta = rng.uniform(-1, 1, (4, n_params(sizes)))
        x = rng.uniform(-1, 2, (4, sizes[0]))
        for tanh_inputs in (False, True):
            y = MLP(sizes, theta, tanh_inputs=tanh_inputs).forward(x)
            assert y.shape == (4, sizes[-1])
            for b in range(4):
                expected = naive_forward(sizes, theta[b], x[b], tanh_inputs)
                np.testing.assert_allclose(y[b], expected, rtol=1e-12, atol=1e-14)


def test_tanh_at_the_output() -> None:
    sizes = (3, 4, 2)
    theta = np.zeros(n_params(sizes))
    theta[layer_slices(sizes)[1].start] = 2.5  # bias of output neuron 0, all weights 0
    theta[layer_slices(sizes)[1].start + 5] = -0.3  # bias of output neuron 1
    y = MLP(sizes, theta).forward(np.ones((1, 3)))
    assert y[0, 0] == np.tanh(2.5)
    assert y[0, 1] == np.tanh(-0.3)
    big = MLP(sizes, np.full(n_params(sizes), 50.0)).forward(np.ones((1, 3)))
    assert np.all(np.abs(big) <= 1.0) and np.all(big > 0.99)


def test_tanh_inputs_switch() -> None:
    rng = np.random.default_rng(0)
    sizes = (5, 5, 2)
    theta = rng.uniform(-1, 1, (3, n_params(sizes)))
    x = rng.uniform(-3, 3, (3, 5))
    with_switch = MLP(sizes, theta, tanh_inputs=True).forward(x)
    # the networks' tanh is vsr_sim_pkg.numerics.tanh (arithmetic only; within 2.3e-16 of libm's)
    by_hand = MLP(sizes, theta).forward(np.vectorize(numerics.tanh)(x))
    np.testing.assert_array_equal(with_switch, by_hand)
    assert not np.array_equal(with_switch, MLP(sizes, theta).forward(x))


@settings(max_examples=40, deadline=None)
@given(
    n_in=st.integers(1, 40),
    n_out=st.integers(1, 12),
    n_layers=st.integers(0, 2),
    batch=st.integers(2, 60),
    seed=st.integers(0, 2**32 - 1),
    tanh_inputs=st.booleans(),
)
def test_batch_and_single_are_bit_identical(n_in, n_out, n_layers, batch, seed, tanh_inputs):
    sizes = topology(n_in, n_out, n_layers)
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-1, 1, (batch, n_params(sizes)))
    x = rng.uniform(-1, 1, (batch, n_in))
    y = MLP(sizes, theta, tanh_inputs=tanh_inputs).forward(x)
    for b in range(batch):
        single = MLP(sizes, theta[b], tanh_inputs=tanh_inputs).forward(x[b : b + 1])
        assert np.array_equal(single[0], y[b])
    # The same robot elsewhere in another batch, and through the stateless function.
    perm = rng.permutation(batch)
    y_perm = MLP(sizes, theta[perm], tanh_inputs=tanh_inputs).forward(x[perm])
    assert np.array_equal(y_perm, y[perm])
    assert np.array_equal(forward(unpack(theta, sizes), x, tanh_inputs=tanh_inputs), y)


def test_batch_of_48_paper_network_bit_identical_over_many_steps() -> None:
    sizes = topology(35, 10, 1)
    rng = np.random.default_rng(7)
    theta = rng.uniform(-1, 1, (48, n_params(sizes)))
    batch = MLP(sizes, theta)
    singles = [MLP(sizes, theta[b]) for b in (0, 17, 47)]
    for _ in range(50):
        x = rng.uniform(0, 1, (48, 35))
        y = batch.forward(x)
        for net, b in zip(singles, (0, 17, 47)):
            assert np.array_equal(net.forward(x[b : b + 1])[0], y[b])


def test_one_network_reads_its_weights_transposed() -> None:
    """Every weight of θ sits where :func:`.kernels.weight_slot` says in the transposed copy a
    single network's pass reads; biases have no slot."""
    sizes = (5, 4, 3, 2)
    theta = np.arange(1.0, n_params(sizes) + 1)
    net = MLP(sizes, theta)
    wt = net.kernel_arguments[4]
    slots = [kernels.weight_slot(np.array(sizes), k) for k in range(theta.size)]
    biases = {p0 + i * (m + 1) for p0, m, n in zip(np.cumsum([0, 24, 15]), sizes, sizes[1:])
              for i in range(n)}  # fmt: skip
    assert [k for k, q in enumerate(slots) if q < 0] == sorted(biases)
    assert sorted(q for q in slots if q >= 0) == list(range(wt.size))
    assert all(wt[q] == theta[k] for k, q in enumerate(slots) if q >= 0)
    assert MLP(sizes, np.tile(theta, (2, 1))).kernel_arguments[4].size == 0  # a batch: none


def test_the_kernel_refuses_scratch_smaller_than_a_layer() -> None:
    """One robot's pass keeps a sum per neuron in ``acc``: too small a scratch is an error, not
    a write past its end."""
    sizes = (35, 35, 10)
    theta = np.zeros((n_params(sizes), 1))
    args = (theta, np.array(sizes), False, np.zeros((1, 35)), np.zeros((70, 1)), np.zeros((1, 10)))
    wt = np.zeros(35 * 35 + 35 * 10)
    with pytest.raises(ValueError, match="acc"):
        kernels.mlp_forward(*args, np.zeros(34), wt)
    with pytest.raises(ValueError, match="transposed weights"):
        kernels.mlp_forward(*args, np.zeros(35), wt[1:])
    out = args[-1]
    kernels.mlp_forward(*args, np.zeros(35), wt)
    assert np.array_equal(out, np.zeros((1, 10)))  # tanh(0): all weights and biases 0


def test_forward_output_is_a_fresh_array() -> None:
    net = MLP((2, 2), np.ones(6))
    y1 = net.forward(np.zeros((1, 2)))
    y2 = net.forward(np.ones((1, 2)))
    assert not np.shares_memory(y1, y2) and not np.array_equal(y1, y2)


def test_inputs_in_the_networks_own_arrays_reach_the_kernel_as_a_copy(monkeypatch) -> None:
    """The forward kernel's arrays must not overlap (it is compiled ``noalias``, so an overlap
    would be undefined, not merely slow): inputs that are a view of the network's own sources
    (one network's are C-contiguous, so they would pass as they are) reach it as a copy, and the
    pass gives what the same values in a fresh array give."""
    from vsr_controller_pkg import mlp as mlp_module

    sizes = (3, 3, 2)
    rng = np.random.default_rng(4)
    net = MLP(sizes, rng.uniform(-1, 1, (1, n_params(sizes))))
    net.forward(rng.uniform(-1, 1, (1, 3)))
    view = net.source_table.reshape(1, -1)[:, 3:6]  # the hidden layer's last activations
    assert view.flags.c_contiguous and view.flags.writeable
    fresh = view.copy()
    overlaps = []

    def recording(theta, sizes_, tanh_inputs, x, sources, out, acc, wt):
        overlaps.append([np.shares_memory(x, a) for a in (theta, sources, out, acc, wt)])
        kernels.mlp_forward(theta, sizes_, tanh_inputs, x, sources, out, acc, wt)

    monkeypatch.setattr(mlp_module, "mlp_forward", recording)
    got = net.forward(view)
    assert overlaps == [[False] * 5]
    np.testing.assert_array_equal(got, MLP(sizes, net._theta.T.copy()).forward(fresh))


@pytest.mark.parametrize(
    "call, fragment",
    [
        (lambda: n_params([5]), "[5]"),
        (lambda: n_params([5, 0]), "[5, 0]"),
        (lambda: check_sizes("ab"), "'a'"),
        (lambda: topology(0, 1, 1), "n_in"),
        (lambda: topology(3, 1, -1), "-1"),
        (lambda: theta_batch(np.zeros(7), (2, 2)), "[7]"),
        (lambda: theta_batch([np.nan] * 6, (2, 2)), "NaN"),
        (lambda: MLP((2, 2), np.zeros(6)).forward(np.zeros((1, 3))), "[1, 3]"),
        (lambda: MLP((2, 2), np.zeros((2, 6))).forward(np.zeros(2)), "[2]"),
        (lambda: pack([np.zeros((1, 2, 3)), np.zeros((1, 1, 4))]), "3"),
    ],
)
def test_bad_input_raises_vsr_input_error(call, fragment) -> None:
    with pytest.raises(VsrInputError) as info:
        call()
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)
