"""The learning curve of a run: ``fitness.png`` beside its ``history.csv``."""

from __future__ import annotations

import csv
from pathlib import Path

from vsr_sim_pkg.files import save_figure


def plot_run(run_dir: Path) -> Path | None:
    """``fitness.png`` of the run directory ``run_dir`` from its ``history.csv`` (None when it
    has no history yet: stopped before generation 0 ended). What ``vsr evolve`` and the
    evolution node write at the end of a run; campaigns leave it out (hundreds of runs)."""
    history = Path(run_dir) / "history.csv"
    return plot_history(history, Path(run_dir) / "fitness.png") if history.exists() else None


def plot_history(history_csv: Path, out: Path, title: str = "") -> Path:
    """Best, median and worst fitness per generation (a run's learning curve) into ``out``.

    Each generation's own: the ES re-evaluates its best on a fresh terrain every generation, so
    the best of a generation can be below an earlier one's."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    with Path(history_csv).open() as fh:
        rows = list(csv.DictReader(fh))
    gens = [int(r["generation"]) for r in rows]
    fig = Figure(figsize=(6.0, 3.6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for key, style in (("best", "-"), ("median", "--"), ("worst", ":")):
        ax.plot(
            gens,
            [float(r[key]) for r in rows],
            style,
            label=f"{key} of the generation",
            marker="." if len(gens) < 30 else None,
        )
    ax.set_xlabel("generation")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # no generation 0.5
    ax.set_ylabel("fitness v_x (m/s)")
    ax.set_title(title or f"{Path(history_csv).parent.name}: fitness per generation")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, out, dpi=120)
    return Path(out)
