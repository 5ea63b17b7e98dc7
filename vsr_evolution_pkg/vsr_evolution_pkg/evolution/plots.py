"""The learning curve of a run: ``fitness.png`` beside its ``history.csv``."""

from __future__ import annotations

import csv
from pathlib import Path

from vsr_sim_pkg.files import save_figure


def plot_history(history_csv: Path, out: Path, title: str = "") -> Path:
    """Best, median and worst fitness per generation (a run's learning curve) into ``out``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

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
            label=key,
            marker="." if len(gens) < 30 else None,
        )
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness v_x (m/s)")
    ax.set_title(title or f"{Path(history_csv).parent.name}: fitness per generation")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, out, dpi=120)
    return Path(out)
