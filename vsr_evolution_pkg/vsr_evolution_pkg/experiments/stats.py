"""Campaign tables and the paper's statistics: Mann–Whitney U of each variant vs its baseline.

The paper (§5.2) compares every pruned variant with the no-pruning baseline of the same
architecture × topology (two-sided Mann–Whitney U over the seeds) and counts the comparisons
with p > 0.05 ("no significant difference"); :func:`write_stats` writes the tests to
``stats.csv`` and that count to ``stats-summary.txt``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import IO, Any

from vsr_sim_pkg.files import atomic_write, atomic_write_text

__all__ = [
    "ALPHA",
    "STATS_COLUMNS",
    "baseline_tests",
    "criterion_vs_random_tests",
    "mann_whitney",
    "post_pruning_tests",
    "read_rows",
    "write_rows",
    "write_stats",
]

ALPHA = 0.05
STATS_COLUMNS = (
    "metric",
    "group",
    "variant",
    "n_variant",
    "n_baseline",
    "median_variant",
    "median_baseline",
    "U",
    "p",
    "significant",
)


def _cell(value: Any) -> str:
    """Exact, deterministic CSV text: repr for floats (round-trips), '' for missing."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_rows(
    path: Path, rows: Sequence[dict[str, Any]], columns: Sequence[str] | None = None
) -> None:
    """``rows`` as CSV at ``path`` (atomically; columns: the union, in first-seen order)."""
    if columns is None:
        seen: dict[str, None] = {}
        for row in rows:
            seen.update(dict.fromkeys(row))
        columns = list(seen)

    def write(fh: IO[str]) -> None:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_cell(row.get(c)) for c in columns])

    atomic_write(path, write, newline="")


def read_rows(path: Path) -> list[dict[str, str]]:
    """A CSV written by :func:`write_rows` (values as text)."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _values(rows: Iterable[dict[str, Any]], key: str) -> list[float]:
    out = []
    for row in rows:
        v = row.get(key)
        if v is not None and v != "" and math.isfinite(float(v)):
            out.append(float(v))
    return out


def mann_whitney(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """(U, p) of scipy's two-sided Mann–Whitney U of ``a`` vs ``b`` (U is ``a``'s statistic);
    NaN when either sample is empty (e.g. every run of a variant diverged)."""
    from scipy.stats import mannwhitneyu

    if not a or not b:
        return math.nan, math.nan
    res = mannwhitneyu(a, b, alternative="two-sided")
    return float(res.statistic), float(res.pvalue)


def _median(values: Sequence[float]) -> float:
    import numpy as np

    return float(np.median(values)) if values else math.nan


def _test(group: str, variant: str, a: list[float], b: list[float], metric: str) -> dict[str, Any]:
    u, p = mann_whitney(a, b)
    return {
        "metric": metric,
        "group": group,
        "variant": variant,
        "n_variant": len(a),
        "n_baseline": len(b),
        "median_variant": _median(a),
        "median_baseline": _median(b),
        "U": u,
        "p": p,
        "significant": (p <= ALPHA) if math.isfinite(p) else None,
    }


def baseline_tests(rows: Sequence[dict[str, Any]], key: str) -> list[dict[str, Any]]:
    """Every pruned variant vs the baseline (criterion "none") of its morphology × architecture
    × topology (× fitness definition: life-long runs are a group of their own), on column
    ``key``; in first-seen order."""
    groups: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for row in rows:
        g = f"{row['morphology']}/{row['architecture']}/l{row['layers']}"
        if row.get("fitness", "post-pruning") != "post-pruning":
            g += f"/{row['fitness']}"
        variant = (
            "none" if row["criterion"] == "none" else f"{row['criterion']}:{float(row['rate']):g}"
        )
        groups.setdefault(g, {}).setdefault(variant, []).append(row)
    tests = []
    for g, by_variant in groups.items():
        base = _values(by_variant.get("none", []), key)
        for variant, vrows in by_variant.items():
            if variant != "none":
                tests.append(_test(g, variant, _values(vrows, key), base, key))
    return tests


def post_pruning_tests(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """§5.2.3: per topology × (criterion, ρ), the re-assessed v_x of the bests evolved with that
    pruning ("variant") vs those evolved without it and pruned only at re-assessment
    ("baseline")."""
    with_p: dict[tuple[str, str], list[float]] = {}
    without: dict[tuple[str, str], list[float]] = {}
    for row in rows:
        if row["reassess_criterion"] == "none":
            continue
        variant = f"{row['reassess_criterion']}:{float(row['reassess_rate']):g}"
        key = (f"{row['morphology']}/{row['architecture']}/l{row['layers']}", variant)
        target = without if row["criterion"] == "none" else with_p
        if row["vx"] is not None and math.isfinite(float(row["vx"])):
            target.setdefault(key, []).append(float(row["vx"]))
    return [
        _test(g, v, with_p.get((g, v), []), without.get((g, v), []), "vx")
        for g, v in sorted(set(with_p) | set(without))
    ]


def criterion_vs_random_tests(
    rows: Sequence[dict[str, Any]], key: str = "e"
) -> list[dict[str, Any]]:
    """§5.1 (static campaign): per topology × scope × ρ > 0, each criterion's ``key`` over the
    networks vs that of the random criterion ("baseline"), the paper's reference for a criterion
    that uses no information; ρ = 0 prunes nothing and is left out."""
    cells: dict[tuple[str, float], dict[str, list[float]]] = {}
    for row in rows:
        rate = float(row["rate"])
        if rate <= 0:
            continue
        g = f"n{row['n_input']}/l{row['n_layers']}/{row['scope']}"
        cells.setdefault((g, rate), {}).setdefault(str(row["criterion"]), []).extend(
            _values([row], key)
        )
    tests = []
    for (g, rate), by_criterion in cells.items():
        base = by_criterion.get("random", [])
        for criterion, values in by_criterion.items():
            if criterion != "random":
                tests.append(_test(g, f"{criterion}:{rate:g}", values, base, key))
    return tests


def _summary_line(tests: Sequence[dict[str, Any]], prefix: str = "",
                  baseline: str = "the baseline") -> tuple[int, int, str]:  # fmt: skip
    valid = [t for t in tests if math.isfinite(t["p"])]
    k = sum(1 for t in valid if t["p"] > ALPHA)
    line = (
        f"{prefix}p > {ALPHA:g} (no significant difference from {baseline}) in {k} of "
        f"{len(valid)} comparisons"
    )
    if len(valid) < len(tests):
        line += f" ({len(tests) - len(valid)} not testable: no values or all tied)"
    return k, len(valid), line


def write_stats(out: Path, tests: Sequence[dict[str, Any]],
                baseline: str = "the baseline") -> dict[str, Any]:  # fmt: skip
    """stats.csv and stats-summary.txt ("p > 0.05 in K of N comparisons", then one such line
    per metric when there are several); returns K and N over all tests. ``baseline`` names what
    the variants were compared with (static: the random criterion)."""
    write_rows(out / "stats.csv", tests, STATS_COLUMNS)
    k, n, line = _summary_line(tests, baseline=baseline)
    metrics = list(dict.fromkeys(t["metric"] for t in tests))
    lines = [line]
    if len(metrics) > 1:
        lines += [
            _summary_line([t for t in tests if t["metric"] == m], f"{m}: ", baseline)[2]
            for m in metrics
        ]
    atomic_write_text(out / "stats-summary.txt", "\n".join(lines) + "\n")
    return {"not_significant": k, "comparisons": n, "stats_summary": line}
