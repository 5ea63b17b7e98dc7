"""Pictures of a recorded run: a film-strip PNG (like the paper's Figure 1) and GIF/MP4 animations.

Everything here is headless: figures are :class:`matplotlib.figure.Figure` objects drawn by
:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg` directly, so no pyplot global state or
GUI backend is touched (rendering works on servers, in tests and beside other matplotlib users).

Voxels are coloured by the ratio of their current to their rest area, as in the paper's Figure 1:
red for contraction, yellow at rest, green for expansion (:func:`area_colour`). The animation
reuses one figure and only updates its artists per frame, because creating figures is what makes
naive matplotlib animation slow.

Entry point: :func:`render` (what ``vsr render`` calls), choosing the output kind by suffix.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.files import atomic_path, atomic_write
from vsr_sim_pkg.recording import Recording

#: Area ratio drawn pure red (this and below: fully contracted).
AREA_CONTRACTED = 0.775
#: Area ratio drawn pure green (this and above: fully expanded).
AREA_EXPANDED = 1.225
#: Output suffixes :func:`render` knows, and what each produces.
SUFFIXES: dict[str, str] = {
    ".png": "film strip",
    ".gif": "animation",
    ".mp4": "animation",
}

_RED = np.array([0.86, 0.08, 0.06])
_YELLOW = np.array([1.0, 0.9, 0.1])
_GREEN = np.array([0.1, 0.7, 0.15])
_TERRAIN_FACE = "#9a9a9a"
_TERRAIN_EDGE = "#4d4d4d"
_OUTLINE = "#262626"
_TOUCH = "#1f5fd6"
_PRUNE = "#c0001a"
_PNG_OPTIONS = frozenset({"times"})
_ANIMATION_OPTIONS = frozenset({"fps", "speed", "max_frames", "size", "window"})


def area_colour(area_ratio: np.ndarray | float) -> np.ndarray:
    """RGBA colours ``[..., 4]`` for area ratios: red (contracted) – yellow (rest) – green.

    Linear between :data:`AREA_CONTRACTED` (red), 1.0 (yellow) and :data:`AREA_EXPANDED` (green),
    clipped beyond, so that the colour saturates where a voxel cannot deform further. The colours
    are slightly darkened primaries, which read better on white than pure ones. Non-finite ratios
    (a voxel whose state is unknown) are drawn grey rather than failing.
    """
    a = np.asarray(area_ratio, dtype=np.float64)
    finite = np.isfinite(a)
    a = np.where(finite, a, 1.0)
    low = np.clip((a - AREA_CONTRACTED) / (1.0 - AREA_CONTRACTED), 0.0, 1.0)[..., None]
    high = np.clip((a - 1.0) / (AREA_EXPANDED - 1.0), 0.0, 1.0)[..., None]
    rgb = np.where(a[..., None] < 1.0, _RED + (_YELLOW - _RED) * low,
                   _YELLOW + (_GREEN - _YELLOW) * high)  # fmt: skip
    rgb = np.where(finite[..., None], rgb, 0.6)
    return np.concatenate([rgb, np.ones((*a.shape, 1))], axis=-1)


def area_colormap(n: int = 256) -> ListedColormap:
    """The :func:`area_colour` map as a matplotlib colormap (for colour bars)."""
    return ListedColormap(area_colour(np.linspace(AREA_CONTRACTED, AREA_EXPANDED, n)), "vsr_area")


# ------------------------------------------------------------------------------------------------
# Shared helpers


def _check_recording(rec: Recording) -> None:
    """Reject recordings nothing can be drawn from, with a message instead of an IndexError."""
    if rec.n_steps < 1:
        raise VsrInputError("cannot render an empty recording: it has no steps")
    if rec.corners.ndim != 4 or rec.corners.shape[2:] != (4, 2):
        raise VsrInputError(
            f"bad recording corners of shape {rec.corners.shape}: allowed is [T, n_voxels, 4, 2]"
        )


def _pruning_times(rec: Recording) -> list[float]:
    """Times of the pruning events (the moments the film strip and animation mark)."""
    return [float(t) for t, name in rec.events if "prun" in name.lower()]


def _fmt_time(t: float) -> str:
    """``20`` for 20.000000000000146 (float steps), ``12.5`` for 12.5: labels, not data."""
    return f"{round(t, 2):g}"


def _terrain_polygon(rec: Recording, x0: float, x1: float, y_bottom: float) -> np.ndarray:
    """The ground between ``x0`` and ``x1`` as a closed polygon down to ``y_bottom``.

    Only the visible slice is returned so that per-frame updates stay cheap whatever the
    terrain's length (the standard terrains are 2 km long).
    """
    pts = rec.terrain.points
    inside = (pts[:, 0] > x0) & (pts[:, 0] < x1)
    xs = np.concatenate([[x0], pts[inside, 0], [x1]])
    ys = np.concatenate([[rec.terrain.height_at(x0)], pts[inside, 1], [rec.terrain.height_at(x1)]])
    bottom = min(y_bottom, float(ys.min())) - 1.0
    return np.column_stack([np.concatenate([xs, [x1, x0]]), np.concatenate([ys, [bottom, bottom]])])


def _voxel_polys(corners: np.ndarray) -> list[np.ndarray]:
    """The drawable voxel quadrilaterals of one step (voxels with non-finite corners skipped)."""
    return [c for c in corners if np.all(np.isfinite(c))]


def _contact_edges(rec: Recording, corners: np.ndarray) -> list[np.ndarray]:
    """For each given voxel, its edge nearest to the ground (the one that touches it).

    Not simply BL-BR: a robot that has tipped over touches the ground with other edges.
    """
    if len(corners) == 0:
        return []
    edges = np.stack([corners, np.roll(corners, -1, axis=1)], axis=2)  # [m, 4, 2 ends, 2]
    mid = edges.mean(axis=2)
    clearance = mid[..., 1] - rec.terrain.height_at(mid[..., 0])
    return list(edges[np.arange(len(corners)), np.argmin(clearance, axis=1)])


def _nearest_index(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the recorded step nearest to each requested time (``t`` is increasing)."""
    right = np.clip(np.searchsorted(t, times), 1, max(len(t) - 1, 1))
    left = right - 1
    if len(t) == 1:
        return np.zeros(len(times), dtype=int)
    return np.where(np.abs(t[left] - times) <= np.abs(t[right] - times), left, right)


