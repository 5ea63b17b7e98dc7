"""Robot shapes: a boolean voxel grid and the voxel order everything else is laid out in.

Conventions (docs/simulator.md §4): x to the right (the walking direction), ``y = 0`` the bottom
row; ``grid[y, x]``. Voxel order, shared by sensor inputs, actuation outputs and the
hetero-distributed genome, is y outer from 0, x inner from 0, empty cells skipped.
"""

from __future__ import annotations

import re
from collections import deque
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from vsr_sim_pkg.errors import VsrInputError

#: Largest accepted grid side: far beyond any experiment, small enough to catch typos like 4x300.
MAX_SIDE = 64

#: Unit steps (dx, dy) of the neighbour directions; N is up (y + 1).
DIRECTIONS: dict[str, tuple[int, int]] = {"N": (0, 1), "E": (1, 0), "S": (0, -1), "W": (-1, 0)}

_NAMED_RE = re.compile(r"(biped|worm|box)-(\d+)x(\d+)")
_FILLED, _EMPTY = frozenset("1Xx"), frozenset("0.")
_ALLOWED = (
    "biped-WxH, worm-WxH, box-WxH, or a grid string such as 1111-1111-1001 "
    "(rows top first, separated by '-'; '1'/'X' filled, '0'/'.' empty)"
)


@dataclass(frozen=True, eq=False)
class Morphology:
    """A named, non-empty, 4-connected voxel grid (``grid[y, x]``, read-only, y = 0 at the bottom).

    Two morphologies are equal when their grids are: the name is only a label.
    """

    name: str
    grid: np.ndarray

    def __post_init__(self) -> None:
        """Freeze a bool copy of the grid and reject shapes no simulation could build."""
        grid = np.array(self.grid, dtype=bool)
        if grid.ndim != 2 or not grid.any():
            raise VsrInputError(
                f"bad morphology {self.name!r}: allowed is a 2D grid with at least one voxel"
            )
        if max(grid.shape) > MAX_SIDE:
            raise VsrInputError(
                f"morphology {self.name!r} is {grid.shape[1]}x{grid.shape[0]}: "
                f"allowed are sides up to {MAX_SIDE}"
            )
        grid.setflags(write=False)
        object.__setattr__(self, "grid", grid)
        if (cell := self._first_disconnected()) is not None:
            raise VsrInputError(
                f"morphology {self.name!r} is not 4-connected: voxel {cell} is not connected to "
                f"{self.voxels[0]}; allowed are shapes whose voxels touch side by side"
            )

    def __eq__(self, other: object) -> bool:
        """Same grid (shape and cells), whatever the names."""
        if not isinstance(other, Morphology):
            return NotImplemented
        return bool(np.array_equal(self.grid, other.grid))

    def __hash__(self) -> int:
        """Consistent with equality: the grid's shape and cells."""
        return hash((self.grid.shape, self.grid.tobytes()))

    @property
    def width(self) -> int:
        """Number of grid columns (W)."""
        return int(self.grid.shape[1])

    @property
    def height(self) -> int:
        """Number of grid rows (H)."""
        return int(self.grid.shape[0])

    @cached_property
    def voxels(self) -> tuple[tuple[int, int], ...]:
        """The (x, y) of every voxel, in voxel order."""
        ys, xs = np.nonzero(self.grid)  # row-major: y outer, x inner, as voxel order wants
        return tuple((int(x), int(y)) for y, x in zip(ys, xs, strict=True))

    @property
    def n_voxels(self) -> int:
        """Number of voxels."""
        return len(self.voxels)

    @cached_property
    def _index_grid(self) -> np.ndarray:
        """Voxel index per cell, -1 where empty."""
        index = np.full(self.grid.shape, -1, dtype=np.int64)
        for i, (x, y) in enumerate(self.voxels):
            index[y, x] = i
        return index

    def index_of(self, x: int, y: int) -> int:
        """The voxel index at (x, y), or -1 for an empty or out-of-grid cell."""
        if 0 <= x < self.width and 0 <= y < self.height:
            return int(self._index_grid[y, x])
        return -1

    def neighbour(self, i: int, direction: str) -> int:
        """Index of voxel ``i``'s neighbour in ``direction`` ('N', 'E', 'S', 'W'), or -1."""
        if direction not in DIRECTIONS:
            raise VsrInputError(f"bad direction {direction!r}: allowed are N, E, S, W")
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or not 0 <= i < self.n_voxels:
            raise VsrInputError(f"bad voxel index {i!r}: allowed are 0 to {self.n_voxels - 1}")
        x, y = self.voxels[i]
        dx, dy = DIRECTIONS[direction]
        return self.index_of(x + dx, y + dy)

    def rows_top_down(self) -> tuple[str, ...]:
        """The grid as text rows, top row first ('X' voxel, '.' empty), as one would draw it."""
        return tuple("".join("X" if c else "." for c in row) for row in self.grid[::-1])

    def to_grid_string(self) -> str:
        """The grid string that :func:`parse_morphology` reads back into this shape."""
        return "-".join("".join("1" if c else "0" for c in row) for row in self.grid[::-1])

    def _first_disconnected(self) -> tuple[int, int] | None:
        """The first voxel (in voxel order) not reachable from voxel 0, or None."""
        start = self.voxels[0]
        seen, queue = {start}, deque([start])
        while queue:
            x, y = queue.popleft()
            for dx, dy in DIRECTIONS.values():
                cell = (x + dx, y + dy)
                if cell not in seen and self.index_of(*cell) >= 0:
                    seen.add(cell)
                    queue.append(cell)
        return next((cell for cell in self.voxels if cell not in seen), None)


