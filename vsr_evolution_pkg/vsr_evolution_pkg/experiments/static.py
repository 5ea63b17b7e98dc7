"""The ``static`` campaign (§5.1, Figures 4 and 5): ``vsr static``'s experiment in a campaign
directory, resumable per topology.

Each of the 9 topologies (n_input × n_layers) is one unit of work, ``runs/static.n<I>.l<L>/``
with ``rows.csv`` and a ``done.json`` that records what it was computed with; a finished unit
with the same settings is skipped. Why per topology: the random networks of a topology come from
their own seed ``[seed, n_input, n_layers]`` (:func:`~vsr_controller_pkg.static.random_networks`),
so the units are independent and their rows equal those of one ``vsr static`` run with the same
nets and rates. The scale sets the budget only: ``paper`` = 10 nets and 20 rates in [0, 0.75]
(the paper's, = ``vsr static``), ``smoke`` = 4 nets, 8 rates, ``test`` = 2 nets, 3 rates on 2
topologies.

``results.csv`` holds the ``static.csv`` rows (n_input, n_layers, scope, criterion, rate, net,
e); ``stats.csv`` tests, per topology × scope × ρ > 0, each criterion's e over the networks
against the random criterion's (Mann–Whitney U, two-sided): the paper's §5.1 reading is that
the informed criteria disturb the output less than random pruning, so "p > 0.05" counts the cells
where a criterion is *not* distinguishable from random.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vsr_evolution_pkg.experiments.specs import CAMPAIGN_FIDELITY, Scale
from vsr_sim_pkg.files import write_json

__all__ = ["STATIC_SCALES", "StaticScale", "aggregate_static"]


@dataclass(frozen=True)
class StaticScale:
    """The budget of the static campaign at one scale."""

    nets: int
    rates: int
    input_sizes: tuple[int, ...] = (10, 25, 50)
    layer_counts: tuple[int, ...] = (0, 1, 2)
    seed: int = 0

    @property
    def rate_values(self) -> np.ndarray:
        """The pruning rates: ``rates`` evenly spaced in [0, 0.75] (the paper's range)."""
        return np.linspace(0.0, 0.75, self.rates)


STATIC_SCALES = {
    "paper": StaticScale(nets=10, rates=20),
    "smoke": StaticScale(nets=4, rates=8),
    "test": StaticScale(nets=2, rates=3, input_sizes=(10,), layer_counts=(0, 1)),
}


def _unit(out: Path, n_input: int, n_layers: int, budget: StaticScale, fidelity: str
          ) -> tuple[list[Any], bool]:  # fmt: skip
    """The rows of one topology: read back when finished with ``budget`` and ``fidelity``,
    else computed."""
    from vsr_controller_pkg.static import read_static_csv, run_static, write_static_csv
    from vsr_sim_pkg.fidelity import fidelity as profile

    unit = out / "runs" / f"static.n{n_input}.l{n_layers}"
    record = {"nets": budget.nets, "rates": budget.rates, "seed": budget.seed,
              "fidelity": fidelity}  # fmt: skip
    try:
        if json.loads((unit / "done.json").read_text()) == record:
            return read_static_csv(unit / "rows.csv"), True
    except (OSError, ValueError):
        pass
    unit.mkdir(parents=True, exist_ok=True)
    rows = run_static(
        budget.nets,
        budget.seed,
        input_sizes=(n_input,),
        layer_counts=(n_layers,),
        rates=budget.rate_values,
        **profile(fidelity).network_options(),
    )
    write_static_csv(rows, unit / "rows.csv")
    write_json(unit / "done.json", record, indent=None)  # last: it means rows.csv is whole
    return rows, False


def aggregate_static(out: Path, scale: Scale, results: list[dict[str, Any]],
                     fidelity: str = CAMPAIGN_FIDELITY) -> dict[str, Any]:  # fmt: skip
    """Compute (or resume) every topology, then results.csv, stats.csv, fig4.png, fig5.png,
    under the networks' switches of profile ``fidelity`` (it has no runs to carry it)."""
    from vsr_controller_pkg.static import plot_fig4, plot_fig5
    from vsr_evolution_pkg.experiments.stats import (
        criterion_vs_random_tests,
        write_rows,
        write_stats,
    )
    from vsr_sim_pkg.fidelity import fidelity as profile

    budget = STATIC_SCALES.get(scale.name, STATIC_SCALES["smoke"])
    rows, skipped = [], 0
    for n_input in budget.input_sizes:
        for n_layers in budget.layer_counts:
            unit_rows, done = _unit(out, n_input, n_layers, budget, fidelity)
            rows += [r._asdict() for r in unit_rows]
            skipped += done
    write_rows(out / "results.csv", rows)
    summary = write_stats(out, criterion_vs_random_tests(rows), "the random criterion")
    plot_fig4(rows, out / "fig4.png")
    plot_fig5(out / "fig5.png", seed=budget.seed, **profile(fidelity).network_options())
    units = len(budget.input_sizes) * len(budget.layer_counts)
    return summary | {
        "runs": units,
        "skipped": skipped,
        "ran": units - skipped,
        "figures": ["fig4.png", "fig5.png"],
    }
