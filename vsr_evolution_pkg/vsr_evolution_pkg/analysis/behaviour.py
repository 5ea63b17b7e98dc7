"""Behaviour features of a recorded run, their PCA and the scatter plots of §5.5 of the paper.

The features follow the paper (Nadizar et al., §5.5), which takes them from Medvet et al. 2021,
"Biodiversity in evolved voxel-based soft robots" (2D-VSR-Sim's behaviour utilities). For one
window [t0, t1] s of life of a :class:`~vsr_sim_pkg.recording.Recording`:

* **Centre of mass** (``fft_x_00 … fft_x_99``, ``fft_y_00 … fft_y_99``): the first differences
  of the centre's x and y signals over the window, the magnitude of their FFT divided by the
  number of samples (so a 15 s and a 40 s window of the same gait give the same values; 2D-VSR-Sim
  leaves the FFT unscaled and zero-pads to a power of two, which makes the values grow with the
  window), resampled by linear interpolation onto :data:`SPECTRUM_FREQS_HZ`, 100 evenly spaced
  frequencies in [0, 10] Hz (2D-VSR-Sim averages the FFT bins falling in each of 100 equal
  bands; interpolation also works for windows so short that bands would be empty). The first
  differences make the steady forward motion a DC term (the velocity) instead of a ramp whose
  spectrum would drown every oscillation.
* **Footprints** (``gait_*``): at every step, the minimal bounding square of the robot (side
  max(width, height) of the voxels' bounding box, centred on the box horizontally, as
  2D-VSR-Sim squares its posture box) is projected on x and split in 8 equal sections; a section
  is 1 iff the x-extents (bounding boxes) of the voxels touching the ground (``touch == 1``)
  cover more than half of it (their union, so overlapping voxels are not counted twice). The
  window is split in complete 0.5 s pieces (an incomplete last piece is dropped); each piece's
  footprint is the element-wise mode (1 iff 1 in more than half of its steps) → sequence M. Among
  the n-grams of M, 2 ≤ n ≤ 10, counted without overlap (greedy, left to right) and occurring at
  least twice, the main gait M* has the longest overall duration (ties: the shorter n-gram, then
  the earlier first occurrence). Descriptors: ``gait_touch_area`` (mean fraction of 1s in M*'s
  footprints), ``gait_duration`` (s, all occurrences together), ``gait_length`` (|M*|),
  ``gait_mode_interval`` (s, the most frequent start-to-start interval between consecutive
  occurrences, i.e. the gait's period; ties: the shorter), ``gait_mode_rate`` (fraction of those
  intervals equal to the mode). 2D-VSR-Sim measures the interval from the end of one occurrence to
  the start of the next (period − |M*|·0.5 s) and divides the count by the occurrences; the
  period keeps 0 free for "no gait": when no n-gram repeats, all five descriptors are 0.
* **Velocity** ``vx``: (x(t1) − x(t0)) / (t1 − t0) between the window's first and last steps.

:func:`pca` standardises every feature column (zero mean, unit variance; constant columns are
only centred) so that the 200 spectral values and the 5 gait descriptors weigh by their spread and
not by their units, then projects on 2 principal components from numpy's SVD with a fixed sign
(the largest-magnitude loading of each component is positive).

:func:`analyze` is the whole §5.5 pipeline over bags or ``.npz`` recordings (``vsr analyze``
and the ``behaviour`` campaign call it): ``features.csv``, ``pca.csv``, ``pca.png`` and, with
``criterion``/``rate`` labels, ``scatter.png`` (Figures 14–15: criterion × ρ). A window that ends
after a complete recording is an error naming the source and its duration; a damaged (truncated)
bag is salvaged, and its windows are cut at its last readable step with a warning (a window
starting less than one 0.5 s piece before that end is skipped, with a warning).
"""

from __future__ import annotations

import csv
import math
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.files import atomic_write, save_figure
from vsr_sim_pkg.recording import Recording