def _save_canvas_png(canvas: FigureCanvasAgg, path: Path) -> None:
    """Write the canvas as a PNG through PIL (no pyplot, no backend switch)."""
    from PIL import Image

    canvas.draw()
    image = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3])
    atomic_write(path, lambda fh: image.save(fh, format="PNG"), mode="wb")


# ------------------------------------------------------------------------------------------------
# Film strip (PNG)


def snapshot_times(rec: Recording, n: int = 6) -> tuple[list[int], list[bool]]:
    """Step indices of the film-strip panels and whether each shows a pruning moment.

    ``n`` evenly spaced times from the first to the last step, plus each pruning time; a regular
    time closer than a quarter spacing to a pruning time is replaced by it, so the strip never
    shows two near-identical panels.
    """
    t = rec.t
    regular = list(np.linspace(t[0], t[-1], n)) if n > 1 else [float(t[0])]
    spacing = (t[-1] - t[0]) / max(n - 1, 1)
    marked: list[float] = []
    for tp in _pruning_times(rec):
        if not t[0] <= tp <= t[-1]:
            continue
        regular = [tr for tr in regular if abs(tr - tp) >= 0.25 * spacing or spacing == 0]
        marked.append(tp)
    idx_regular = _nearest_index(t, np.array(regular, dtype=float)).tolist()
    idx_marked = set(_nearest_index(t, np.array(marked, dtype=float)).tolist())
    indices = sorted(set(idx_regular) | idx_marked)
    return indices, [i in idx_marked for i in indices]


