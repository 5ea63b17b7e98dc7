"""Terrains must be the very polylines of 2D-VSR-Sim (docs/simulator.md §6 test vectors)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.terrain import (
    REASSESSMENT_TERRAINS,
    Terrain,
    build_terrain,
    is_random_terrain,
    resolve_terrain_name,
)


def test_flat() -> None:
    points = build_terrain("flat").points
    np.testing.assert_array_equal(points, [[0, 100], [10, 5], [1990, 5], [2000, 100]])


def test_hilly_1_10_0_matches_vectors() -> None:
    points = build_terrain("hilly-1-10-0").points
    assert points.shape == (205, 2)
    expected = [
        (0, 100),
        (10, 0),
        (22.006333, -0.901546),
        (37.208635, -0.137775),
        (49.670071, -1.821188),
        (59.601845, -1.705942),
        (68.626428, -2.349331),
    ]
    np.testing.assert_allclose(points[: len(expected)], expected, atol=1e-6)
    np.testing.assert_allclose(points[-1], (2014.601546, 100), atol=1e-6)


def test_steppy_1_10_0_matches_vectors() -> None:
    points = build_terrain("steppy-1-10-0").points
    assert points.shape == (387, 2)
    expected = [
        (10, 0),
        (22.006333, 0),
        (22.506333, -0.901546),
        (37.708635, -0.901546),
        (38.208635, -0.137775),
    ]
    np.testing.assert_allclose(points[1 : 1 + len(expected)], expected, atol=1e-6)
    np.testing.assert_allclose(points[0], (0, 100))
    inner = points[1:-2]  # (10, 0) then (tread end, ramp end) pairs, less the final ramp end
    assert np.all(inner[1::2, 1] == inner[0::2, 1])  # flat treads ...
    np.testing.assert_allclose(np.diff(inner[:, 0])[1::2], 0.5)  # ... joined by 0.5-wide ramps


def test_slopes_match_vectors() -> None:
    np.testing.assert_allclose(build_terrain("uphill-10").points[2], (1990, 348.823392), atol=1e-6)
    np.testing.assert_allclose(build_terrain("downhill-20").points[0], (0, 777.199884), atol=1e-6)
    np.testing.assert_allclose(build_terrain("uphill-0").points, build_terrain("flat").points)


def test_reassessment_terrains() -> None:
    assert len(REASSESSMENT_TERRAINS) == 17
    assert REASSESSMENT_TERRAINS[:2] == ("flat", "hilly-1-10-0")
    assert REASSESSMENT_TERRAINS[-4:] == ("downhill-10", "downhill-20", "uphill-10", "uphill-20")
    for name in REASSESSMENT_TERRAINS:
        terrain = build_terrain(name)
        assert terrain.name == name
        assert np.all(np.diff(terrain.points[:, 0]) > 0), name
        assert terrain.points[-1, 0] >= 1990
        assert not is_random_terrain(name)


def test_random_terrain_needs_a_seed_and_is_reproducible() -> None:
    assert is_random_terrain("hilly-1-10-rnd") and is_random_terrain("steppy-2-5.5-rnd")
    with pytest.raises(VsrInputError, match="hilly-1-10-rnd"):
        build_terrain("hilly-1-10-rnd")
    terrain = build_terrain("hilly-1-10-rnd", seed=0)
    assert terrain.name == "hilly-1-10-0"
    np.testing.assert_array_equal(terrain.points, build_terrain("hilly-1-10-0").points)
    assert resolve_terrain_name("steppy-1-10-rnd", -12) == "steppy-1-10--12"
    assert build_terrain("steppy-1-10--12") == build_terrain("steppy-1-10-rnd", -12)
    assert resolve_terrain_name("flat", 5) == "flat"


def test_large_java_long_seeds() -> None:
    big = build_terrain(f"hilly-1-10-{2**63 - 1}")
    same_low_bits = build_terrain(f"hilly-1-10-{(2**63 - 1) & (2**48 - 1)}")
    np.testing.assert_array_equal(big.points, same_low_bits.points)
    with pytest.raises(VsrInputError, match=str(2**63)):
        build_terrain(f"hilly-1-10-{2**63}")


@given(
    kind=st.sampled_from(["hilly", "steppy"]),
    height=st.sampled_from(["0", "1", "2.5", "10"]),
    width=st.sampled_from(["1", "10", "0.5", "37"]),
    seed=st.integers(min_value=-(2**63), max_value=2**63 - 1),
)
def test_random_walks_are_functions_of_x(kind: str, height: str, width: str, seed: int) -> None:
    terrain = build_terrain(f"{kind}-{height}-{width}-rnd", seed)
    xs = terrain.points[:, 0]
    assert np.all(np.diff(xs) > 0)
    assert xs[-2] >= 1990 and xs[-1] == xs[-2] + 10 and terrain.points[-1, 1] == 100


def test_height_at_interpolates() -> None:
    terrain = build_terrain("flat")
    assert terrain.height_at(5.0) == pytest.approx(52.5)
    np.testing.assert_allclose(terrain.height_at(np.array([10.0, 1000.0, 1995.0])), [5, 5, 52.5])
    assert terrain.x_range == (0.0, 2000.0)
    hilly = build_terrain("hilly-1-10-0")
    assert hilly.height_at(22.006333) == pytest.approx(-0.901546, abs=1e-5)


def test_terrain_points_are_read_only() -> None:
    with pytest.raises(ValueError):
        build_terrain("flat").points[0, 0] = 1.0


def test_non_monotone_points_rejected() -> None:
    with pytest.raises(VsrInputError, match="strictly increasing"):
        Terrain("wall", np.array([[0.0, 0.0], [0.0, 100.0]]))


@pytest.mark.parametrize(
    "name",
    [
        "hily-1-10-0",
        "flat2",
        "hilly-1-10",
        "hilly-1-10-0-1",
        "hilly-a-10-0",
        "hilly-1-10-x",
        "uphill",
        "uphill--10",
        "steppy-1-10-rand",
        "",
    ],
)
def test_unknown_names_are_rejected(name: str) -> None:
    with pytest.raises(VsrInputError, match="allowed are flat, hilly-H-W-SEED") as info:
        build_terrain(name)
    assert repr(name) in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("name", ["hilly-1-0-0", "uphill-90", "downhill-120"])
def test_out_of_range_parameters_are_rejected(name: str) -> None:
    with pytest.raises(VsrInputError, match=name):
        build_terrain(name)


def test_numpy_integer_seeds_are_seeds() -> None:
    """Seeds drawn with numpy (a researcher's Generator) are taken as the same int seeds."""
    import numpy as np

    from vsr_sim_pkg.errors import VsrInputError
    from vsr_sim_pkg.terrain import build_terrain

    a = build_terrain("hilly-1-10-rnd", seed=np.int64(1016164991))
    b = build_terrain("hilly-1-10-rnd", seed=1016164991)
    assert a.name == b.name == "hilly-1-10-1016164991"
    assert np.array_equal(a.points, b.points)
    for bad in (np.bool_(True), 2.0, np.uint64(2**63)):
        with pytest.raises(VsrInputError, match="Java long"):
            build_terrain("hilly-1-10-rnd", seed=bad)
