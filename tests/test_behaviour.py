"""Behaviour features (§5.5): bag vs in-process, footprints and gaits, spectra, PCA, analyze().

One short open-loop run (a 7 s travelling wave) is recorded once per module both as a bag and in
memory; the footprint, n-gram, spectrum and PCA tests use hand-made data with known answers.
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vsr_evolution_pkg.analysis import behaviour as bh
from vsr_evolution_pkg.analysis.bags import load_source
from vsr_evolution_pkg.cli import main
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.recording import Recording

RUN = ["--controller", "sinusoid:2:-1", "--duration", "7", "--seed", "1"]
WINDOWS = ((1.0, 3.0), (3.0, 6.0))


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("behaviour") / "run"
    assert main(["simulate", *RUN, "--record", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def in_process() -> Recording:
    from vsr_evolution_pkg.cli.common import add_episode_arguments, episode_from_args
    from vsr_evolution_pkg.evolution.episodes import simulate_recorded

    parser = argparse.ArgumentParser()
    add_episode_arguments(parser)
    _, rec = simulate_recorded(episode_from_args(parser.parse_args(RUN)), keep=True)
    assert rec is not None
    return rec


# ---------------------------------------------------------------------------------------------
# Bag and in-process give the same features


def test_bag_features_equal_in_process_features(bag: Path, in_process: Recording) -> None:
    rec = load_source(bag)
    for t0, t1 in WINDOWS:
        from_bag = bh.window_features(rec, t0, t1)
        ref = bh.window_features(in_process, t0, t1)
        assert list(from_bag) == ["t0", "t1", "vx", *bh.FEATURE_NAMES]
        assert from_bag == ref
        assert all(np.isfinite(v) for v in ref.values())
    # The travelling wave walks forward; the features depend on the window.
    assert ref["vx"] > 0.5
    assert bh.window_features(in_process, 1, 3) != bh.window_features(in_process, 3, 6)


def test_window_errors(in_process: Recording) -> None:
    with pytest.raises(VsrInputError, match=r"6:9 s ends after the recording \(7\.0\d\d s long\)"):
        bh.window_features(in_process, 6, 9)
    for bad in ((3, 1), (-1, 2), (2, 2), (0, float("nan"))):
        with pytest.raises(VsrInputError, match="bad window"):
            bh.window_features(in_process, *bad)


def test_parse_windows() -> None:
    assert bh.parse_windows("5:20,20:60") == [(5.0, 20.0), (20.0, 60.0)]
    assert bh.parse_windows(" 0:1.5 ") == [(0.0, 1.5)]
    for text, bad in (("5-20", "5-20"), ("5:20,x:3", "x:3"), ("20:5", "20:5"), ("", "''"),
                      ("1:2:3", "1:2:3"), ("-1:3", "-1:3")):  # fmt: skip
        with pytest.raises(VsrInputError, match=bad):
            bh.parse_windows(text)
    with pytest.raises(VsrInputError, match="twice"):
        bh.parse_windows("1:2,1:2")


# ---------------------------------------------------------------------------------------------
# Footprints


def _boxes(*extents: tuple[float, float, float, float]) -> np.ndarray:
    """Corners [1, V, 4, 2] of axis-aligned voxels given as (x0, x1, y0, y1)."""
    return np.array([[[(x0, y0), (x1, y0), (x1, y1), (x0, y1)] for x0, x1, y0, y1 in extents]])


def test_footprint_of_a_wide_robot() -> None:
    """Width 4 > height 1: the square's projection is the box; the two end voxels touch."""
    corners = _boxes((0, 1, 0, 1), (1, 2, 0, 1), (2, 3, 0, 1), (3, 4, 0, 1))
    fp = bh.footprints(corners, np.array([[1, 0, 0, 1]]))
    assert fp.astype(int).tolist() == [[1, 1, 0, 0, 0, 0, 1, 1]]


def test_footprint_square_is_centred_on_a_tall_robot() -> None:
    """Width 1 < height 2: a square of side 2 centred on x = 0.5, sections 0.25 wide."""
    corners = _boxes((0, 1, 0, 1), (0, 1, 1, 2))
    fp = bh.footprints(corners, np.array([[1, 0]]))
    assert fp.astype(int).tolist() == [[0, 0, 1, 1, 1, 1, 0, 0]]