def _named_grid(kind: str, width: int, height: int) -> np.ndarray:
    """The grid of ``biped``/``worm``/``box``: full, except the biped's gap between the legs."""
    grid = np.ones((height, width), dtype=bool)
    if kind == "biped":
        grid[: height // 2, width // 4 : 3 * width // 4] = False
    return grid


def _parse_grid_string(spec: str) -> np.ndarray:
    """Rows top first separated by '-', trimmed to the bounding box of the filled cells."""
    rows = spec.split("-")
    for row in rows:
        if bad := sorted(set(row) - _FILLED - _EMPTY):
            raise VsrInputError(
                f"bad character {bad[0]!r} in morphology grid {spec!r}: allowed are 1/X (voxel), "
                "0/. (empty) and '-' between rows"
            )
    if any(not row for row in rows):
        raise VsrInputError(f"empty row in morphology grid {spec!r}: allowed are non-empty rows")
    if len({len(row) for row in rows}) > 1:
        raise VsrInputError(
            f"ragged morphology grid {spec!r} (row lengths {[len(r) for r in rows]}): "
            "allowed are rows of equal length"
        )
    if max(len(rows), len(rows[0])) > MAX_SIDE:
        raise VsrInputError(
            f"morphology grid {spec!r} is {len(rows[0])}x{len(rows)}: "
            f"allowed are sides up to {MAX_SIDE}"
        )
    grid = np.array([[c in _FILLED for c in row] for row in reversed(rows)], dtype=bool)
    if not grid.any():
        raise VsrInputError(f"empty morphology grid {spec!r}: allowed are grids with a '1' or 'X'")
    # Empty outer rows/columns carry no meaning and would shift "bottom row" and "rightmost column".
    ys, xs = np.nonzero(grid)
    return grid[ys.min() : ys.max() + 1, xs.min() : xs.max() + 1]


def parse_morphology(spec: str) -> Morphology:
    """Build a morphology from ``biped-WxH``, ``worm-WxH``, ``box-WxH`` or a grid string."""
    if not isinstance(spec, str) or not spec:
        raise VsrInputError(f"unknown morphology {spec!r}: allowed are {_ALLOWED}")
    if match := _NAMED_RE.fullmatch(spec):
        kind, width, height = match.group(1), int(match.group(2)), int(match.group(3))
        if not (1 <= width <= MAX_SIDE and 1 <= height <= MAX_SIDE):
            raise VsrInputError(
                f"bad size in morphology {spec!r}: allowed are W and H from 1 to {MAX_SIDE}"
            )
        return Morphology(spec, _named_grid(kind, width, height))
    if spec[0] in _FILLED | _EMPTY | {"-"}:
        return Morphology(spec, _parse_grid_string(spec))
    raise VsrInputError(f"unknown morphology {spec!r}: allowed are {_ALLOWED}")
