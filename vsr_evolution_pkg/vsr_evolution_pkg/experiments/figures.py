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

from vsr_sim_pkg.files import save_figure

__all__ = ["plot_grid", "plot_phases", "plot_post_pruning"]

_COLOURS = {
    "weight": "tab:blue",
    "abs-signal-mean": "tab:orange",
    "random": "tab:green",
    "signal-mean": "tab:red",
    "signal-variance": "tab:purple",
}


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


def _line(
    ax: Any,
    xs: Sequence[float],
    groups: Sequence[Sequence[float]],
    label: str,
    colour: str,
    style: str = "-",
) -> None:
    q = np.array([_quartiles(g) for g in groups]).reshape(-1, 3)
    if len(xs) == 1:  # one ρ (the test scale): a band needs two points, so an error bar
        ax.errorbar(xs, q[:, 1], yerr=[q[:, 1] - q[:, 0], q[:, 2] - q[:, 1]], fmt="o",
                    ls=style, color=colour, ms=4, capsize=4, label=label)  # fmt: skip
        return
    ax.plot(xs, q[:, 1], style, color=colour, marker="o", ms=3, label=label)
    ax.fill_between(xs, q[:, 0], q[:, 2], color=colour, alpha=0.2, lw=0)


def _panel_label(key: str | None, value: Any, scale: Any) -> str:
    """A panel's title part for one grouping column (``fitness`` spelled as t_i/t_p)."""
    if key is None:
        return ""
    if key == "layers":
        return f"n_layers = {value}"
    if key == "fitness":
        if value == "life-long":
            return f"t_i = {scale.t_life_start_s:g} s, t_p = {scale.t_prune_s:g} s"
        return f"t_i = t_p = {scale.t_prune_s:g} s"
    return str(value)


def plot_grid(
    rows: Sequence[dict[str, Any]],
    key: str,
    path: Path,
    scale: Any,
    *,
    title: str,
    ylabel: str,
    row: str | None = "architecture",
    col: str = "layers",
) -> None:
    """Figures 6, 7, 10, 11, 13: ``key`` vs ρ, one panel row per value of column ``row``
    (architecture; morphology for Figure 7; None: one row), one panel column per value of
    ``col`` (topology; fitness definition for Figures 11 and 13), one line per criterion, the
    no-pruning baseline as a horizontal line and band."""
    row_values = list(dict.fromkeys(r[row] for r in rows)) if row is not None else [None]
    col_values = list(dict.fromkeys(r[col] for r in rows))  # the campaign's (sorted) run order
    criteria = list(dict.fromkeys(str(r["criterion"]) for r in rows if r["criterion"] != "none"))
    rates = sorted({float(r["rate"]) for r in rows if r["criterion"] != "none"})
    fig, axes = _figure(len(row_values), len(col_values))
    for i, rv in enumerate(row_values):
        for j, cv in enumerate(col_values):
            ax = axes[i][j]
            cell = [r for r in rows if (row is None or r[row] == rv) and r[col] == cv]
            base = [_num(r[key]) for r in cell if r["criterion"] == "none"]
            q1, med, q3 = _quartiles(base)
            if math.isfinite(med):
                ax.axhline(med, color="black", lw=1, label="no pruning")
                ax.axhspan(q1, q3, color="grey", alpha=0.2, lw=0)
            for c in criteria:
                groups = [
                    [_num(r[key]) for r in cell if r["criterion"] == c and float(r["rate"]) == rate]
                    for rate in rates
                ]
                _line(ax, rates, groups, c, _COLOURS.get(c, "tab:gray"))
            parts = [_panel_label(row, rv, scale), _panel_label(col, cv, scale)]
            ax.set_title(", ".join(p for p in parts if p), fontsize=9)
            if i == len(row_values) - 1:
                ax.set_xlabel("pruning rate ρ")
            if j == 0:
                ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
    life_long = any(r.get("fitness") == "life-long" for r in rows)
    _finish(fig, axes, path, f"{title}\n{scale.describe(life_long)}")


