"""``vsr analyze``: the paper's §5.5 behaviour analysis (features, PCA, scatter plots) of bags."""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Any

from vsr_evolution_pkg.cli.common import add_force_argument, add_json_argument, print_json

#: More sources than this get a progress bar (on a terminal).
_PROGRESS_MIN_SOURCES = 4


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "analyze",
        help="behaviour features, PCA and scatter plots from bags (§5.5 of the paper)",
        description="Extract the behaviour features of the paper's §5.5 (spectra of the centre "
        "of mass motion and footprint gait descriptors, after Medvet et al. 2021) from each "
        "SOURCE over each window of life, reduce them to 2 principal components and plot them: "
        "DIR/features.csv, DIR/pca.csv, DIR/pca.png and, with criterion and rate labels, "
        "DIR/scatter.png (one panel per criterion x rate, as Figures 14-15). A window past the "
        "end of a recording is an error; a damaged (truncated) bag is analysed up to its last "
        "readable step, with a warning.",
    )
    parser.add_argument("sources", nargs="+", metavar="SOURCE",
                        help="a bag directory (from `vsr simulate --record BAGDIR`) or a .npz "
                        "recording")  # fmt: skip
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    add_force_argument(parser)
    parser.add_argument("--windows", default="5:20,20:60", metavar="T0:T1[,T0:T1...]",
                        help="windows of life in seconds (default: %(default)s, before and "
                        "after pruning at 20 s)")  # fmt: skip
    parser.add_argument("--labels", metavar="FILE.csv|FILE.json",
                        help="extra columns per source: a CSV with a 'source' column, or a JSON "
                        "object {SOURCE: {column: value}}; 'criterion' and 'rate' columns give "
                        "the criterion x rate scatter (criterion 'none' or rate 0: the "
                        "baseline)")  # fmt: skip
    add_json_argument(parser)
    parser.set_defaults(func=run)


def _value(text: str) -> Any:
    """A CSV cell as int, float or the string itself."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def read_labels(path: str | Path) -> dict[str, dict[str, Any]]:
    """``--labels``: {source: {column: value}} from a CSV (``source`` column) or a JSON file."""
    from vsr_sim_pkg.errors import VsrInputError
    from vsr_sim_pkg.files import load_json, read_text

    path = Path(path)
    if path.suffix.lower() == ".json":
        data = load_json(path, "--labels")
        if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
            raise VsrInputError(f"--labels {str(path)!r}: expected a JSON object "
                                "{SOURCE: {column: value}}")  # fmt: skip
        return {str(k): dict(v) for k, v in data.items()}
    reader = csv.DictReader(read_text(path, "--labels").splitlines())
    if reader.fieldnames is None or "source" not in reader.fieldnames:
        raise VsrInputError(f"--labels {str(path)!r}: expected a CSV with a 'source' column")
    out: dict[str, dict[str, Any]] = {}
    for row in reader:
        source = row.pop("source")
        out[source] = {k: _value(v) for k, v in row.items() if k is not None}
    return out


def _labels_for(sources: list[str], labels: dict[str, dict[str, Any]]) -> dict[str, dict]:
    """Labels keyed by each SOURCE as typed, matching the file's keys also as resolved paths;
    the ``criterion`` and ``rate`` columns checked (the scatter reads them), and a warning
    naming the SOURCEs the file has no row for (their rows get no labels)."""
    from vsr_controller_pkg.pruning import CRITERIA
    from vsr_sim_pkg.errors import VsrInputError
    from vsr_sim_pkg.typed_values import describe_allowed, is_allowed

    resolved = {str(Path(k).resolve()): v for k, v in labels.items()}
    out = {}
    for s in sources:
        found = labels.get(s, resolved.get(str(Path(s).resolve())))
        if found is None:
            continue
        criterion, rate = found.get("criterion"), found.get("rate")
        if criterion is not None and str(criterion) not in (*CRITERIA, "none"):
            raise VsrInputError(
                f"--labels: criterion {criterion!r} of {s!r}: allowed are "
                f"{', '.join(CRITERIA)}, none"
            )
        if rate is not None and not is_allowed(float, rate, 0.0, 1.0):
            raise VsrInputError(
                f"--labels: rate {rate!r} of {s!r}: allowed is {describe_allowed(float, 0.0, 1.0)}"
            )
        out[s] = found
    missing = [s for s in sources if s not in out]
    if missing:
        shown = ", ".join(missing[:3]) + (
            f" and {len(missing) - 3} more" if len(missing) > 3 else ""
        )
        print(f"vsr: warning: --labels has no row for {shown}: its rows get no labels",
              file=sys.stderr)  # fmt: skip
    return out


def run(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.analysis.behaviour import analyze, parse_windows
    from vsr_sim_pkg.typed_values import counted

    windows = parse_windows(args.windows)
    labels = _labels_for(args.sources, read_labels(args.labels)) if args.labels else None
    progress = len(args.sources) >= _PROGRESS_MIN_SOURCES and sys.stderr.isatty()
    summary = analyze(args.sources, args.out, windows, labels, progress=progress,
                      force=args.force)  # fmt: skip
    if args.json:
        print_json(summary)
    else:
        ratio = summary["explained_variance_ratio"]
        print(f"{summary['rows']} rows ({counted(summary['sources'], 'source')} x "
              f"{counted(len(summary['windows']), 'window')}); PC1 {100 * ratio[0]:.1f}%, "
              f"PC2 {100 * ratio[1]:.1f}% of variance")  # fmt: skip
        for path in summary["files"].values():
            if path:
                print(path)
    return 0