def test_footprint_needs_more_than_half_of_a_section_and_counts_overlaps_once() -> None:
    # Box [0, 4]: sections 0.5 wide. Voxel A covers [0, 1.25]: sections 0, 1 and half of 2.
    corners = _boxes((0, 1.25, 0, 1), (1.25, 4, 0, 1))
    assert bh.footprints(corners, np.array([[1, 0]])).astype(int).tolist() == [[1, 1, 0, 0, 0, 0,
                                                                                 0, 0]]  # fmt: skip
    # Two touching voxels over [0, 0.2] and [0.1, 0.2]: 0.2 of 0.5 (a sum would give 0.3).
    corners = _boxes((0, 0.2, 0, 1), (0.1, 0.2, 0, 1), (0.2, 4, 0, 1))
    assert not bh.footprints(corners, np.array([[1, 1, 0]]))[0, 0]
    corners = _boxes((0, 0.2, 0, 1), (0.15, 0.3, 0, 1), (0.3, 4, 0, 1))
    assert bh.footprints(corners, np.array([[1, 1, 0]]))[0, 0]  # union 0.3 > 0.25


def test_piece_footprints_take_the_mode_of_complete_pieces() -> None:
    t = np.arange(0, 1.6 + 1e-9, 0.1)  # pieces [0, .5), [.5, 1), [1, 1.5); the rest is dropped
    steps = np.zeros((t.size, 2), dtype=bool)
    steps[0:3, 0] = True  # 3 of 5 steps of piece 0
    steps[5:7, 1] = True  # 2 of 5 of piece 1: not a majority
    steps[10:15, 1] = True
    m = bh.piece_footprints(t, steps, 0.0, 1.6)
    assert m.astype(int).tolist() == [[1, 0], [0, 0], [0, 1]]


# ---------------------------------------------------------------------------------------------
# Main gait


A, B, C, X = ([1, 0, 0, 0], [1, 1, 0, 0], [0, 0, 1, 1], [1, 1, 1, 1])


def test_main_gait_of_a_period_3_sequence() -> None:
    gait = bh.main_gait(np.array([A, B, C] * 4))
    assert gait is not None
    assert gait.pattern == (tuple(A), tuple(B), tuple(C))
    assert gait.starts == (0, 3, 6, 9)
    d = gait.descriptors()
    assert d == {"gait_touch_area": 5 / 12, "gait_duration": 6.0, "gait_length": 3.0,
                 "gait_mode_interval": 1.5, "gait_mode_rate": 1.0}  # fmt: skip


def test_main_gait_with_irregular_intervals() -> None:
    """A B A B X A B: AB at pieces 0, 2, 5 (intervals 1 s and 1.5 s: the tie goes to 1 s)."""
    gait = bh.main_gait(np.array([A, B, A, B, X, A, B]))
    assert gait is not None and gait.pattern == (tuple(A), tuple(B))
    assert gait.starts == (0, 2, 5)
    assert gait.duration_s == 3.0 and gait.mode_interval_s == 1.0 and gait.mode_rate == 0.5
    np.testing.assert_array_equal(gait.intervals_s, [1.0, 1.5])


def test_occurrences_do_not_overlap() -> None:
    """A A A A A: 'A A' occurs at 0 and 2 (not at 1, 3), 'A A A' once: M* = 'A A', 2 times."""
    gait = bh.main_gait(np.array([A] * 5))
    assert gait is not None and gait.length == 2 and gait.starts == (0, 2)


def test_no_repeated_ngram() -> None:
    assert bh.main_gait(np.array([A, B, C, X])) is None
    assert bh.main_gait(np.zeros((1, 8))) is None
    assert bh.gait_descriptors(None) == dict.fromkeys(bh.GAIT_FEATURES, 0.0)


# ---------------------------------------------------------------------------------------------
# Centre spectrum


