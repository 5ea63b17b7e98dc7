"""§5.1 of the paper: pruning variants characterised on static, disembodied networks (Figs. 4, 5).

Protocol (paper §5.1, docs/experiments.md): topologies n_input ∈ {10, 25, 50} × n_layers ∈ {0, 1, 2}
(hidden layers as wide as the input, one output), ``n_nets`` networks per topology with
θ ~ U(−1, 1)^p; input ``x_i(k) = sin(k·Δt/(i+1))``, Δt = 0.1 s, for 10 s; pruning at t_p = 5 s;
3 scopes × 5 criteria × 20 rates ``np.linspace(0, 0.75, 20)``; for every pruned network
``e = (1/50)·Σ_{k=50}^{100} |f_pruned(x(k)) − f(x(k))|``.

Indices, decided from the paper's equation (1): steps k = 0 … 100 (t = 0 … 10 s, both ends
included). Pruning happens at k = 50 (t = 5 s) *before* that step's output, so the statistics cover
k = 0 … 49 (50 samples) and e sums the 51 pruned outputs k = 50 … 100, divided by 50 exactly as
written (a constant factor 51/50 over the mean; it changes no comparison).

Seeding: the networks of a topology come from ``default_rng([seed, n_input, n_layers])`` in net
order, so a smaller ``n_nets`` gives a prefix of the same networks. The random criterion uses one
seed per network (shared by its scopes and rates, so random pruning sets grow with ρ), as
2D-VSR-Sim, whose random order is a function of the network only.

Speed: each network's 300 variants (or several small networks' variants together) run as one batch
of a :class:`~vsr_controller_pkg.pruning.PrunableMLP`, so the whole experiment is ~100 batched steps
per network.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import fidelity as fidelity_profile
from vsr_sim_pkg.files import atomic_write, claim_output_dir, save_figure
from vsr_sim_pkg.limits import check_memory

from .mlp import MLP, n_params, topology
from .pruning import CRITERIA, SCOPES, PrunableMLP, PruneSpec

__all__ = [
    "COLUMNS",
    "FIG5_CRITERIA",
    "FIG5_RATES",
    "FIG5_TOPOLOGIES",
    "INPUT_SIZES",
    "LAYER_COUNTS",
    "RATES",
    "StaticRow",
    "plot_fig4",
    "plot_fig5",
    "pruned_outputs",
    "random_networks",
    "random_pruning_seed",
    "read_static_csv",
    "run_static",
    "static_experiment",
    "static_inputs",
    "write_static_csv",
]

INPUT_SIZES: tuple[int, ...] = (10, 25, 50)
LAYER_COUNTS: tuple[int, ...] = (0, 1, 2)
RATES: np.ndarray = np.linspace(0.0, 0.75, 20)
DT_S = 0.1
DURATION_S = 10.0
T_PRUNE_S = 5.0
#: Figure 5 of the paper: its caption's two networks, the three criteria kept for §5.2, network
#: scope. The paper does not list the four ρ; these are the rates of its evolution experiments.
FIG5_TOPOLOGIES: tuple[tuple[int, int], ...] = ((10, 0), (100, 2))
FIG5_CRITERIA: tuple[str, ...] = ("weight", "abs-signal-mean", "random")
FIG5_RATES: tuple[float, ...] = (0.125, 0.25, 0.5, 0.75)
#: Entries of θ per batch (B·p): keeps the largest topology's batch near 13 MB per array.
_BATCH_BUDGET = 2_000_000


class StaticRow(NamedTuple):
    """One pruned network of the static experiment (one line of ``static.csv``)."""

    n_input: int
    n_layers: int
    scope: str
    criterion: str
    rate: float
    net: int
    e: float


COLUMNS: tuple[str, ...] = StaticRow._fields


def static_inputs(n_input: int, n_steps: int, dt_s: float = DT_S) -> np.ndarray:
    """``[n_steps, n_input]`` with ``x_i(k) = sin(k·Δt/(i+1))``: sinusoids slower for larger i."""
    k = np.arange(n_steps, dtype=np.float64)[:, None]
    i = np.arange(n_input, dtype=np.float64)[None, :]
    return np.sin(k * dt_s / (i + 1.0))


def random_networks(n_input: int, n_layers: int, n_nets: int, seed: int = 0) -> np.ndarray:
    """θ ``[n_nets, p]`` ~ U(−1, 1) for the topology; the same prefix for any ``n_nets``."""
    rng = np.random.default_rng([int(seed), int(n_input), int(n_layers)])
    return rng.uniform(-1.0, 1.0, size=(int(n_nets), n_params(topology(n_input, 1, n_layers))))


def random_pruning_seed(seed: int, n_input: int, n_layers: int, net: int) -> int:
    """The random criterion's seed for one network (independent of the θ stream)."""
    state = np.random.SeedSequence([int(seed), int(n_input), int(n_layers), int(net), 1])
    return int(state.generate_state(1)[0])