def render_png(rec: Recording, path: str | Path, *, times: Sequence[float] | None = None) -> Path:
    """Write a film strip of the run (like the paper's Figure 1) and its x(t) trajectory.

    Top: one panel per snapshot time (default: six evenly spaced times plus the pruning time),
    the robot's voxels coloured by area ratio over the grey ground, every panel the same scale
    so shapes compare; pruning panels have a red title and frame. Bottom: the centre's x against
    time with the pruning as a vertical line, which tells at a glance whether pruning changed the
    gait's speed. ``times`` (seconds) overrides the snapshot times. The image is 1600x600 px.
    """
    _check_recording(rec)
    path = Path(path)
    if times is None:
        indices, pruned = snapshot_times(rec)
    else:
        req = np.atleast_1d(np.asarray(times, dtype=float))
        lo, hi = float(rec.t[0]), float(rec.t[-1])
        bad = [float(x) for x in req if not (np.isfinite(x) and lo - 1e-9 <= x <= hi + 1e-9)]
        if bad or req.size == 0:
            raise VsrInputError(
                f"bad snapshot times {bad or list(req)}: allowed are 1 or more times within the "
                f"recording, {_fmt_time(lo)} to {_fmt_time(hi)} s"
            )
        indices = sorted(set(_nearest_index(rec.t, req).tolist()))
        prune_idx = set(_nearest_index(rec.t, np.array(_pruning_times(rec))).tolist())
        pruned = [i in prune_idx for i in indices]

    # One common window size: the largest robot extent over the shown steps, plus margins.
    shown = rec.corners[indices].reshape(len(indices), -1, 2)
    extent = np.nanmax(shown, axis=1) - np.nanmin(shown, axis=1)
    size = float(np.nanmax(extent)) if np.isfinite(extent).any() else 1.0
    half_w = 0.5 * size + 0.3 * size

    fig = Figure(figsize=(16, 6), dpi=100)
    canvas = FigureCanvasAgg(fig)
    n = len(indices)
    grid = fig.add_gridspec(2, n, height_ratios=[2.4, 1.0], hspace=0.3, wspace=0.08,
                            left=0.04, right=0.985, top=0.9, bottom=0.1)  # fmt: skip
    morph = rec.morphology.name
    fig.suptitle(
        f"{morph} on {rec.terrain.name} ({rec.sensor_config}), colour = area ratio "
        f"(red {AREA_CONTRACTED} contracted, yellow 1 rest, green {AREA_EXPANDED} expanded)",
        fontsize=12,
    )
    for col, (k, is_pruned) in enumerate(zip(indices, pruned)):
        ax = fig.add_subplot(grid[0, col])
        corners = rec.corners[k]
        cx = float(rec.centre[k, 0])
        ground = float(rec.terrain.height_at(cx))
        # Fill the panel's box at equal aspect: its height in metres follows its pixel shape.
        box = ax.get_position()
        height_m = (
            2 * half_w * (box.height * fig.get_figheight()) / (box.width * fig.get_figwidth())
        )
        y_low = min(ground, float(np.nanmin(corners[..., 1]))) - 0.3 * min(height_m, 1.5 * size)
        y_high = y_low + height_m
        x0, x1 = cx - half_w, cx + half_w
        ax.add_patch(Polygon(_terrain_polygon(rec, x0, x1, y_low), closed=True,
                             facecolor=_TERRAIN_FACE, edgecolor=_TERRAIN_EDGE, lw=1.0))  # fmt: skip
        ax.add_collection(PolyCollection(
            _voxel_polys(corners), facecolors=area_colour(rec.area_ratio[k]),
            edgecolors=_OUTLINE, linewidths=0.8,
        ))  # fmt: skip
        ax.set_xlim(x0, x1)
        ax.set_ylim(y_low, y_high)
        ax.set_aspect("equal", adjustable="box")
        ax.tick_params(labelsize=7, length=2)
        if col:
            ax.set_yticklabels([])
        title = f"t = {rec.t[k]:.1f} s"
        if is_pruned:
            title += "  (pruning)"
            for spine in ax.spines.values():
                spine.set_edgecolor(_PRUNE)
                spine.set_linewidth(2.2)
        ax.set_title(title, fontsize=10, color=_PRUNE if is_pruned else "black",
                     fontweight="bold" if is_pruned else "normal")  # fmt: skip

    ax = fig.add_subplot(grid[1, : max(n - 1, 1)] if n > 1 else grid[1, 0])
    ax.plot(rec.t, rec.centre[:, 0], color="#333333", lw=1.4, label="centre x")
    ax.plot(rec.t[indices], rec.centre[indices, 0], "o", ms=4, color="#333333", label="snapshots")
    for tp in _pruning_times(rec):
        ax.axvline(tp, color=_PRUNE, lw=1.5, ls="--", label=f"pruning (t = {_fmt_time(tp)} s)")
    for te, name in rec.events:
        if "prun" not in name.lower():
            ax.axvline(te, color="#777777", lw=1.0, ls=":", label=f"{name} (t = {_fmt_time(te)} s)")
    ax.set_xlim(rec.t[0], max(rec.t[-1], rec.t[0] + 1e-9))
    ax.set_xlabel("t [s]", fontsize=9)
    ax.set_ylabel("x [m]", fontsize=9)
    ax.tick_params(labelsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", frameon=False)
    if n > 1:
        cax = fig.add_subplot(grid[1, n - 1])
        gradient = np.linspace(AREA_CONTRACTED, AREA_EXPANDED, 256)[None, :]
        cax.imshow(gradient, aspect="auto", cmap=area_colormap(),
                   norm=Normalize(AREA_CONTRACTED, AREA_EXPANDED),
                   extent=(AREA_CONTRACTED, AREA_EXPANDED, 0, 1))  # fmt: skip
        cax.set_yticks([])
        cax.set_xticks([AREA_CONTRACTED, 1.0, AREA_EXPANDED])
        cax.tick_params(labelsize=8)
        ends = cax.get_xticklabels()  # inside the bar: centred, 0.775 ran into the x plot
        ends[0].set_horizontalalignment("left")
        ends[-1].set_horizontalalignment("right")
        cax.set_xlabel("area ratio", fontsize=9)
        cax.set_box_aspect(0.25)
    _save_canvas_png(canvas, path)
    return path


# ------------------------------------------------------------------------------------------------
# Animation (GIF / MP4)


def frame_indices(
    rec: Recording, *, fps: float = 20, speed: float = 1.0, max_frames: int = 600
) -> np.ndarray:
    """Recorded steps shown by an animation at ``fps`` frames/s and ``speed`` × real time.

    One frame every ``speed / fps`` simulated seconds (the nearest step). When that would exceed
    ``max_frames``, the frames are spread over the whole run instead (a faster playback), because
    a summary of the entire episode, pruning included, is more useful than its first part.
    """
    _check_animation_args(fps, speed, max_frames)
    t0, t1 = float(rec.t[0]), float(rec.t[-1])
    n = int(np.floor((t1 - t0) * fps / speed + 1e-9)) + 1
    if n > max_frames:
        times = np.linspace(t0, t1, max_frames)
    else:
        times = t0 + np.arange(n) * (speed / fps)
    return _nearest_index(rec.t, times)


def _check_animation_args(fps: float, speed: float, max_frames: int) -> None:
    """Reject non-positive rates before any work, with the allowed ranges."""
    if not (np.isfinite(fps) and fps > 0):
        raise VsrInputError(f"bad fps {fps!r}: allowed is a positive number")
    if not (np.isfinite(speed) and speed > 0):
        raise VsrInputError(f"bad speed {speed!r}: allowed is a positive number (1 = real time)")
    if int(max_frames) != max_frames or max_frames < 1:
        raise VsrInputError(f"bad max_frames {max_frames!r}: allowed is an integer >= 1")


def _font(size: int, bold: bool = False) -> Any:
    """matplotlib's own DejaVu Sans as a PIL font, so frame text matches the PNG's."""
    from matplotlib import font_manager
    from PIL import ImageFont

    props = font_manager.FontProperties(family="DejaVu Sans", weight="bold" if bold else "normal")
    try:
        return ImageFont.truetype(font_manager.findfont(props), size)
    except OSError:  # no FreeType: PIL's bitmap font still labels the frame
        return ImageFont.load_default()


class FrameRenderer:
    """One reusable figure that draws any step of a recording into an RGB array.

    The figure, axes and artists are made once; :meth:`draw` only moves the camera and replaces
    the artists' data. Matplotlib's tick, title and text layout cost several times the drawing
    itself, so the axes have none: distance is shown by grid lines every ``grid`` metres, and
    the texts (time, pruning label, caption with the centre's x) are drawn onto the frame with
    PIL afterwards. The camera follows the robot's centre at a fixed scale (``window`` metres
    wide) so that speed is visible as the ground scrolling by.
    """

    def __init__(
        self, rec: Recording, *, size: tuple[int, int] = (800, 450), window: float = 40.0,
        grid: float = 5.0,
    ) -> None:  # fmt: skip
        _check_recording(rec)
        width, height = int(size[0]), int(size[1])
        if width < 64 or height < 64:
            raise VsrInputError(f"bad frame size {size!r}: allowed are sides of 64 px or more")
        if not (np.isfinite(window) and window > 0):
            raise VsrInputError(f"bad window {window!r}: allowed is a positive width in metres")
        if not (np.isfinite(grid) and grid > 0):
            raise VsrInputError(f"bad grid {grid!r}: allowed is a positive spacing in metres")
        self.rec = rec
        self.size = (width, height)
        self.prunings = sorted(_pruning_times(rec))
        self.grid = float(grid)
        self.fig = Figure(figsize=(width / 100, height / 100), dpi=100, facecolor="#f4f8fc")
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_axis_off()
        self.width_m = float(window)
        self.height_m = self.width_m * height / width  # equal aspect, no adjustable axes
        self.gridlines = LineCollection([], colors="#d5dde6", linewidths=0.8, zorder=1)
        ax.add_collection(self.gridlines)
        self.ground = Polygon(np.zeros((3, 2)), closed=True, facecolor=_TERRAIN_FACE,
                              edgecolor=_TERRAIN_EDGE, lw=1.0, zorder=2)  # fmt: skip
        ax.add_patch(self.ground)
        self.voxels = PolyCollection([], edgecolors=_OUTLINE, linewidths=0.7, zorder=3)
        ax.add_collection(self.voxels)
        self.touch = LineCollection([], colors=_TOUCH, linewidths=2.5, zorder=4)
        ax.add_collection(self.touch)
        scale = height / 450
        self._fonts = {
            "title": _font(max(int(20 * scale), 8)),
            "title_bold": _font(max(int(20 * scale), 8), bold=True),
            "label": _font(max(int(16 * scale), 8), bold=True),
            "caption": _font(max(int(12 * scale), 7)),
        }
        self._margin = max(int(10 * scale), 3)
        self._scene = f"{rec.morphology.name} on {rec.terrain.name}"

    def draw(self, k: int) -> np.ndarray:
        """Draw step ``k`` and return the frame as an ``[H, W, 3]`` uint8 array."""
        return np.asarray(self.draw_image(k))

    def draw_image(self, k: int) -> Any:
        """Draw step ``k`` and return it as an RGB ``PIL.Image`` (what the GIF writer wants)."""
        from PIL import Image, ImageDraw

        rec = self.rec
        t = float(rec.t[k])
        cx, cy = (float(v) for v in rec.centre[k])
        ground = float(rec.terrain.height_at(cx))
        x0, x1 = cx - 0.5 * self.width_m, cx + 0.5 * self.width_m
        # The ground in the lower third, and the robot in view even when it jumps.
        y0 = min(ground, cy) - 0.3 * self.height_m
        y1 = y0 + self.height_m
        self.ax.set_xlim(x0, x1)
        self.ax.set_ylim(y0, y1)
        gx = np.arange(np.ceil(x0 / self.grid), np.floor(x1 / self.grid) + 1) * self.grid
        self.gridlines.set_segments([((x, y0), (x, y1)) for x in gx])
        self.ground.set_xy(_terrain_polygon(rec, x0 - 1.0, x1 + 1.0, y0))
        corners = rec.corners[k]
        self.voxels.set_verts(_voxel_polys(corners))
        finite = np.all(np.isfinite(corners), axis=(1, 2))
        self.voxels.set_facecolor(area_colour(rec.area_ratio[k][finite]))
        self.touch.set_segments(_contact_edges(rec, corners[(rec.touch[k] > 0) & finite]))
        done = [tp for tp in self.prunings if tp <= t + 1e-9]
        just = bool(done) and t - done[-1] < 1.0
        self.voxels.set_edgecolor(_PRUNE if just else _OUTLINE)
        self.voxels.set_linewidth(2.0 if just else 0.7)
        self.canvas.draw()
        image = Image.frombuffer("RGBA", self.size, self.canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
        image = image.convert("RGB")
        pen = ImageDraw.Draw(image)
        m, fonts = self._margin, self._fonts
        pen.text((m, m), f"t = {t:.1f} s", fill=_PRUNE if done else "black",
                 font=fonts["title_bold" if done else "title"])  # fmt: skip
        pen.text((m, self.size[1] - m), f"{self._scene}   x = {cx:.1f} m   grid {self.grid:g} m",
                 fill="#222222", font=fonts["caption"], anchor="ld")  # fmt: skip
        if done:
            text = f"pruned at t = {_fmt_time(done[-1])} s"
            box = pen.textbbox((self.size[0] - 2 * m, 2 * m), text, font=fonts["label"],
                               anchor="ra")  # fmt: skip
            pad = m // 2 + 2
            pen.rounded_rectangle((box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad),
                                  radius=pad, fill=_PRUNE)  # fmt: skip
            pen.text((self.size[0] - 2 * m, 2 * m), text, fill="white", font=fonts["label"],
                     anchor="ra")  # fmt: skip
        return image


def iter_frames(
    rec: Recording, *, fps: float = 20, speed: float = 1.0, max_frames: int = 600,
    size: tuple[int, int] = (800, 450), window: float = 40.0,
) -> Iterator[np.ndarray]:  # fmt: skip
    """The animation's frames as ``[H, W, 3]`` uint8 arrays, one figure reused for all."""
    indices = frame_indices(rec, fps=fps, speed=speed, max_frames=max_frames)
    renderer = FrameRenderer(rec, size=size, window=window)
    for k in indices:
        yield renderer.draw(int(k))


def _gif_palette() -> Any:
    """A fixed 256-colour palette for all GIF frames (no per-frame flicker, fast quantising).

    It holds the area-colour ramp with its darker/lighter blends (antialiased outlines and
    background), a grey ramp (ground, text, grid) and the marker colours.
    """
    from PIL import Image

    ramp = area_colour(np.linspace(AREA_CONTRACTED, AREA_EXPANDED, 56))[:, :3]
    greys = np.repeat(np.linspace(0.0, 1.0, 64)[:, None], 3, axis=1)
    prune = np.array([[0.75, 0.0, 0.1]])
    touch = np.array([[0.12, 0.37, 0.84]])
    bg = np.array([[0.957, 0.973, 0.988]])
    accents = np.concatenate([prune, touch, bg])
    accent_blends = np.stack([a * w + (1 - w) * np.array([1.0, 1.0, 1.0])
                                    for w in (0.25, 0.5, 0.75) for a in accents])  # fmt: skip
    colours = np.concatenate([
        ramp, ramp * 0.55 + 0.15 * 0.45, ramp * 0.5 + 0.5 * bg, greys, accents, accent_blends,
        bg * 0.5 + 0.5 * 0.6,  # ground/background antialiasing
    ])  # fmt: skip
    colours = colours[:256]
    flat = np.zeros((256, 3), dtype=np.uint8)
    flat[: len(colours)] = np.round(np.clip(colours, 0, 1) * 255).astype(np.uint8)
    pal = Image.new("P", (1, 1))
    pal.putpalette(flat.reshape(-1).tolist())
    return pal


def render_animation(
    rec: Recording, path: str | Path, *, fps: float = 20, speed: float = 1.0,
    max_frames: int = 600, size: tuple[int, int] = (800, 450), window: float = 40.0,
) -> Path:  # fmt: skip
    """Write a GIF or MP4 of the run, the camera following the robot at a fixed scale.

    Each frame shows the voxels coloured by area ratio (touching voxels' ground-side edges in blue),
    the ground around the robot (``window`` metres wide), the time, and from the pruning on a red
    "pruned at t = …" label and red time (the outlines flash red for a second at the pruning
    itself). Frames are the steps nearest to every ``speed / fps`` simulated seconds; see
    :func:`frame_indices` for ``max_frames``. MP4 needs the ``imageio-ffmpeg`` package.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    _check_animation_args(fps, speed, max_frames)
    if suffix == ".mp4":
        if not _has_ffmpeg():
            raise VsrInputError(
                f"cannot write {str(path)!r}: mp4 needs the 'imageio-ffmpeg' package "
                "(pip install imageio-ffmpeg), or write a .gif instead"
            )
        import imageio.v2 as iio

        # veryfast: the default x264 preset, not the drawing, would limit the frame rate.
        with atomic_path(path) as tmp, iio.get_writer(
            tmp, format="FFMPEG", fps=fps, codec="libx264", quality=7, pixelformat="yuv420p",
            macro_block_size=2, ffmpeg_params=["-preset", "veryfast"],
        ) as writer:  # fmt: skip
            for frame in iter_frames(rec, fps=fps, speed=speed, max_frames=max_frames,
                                     size=_even(size), window=window):  # fmt: skip
                writer.append_data(frame)
        return path
    if suffix != ".gif":
        raise VsrInputError(f"bad animation suffix {suffix!r}: allowed are .gif, .mp4")
    from PIL import Image

    palette = _gif_palette()
    renderer = FrameRenderer(rec, size=size, window=window)
    frames = [
        renderer.draw_image(int(k)).quantize(palette=palette, dither=Image.Dither.NONE)
        for k in frame_indices(rec, fps=fps, speed=speed, max_frames=max_frames)
    ]
    atomic_write(path, lambda fh: frames[0].save(
        fh, format="GIF", save_all=True, append_images=frames[1:],
        duration=max(round(1000 / fps), 10), loop=0, optimize=False), mode="wb")  # fmt: skip
    return path


def _has_ffmpeg() -> bool:
    """Whether imageio can write MP4 (its ffmpeg plugin ships in ``imageio-ffmpeg``)."""
    return importlib.util.find_spec("imageio_ffmpeg") is not None


def _even(size: tuple[int, int]) -> tuple[int, int]:
    """H.264 in yuv420p needs even sides."""
    return (int(size[0]) // 2 * 2, int(size[1]) // 2 * 2)


# ------------------------------------------------------------------------------------------------
# Entry point


def _writable_target(out_path: str | Path) -> Path:
    """Check (creating its folder if needed) that the output can be written, else a clear error."""
    path = Path(out_path)
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise VsrInputError(f"cannot create output directory {str(parent)!r}: {exc}") from exc
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise VsrInputError(f"output directory {str(parent)!r} is not writable")
    if path.is_dir():
        raise VsrInputError(f"output {str(path)!r} is a directory: allowed is a file path")
    return path


def render(rec_or_path: Recording | str | Path, out_path: str | Path, **kw: Any) -> Path:
    """Render a recording to ``out_path``, the kind chosen by its suffix; returns the path.

    ``.png``: :func:`render_png` (option ``times``); ``.gif`` / ``.mp4``: :func:`render_animation`
    (options ``fps``, ``speed``, ``max_frames``, ``size``, ``window``). Options that belong to
    the other kind are ignored so that one caller (the CLI) can pass all of them; unknown option
    names are a programming error (TypeError). ``rec_or_path`` is a :class:`Recording` or the
    path of one saved with :meth:`Recording.save`.
    """
    out = Path(out_path)
    suffix = out.suffix.lower()
    if suffix not in SUFFIXES:
        allowed = ", ".join(SUFFIXES)
        raise VsrInputError(
            f"bad output suffix {suffix or '(none)'!r} for {str(out)!r}: allowed are {allowed}"
        )
    unknown = set(kw) - _PNG_OPTIONS - _ANIMATION_OPTIONS
    if unknown:
        raise TypeError(f"render() got unknown options {sorted(unknown)}")
    if isinstance(rec_or_path, Recording):
        rec = rec_or_path
    else:
        try:
            rec = Recording.load(rec_or_path)
        except FileNotFoundError as exc:
            raise VsrInputError(f"no recording at {str(rec_or_path)!r}") from exc
    out = _writable_target(out)
    try:
        if suffix == ".png":
            return render_png(rec, out, **{k: v for k, v in kw.items() if k in _PNG_OPTIONS})
        opts = {k: v for k, v in kw.items() if k in _ANIMATION_OPTIONS}
        return render_animation(rec, out, **opts)
    except PermissionError as exc:
        raise VsrInputError(f"cannot write {str(out)!r}: {exc}") from exc