def test_spectrum_of_a_sinusoidal_centre_peaks_at_its_frequency() -> None:
    dt = 1 / 60
    t = np.arange(0, 15 + 1e-9, dt)
    for f in (1.5, 2.0, 4.3):
        x = 0.2 * t + 0.1 * np.sin(2 * np.pi * f * t)
        spectrum = bh.centre_spectrum(x, dt)
        assert spectrum.shape == (100,)
        assert np.argmax(spectrum) == np.argmin(np.abs(bh.SPECTRUM_FREQS_HZ - f))
        # |FFT|/N: a sinusoid of amplitude a in the differences gives a/2 at its frequency
        # (less on the grid when f falls between the FFT's own frequencies, k / 15 s).
        a = 0.1 * 2 * np.sin(np.pi * f * dt)
        assert a / 4 < spectrum.max() <= a / 2 * 1.01
        assert spectrum[0] == pytest.approx(0.2 * dt, rel=0.02)  # DC: the velocity
    x = 0.2 * t + 0.1 * np.sin(2 * np.pi * 2.0 * t)  # 2 Hz = 30 / 15 s
    on_fft_grid = bh.centre_spectrum(x, dt, freqs_hz=np.array([2.0, 4.0]))
    a = 0.1 * 2 * np.sin(np.pi * 2.0 * dt)
    np.testing.assert_allclose(on_fft_grid, [a / 2, 0.0], atol=1e-4 * a)


def test_window_features_see_the_centre_frequency(in_process: Recording) -> None:
    """The spectra come from the recording's centre: replace it by a 2.5 Hz bobbing."""
    t = in_process.t
    centre = np.stack([0.3 * t, 5 + 0.05 * np.sin(2 * np.pi * 2.5 * t)], axis=1)
    feats = bh.window_features(replace(in_process, centre=centre), 1.0, 6.0)
    fy = np.array([feats[f"fft_y_{i:02d}"] for i in range(100)])
    assert np.argmax(fy) == np.argmin(np.abs(bh.SPECTRUM_FREQS_HZ - 2.5))
    assert feats["vx"] == pytest.approx(0.3)


# ---------------------------------------------------------------------------------------------
# PCA


def test_pca_of_points_on_a_line() -> None:
    rng = np.random.default_rng(0)
    s = rng.normal(size=200)
    X = np.stack([s, 3 * s + 1, -2 * s, np.full(200, 7.0)], axis=1)  # rank 1 after scaling
    out = bh.pca(X)
    assert out.scores.shape == (200, 2)
    np.testing.assert_allclose(out.explained_variance_ratio, [1.0, 0.0], atol=1e-12)
    z = (s - s.mean()) / s.std()
    expected = np.stack([z, z, -z, 0 * z], axis=1) @ np.array([1, 1, -1, 0]) / np.sqrt(3)
    # Sign convention: the largest-magnitude loading is positive (here the three tie: first).
    np.testing.assert_allclose(np.abs(out.components[0]), [1, 1, 1, 0] / np.sqrt(3), atol=1e-9)
    assert out.components[0][np.argmax(np.abs(out.components[0]))] > 0
    np.testing.assert_allclose(np.abs(out.scores[:, 0]), np.abs(expected), atol=1e-9)
    np.testing.assert_allclose(out.scores[:, 1], 0.0, atol=1e-9)


def test_pca_of_two_independent_directions() -> None:
    """Standardised columns: the variance ratio follows the correlation structure, not units."""
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(2, 500))
    X = np.stack([a, 1000 * a + 0.01 * rng.normal(size=500), b], axis=1)
    out = bh.pca(X)
    assert out.explained_variance_ratio[0] == pytest.approx(2 / 3, abs=0.02)
    assert out.explained_variance_ratio[1] == pytest.approx(1 / 3, abs=0.02)
    np.testing.assert_allclose(np.abs(out.components[0]), [2**-0.5, 2**-0.5, 0], atol=0.02)
    assert out.components[1][2] == pytest.approx(1.0, abs=0.02)  # positive largest loading
    # Deterministic: the same rows in another order give the same components and scores.
    perm = rng.permutation(500)
    again = bh.pca(X[perm])
    np.testing.assert_allclose(again.components, out.components, atol=1e-9)
    np.testing.assert_allclose(again.scores, out.scores[perm], atol=1e-9)


def test_pca_degenerate_inputs() -> None:
    one = bh.pca(np.ones((1, 5)))
    np.testing.assert_array_equal(one.scores, [[0.0, 0.0]])
    np.testing.assert_array_equal(one.explained_variance_ratio, [0.0, 0.0])
    two = bh.pca(np.array([[0.0, 1.0], [2.0, 1.0]]))
    assert two.explained_variance_ratio.tolist() == [1.0, 0.0]
    np.testing.assert_allclose(two.scores[:, 0], [-1.0, 1.0])
    with pytest.raises(VsrInputError):
        bh.pca(np.array([[np.nan, 1.0]]))


