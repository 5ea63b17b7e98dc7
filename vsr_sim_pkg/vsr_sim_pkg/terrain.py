"""Terrains: the ground polylines of docs/simulator.md §6, built from their names.

The names and the generation algorithm are those of 2D-VSR-Sim, including its use of
``java.util.Random`` (see :mod:`vsr_sim_pkg.java_random`), so that a name here denotes the same
ground as in the paper's experiments. The body below the polyline is solid.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.java_random import JavaRandom, check_java_long

LENGTH = 2000.0
BORDER = 10.0
WALL_HEIGHT = 100.0
#: The base height of flat, uphill and downhill terrains (and the floor level of their walls).
FLAT_HEIGHT = 5.0

#: The 17 terrains of the paper's re-assessment (§5.3), in the paper's order.
REASSESSMENT_TERRAINS: tuple[str, ...] = (
    "flat",
    *(f"hilly-1-10-{seed}" for seed in range(6)),
    *(f"steppy-1-10-{seed}" for seed in range(6)),
    "downhill-10",
    "downhill-20",
    "uphill-10",
    "uphill-20",
)

_ALLOWED = "flat, hilly-H-W-SEED, steppy-H-W-SEED, uphill-A, downhill-A (SEED may be 'rnd')"
_NUMBER = r"\d+(?:\.\d*)?|\.\d+"
_RANDOM_RE = re.compile(rf"(hilly|steppy)-({_NUMBER})-({_NUMBER})-(-?\d+|rnd)")
_SLOPE_RE = re.compile(rf"(uphill|downhill)-({_NUMBER})")


@dataclass(frozen=True)
class Terrain:
    """A named ground polyline; ``points`` is a read-only (N, 2) float64 array, x increasing.

    Equality and hashing use the name only: a (resolved) name determines the points.
    """

    name: str
    points: np.ndarray = field(compare=False, repr=False)

    def __post_init__(self) -> None:
        """Freeze a float64 copy of the points and check that they form a function of x."""
        points = np.array(self.points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 2:
            raise VsrInputError(
                f"bad terrain points of shape {points.shape}: allowed is (N, 2) with N >= 2"
            )
        if not np.all(np.isfinite(points)) or not np.all(np.diff(points[:, 0]) > 0):
            raise VsrInputError(
                f"bad terrain points for {self.name!r}: allowed are finite points with x "
                "strictly increasing"
            )
        points.setflags(write=False)
        object.__setattr__(self, "points", points)

    @property
    def x_range(self) -> tuple[float, float]:
        """The first and last x of the polyline."""
        return float(self.points[0, 0]), float(self.points[-1, 0])

    def height_at(self, x: float | np.ndarray) -> float | np.ndarray:
        """Ground height at ``x`` by linear interpolation; beyond the ends, the end heights."""
        heights = np.interp(x, self.points[:, 0], self.points[:, 1])
        return float(heights) if np.ndim(heights) == 0 else heights


@dataclass(frozen=True)
class _Spec:
    """A parsed terrain name."""

    kind: str  # flat, hilly, steppy, uphill, downhill
    height: float = 0.0  # H, or A in degrees for uphill/downhill
    width: float = 0.0  # W
    seed: int | None = None  # None: 'rnd' (or not a random kind)


def _parse(name: object) -> _Spec:
    """Parse a terrain name, raising VsrInputError with the allowed forms on any mistake."""
    if not isinstance(name, str):
        raise VsrInputError(f"unknown terrain {name!r}: allowed are {_ALLOWED}")
    if name == "flat":
        return _Spec("flat")
    if match := _RANDOM_RE.fullmatch(name):
        kind, height, width, seed = match.groups()
        if float(width) <= 0:
            raise VsrInputError(f"bad terrain width W in {name!r}: allowed is W > 0")
        parsed_seed = None if seed == "rnd" else check_java_long(int(seed), f"seed in {name!r}")
        return _Spec(kind, float(height), float(width), parsed_seed)
    if match := _SLOPE_RE.fullmatch(name):
        kind, angle = match.groups()
        if not float(angle) < 90:
            raise VsrInputError(f"bad slope angle in {name!r}: allowed are 0 <= A < 90 (degrees)")
        return _Spec(kind, float(angle))
    raise VsrInputError(f"unknown terrain {name!r}: allowed are {_ALLOWED}")


def is_random_terrain(name: str) -> bool:
    """True for ``hilly-…-rnd`` / ``steppy-…-rnd``, which need a fresh seed per evaluation.

    The name is validated too, so that a typo fails when a run is configured, not mid-run.
    """
    spec = _parse(name)
    return spec.kind in ("hilly", "steppy") and spec.seed is None


def resolve_terrain_name(name: str, seed: int | None = None) -> str:
    """The concrete name: ``hilly-1-10-rnd`` with seed 7 gives ``hilly-1-10-7``; others unchanged.

    Recording the resolved name (not ``…-rnd``) is what makes an evaluation reproducible.
    """
    if not is_random_terrain(name):
        return name
    if seed is None:
        raise VsrInputError(
            f"terrain {name!r} needs a seed (vsr: --seed N): allowed is an integer (a Java long)"
        )
    return f"{name[: -len('rnd')]}{check_java_long(seed)}"


def _gaussian_stream(rng: JavaRandom, chunk: int) -> Iterator[float]:
    """``rng``'s Gaussians one by one, drawn ``chunk`` at a time (compiled: the same stream)."""
    while True:
        yield from rng.next_gaussians(chunk).tolist()