#: Sections of the bounding square's projection on x (length of a footprint).
FOOTPRINT_SECTIONS = 8
#: Duration of the pieces whose mode footprint makes the sequence M (s).
FOOTPRINT_PIECE_S = 0.5
#: n-gram lengths considered for the main gait.
NGRAM_MIN, NGRAM_MAX = 2, 10
#: Frequencies (Hz) at which the centre spectra are sampled: 100 per axis in [0, 10] Hz.
SPECTRUM_FREQS_HZ = np.linspace(0.0, 10.0, 100)
#: Paper's windows of life: before pruning and after (s).
DEFAULT_WINDOWS: tuple[tuple[float, float], ...] = ((5.0, 20.0), (20.0, 60.0))
#: Slack on step times (multiples of 1/60 s accumulated in floating point).
_TIME_TOL_S = 1e-6

GAIT_FEATURES = ("gait_touch_area", "gait_duration", "gait_length", "gait_mode_interval",
                 "gait_mode_rate")  # fmt: skip
#: Names of the feature columns, in the order of the vectors given to :func:`pca`.
FEATURE_NAMES: tuple[str, ...] = (
    *(f"fft_x_{i:02d}" for i in range(SPECTRUM_FREQS_HZ.size)),
    *(f"fft_y_{i:02d}" for i in range(SPECTRUM_FREQS_HZ.size)),
    *GAIT_FEATURES,
)
#: Columns that precede the labels in ``features.csv`` (label keys may not reuse them).
_ROW_COLUMNS = ("source", "window", "t0", "t1", "vx")
_CRITERIA_ORDER = ("weight", "signal-mean", "abs-signal-mean", "signal-variance", "random")
_BASELINE_CRITERIA = ("", "none", "None")

__all__ = [
    "DEFAULT_WINDOWS",
    "FEATURE_NAMES",
    "GAIT_FEATURES",
    "SPECTRUM_FREQS_HZ",
    "Gait",
    "analyze",
    "centre_spectrum",
    "footprints",
    "format_window",
    "main_gait",
    "parse_windows",
    "pca",
    "piece_footprints",
    "validate_windows",
    "window_features",
]


# ---------------------------------------------------------------------------------------------
# Windows


def format_window(t0: float, t1: float) -> str:
    """The label of a window, as ``--windows`` spells it: ``5:20``."""
    return f"{t0:g}:{t1:g}"


def validate_windows(windows: Iterable[Sequence[float]]) -> list[tuple[float, float]]:
    """``windows`` as (t0, t1) float pairs, or a VsrInputError naming the bad one."""
    out: list[tuple[float, float]] = []
    for w in windows:
        try:
            t0, t1 = (float(v) for v in w)
        except (TypeError, ValueError):
            raise VsrInputError(
                f"bad window {w!r}: allowed is a pair (t0, t1) of seconds"
            ) from None
        if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
            raise VsrInputError(
                f"bad window {format_window(t0, t1)!r}: allowed is 0 <= t0 < t1 (seconds)"
            )
        out.append((t0, t1))
    if not out:
        raise VsrInputError("no window given: allowed is e.g. 5:20,20:60")
    if len(set(out)) != len(out):
        raise VsrInputError(f"window given twice in {[format_window(*w) for w in out]}")
    return out


def parse_windows(text: str) -> list[tuple[float, float]]:
    """``"5:20,20:60"`` → [(5, 20), (20, 60)]; a VsrInputError naming the bad part."""
    pairs = []
    for part in text.split(","):
        fields = part.strip().split(":")
        try:
            if len(fields) != 2:
                raise ValueError
            pairs.append((float(fields[0]), float(fields[1])))
        except ValueError:
            raise VsrInputError(
                f"bad window {part.strip()!r} in --windows {text!r}: allowed is T0:T1 in "
                "seconds, comma-separated, e.g. 5:20,20:60"
            ) from None
    try:
        return validate_windows(pairs)
    except VsrInputError as exc:
        raise VsrInputError(f"{exc} (in --windows {text!r})") from None