# ---------------------------------------------------------------------------------------------
# analyze()


def test_analyze_writes_csvs_and_figures(bag: Path, in_process: Recording, tmp_path: Path) -> None:
    npz = in_process.save(tmp_path / "same.npz")
    labels = {str(bag): {"criterion": "none", "rate": 0.0, "seed": 1},
              str(npz): {"criterion": "weight", "rate": 0.5, "seed": 2}}  # fmt: skip
    summary = bh.analyze([bag, npz], tmp_path / "out", WINDOWS, labels)
    assert summary["rows"] == 4 and summary["sources"] == 2 and summary["features"] == 205
    assert summary["windows"] == ["1:3", "3:6"] and summary["truncated"] == []
    files = summary["files"]
    for key in ("features", "pca", "pca_png", "scatter_png"):
        assert Path(files[key]).stat().st_size > 0, key
    with open(files["features"], newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0])[:8] == ["source", "window", "t0", "t1", "vx", "criterion", "rate", "seed"]
    assert list(rows[0])[8:] == list(bh.FEATURE_NAMES)
    assert [r["window"] for r in rows] == ["1:3", "3:6", "1:3", "3:6"]
    assert [r["criterion"] for r in rows] == ["none", "none", "weight", "weight"]
    # Bag and .npz of the same run: the same feature values, written at full precision.
    ref = bh.window_features(in_process, 3.0, 6.0)
    for r in (rows[1], rows[3]):
        assert {k: float(r[k]) for k in ("vx", *bh.FEATURE_NAMES)} == {
            k: ref[k] for k in ("vx", *bh.FEATURE_NAMES)
        }
    with open(files["pca"], newline="") as f:
        pca_rows = list(csv.DictReader(f))
    assert list(pca_rows[0]) == ["source", "window", "pc1", "pc2", "vx", "criterion", "rate",
                                 "seed"]  # fmt: skip
    assert pca_rows[0]["pc1"] == pca_rows[2]["pc1"]  # identical features, identical scores


def test_analyze_without_labels_draws_no_grid(bag: Path, tmp_path: Path) -> None:
    summary = bh.analyze([str(bag)], tmp_path / "out", [(1.0, 6.0)])
    assert summary["files"]["scatter_png"] is None
    assert not (tmp_path / "out" / "scatter.png").exists()
    assert Path(summary["files"]["pca_png"]).exists()


def test_analyze_errors_name_the_source(bag: Path, tmp_path: Path) -> None:
    with pytest.raises(VsrInputError, match=r"run'.*window 5:20 s ends after .*7\.0\d\d s long"):
        bh.analyze([bag], tmp_path / "out")
    with pytest.raises(VsrInputError, match="no such bag"):
        bh.analyze([tmp_path / "missing"], tmp_path / "out")
    with pytest.raises(VsrInputError, match="reserved"):
        bh.analyze([bag], tmp_path / "out", WINDOWS, {str(bag): {"vx": 1}})


def test_bubbles_size_speed_either_way_and_the_legend_says_so() -> None:
    """A robot going backwards is as big as one going forwards at that speed (it was drawn as
    the smallest dot) and drawn hollow; the legend gives two round speeds and the hollow mark."""
    sizes = bh._bubble_sizes(np.array([-0.8, 0.8, 0.0, np.nan]), 0.8)
    assert sizes[0] == sizes[1] > sizes[2] == sizes[3] == 12.0
    rows = [{"vx": v} for v in (0.2, -2.37, 1.1)]
    vmax = bh._vmax(rows)
    assert vmax == 2.37
    labels = [h.get_label() for h in bh._size_handles(rows, vmax)]
    assert labels == ["|v_x| = 1 m/s", "|v_x| = 2 m/s", "v_x < 0 (hollow)"]
    assert [h.get_label() for h in bh._size_handles([{"vx": 0.06}], 0.06)] == [
        "|v_x| = 0.03 m/s", "|v_x| = 0.06 m/s"]  # fmt: skip
    assert bh._size_handles([{"vx": 0.0}], 0.0) == []
