"""The campaigns' figures (matplotlib's Agg canvas: no display, no global pyplot state).

Every panel shows the median across seeds with the interquartile range as a band, as the
paper's figures do.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plot_grid", "plot_post_pruning"]

_COLOURS = {"weight": "tab:blue", "abs-signal-mean": "tab:orange", "random": "tab:green",
            "signal-mean": "tab:red", "signal-variance": "tab:purple"}


def _quartiles(values: Sequence[float]) -> tuple[float, float, float]:
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return math.nan, math.nan, math.nan
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return float(q1), float(med), float(q3)


def _num(value: Any) -> float:
    return math.nan if value is None or value == "" else float(value)


def _figure(n_rows: int, n_cols: int) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(7.0, 3.2 * n_cols + 1), 2.6 * n_rows + 1.2))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, n_cols, squeeze=False, sharex=True)
    return fig, axes


def _line(ax: Any, xs: Sequence[float], groups: Sequence[Sequence[float]], label: str,
          colour: str, style: str = "-") -> None:
    q = np.array([_quartiles(g) for g in groups]).reshape(-1, 3)
    ax.plot(xs, q[:, 1], style, color=colour, marker="o", ms=3, label=label)
    ax.fill_between(xs, q[:, 0], q[:, 2], color=colour, alpha=0.2, lw=0)


def plot_grid(rows: Sequence[dict[str, Any]], key: str, path: Path, scale: Any, *,
              title: str, ylabel: str) -> None:
    """Figure 6 / 10 layout: ``key`` vs ρ, one row per architecture, one column per topology,
    one line per criterion, the no-pruning baseline as a horizontal line and band."""
    archs = list(dict.fromkeys(str(r["architecture"]) for r in rows))
    layers = sorted({int(r["layers"]) for r in rows})
    criteria = list(dict.fromkeys(str(r["criterion"]) for r in rows if r["criterion"] != "none"))
    rates = sorted({float(r["rate"]) for r in rows if r["criterion"] != "none"})
    fig, axes = _figure(len(archs), len(layers))
    for i, arch in enumerate(archs):
        for j, n in enumerate(layers):
            ax = axes[i][j]
            cell = [r for r in rows if r["architecture"] == arch and int(r["layers"]) == n]
            base = [_num(r[key]) for r in cell if r["criterion"] == "none"]
            q1, med, q3 = _quartiles(base)
            if math.isfinite(med):
                ax.axhline(med, color="black", lw=1, label="no pruning")
                ax.axhspan(q1, q3, color="grey", alpha=0.2, lw=0)
            for c in criteria:
                groups = [[_num(r[key]) for r in cell
                           if r["criterion"] == c and float(r["rate"]) == rate] for rate in rates]
                _line(ax, rates, groups, c, _COLOURS.get(c, "tab:gray"))
            ax.set_title(f"{arch}, n_layers = {n}", fontsize=9)
            if i == len(archs) - 1:
                ax.set_xlabel("pruning rate ρ")
            if j == 0:
                ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8)
    fig.suptitle(f"{title}\n{scale.describe()}", fontsize=9)
    fig.tight_layout(rect=(0, 0.07, 1, 0.93))
    fig.savefig(path, dpi=100)


def plot_post_pruning(rows: Sequence[dict[str, Any]], path: Path, scale: Any) -> None:
    """Figure 8 layout: re-assessed v_x vs ρ, one row per criterion, one column per topology;
    evolved with pruning vs evolved without and pruned only at re-assessment (the unpruned
    re-assessment of the latter as a horizontal line)."""
    layers = sorted({int(r["layers"]) for r in rows})
    criteria = list(dict.fromkeys(str(r["reassess_criterion"]) for r in rows
                                  if r["reassess_criterion"] != "none"))
    rates = sorted({float(r["reassess_rate"]) for r in rows if r["reassess_criterion"] != "none"})
    fig, axes = _figure(max(1, len(criteria)), len(layers))
    for i, c in enumerate(criteria):
        for j, n in enumerate(layers):
            ax = axes[i][j]
            cell = [r for r in rows if int(r["layers"]) == n]
            unpruned = [_num(r["vx"]) for r in cell
                        if r["criterion"] == "none" and r["reassess_criterion"] == "none"]
            _, med, _ = _quartiles(unpruned)
            if math.isfinite(med):
                ax.axhline(med, color="black", lw=1, label="evolved and assessed unpruned")
            for evolved, label, colour in (("with", "evolved with pruning", "tab:blue"),
                                           ("without", "evolved without pruning", "tab:red")):
                groups = [[_num(r["vx"]) for r in cell
                           if r["reassess_criterion"] == c and float(r["reassess_rate"]) == rate
                           and (r["criterion"] == "none") == (evolved == "without")]
                          for rate in rates]
                _line(ax, rates, groups, label, colour)
            ax.set_title(f"{c}, n_layers = {n}", fontsize=9)
            if i == len(criteria) - 1:
                ax.set_xlabel("pruning rate ρ")
            if j == 0:
                ax.set_ylabel("re-assessed v_x [m/s]")
            ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8)
    fig.suptitle(f"Post-pruning (Figure 8), centralized biped\n{scale.describe()}", fontsize=9)
    fig.tight_layout(rect=(0, 0.07, 1, 0.93))
    fig.savefig(path, dpi=100)