def _window_steps(rec: Recording, t0: float, t1: float) -> np.ndarray:
    """Indices of the steps with t0 ≤ t ≤ t1; an error when the window is not all recorded."""
    (t0, t1), = validate_windows([(t0, t1)])  # fmt: skip
    end = float(rec.t[-1])
    if t1 > end + _TIME_TOL_S:
        raise VsrInputError(
            f"window {format_window(t0, t1)} s ends after the recording ({end:.3f} s long)"
        )
    idx = np.flatnonzero((rec.t >= t0 - _TIME_TOL_S) & (rec.t <= t1 + _TIME_TOL_S))
    if idx.size < 3:
        raise VsrInputError(
            f"window {format_window(t0, t1)} s holds {idx.size} steps: at least 3 are needed"
        )
    return idx


# ---------------------------------------------------------------------------------------------
# Centre of mass


def centre_spectrum(
    signal: np.ndarray, dt_s: float, freqs_hz: np.ndarray = SPECTRUM_FREQS_HZ
) -> np.ndarray:
    """|FFT| / N of the first differences of ``signal`` (sampled every ``dt_s``) at ``freqs_hz``.

    Linear interpolation between the FFT's own frequencies k / (N·dt); frequencies beyond the
    Nyquist limit take its value (never the case at 60 Hz for 0–10 Hz).
    """
    d = np.diff(np.asarray(signal, dtype=np.float64))
    if d.size < 2:
        raise VsrInputError("a spectrum needs at least 3 samples")
    magnitude = np.abs(np.fft.rfft(d)) / d.size
    return np.interp(freqs_hz, np.fft.rfftfreq(d.size, dt_s), magnitude)


# ---------------------------------------------------------------------------------------------
# Footprints and gaits


def footprints(
    corners: np.ndarray, touch: np.ndarray, sections: int = FOOTPRINT_SECTIONS
) -> np.ndarray:
    """Per-step footprints ``[T, sections]`` (bool) from corners ``[T, V, 4, 2]``, touch ``[T, V]``.

    The union of the touching voxels' x-extents is measured in each section exactly: with the
    intervals sorted by their left end, interval i adds max(0, hi_i − max(lo_i, max_{k<i} hi_k)).
    """
    xs = np.asarray(corners, dtype=np.float64)[..., 0]
    ys = np.asarray(corners, dtype=np.float64)[..., 1]
    lo, hi = xs.min(axis=-1), xs.max(axis=-1)  # [T, V] voxel x-extents
    box_lo, box_hi = lo.min(axis=-1), hi.max(axis=-1)
    side = np.maximum(box_hi - box_lo, ys.max(axis=(-1, -2)) - ys.min(axis=(-1, -2)))
    left = 0.5 * (box_lo + box_hi) - 0.5 * side
    edges = left[:, None] + side[:, None] * (np.arange(sections + 1) / sections)  # [T, S+1]
    a, b = edges[:, :-1, None], edges[:, 1:, None]  # [T, S, 1]
    touching = np.asarray(touch) > 0.5
    hi = np.where(touching, hi, lo)  # a voxel off the ground: an empty interval
    order = np.argsort(lo, axis=-1, kind="stable")
    lo, hi = np.take_along_axis(lo, order, -1), np.take_along_axis(hi, order, -1)
    clo = np.clip(lo[:, None, :], a, b)  # [T, S, V], clipping keeps the order of left ends
    chi = np.clip(hi[:, None, :], a, b)
    reach = np.maximum.accumulate(chi, axis=-1)
    before = np.concatenate([np.full_like(reach[..., :1], -np.inf), reach[..., :-1]], axis=-1)
    covered = np.maximum(0.0, chi - np.maximum(clo, before)).sum(axis=-1)  # [T, S]
    return covered > 0.5 * (b[..., 0] - a[..., 0])


