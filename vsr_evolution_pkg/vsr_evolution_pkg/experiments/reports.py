"""What each campaign writes from its runs' results: ``results.csv``, ``stats.csv`` (+
``stats-summary.txt``) and its figures (``aggregate_<name>``, looked up by
:meth:`~vsr_evolution_pkg.experiments.campaigns.Campaign.aggregator`).

Why every table is rebuilt from the runs' ``result.json`` on every call: a resumed or extended
campaign then never carries a stale row, and the files are the same whatever the executor.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np

from vsr_evolution_pkg.experiments.figures import plot_grid, plot_phases, plot_post_pruning
from vsr_evolution_pkg.experiments.specs import IDENTITY_COLUMNS, Scale
from vsr_evolution_pkg.experiments.static import aggregate_static
from vsr_evolution_pkg.experiments.stats import (
    baseline_tests,
    post_pruning_tests,
    read_rows,
    write_rows,
    write_stats,
)

__all__ = [
    "aggregate_behaviour",
    "aggregate_post_pruning",
    "aggregate_rq1",
    "aggregate_rq1_worm",
    "aggregate_rq2",
    "aggregate_rq3",
    "aggregate_static",
]

Results = list[dict[str, Any]]


def _result_row(result: dict[str, Any]) -> dict[str, Any]:
    """The identity and evolution columns of a run (results of older runs lack ``fitness``:
    they are all post-pruning runs)."""
    keys = (*IDENTITY_COLUMNS, "best", "vx_pre", "vx_post", "generations", "evaluations")
    return {k: result.get(k, "post-pruning") if k == "fitness" else result[k] for k in keys}


def _terrain_columns(result: dict[str, Any]) -> dict[str, Any]:
    """rq2's columns: v_x averaged over the re-assessment terrains, and per terrain."""
    per_terrain = result["reassess"]["terrains"]
    values = [v for v in per_terrain.values() if v is not None]
    return {"vx_terrains": float(np.mean(values)) if values else None} | {
        f"vx_{t}": v for t, v in per_terrain.items()
    }


def aggregate_rq1(out: Path, scale: Scale, results: Results) -> dict[str, Any]:
    """Figure 6: best fitness vs ρ, architecture (row) × topology (column)."""
    rows = [_result_row(r) for r in results]
    write_rows(out / "results.csv", rows)
    summary = write_stats(out, baseline_tests(rows, "best"))
    plot_grid(
        rows,
        "best",
        out / "rq1.png",
        scale,
        title="RQ1 (Figure 6): best fitness vs pruning rate",
        ylabel="best v_x [m/s]",
    )
    return summary | {"figures": ["rq1.png"]}


def aggregate_rq1_worm(out: Path, scale: Scale, results: Results) -> dict[str, Any]:
    """Figure 7: best fitness vs ρ of the centralized controllers, morphology (row: biped,
    worm) × topology (column); the paper counts p > 0.05 over both morphologies (30 of 72)."""
    rows = [_result_row(r) for r in results]
    write_rows(out / "results.csv", rows)
    summary = write_stats(out, baseline_tests(rows, "best"))
    plot_grid(
        rows,
        "best",
        out / "rq1-worm.png",
        scale,
        row="morphology",
        title="RQ1, morphologies (Figure 7): best fitness vs pruning rate, centralized",
        ylabel="best v_x [m/s]",
    )
    return summary | {"figures": ["rq1-worm.png"]}


def aggregate_post_pruning(out: Path, scale: Scale, results: Results) -> dict[str, Any]:
    """Figure 8: evolved with vs without pruning, re-assessed with pruning."""
    rows = [_result_row(r) | re_row for r in results for re_row in r["reassess"]["post-pruning"]]
    write_rows(out / "results.csv", rows)
    summary = write_stats(out, post_pruning_tests(rows))
    plot_post_pruning(rows, out / "post-pruning.png", scale)
    return summary | {"figures": ["post-pruning.png"]}


def aggregate_rq2(out: Path, scale: Scale, results: Results) -> dict[str, Any]:
    """Figure 10: v_x averaged over the re-assessment terrains vs ρ."""
    rows = [_result_row(r) | _terrain_columns(r) for r in results]
    write_rows(out / "results.csv", rows)
    summary = write_stats(out, baseline_tests(rows, "vx_terrains"))
    plot_grid(
        rows,
        "vx_terrains",
        out / "rq2.png",
        scale,
        title="RQ2 (Figure 10): v_x averaged over the re-assessment terrains",
        ylabel="mean v_x [m/s]",
    )
    return summary | {"figures": ["rq2.png"]}