def pruned_outputs(
    thetas: np.ndarray,
    sizes: Sequence[int],
    specs: Sequence[PruneSpec],
    x: np.ndarray,
    *,
    dt_s: float,
    t_prune_s: float,
    seeds: Sequence[int],
    **switches: Any,
) -> tuple[np.ndarray, np.ndarray]:
    """Run networks unpruned and under every spec on the same input sequence.

    ``thetas`` ``[N, p]``, ``x`` ``[K, n_in]``, one seed per network. Returns the unpruned outputs
    ``[N, K]`` and the pruned ones ``[N, len(specs), K]`` (first output neuron), all variants of
    all networks stepping as one batch. ``switches``: those of
    :class:`~vsr_controller_pkg.pruning.PrunableMLP` (``tanh_inputs``, ``rounding``,
    ``compensate_variance``, ``reprune_every_step``; all at once:
    ``**fidelity(name).network_options()``).
    """
    th = np.asarray(thetas, dtype=np.float64)
    n_nets, n_var, n_steps = th.shape[0], len(specs), x.shape[0]
    batch_theta = np.repeat(th, n_var, axis=0)
    batch_seeds = np.repeat(np.asarray(seeds, dtype=np.int64), n_var)
    net = PrunableMLP(
        sizes,
        batch_theta,
        list(specs) * n_nets,
        t_prune_s=None,
        seeds=batch_seeds,
        **switches,
    )
    reference = MLP(sizes, th, tanh_inputs=net.mlp.tanh_inputs)
    k_prune = round(t_prune_s / dt_s)
    y_ref = np.empty((n_nets, n_steps))
    y = np.empty((n_nets * n_var, n_steps))
    for k in range(n_steps):
        # integer step, so t_p = 5 s is k = 50 with no float-time doubt; with re-pruning, again
        # before every later step (as the episodes' schedule does)
        if k == k_prune or (k > k_prune and net.reprune_every_step):
            net.prune()
        y_ref[:, k] = reference.forward(np.broadcast_to(x[k], (n_nets, x.shape[1])))[:, 0]
        y[:, k] = net.step(np.broadcast_to(x[k], (n_nets * n_var, x.shape[1])), k * dt_s)[:, 0]
    return y_ref, y.reshape(n_nets, n_var, n_steps)


#: Bytes of one result row in memory (a StaticRow and its place in the list).
_BYTES_PER_ROW = 256