def piece_footprints(
    t: np.ndarray, steps: np.ndarray, t0: float, t1: float, piece_s: float = FOOTPRINT_PIECE_S
) -> np.ndarray:
    """The sequence M ``[P, S]``: element-wise mode of ``steps`` over complete pieces of [t0, t1].

    A piece is [t0 + j·piece_s, t0 + (j+1)·piece_s); a section is 1 when it is 1 in more than half
    of the piece's steps (a tie is 0, as in 2D-VSR-Sim).
    """
    n_pieces = math.floor((t1 - t0) / piece_s + 1e-9)
    piece = np.floor((np.asarray(t) - t0 + _TIME_TOL_S) / piece_s).astype(np.int64)
    out = np.zeros((n_pieces, steps.shape[1]), dtype=bool)
    for j in range(n_pieces):
        sel = piece == j
        out[j] = steps[sel].sum(axis=0) > 0.5 * sel.sum()
    return out


@dataclass(frozen=True)
class Gait:
    """The main gait M* of a footprint sequence: its pattern and where it occurs."""

    pattern: tuple[tuple[int, ...], ...]  # |M*| footprints of 0/1
    starts: tuple[int, ...]  # piece index of each (non-overlapping) occurrence
    piece_s: float = FOOTPRINT_PIECE_S

    @property
    def length(self) -> int:
        return len(self.pattern)

    @property
    def duration_s(self) -> float:
        return len(self.starts) * self.length * self.piece_s

    @property
    def touch_area(self) -> float:
        return float(np.mean(self.pattern))

    @property
    def intervals_s(self) -> np.ndarray:
        """Start-to-start times between consecutive occurrences."""
        return np.diff(np.array(self.starts)) * self.piece_s

    @property
    def mode_interval_s(self) -> float:
        values, counts = np.unique(np.diff(np.array(self.starts)), return_counts=True)
        return float(values[np.argmax(counts)] * self.piece_s)  # argmax: first = shortest

    @property
    def mode_rate(self) -> float:
        pieces = np.diff(np.array(self.starts))
        _, counts = np.unique(pieces, return_counts=True)
        return float(counts.max() / pieces.size)

    def descriptors(self) -> dict[str, float]:
        return dict(zip(GAIT_FEATURES, (self.touch_area, self.duration_s, float(self.length),
                                        self.mode_interval_s, self.mode_rate)))  # fmt: skip