def _finish(fig: Any, axes: Any, path: Path, title: str, ncol: int = 4) -> None:
    """The shared legend below the panels, the title above, and the PNG."""
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), ncol), fontsize=8)
    fig.suptitle(title, fontsize=9)
    legend_rows = math.ceil(len(labels) / ncol) if labels else 1
    # the legend's rows in inches, whatever the figure's height; tight_layout makes room for the
    # title itself (a top below 1 left a second, empty band under it)
    height = fig.get_figheight()
    fig.tight_layout(rect=(0, (0.2 + 0.22 * legend_rows) / height, 1, 1))
    save_figure(fig, path, dpi=100)


def plot_phases(rows: Sequence[dict[str, Any]], path: Path, scale: Any) -> None:
    """Figure 12: re-assessed v_x before pruning (solid) and after (dashed) vs ρ, colour =
    criterion; the no-pruning runs are every line's ρ = 0 point (same windows, no pruning)."""
    from vsr_evolution_pkg.experiments.specs import phase_windows

    (a0, a1), (b0, b1) = phase_windows(scale)
    criteria = list(dict.fromkeys(str(r["criterion"]) for r in rows if r["criterion"] != "none"))
    rates = [0.0, *sorted({float(r["rate"]) for r in rows if r["criterion"] != "none"})]
    fig, axes = _figure(1, 1)
    fig.set_size_inches(8.0, 5.0)
    ax = axes[0][0]
    for c in criteria:
        for key, style, when in (
            ("reassess_vx_pre", "-", f"before ({a0:g}–{a1:g} s)"),
            ("reassess_vx_post", "--", f"after ({b0:g}–{b1:g} s)"),
        ):
            groups = [
                [
                    _num(r[key])
                    for r in rows
                    if (
                        r["criterion"] == "none"
                        if rate == 0
                        else r["criterion"] == c and float(r["rate"]) == rate
                    )
                ]
                for rate in rates
            ]
            _line(ax, rates, groups, f"{c}, {when}", _COLOURS.get(c, "tab:gray"), style)
    ax.set_xlabel("pruning rate ρ")
    ax.set_ylabel("re-assessed v_x [m/s]")
    ax.grid(alpha=0.3)
    _finish(
        fig,
        axes,
        path,
        "RQ3 (Figure 12): v_x before and after pruning, life-long fitness "
        f"(t_i = {scale.t_life_start_s:g} s)\n{scale.describe(life_long=True)}",
        ncol=2,
    )


def plot_post_pruning(rows: Sequence[dict[str, Any]], path: Path, scale: Any) -> None:
    """Figure 8 layout: re-assessed v_x vs ρ, one row per criterion, one column per topology;
    evolved with pruning vs evolved without and pruned only at re-assessment (the unpruned
    re-assessment of the latter as a horizontal line)."""
    layers = sorted({int(r["layers"]) for r in rows})
    criteria = list(
        dict.fromkeys(
            str(r["reassess_criterion"]) for r in rows if r["reassess_criterion"] != "none"
        )
    )
    rates = sorted({float(r["reassess_rate"]) for r in rows if r["reassess_criterion"] != "none"})
    fig, axes = _figure(max(1, len(criteria)), len(layers))
    for i, c in enumerate(criteria):
        for j, n in enumerate(layers):
            ax = axes[i][j]
            cell = [r for r in rows if int(r["layers"]) == n]
            unpruned = [
                _num(r["vx"])
                for r in cell
                if r["criterion"] == "none" and r["reassess_criterion"] == "none"
            ]
            _, med, _ = _quartiles(unpruned)
            if math.isfinite(med):
                ax.axhline(med, color="black", lw=1, label="evolved and assessed unpruned")
            for evolved, label, colour in (
                ("with", "evolved with pruning", "tab:blue"),
                ("without", "evolved without pruning", "tab:red"),
            ):
                groups = [
                    [
                        _num(r["vx"])
                        for r in cell
                        if r["reassess_criterion"] == c
                        and float(r["reassess_rate"]) == rate
                        and (r["criterion"] == "none") == (evolved == "without")
                    ]
                    for rate in rates
                ]
                _line(ax, rates, groups, label, colour)
            ax.set_title(f"{c}, n_layers = {n}", fontsize=9)
            if i == len(criteria) - 1:
                ax.set_xlabel("pruning rate ρ")
            if j == 0:
                ax.set_ylabel("re-assessed v_x [m/s]")
            ax.grid(alpha=0.3)
    _finish(fig, axes, path, f"Post-pruning (Figure 8), centralized biped\n{scale.describe()}")