def _random_walk(spec: _Spec, rng: JavaRandom) -> list[tuple[float, float]]:
    """The hilly/steppy points after the left wall, as 2D-VSR-Sim draws them (x first, then y)."""
    points: list[tuple[float, float]] = []
    x, y = BORDER, 0.0
    # rng is this terrain's own, so the draws past the walk's end in the last chunk change nothing
    gaussians = _gaussian_stream(rng, 2 * int(LENGTH / max(1.0, spec.width)) + 64)
    while x < LENGTH - BORDER:
        x += max(1.0, (next(gaussians) * 0.25 + 1.0) * spec.width)
        dy = next(gaussians) * spec.height
        if spec.kind == "steppy":  # a flat tread, then a 0.5-wide ramp to the next level
            points.append((x, y))
            x += 0.5
        y += dy
        points.append((x, y))
    return points


def build_terrain(name: str, seed: int | None = None) -> Terrain:
    """Build the terrain called ``name``; ``seed`` is required (and used) only for ``…-rnd``.

    The returned terrain carries the resolved name (``hilly-1-10-<seed>`` for a random one).
    """
    resolved = resolve_terrain_name(name, seed)
    spec = _parse(resolved)
    if spec.kind == "flat":
        points = [(0.0, WALL_HEIGHT), (BORDER, FLAT_HEIGHT), (LENGTH - BORDER, FLAT_HEIGHT)]
        points.append((LENGTH, WALL_HEIGHT))
    elif spec.kind in ("uphill", "downhill"):
        dy = (LENGTH - 2 * BORDER) * math.sin(math.radians(spec.height))
        rise, fall = (dy, 0.0) if spec.kind == "uphill" else (0.0, dy)
        points = [
            (0.0, WALL_HEIGHT + fall),
            (BORDER, FLAT_HEIGHT + fall),
            (LENGTH - BORDER, FLAT_HEIGHT + rise),
            (LENGTH, WALL_HEIGHT + rise),
        ]
    else:
        assert spec.seed is not None  # resolve_terrain_name guarantees a concrete seed
        points = [(0.0, WALL_HEIGHT), (BORDER, 0.0), *_random_walk(spec, JavaRandom(spec.seed))]
        points.append((points[-1][0] + BORDER, WALL_HEIGHT))
    return Terrain(resolved, np.array(points, dtype=np.float64))
