"""Shapes, voxel order and neighbours (docs/simulator.md §4): all layouts rest on them."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import DIRECTIONS, MAX_SIDE, Morphology, parse_morphology

OPPOSITE = {"N": "S", "S": "N", "E": "W", "W": "E"}


@st.composite
def connected_grid_strings(draw: st.DrawFn) -> str:
    """A random 4-connected shape grown cell by cell from a seed cell, as a grid string."""
    cells = {(0, 0)}
    for _ in range(draw(st.integers(min_value=0, max_value=30))):
        x, y = draw(st.sampled_from(sorted(cells)))
        dx, dy = draw(st.sampled_from(list(DIRECTIONS.values())))
        cells.add((x + dx, y + dy))
    x0, y0 = min(x for x, _ in cells), min(y for _, y in cells)
    width = max(x for x, _ in cells) - x0 + 1
    height = max(y for _, y in cells) - y0 + 1
    filled, empty = draw(st.sampled_from([("1", "0"), ("X", ".")]))
    rows = [
        "".join(filled if (x + x0, y + y0) in cells else empty for x in range(width))
        for y in reversed(range(height))
    ]
    return "-".join(rows)


def test_biped_4x3() -> None:
    biped = parse_morphology("biped-4x3")
    assert (biped.width, biped.height, biped.n_voxels) == (4, 3, 10)
    assert biped.rows_top_down() == ("XXXX", "XXXX", "X..X")
    assert biped.voxels[:3] == ((0, 0), (3, 0), (0, 1))
    assert biped.voxels[-1] == (3, 2)
    assert biped.grid[0, 0] and not biped.grid[0, 1]  # grid[y, x], y = 0 at the bottom
    assert biped.to_grid_string() == "1111-1111-1001"


def test_grid_string_equals_named_shape() -> None:
    biped = parse_morphology("biped-4x3")
    for spec in ("1111-1111-1001", "XXXX-XXXX-X..X", "xxxx-xxxx-x..x"):
        shape = parse_morphology(spec)
        assert shape == biped and hash(shape) == hash(biped)
        assert shape.voxels == biped.voxels and shape.name == spec


@pytest.mark.parametrize(
    ("spec", "rows"),
    [
        ("worm-5x2", ("XXXXX", "XXXXX")),
        ("box-3x3", ("XXX", "XXX", "XXX")),
        ("biped-1x1", ("X",)),
        ("biped-2x2", ("XX", ".X")),
        ("biped-8x4", ("XXXXXXXX", "XXXXXXXX", "XX....XX", "XX....XX")),
        ("biped-5x3", ("XXXXX", "XXXXX", "X..XX")),  # integer division: gap 5//4 <= x < 15//4
    ],
)
def test_named_shapes(spec: str, rows: tuple[str, ...]) -> None:
    assert parse_morphology(spec).rows_top_down() == rows


def test_index_and_neighbours() -> None:
    biped = parse_morphology("biped-4x3")
    assert biped.index_of(3, 0) == 1 and biped.index_of(0, 1) == 2
    assert biped.index_of(1, 0) == -1 and biped.index_of(-1, 0) == -1 and biped.index_of(4, 2) == -1
    assert [biped.neighbour(0, d) for d in "NESW"] == [2, -1, -1, -1]
    assert [biped.neighbour(3, d) for d in "NESW"] == [7, 4, -1, 2]
    with pytest.raises(VsrInputError, match="'U'"):
        biped.neighbour(0, "U")
    with pytest.raises(VsrInputError, match="10"):
        biped.neighbour(10, "N")


def test_grid_string_is_trimmed_to_its_bounding_box() -> None:
    assert parse_morphology("0000-0110-0110").rows_top_down() == ("XX", "XX")


def test_grid_is_read_only() -> None:
    with pytest.raises(ValueError):
        parse_morphology("box-2x2").grid[0, 0] = False


@pytest.mark.parametrize(
    ("spec", "fragment"),
    [
        ("bipod-4x3", "unknown morphology 'bipod-4x3'"),
        ("biped-4", "unknown morphology 'biped-4'"),
        ("biped-0x3", "'biped-0x3'"),
        ("worm-4x0", "'worm-4x0'"),
        (f"box-{MAX_SIDE + 1}x2", f"box-{MAX_SIDE + 1}x2"),
        ("", "unknown morphology ''"),
        ("0000-0000", "empty morphology grid '0000-0000'"),
        ("11--11", "empty row"),
        ("111-11", "ragged"),
        ("1121-1111", "bad character '2'"),
        ("11-00-11", "voxel (0, 2) is not connected"),
        ("10-01", "voxel (0, 1) is not connected to (1, 0)"),
        ("1" * (MAX_SIDE + 1), "up to 64"),
    ],
)
def test_bad_shapes_are_rejected(spec: str, fragment: str) -> None:
    with pytest.raises(VsrInputError) as info:
        parse_morphology(spec)
    message = str(info.value)
    assert fragment in message and "allowed" in message and "\n" not in message


def test_constructor_validates_too() -> None:
    with pytest.raises(VsrInputError, match="4-connected"):
        Morphology("diagonal", np.eye(2, dtype=bool))
    with pytest.raises(VsrInputError, match="at least one voxel"):
        Morphology("none", np.zeros((2, 2), dtype=bool))


@given(connected_grid_strings())
def test_random_connected_shapes(spec: str) -> None:
    shape = parse_morphology(spec)
    assert shape.n_voxels == spec.count("1") + spec.count("X")
    assert list(shape.voxels) == sorted(shape.voxels, key=lambda c: (c[1], c[0]))
    assert parse_morphology(shape.to_grid_string()) == shape
    for i, (x, y) in enumerate(shape.voxels):
        assert shape.index_of(x, y) == i and shape.grid[y, x]
        for direction in "NESW":
            j = shape.neighbour(i, direction)
            dx, dy = DIRECTIONS[direction]
            assert j == shape.index_of(x + dx, y + dy)
            if j >= 0:
                assert shape.neighbour(j, OPPOSITE[direction]) == i


@given(connected_grid_strings(), connected_grid_strings())
def test_shapes_side_by_side_with_a_gap_are_rejected(left: str, right: str) -> None:
    a, b = parse_morphology(left).rows_top_down(), parse_morphology(right).rows_top_down()
    height = max(len(a), len(b))
    a = ("." * len(a[0]),) * (height - len(a)) + a
    b = ("." * len(b[0]),) * (height - len(b)) + b
    with pytest.raises(VsrInputError, match="not 4-connected"):
        parse_morphology("-".join(ra + "." + rb for ra, rb in zip(a, b, strict=True)))
