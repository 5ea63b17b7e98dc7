"""§5.1 static characterisation (Figures 4 and 5): the CSV, the error measure, the figures."""

import csv
from itertools import pairwise

import numpy as np
import pytest

from vsr_controller_pkg.mlp import MLP, n_params, topology
from vsr_controller_pkg.pruning import CRITERIA, SCOPES, PrunableMLP, PruneSpec
from vsr_controller_pkg.static import (
    COLUMNS,
    RATES,
    plot_fig4,
    plot_fig5,
    random_networks,
    random_pruning_seed,
    read_static_csv,
    run_static,
    static_inputs,
    write_static_csv,
)
from vsr_sim_pkg.errors import VsrInputError

N_NETS = 2


@pytest.fixture(scope="module")
def rows():
    return run_static(n_nets=N_NETS, seed=0)


def test_row_count_and_csv_columns(rows, tmp_path) -> None:
    assert len(rows) == 9 * N_NETS * 3 * 5 * 20
    path = write_static_csv(rows, tmp_path / "static.csv")
    with path.open() as fh:
        reader = csv.reader(fh)
        header = next(reader)
        lines = list(reader)
    assert header == ["n_input", "n_layers", "scope", "criterion", "rate", "net", "e"]
    assert tuple(header) == COLUMNS
    assert len(lines) == len(rows)
    assert {line[2] for line in lines} == set(SCOPES)
    assert {line[3] for line in lines} == set(CRITERIA)
    assert {int(line[0]) for line in lines} == {10, 25, 50}
    assert {int(line[1]) for line in lines} == {0, 1, 2}
    assert len({line[4] for line in lines}) == 20
    assert read_static_csv(path) == rows  # full precision round trip


def test_rates_are_twenty_evenly_spaced_up_to_three_quarters() -> None:
    np.testing.assert_allclose(RATES, np.linspace(0, 0.75, 20))


def test_zero_error_at_rate_zero(rows) -> None:
    zero = [r.e for r in rows if r.rate == 0.0]
    assert len(zero) == 9 * N_NETS * 15
    assert all(e == 0.0 for e in zero)
    assert all(r.e >= 0.0 for r in rows)


def test_random_pruning_error_grows_with_rate(rows) -> None:
    rates = sorted({r.rate for r in rows})
    medians = [
        np.median([r.e for r in rows if r.criterion == "random" and r.rate == x]) for x in rates
    ]
    assert medians[0] == 0.0
    assert medians[-1] > medians[1] > 0.0
    assert np.corrcoef(rates, medians)[0, 1] > 0.8
    # Coarse monotonicity: each quarter of the rates has a larger median error than the last.
    quarters = [np.median(medians[i : i + 5]) for i in range(0, 20, 5)]
    assert all(a < b for a, b in pairwise(quarters))


def test_shallow_networks_do_not_depend_on_the_scope(rows) -> None:
    for n_input in (10, 25, 50):
        for criterion in CRITERIA:
            by_scope = [
                [
                    r.e
                    for r in rows
                    if (r.n_input, r.n_layers, r.scope, r.criterion)
                    == (n_input, 0, scope, criterion)
                ]
                for scope in SCOPES
            ]
            assert by_scope[0] == by_scope[1] == by_scope[2]


def test_error_matches_a_direct_single_network_computation(rows) -> None:
    n_input, n_layers, net, spec = 25, 1, 1, PruneSpec("abs-signal-mean", float(RATES[9]), "layer")
    sizes = topology(n_input, 1, n_layers)
    theta = random_networks(n_input, n_layers, N_NETS, seed=0)[net]
    x = static_inputs(n_input, 101)
    pruned = PrunableMLP(sizes, theta, spec, t_prune_s=5.0, seeds=0)
    dense = MLP(sizes, theta)
    diffs = []
    for k in range(101):
        y = pruned.step(x[k : k + 1], k * 0.1)
        if k >= 50:
            assert pruned.pruned and pruned.n_observed == 50
            diffs.append(abs(y[0, 0] - dense.forward(x[k : k + 1])[0, 0]))
    expected = sum(diffs) / 50
    (row,) = [
        r
        for r in rows
        if (r.n_input, r.n_layers, r.net, r.scope, r.criterion, r.rate)
        == (n_input, n_layers, net, spec.scope, spec.criterion, spec.rate)
    ]
    assert row.e == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert row.e > 0


def test_inputs_and_networks() -> None:
    x = static_inputs(3, 4, 0.1)
    k = np.arange(4)[:, None]
    np.testing.assert_array_equal(x, np.sin(k * 0.1 / np.array([1.0, 2.0, 3.0])))
    nets = random_networks(10, 2, 3, seed=0)
    assert nets.shape == (3, n_params((10, 10, 10, 1)))
    assert nets.min() >= -1 and nets.max() <= 1
    np.testing.assert_array_equal(random_networks(10, 2, 1, seed=0)[0], nets[0])  # a prefix
    assert not np.array_equal(random_networks(10, 2, 1, seed=1)[0], nets[0])
    assert random_pruning_seed(0, 10, 2, 0) != random_pruning_seed(0, 10, 2, 1)


def test_run_is_reproducible() -> None:
    a = run_static(n_nets=1, seed=3, input_sizes=(10,), layer_counts=(1,))
    b = run_static(n_nets=1, seed=3, input_sizes=(10,), layer_counts=(1,))
    c = run_static(n_nets=1, seed=4, input_sizes=(10,), layer_counts=(1,))
    assert a == b and a != c


def test_figures_are_written(rows, tmp_path) -> None:
    fig4 = plot_fig4(rows, tmp_path / "fig4.png")
    subset = [r for r in rows if r.n_input == 10]
    fig4_mean = plot_fig4(
        read_static_csv(write_static_csv(subset, tmp_path / "s.csv")),
        tmp_path / "fig4_mean.png",
        statistic="mean",
    )
    fig5 = plot_fig5(tmp_path / "fig5.png", topologies=((10, 0), (25, 2)))
    for path in (fig4, fig4_mean, fig5):
        assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert path.stat().st_size > 10_000


def test_bad_arguments() -> None:
    with pytest.raises(VsrInputError, match="0"):
        run_static(n_nets=0)
    with pytest.raises(VsrInputError, match="t_prune_s"):
        run_static(n_nets=1, t_prune_s=20.0)
    with pytest.raises(VsrInputError, match="'max'"):
        plot_fig4([], "x.png", statistic="max")