def aggregate_rq3(out: Path, scale: Scale, results: Results) -> dict[str, Any]:
    """Figures 11–13: fitness, pre/post-pruning v_x and the terrains' mean v_x vs ρ, for the
    t_i = t_p runs (column 1) and the life-long ones (column 2); Mann–Whitney U of every variant
    vs the baseline of its fitness definition, on the fitness and on the terrains' mean."""
    rows = []
    for r in results:
        phases = r["reassess"]["phases"]
        rows.append(
            _result_row(r)
            | {"reassess_vx_pre": phases["vx_pre"], "reassess_vx_post": phases["vx_post"]}
            | _terrain_columns(r)
        )
    write_rows(out / "results.csv", rows)
    summary = write_stats(out, baseline_tests(rows, "best") + baseline_tests(rows, "vx_terrains"))
    plot_grid(
        rows,
        "best",
        out / "fig11.png",
        scale,
        row=None,
        col="fitness",
        title="RQ3 (Figure 11): fitness vs pruning rate, centralized, n_layers = 1",
        ylabel="best v_x [m/s]",
    )
    plot_phases([r for r in rows if r["fitness"] == "life-long"], out / "fig12.png", scale)
    plot_grid(
        rows,
        "vx_terrains",
        out / "fig13.png",
        scale,
        row=None,
        col="fitness",
        title="RQ3 (Figure 13): v_x averaged over the re-assessment terrains",
        ylabel="mean v_x [m/s]",
    )
    return summary | {"figures": ["fig11.png", "fig12.png", "fig13.png"]}


def _pca_shifts(pca_csv: Path) -> dict[str, float]:
    """Per source, the distance between its first two windows' PCA points (before/after
    pruning): how much its behaviour changed at t_p."""
    points: dict[str, list[tuple[float, float]]] = {}
    for row in read_rows(pca_csv):
        points.setdefault(row["source"], []).append((float(row["pc1"]), float(row["pc2"])))
    return {
        src: float(np.hypot(p[1][0] - p[0][0], p[1][1] - p[0][1]))
        for src, p in points.items()
        if len(p) >= 2
    }


def aggregate_behaviour(out: Path, scale: Scale, results: Results) -> dict[str, Any]:
    """Figures 14 (t_i = t_p runs) and 15 (life-long runs): the flat-terrain bags analysed by
    :func:`vsr_evolution_pkg.analysis.behaviour.analyze` over the two windows of life, one
    directory each
    (``fig14/``, ``fig15/``: features.csv, pca.csv, pca.png, scatter.png), the scatter copied to
    ``fig14.png``/``fig15.png``. stats.csv: Mann–Whitney U, variant vs baseline, of the PCA
    shift between the windows (does pruning change the behaviour more than no pruning?) and of
    the flat v_x."""
    from vsr_evolution_pkg.analysis.behaviour import analyze
    from vsr_evolution_pkg.experiments.reassess import behaviour_windows

    rows = []
    for r in results:
        beh = r["reassess"]["behaviour"]
        rows.append(
            _result_row(r) | {"vx_flat": beh["vx_flat"], "bag": f"runs/{r['run_id']}/{beh['bag']}"}
        )
    figures = []
    arms = (
        ("fig14", "post-pruning", f"Figure 14, t_i = t_p = {scale.t_prune_s:g} s: behaviour"),
        ("fig15", "life-long", f"Figure 15, life-long t_i = {scale.t_life_start_s:g} s: behaviour"),
    )
    for figure, fitness, title in arms:
        arm = [r for r in rows if r["fitness"] == fitness]
        if not arm:
            continue
        labels = {
            str(out / r["bag"]): {
                "criterion": r["criterion"],
                "rate": r["rate"],
                "seed": r["seed_index"],
                "run_id": r["run_id"],
            }
            for r in arm
        }
        analysis = analyze(list(labels), out / figure, behaviour_windows(scale), labels,
                           title=title)  # fmt: skip
        shifts = _pca_shifts(out / figure / "pca.csv")
        for r in arm:
            r["pca_shift"] = shifts.get(str(out / r["bag"]))
        picture = analysis["files"]["scatter_png"] or analysis["files"]["pca_png"]
        shutil.copyfile(picture, out / f"{figure}.png")
        figures.append(f"{figure}.png")
    write_rows(out / "results.csv", rows)
    summary = write_stats(out, baseline_tests(rows, "pca_shift") + baseline_tests(rows, "vx_flat"))
    return summary | {"figures": figures}
