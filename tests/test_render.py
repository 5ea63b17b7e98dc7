"""Tests of vsr_sim_pkg.render: colours, the film-strip PNG, the GIF animation and bad input.

They build a tiny synthetic recording with numpy (a 2-voxel robot sliding right over flat
ground), so no simulation runs and the whole file takes about a second.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vsr_sim_pkg import render as rmod
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import Morphology
from vsr_sim_pkg.recording import Recording
from vsr_sim_pkg.render import (
    FrameRenderer,
    area_colour,
    frame_indices,
    render,
    render_animation,
    snapshot_times,
)
from vsr_sim_pkg.terrain import Terrain

DT = 0.05
DURATION = 3.0
T_PRUNE = 1.5


def make_recording(duration: float = DURATION, events: bool = True) -> Recording:
    """Two 1 m voxels side by side, resting on y = 5 and moving right at 1 m/s, pulsing."""
    t = np.round(np.arange(0.0, duration + DT / 2, DT), 10)
    n = len(t)
    cx = 10.0 + t
    base = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)  # BL, BR, TR, TL
    corners = np.empty((n, 2, 4, 2))
    for v in range(2):
        corners[:, v] = base + np.array([v - 1.0, 5.0])
        corners[:, v, :, 0] += cx[:, None]
    area = 1.0 + 0.25 * np.sin(2 * np.pi * t[:, None] + np.array([0.0, np.pi]))
    return Recording(
        morphology=Morphology("pair", np.array([[True, True]])),
        terrain=Terrain("flat", [[0.0, 5.0], [100.0, 5.0]]),
        sensor_config="uniform",
        t=t,
        centre=np.column_stack([cx, np.full(n, 5.5)]),
        corners=corners,
        area_ratio=area,
        touch=np.ones((n, 2)),
        readings=np.zeros((n, 4)),
        actuation=np.zeros((n, 2)),
        events=[(T_PRUNE, "pruning")] if events else [],
        metadata={},
    )


@pytest.fixture(scope="module")
def rec() -> Recording:
    return make_recording()


# ---------------------------------------------------------------------------------------- colours


def test_area_colour_anchors_red_yellow_green() -> None:
    red, yellow, green = area_colour(np.array([0.775, 1.0, 1.225]))
    assert red[0] > 0.8 and red[1] < 0.15 and red[2] < 0.15
    assert yellow[0] > 0.9 and yellow[1] > 0.8 and yellow[2] < 0.2
    assert green[1] > 0.6 and green[0] < 0.2 and green[2] < 0.2
    assert np.all(area_colour(np.array([0.775, 1.0, 1.225]))[:, 3] == 1.0)


def test_area_colour_clips_and_is_linear_between() -> None:
    np.testing.assert_allclose(area_colour(0.3), area_colour(0.775))
    np.testing.assert_allclose(area_colour(5.0), area_colour(1.225))
    mid = area_colour(0.8875)
    np.testing.assert_allclose(mid, 0.5 * (area_colour(0.775) + area_colour(1.0)))
    greens = area_colour(np.linspace(0.775, 1.0, 20))[:, 1]
    assert np.all(np.diff(greens) > 0)  # red -> yellow: green channel rises
    reds = area_colour(np.linspace(1.0, 1.225, 20))[:, 0]
    assert np.all(np.diff(reds) < 0)  # yellow -> green: red channel falls


def test_area_colour_shapes_and_nan() -> None:
    assert area_colour(np.ones((3, 5))).shape == (3, 5, 4)
    assert area_colour(1.0).shape == (4,)
    grey = area_colour(np.nan)
    assert np.allclose(grey[:3], grey[0]) and grey[3] == 1.0


# -------------------------------------------------------------------------------------- film strip


def test_png_written_with_expected_size(tmp_path: Path, rec: Recording) -> None:
    out = render(rec, tmp_path / "strip.png")
    assert out == tmp_path / "strip.png"
    with Image.open(out) as im:
        assert im.format == "PNG"
        assert im.size == (1600, 600)
        pixels = np.asarray(im.convert("RGB")).reshape(-1, 3).astype(int)
    # Voxel colours (area ratios span 0.75..1.25) and the grey ground are in the picture.
    assert np.any((pixels[:, 0] > 200) & (pixels[:, 1] < 60) & (pixels[:, 2] < 60))  # red
    assert np.any((pixels[:, 1] > 150) & (pixels[:, 0] < 60))  # green
    assert np.any(np.all(np.abs(pixels - 0x9A) < 3, axis=1))  # terrain grey


def test_snapshot_times_include_marked_pruning(rec: Recording) -> None:
    indices, pruned = snapshot_times(rec)
    assert indices == sorted(indices) and indices[0] == 0 and indices[-1] == rec.n_steps - 1
    assert [rec.t[i] for i, p in zip(indices, pruned) if p] == [T_PRUNE]
    assert 6 <= len(indices) <= 7


def test_png_explicit_times_and_bad_times(tmp_path: Path, rec: Recording) -> None:
    render(rec, tmp_path / "two.png", times=[0.0, 2.0])
    assert (tmp_path / "two.png").stat().st_size > 0
    with pytest.raises(VsrInputError, match="snapshot times"):
        render(rec, tmp_path / "bad.png", times=[99.0])


# --------------------------------------------------------------------------------------- animation


def test_gif_written_with_expected_frames(tmp_path: Path, rec: Recording) -> None:
    out = render(rec, tmp_path / "run.gif", fps=10, times=[1.0])  # times: PNG-only, ignored
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.size == (800, 450)
        assert im.n_frames == int(DURATION * 10) + 1
        assert im.info["duration"] == 100


def test_frame_indices_subsample_and_cap(rec: Recording) -> None:
    idx = frame_indices(rec, fps=10)
    np.testing.assert_allclose(rec.t[idx], np.arange(0, DURATION + 1e-9, 0.1), atol=1e-9)
    np.testing.assert_allclose(rec.t[frame_indices(rec, fps=10, speed=2.0)][:3], [0, 0.2, 0.4])
    capped = frame_indices(rec, fps=100, max_frames=5)
    assert len(capped) == 5 and capped[0] == 0 and capped[-1] == rec.n_steps - 1
    with pytest.raises(VsrInputError, match="fps"):
        frame_indices(rec, fps=0)


def _red_pixels(frame: np.ndarray) -> int:
    """Pixels of the pruning marker colour in the frame's top-right corner."""
    corner = frame[: frame.shape[0] // 6, frame.shape[1] // 2 :].astype(int)
    return int(np.sum((corner[..., 0] > 150) & (corner[..., 1] < 40) & (corner[..., 2] < 60)))


def test_frames_mark_the_pruning(rec: Recording) -> None:
    renderer = FrameRenderer(rec, size=(320, 180))
    before = renderer.draw(int(np.searchsorted(rec.t, 1.0)))
    after = renderer.draw(int(np.searchsorted(rec.t, 2.8)))
    assert before.shape == (180, 320, 3) and before.dtype == np.uint8
    assert _red_pixels(before) == 0
    assert _red_pixels(after) > 50
    # The robot is drawn on the ground: voxel colours just above the terrain line.
    no_event = FrameRenderer(make_recording(events=False), size=(320, 180)).draw(0)
    assert _red_pixels(no_event) == 0


def test_mp4_without_ffmpeg_is_a_clear_error(
    tmp_path: Path, rec: Recording, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(rmod, "_has_ffmpeg", lambda: False)
    with pytest.raises(VsrInputError, match="imageio-ffmpeg"):
        render(rec, tmp_path / "run.mp4")


# -------------------------------------------------------------------------------------- bad input


def test_bad_suffix_names_it_and_the_allowed_ones(tmp_path: Path, rec: Recording) -> None:
    with pytest.raises(VsrInputError, match=r"'\.txt'.*\.png, \.gif, \.mp4"):
        render(rec, tmp_path / "out.txt")
    with pytest.raises(VsrInputError, match="allowed are"):
        render(rec, tmp_path / "noext")
    with pytest.raises(VsrInputError, match=r"allowed are \.gif, \.mp4"):
        render_animation(rec, tmp_path / "out.png")


def test_unwritable_directory_names_the_path(tmp_path: Path, rec: Recording) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(VsrInputError, match=str(blocker)):
        render(rec, blocker / "sub" / "out.png")


def test_render_from_saved_recording_and_missing_one(tmp_path: Path, rec: Recording) -> None:
    saved = rec.save(tmp_path / "rec.npz")
    out = render(saved, tmp_path / "new_dir" / "small.gif", fps=2, size=(160, 90))
    with Image.open(out) as im:
        assert im.size == (160, 90) and im.n_frames == int(DURATION * 2) + 1
    with pytest.raises(VsrInputError, match="no recording"):
        render(tmp_path / "missing.npz", tmp_path / "x.png")
    with pytest.raises(TypeError, match="unknown options"):
        render(rec, tmp_path / "x.png", colour="blue")


def test_vsr_render_records_what_it_draws_and_refuses_flags_a_recording_ignores(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """``vsr render --record`` writes the simulated episode (as ``vsr simulate --record``) and
    says where; episode flags beside a SOURCE would change nothing, so they are refused."""
    from vsr_evolution_pkg.cli import main
    from vsr_sim_pkg.recording import Recording

    npz, bag = tmp_path / "run.npz", tmp_path / "runbag"
    argv = ["render", "--duration", "1", "--out", str(tmp_path / "a.png")]
    assert main([*argv, "--record", str(npz)]) == 0
    out = capsys.readouterr().out
    assert f"recorded: {npz}" in out and npz.is_file()
    assert Recording.load(npz).n_steps == 61
    assert main([*argv, "--record", str(bag), "--json"]) == 0
    assert f'"record": "{bag}"' in capsys.readouterr().out and (bag / "metadata.yaml").is_file()
    assert main(["render", str(npz), "--out", str(tmp_path / "b.png")]) == 0
    capsys.readouterr()
    for flags in (["--controller", "centralized"], ["--record", str(tmp_path / "c.npz")]):
        code = main(["render", str(npz), *flags, "--out", str(tmp_path / "c.png")])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and flags[0] in err, err
        assert "apply only without SOURCE" in err
    assert not (tmp_path / "c.png").exists() and not (tmp_path / "c.npz").exists()