def run_static(
    n_nets: int = 10,
    seed: int = 0,
    *,
    input_sizes: Sequence[int] = INPUT_SIZES,
    layer_counts: Sequence[int] = LAYER_COUNTS,
    scopes: Sequence[str] = SCOPES,
    criteria: Sequence[str] = CRITERIA,
    rates: Sequence[float] | np.ndarray = RATES,
    dt_s: float = DT_S,
    duration_s: float = DURATION_S,
    t_prune_s: float = T_PRUNE_S,
    progress: Callable[[int, int], None] | None = None,
    **switches: Any,
) -> list[StaticRow]:
    """The §5.1 experiment: one :class:`StaticRow` per (topology, scope, criterion, rate, net).

    Rows come sorted by n_input, n_layers, scope, criterion (in the order given), rate, net.
    ``switches`` are the networks' (:func:`pruned_outputs`). ``progress(done, total)`` is called
    after every batch, in units of network parameters processed (the cost is about proportional).
    """
    if isinstance(n_nets, bool) or not isinstance(n_nets, (int, np.integer)) or n_nets < 1:
        raise VsrInputError(f"n_nets must be an integer >= 1: got {n_nets!r}")
    if not (dt_s > 0 and 0 < t_prune_s < duration_s):
        raise VsrInputError(
            f"need dt_s > 0 and 0 < t_prune_s < duration_s: got {dt_s!r}, {t_prune_s!r}, "
            f"{duration_s!r}"
        )
    specs = [PruneSpec(c, float(r), s) for s in scopes for c in criteria for r in rates]
    n_steps = round(duration_s / dt_s) + 1  # k = 0 … 100
    k_prune = round(t_prune_s / dt_s)
    rows: list[StaticRow] = []
    total = n_nets * sum(
        n_params(topology(n_input, 1, n_layers))
        for n_input in input_sizes
        for n_layers in layer_counts
    )
    largest = max(n_params(topology(i, 1, n)) for i in input_sizes for n in layer_counts)
    n_rows = n_nets * len(input_sizes) * len(layer_counts) * len(specs)
    check_memory(f"the static experiment of {n_nets} networks ({n_rows} rows)",
                 n_nets * largest * 8 + n_rows * _BYTES_PER_ROW)  # fmt: skip
    done = 0
    for n_input in input_sizes:
        x = static_inputs(n_input, n_steps, dt_s)
        for n_layers in layer_counts:
            sizes = topology(n_input, 1, n_layers)
            thetas = random_networks(n_input, n_layers, n_nets, seed)
            seeds = [random_pruning_seed(seed, n_input, n_layers, j) for j in range(n_nets)]
            per_batch = max(1, _BATCH_BUDGET // (len(specs) * thetas.shape[1]))
            errors = np.empty((n_nets, len(specs)))
            for j0 in range(0, n_nets, per_batch):
                j1 = min(n_nets, j0 + per_batch)
                y_ref, y = pruned_outputs(
                    thetas[j0:j1],
                    sizes,
                    specs,
                    x,
                    dt_s=dt_s,
                    t_prune_s=t_prune_s,
                    seeds=seeds[j0:j1],
                    **switches,
                )
                diff = np.abs(y[:, :, k_prune:] - y_ref[:, None, k_prune:])
                # Equation (1) as printed: Σ over k = 50…100, divided by 50.
                errors[j0:j1] = diff.sum(axis=2) / (n_steps - 1 - k_prune)
                done += (j1 - j0) * thetas.shape[1]
                if progress is not None:
                    progress(done, total)
            for v, spec in enumerate(specs):
                for j in range(n_nets):
                    rows.append(
                        StaticRow(
                            n_input,
                            n_layers,
                            spec.scope,
                            spec.criterion,
                            spec.rate,
                            j,
                            float(errors[j, v]),
                        )
                    )
    return rows


def write_static_csv(rows: Iterable[StaticRow], path: str | Path) -> Path:
    """Write ``static.csv`` (columns :data:`COLUMNS`; floats at full precision)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)

    def write(fh) -> None:
        writer = csv.writer(fh)
        writer.writerow(COLUMNS)
        for r in rows:
            writer.writerow(
                [
                    r.n_input,
                    r.n_layers,
                    r.scope,
                    r.criterion,
                    repr(float(r.rate)),
                    r.net,
                    repr(float(r.e)),
                ]
            )

    return atomic_write(out, write, newline="")


def read_static_csv(path: str | Path) -> list[StaticRow]:
    """Read a ``static.csv`` back into rows (for re-plotting without re-running)."""
    with Path(path).open(newline="") as fh:
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != COLUMNS:
            raise VsrInputError(
                f"{path}: columns must be {','.join(COLUMNS)}: got {reader.fieldnames!r}"
            )
        return [_row(r) for r in reader]


def _row(r: StaticRow | Mapping[str, object]) -> StaticRow:
    if isinstance(r, StaticRow):
        return r
    return StaticRow(
        int(r["n_input"]),
        int(r["n_layers"]),
        str(r["scope"]),
        str(r["criterion"]),  # type: ignore[arg-type]
        float(r["rate"]),
        int(r["net"]),
        float(r["e"]),  # type: ignore[arg-type]
    )


_LINESTYLES = {"network": "-", "layer": "--", "neuron": ":"}


def _figure(n_rows: int, n_cols: int, width: float, height: float) -> tuple[Any, Any]:
    # The Agg canvas directly, not pyplot: no global backend state, safe in nodes and tests.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, n_cols, squeeze=False, sharex=True, sharey=True)
    return fig, axes


def plot_fig4(
    rows: Iterable[StaticRow | Mapping[str, object]],
    path: str | Path,
    *,
    statistic: str = "median",
) -> Path:
    """Figure 4: e vs ρ per topology (row = n_layers, column = n_input), across networks.

    Colour = criterion, line style = scope. ``statistic`` is ``"median"`` (default) or ``"mean"``
    (the paper's text says the lines are averages over the 10 networks).
    """
    if statistic not in ("median", "mean"):
        raise VsrInputError(f"statistic must be 'median' or 'mean': got {statistic!r}")
    reduce = np.median if statistic == "median" else np.mean
    data = [_row(r) for r in rows]
    if not data:
        raise VsrInputError("plot_fig4 needs at least one row: got none")
    layers = sorted({r.n_layers for r in data})
    inputs = sorted({r.n_input for r in data})
    criteria = [c for c in CRITERIA if any(r.criterion == c for r in data)]
    scopes = [s for s in SCOPES if any(r.scope == s for r in data)]
    groups: dict[tuple[int, int, str, str], dict[float, list[float]]] = {}
    for r in data:
        groups.setdefault((r.n_layers, r.n_input, r.scope, r.criterion), {}).setdefault(
            r.rate, []
        ).append(r.e)
    colours = {c: f"C{i}" for i, c in enumerate(CRITERIA)}
    # the legend (15 entries, right of the panels) has a width of its own: with one column of
    # panels it squeezed them narrower than their titles
    fig, axes = _figure(len(layers), len(inputs), 3.2 * len(inputs) + 2.2, 2.6 * len(layers))
    for a, nl in enumerate(layers):
        for b, ni in enumerate(inputs):
            ax = axes[a][b]
            for sc in scopes:
                for cr in criteria:
                    by_rate = groups.get((nl, ni, sc, cr))
                    if not by_rate:
                        continue
                    rho = np.array(sorted(by_rate))
                    ax.plot(
                        rho,
                        [reduce(by_rate[x]) for x in rho],
                        color=colours[cr],
                        linestyle=_LINESTYLES[sc],
                        linewidth=1.2,
                        label=f"{cr} / {sc}",
                    )
            ax.set_title(f"n_input = {ni}, n_layers = {nl}", fontsize=9)
            ax.grid(alpha=0.3)
            if a == len(layers) - 1:
                ax.set_xlabel("pruning rate ρ")
            if b == 0:
                ax.set_ylabel(f"e ({statistic} over nets)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=7)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out, dpi=120)
    return out


def plot_fig5(
    path: str | Path,
    *,
    topologies: Sequence[tuple[int, int]] = FIG5_TOPOLOGIES,
    criteria: Sequence[str] = FIG5_CRITERIA,
    rates: Sequence[float] = FIG5_RATES,
    scope: str = "network",
    seed: int = 0,
    net: int = 0,
    duration_s: float = 20.0,
    dt_s: float = DT_S,
    t_prune_s: float = T_PRUNE_S,
    **switches: Any,
) -> Path:
    """Figure 5: output vs time of pruned and unpruned networks (row = topology, col = criterion).
    ``switches``: the networks' (:func:`pruned_outputs`).

    The unpruned output is grey; each ρ one colour; the dashed line marks t_p. The network of a
    topology is net ``net`` of :func:`random_networks` (the static run's, for its topologies).
    """
    specs = [PruneSpec(c, float(r), scope) for c in criteria for r in rates]
    n_steps = round(duration_s / dt_s) + 1
    t = np.arange(n_steps) * dt_s
    fig, axes = _figure(len(topologies), len(criteria), 3.6 * len(criteria), 2.4 * len(topologies))
    for a, (n_input, n_layers) in enumerate(topologies):
        theta = random_networks(n_input, n_layers, net + 1, seed)[net : net + 1]
        y_ref, y = pruned_outputs(
            theta,
            topology(n_input, 1, n_layers),
            specs,
            static_inputs(n_input, n_steps, dt_s),
            dt_s=dt_s,
            t_prune_s=t_prune_s,
            seeds=[random_pruning_seed(seed, n_input, n_layers, net)],
            **switches,
        )
        for b, cr in enumerate(criteria):
            ax = axes[a][b]
            ax.plot(t, y_ref[0], color="0.55", linewidth=2.0, label="unpruned")
            # Before t_p every variant equals the unpruned network: draw them from the last
            # common step on, so the grey line stays visible.
            k0 = max(0, round(t_prune_s / dt_s) - 1)
            for i, r in enumerate(rates):
                ax.plot(
                    t[k0:],
                    y[0, b * len(rates) + i, k0:],
                    color=f"C{i}",
                    linewidth=1.0,
                    label=f"ρ = {r:g}",
                )
            ax.axvline(t_prune_s, color="k", linestyle="--", linewidth=0.8)
            ax.set_title(f"{cr}; n_input = {n_input}, n_layers = {n_layers}", fontsize=9)
            ax.grid(alpha=0.3)
            if a == len(topologies) - 1:
                ax.set_xlabel("t [s]")
            if b == 0:
                ax.set_ylabel("output y")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=8)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out, dpi=120)
    return out


def static_experiment(
    out_dir: str | Path,
    n_nets: int = 10,
    seed: int = 0,
    *,
    progress: Callable[[int, int], None] | None = None,
    force: bool = False,
    fidelity: str | None = None,
) -> dict[str, object]:
    """``vsr static``: ``static.csv``, ``fig4.png`` and ``fig5.png`` in ``out_dir``; a summary.

    ``progress`` is passed to :func:`run_static` (the figures take a few more seconds). A
    directory holding files vsr did not write is refused unless ``force``. ``fidelity``: the
    profile of the networks' switches (:mod:`vsr_sim_pkg.fidelity`; None: the default).
    """
    profile = fidelity_profile(fidelity)
    switches = profile.network_options()
    out = claim_output_dir(out_dir, "static experiment", force=force)
    t0 = time.perf_counter()
    rows = run_static(n_nets=n_nets, seed=seed, progress=progress, **switches)
    run_s = time.perf_counter() - t0
    csv_path = write_static_csv(rows, out / "static.csv")
    fig4 = plot_fig4(rows, out / "fig4.png")
    fig5 = plot_fig5(out / "fig5.png", seed=seed, **switches)
    return {
        "fidelity": profile.name,
        "csv": str(csv_path),
        "fig4": str(fig4),
        "fig5": str(fig5),
        "rows": len(rows),
        "run_s": run_s,
        "wall_s": time.perf_counter() - t0,
    }