def main_gait(
    sequence: np.ndarray,
    piece_s: float = FOOTPRINT_PIECE_S,
    n_min: int = NGRAM_MIN,
    n_max: int = NGRAM_MAX,
) -> Gait | None:
    """M* of ``sequence`` ``[P, S]`` (0/1), or None when no n-gram occurs twice without overlap."""
    seq = [tuple(int(v) for v in row) for row in np.asarray(sequence)]
    best: tuple[tuple[int, int, int], Gait] | None = None
    for n in range(n_min, min(n_max, len(seq) // 2) + 1):
        starts: dict[tuple[tuple[int, ...], ...], list[int]] = {}
        for i in range(len(seq) - n + 1):
            key = tuple(seq[i : i + n])
            found = starts.setdefault(key, [])
            if not found or found[-1] + n <= i:
                found.append(i)
        for key, found in starts.items():
            if len(found) < 2:
                continue
            score = (len(found) * n, -n, -found[0])  # longest duration, shorter, earlier
            if best is None or score > best[0]:
                best = (score, Gait(key, tuple(found), piece_s))
    return None if best is None else best[1]


def gait_descriptors(gait: Gait | None) -> dict[str, float]:
    """The five footprint features (all 0 without a gait)."""
    return gait.descriptors() if gait is not None else dict.fromkeys(GAIT_FEATURES, 0.0)


# ---------------------------------------------------------------------------------------------
# One window


def window_features(rec: Recording, t0: float, t1: float) -> dict[str, float]:
    """``t0``, ``t1``, ``vx`` and the :data:`FEATURE_NAMES` features of ``rec`` over [t0, t1] s.

    Works the same on an in-process recording and on one read back from a bag (the arrays are
    identical). A window not wholly recorded is a VsrInputError.
    """
    idx = _window_steps(rec, t0, t1)
    t = rec.t[idx]
    centre = rec.centre[idx]
    dt = float(np.mean(np.diff(t)))
    out: dict[str, float] = {
        "t0": float(t0),
        "t1": float(t1),
        "vx": float((centre[-1, 0] - centre[0, 0]) / (t[-1] - t[0])),
    }
    for axis, name in ((0, "x"), (1, "y")):
        spectrum = centre_spectrum(centre[:, axis], dt)
        out |= {f"fft_{name}_{i:02d}": float(v) for i, v in enumerate(spectrum)}
    steps = footprints(rec.corners[idx], rec.touch[idx])
    sequence = piece_footprints(t, steps, t0, t1)
    out |= gait_descriptors(main_gait(sequence))
    return out


# ---------------------------------------------------------------------------------------------
# PCA


@dataclass(frozen=True)
class PCA:
    """Scores ``[N, k]``, explained variance ratios ``[k]`` and unit loadings ``[k, F]``."""

    scores: np.ndarray
    explained_variance_ratio: np.ndarray
    components: np.ndarray
    mean: np.ndarray
    scale: np.ndarray


def pca(X: np.ndarray, n_components: int = 2) -> PCA:
    """PCA of the standardised columns of ``X`` ``[N, F]`` by SVD, with a deterministic sign.

    A component that the data cannot span (N or F too small, or no variance) has zero scores and
    loadings, so the output always has ``n_components`` columns.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or not np.all(np.isfinite(X)):
        raise VsrInputError("PCA needs a finite 2-D matrix of features")
    n, f = X.shape
    mean = X.mean(axis=0) if n else np.zeros(f)
    std = X.std(axis=0) if n else np.ones(f)
    constant = std <= 1e-12 * np.maximum(np.abs(X).max(axis=0, initial=0.0), 1e-300)
    scale = np.where(constant, 1.0, std)
    Z = (X - mean) / scale
    Z[:, constant] = 0.0
    scores = np.zeros((n, n_components))
    ratio = np.zeros(n_components)
    comps = np.zeros((n_components, f))
    if n >= 2 and f >= 1:
        _, S, Vt = np.linalg.svd(Z, full_matrices=False)
        total = float(np.sum(S**2))
        k = min(n_components, Vt.shape[0])
        for i in range(k):
            if S[i] <= 1e-12 * max(S[0], 1e-300):
                break
            v = Vt[i]
            v = v if v[np.argmax(np.abs(v))] > 0 else -v
            comps[i] = v
            scores[:, i] = Z @ v
            ratio[i] = S[i] ** 2 / total
    return PCA(scores, ratio, comps, mean, scale)


# ---------------------------------------------------------------------------------------------
# The pipeline


def _warn(message: str) -> None:
    print(f"vsr: warning: {' '.join(message.split())}", file=sys.stderr)


def _load(source: str | Path, salvage: bool) -> tuple[Recording, bool]:
    """The recording of ``source`` and whether it came from a damaged (salvaged) bag."""
    from vsr_evolution_pkg.analysis.bags import is_npz, load_source

    path = Path(source)
    if not path.exists():
        raise VsrInputError(f"no such bag or recording: {str(source)!r}")
    try:
        return load_source(path), False
    except VsrInputError:
        if not salvage or is_npz(path):
            raise
    return load_source(path, salvage=True), True


def _label_of(labels: Mapping[str, Mapping[str, Any]] | None, source: str | Path) -> dict:
    if not labels:
        return {}
    for key in (str(source), str(Path(source)), str(Path(source).resolve())):
        if key in labels:
            return dict(labels[key])
    return {}


def _number(value: Any) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def analyze(
    sources: Sequence[str | Path],
    out: str | Path,
    windows: Sequence[tuple[float, float]] = DEFAULT_WINDOWS,
    labels: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    salvage: bool = True,
    force: bool = False,
    progress: bool = False,
    warn: Callable[[str], None] = _warn,
    title: str | None = None,
) -> dict[str, Any]:
    """§5.5 over ``sources`` (bag dirs or ``.npz``): CSVs and figures in ``out``; a summary.

    ``labels[str(source)]`` adds columns to that source's rows (e.g. ``criterion``, ``rate``,
    ``campaign``, ``seed``); with ``criterion`` and ``rate`` the criterion × ρ ``scatter.png`` is
    drawn too (``criterion`` ``none`` or ρ = 0 is the baseline, the ρ = 0 column of every row).
    ``progress`` shows a bar over the sources; ``warn`` receives each warning (default: stderr).
    ``title`` heads both figures (default: "Behaviour features", "PCA of behaviour features").
    """
    from vsr_sim_pkg.files import claim_output_dir

    wins = validate_windows(windows)
    if not sources:
        raise VsrInputError("no source given: allowed are bag directories and .npz recordings")
    out = Path(out)
    claim_output_dir(out, "analysis", force=force)
    rows: list[dict[str, Any]] = []
    warnings: list[str] = []
    truncated: list[str] = []

    def note(message: str) -> None:
        warnings.append(message)
        warn(message)

    iterator: Iterable[str | Path] = sources
    if progress:
        from tqdm import tqdm

        iterator = tqdm(sources, desc="analyze", unit="run", file=sys.stderr)
    for source in iterator:
        rec, damaged = _load(source, salvage)
        end = float(rec.t[-1])
        if damaged:
            truncated.append(str(source))
        label = _label_of(labels, source)
        clash = sorted(set(label) & set(_ROW_COLUMNS + FEATURE_NAMES))
        if clash:
            raise VsrInputError(f"labels of {str(source)!r} reuse reserved column(s) {clash}")
        for t0, t1 in wins:
            name = format_window(t0, t1)
            if t1 > end + _TIME_TOL_S:
                if not damaged:
                    raise VsrInputError(
                        f"{str(source)!r}: window {name} s ends after the recording "
                        f"({end:.3f} s long)"
                    )
                if end - t0 < FOOTPRINT_PIECE_S:
                    note(f"{str(source)!r} (truncated, {end:.3f} s): window {name} s skipped")
                    continue
                note(f"{str(source)!r} (truncated, {end:.3f} s): window {name} s cut to "
                     f"{format_window(t0, end)} s")  # fmt: skip
                t1 = end
            try:
                feats = window_features(rec, t0, t1)
            except VsrInputError as exc:
                raise VsrInputError(f"{str(source)!r}: {exc}") from None
            rows.append({"source": str(source), "window": name, **feats, "label": label})
    if not rows:
        raise VsrInputError("no window could be analysed in any source")
    label_keys = list(dict.fromkeys(k for r in rows for k in r["label"]))
    X = np.array([[r[k] for k in FEATURE_NAMES] for r in rows])
    result = pca(X, 2)
    for r, (pc1, pc2) in zip(rows, result.scores):
        r["pc1"], r["pc2"] = float(pc1), float(pc2)

    files = {"features": out / "features.csv", "pca": out / "pca.csv", "pca_png": out / "pca.png"}
    _write_csv(files["features"], rows,
               ["source", "window", "t0", "t1", "vx", *label_keys, *FEATURE_NAMES])  # fmt: skip
    _write_csv(files["pca"], rows, ["source", "window", "pc1", "pc2", "vx", *label_keys])
    window_names = [format_window(*w) for w in wins]
    _plot_pca(rows, window_names, result.explained_variance_ratio, files["pca_png"], title)
    grid_rows = [r for r in rows if "criterion" in r["label"] and _number(r["label"].get("rate"))
                 is not None]  # fmt: skip
    scatter = None
    if grid_rows:
        scatter = out / "scatter.png"
        _plot_scatter(grid_rows, window_names, scatter, title)
    return {
        "sources": len(sources),
        "rows": len(rows),
        "windows": window_names,
        "features": len(FEATURE_NAMES),
        "explained_variance_ratio": [float(v) for v in result.explained_variance_ratio],
        "truncated": truncated,
        "warnings": warnings,
        "out": str(out),
        "files": {k: str(v) for k, v in files.items()} | {"scatter_png": scatter and str(scatter)},
    }


def _write_csv(path: Path, rows: list[dict[str, Any]], columns: list[str]) -> None:
    """Floats with repr precision (``features.csv`` reproduces the PCA exactly)."""

    def write(f: IO[str]) -> None:
        writer = csv.writer(f)
        writer.writerow(columns)
        for r in rows:
            values = [r["label"].get(c, "") if c in r["label"] else r.get(c, "") for c in columns]
            writer.writerow(["" if v is None else repr(v) if isinstance(v, float) else v
                             for v in values])  # fmt: skip

    atomic_write(path, write, newline="")


# ---------------------------------------------------------------------------------------------
# Figures (matplotlib's Agg canvas: no display, no global pyplot state)


def _bubble_sizes(vx: np.ndarray, vmax: float) -> np.ndarray:
    """Marker areas ∝ |v_x|, plus a minimum so that standing robots show (a robot going
    backwards is drawn hollow: :func:`_scatter_windows`)."""
    v = np.abs(np.nan_to_num(vx))
    return 12.0 + 180.0 * (v / vmax if vmax > 0 else v)


def _size_handles(rows: list[dict[str, Any]], vmax: float) -> list[Any]:
    """Legend entries for the bubbles' sizes: two round speeds up to the largest |v_x|, and the
    hollow marker of v_x < 0 where a robot went backwards."""
    from matplotlib.lines import Line2D

    handles = []
    if vmax > 0:
        top = float(f"{vmax:.1g}")  # one significant digit, at most the largest
        top = top if top <= vmax else top - 10 ** math.floor(math.log10(vmax))
        for v in dict.fromkeys((top / 2, top)):
            if v > 0:
                size = float(_bubble_sizes(np.array([v]), vmax)[0])
                handles.append(Line2D([], [], ls="", marker="o", ms=math.sqrt(size), color="grey",
                                      alpha=0.6, label=f"|v_x| = {v:g} m/s"))  # fmt: skip
    if any(math.isfinite(r["vx"]) and r["vx"] < 0 for r in rows):
        handles.append(Line2D([], [], ls="", marker="o", ms=7, markerfacecolor="none",
                              markeredgecolor="grey", label="v_x < 0 (hollow)"))  # fmt: skip
    return handles


def _colours(window_names: Sequence[str]) -> dict[str, Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return {w: cmap(i % 10) for i, w in enumerate(window_names)}


def _window_handles(window_names: Sequence[str]) -> list[Any]:
    """Legend entries of one size per window (the bubbles' sizes carry v_x, not the window)."""
    from matplotlib.lines import Line2D

    colours = _colours(window_names)
    return [Line2D([], [], ls="", marker="o", ms=7, color=colours[w], label=f"{w} s")
            for w in window_names]  # fmt: skip


def _new_figure(n_rows: int, n_cols: int, size: tuple[float, float]) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, n_cols, squeeze=False, sharex=True, sharey=True)
    return fig, axes


def _scatter_windows(
    ax: Any,
    rows: list[dict[str, Any]],
    window_names: Sequence[str],
    colours: dict[str, Any],
    vmax: float,
) -> None:
    for w in window_names:
        for backwards in (False, True):  # v_x < 0 hollow: its size alone would read as slow
            sel = [r for r in rows if r["window"] == w and (r["vx"] < 0) == backwards]
            if not sel:
                continue
            fill = {"facecolors": "none", "edgecolors": colours[w], "linewidths": 1.2} \
                if backwards else {"color": colours[w], "edgecolors": "none"}  # fmt: skip
            ax.scatter([r["pc1"] for r in sel], [r["pc2"] for r in sel],
                       s=_bubble_sizes(np.array([r["vx"] for r in sel]), vmax), alpha=0.6,
                       **fill)  # fmt: skip


def _vmax(rows: list[dict[str, Any]]) -> float:
    """The largest |v_x| (the bubbles' scale)."""
    return max([0.0] + [abs(float(r["vx"])) for r in rows if math.isfinite(r["vx"])])


def _plot_pca(rows: list[dict[str, Any]], window_names: Sequence[str], ratio: np.ndarray,
              path: Path, title: str | None = None) -> None:  # fmt: skip
    fig, axes = _new_figure(1, 1, (6.4, 5.0))
    ax = axes[0, 0]
    _scatter_windows(ax, rows, window_names, _colours(window_names), _vmax(rows))
    ax.set_xlabel(f"PC1 ({100 * ratio[0]:.1f}% of variance)")
    ax.set_ylabel(f"PC2 ({100 * ratio[1]:.1f}% of variance)")
    ax.set_title(f"{title or 'Behaviour features'} (bubble area ∝ |$v_x$|)")
    ax.legend(handles=_window_handles(window_names) + _size_handles(rows, _vmax(rows)),
              title="window, speed", fontsize="small")  # fmt: skip
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def _plot_scatter(rows: list[dict[str, Any]], window_names: Sequence[str], path: Path,
                  title: str | None = None) -> None:  # fmt: skip
    """Figures 14–15: one panel per criterion (row) × ρ (column); baselines in the ρ = 0 column."""

    def is_baseline(r: dict[str, Any]) -> bool:
        return str(r["label"]["criterion"]) in _BASELINE_CRITERIA or _number(
            r["label"]["rate"]) == 0.0  # fmt: skip

    pruned = [r for r in rows if not is_baseline(r)]
    found = {str(r["label"]["criterion"]) for r in pruned}
    criteria = [c for c in _CRITERIA_ORDER if c in found] + sorted(found - set(_CRITERIA_ORDER))
    if not criteria:
        criteria = ["none"]
    rates = sorted({_number(r["label"]["rate"]) for r in pruned} | (
        {0.0} if len(pruned) < len(rows) else set()))  # fmt: skip
    fig, axes = _new_figure(len(criteria), len(rates),
                            (max(4.0, 2.6 * len(rates) + 1), 2.4 * len(criteria) + 1))  # fmt: skip
    colours, vmax = _colours(window_names), _vmax(rows)
    for i, criterion in enumerate(criteria):
        for j, rate in enumerate(rates):
            ax = axes[i, j]
            cell = [r for r in rows
                    if (is_baseline(r) if rate == 0.0 else
                        str(r["label"]["criterion"]) == criterion
                        and _number(r["label"]["rate"]) == rate)]  # fmt: skip
            _scatter_windows(ax, cell, window_names, colours, vmax)
            if i == 0:
                ax.set_title(f"ρ = {rate:g}")
            if j == 0:  # the row's criterion, bold, left of the axis label
                ax.set_ylabel("PC2")
                ax.annotate(criterion, (0, 0.5), xytext=(-62, 0), xycoords="axes fraction",
                            textcoords="offset points", rotation=90, ha="center",
                            va="center", fontweight="bold")  # fmt: skip
            if i == len(criteria) - 1:
                ax.set_xlabel("PC1")
    # below the panels: at the upper right it covered the title of a figure one panel wide
    handles = _window_handles(window_names) + _size_handles(rows, vmax)
    fig.legend(handles=handles, loc="lower center", title="window, speed", fontsize="small",
               ncol=min(len(handles), 4), frameon=False)  # fmt: skip
    fig.suptitle(f"{title or 'PCA of behaviour features'} (bubble area ∝ |$v_x$|)")
    legend_inches = 0.3 + 0.25 * -(-len(handles) // 4)  # its title and rows of four
    fig.tight_layout(rect=(0, legend_inches / fig.get_figheight(), 1, 0.96))
    save_figure(fig, path, dpi=110)
