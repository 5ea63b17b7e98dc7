"""Sensor layouts fix the input vector's length and order (docs/simulator.md §5)."""

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import SENSOR_DIMENSIONS, SENSOR_KINDS, SensorLayout, parse_sensor_config

BIPED = parse_morphology("biped-4x3")
WORM = parse_morphology("worm-5x2")


@pytest.mark.parametrize(
    ("config", "shape", "n_readings"),
    [
        ("spined-touch-sighted", BIPED, 35),
        ("spined-touch-sighted", WORM, 35),
        ("uniform", BIPED, 40),
        ("uniform", WORM, 40),
        ("uniform-area-touch", BIPED, 20),
        ("uniform-vision", WORM, 50),
    ],
)
def test_n_readings(config: str, shape: object, n_readings: int) -> None:
    layout = parse_sensor_config(config, shape)  # type: ignore[arg-type]
    assert layout.n_readings == n_readings == len(layout.labels)


def test_spined_touch_sighted_on_biped() -> None:
    layout = parse_sensor_config("spined-touch-sighted", BIPED)
    assert layout.sensors[0] == ("area", "touch")  # (0, 0): bottom-left foot
    assert layout.sensors[1] == ("area", "touch", "vision")  # (3, 0): front foot
    assert layout.sensors[2] == ("area",)  # (0, 1)
    assert layout.sensors[5] == ("area", "vision")  # (3, 1)
    assert layout.sensors[6] == ("area", "velocity")  # (0, 2)
    assert layout.sensors[9] == ("area", "velocity", "vision")  # (3, 2)
    assert layout.readings_per_voxel == (2, 7, 1, 1, 1, 6, 3, 3, 3, 8)
    assert layout.offsets == (0, 2, 9, 10, 11, 12, 18, 21, 24, 27)
    assert layout.labels[:4] == ("v(0,0).area", "v(0,0).touch", "v(3,0).area", "v(3,0).touch")
    assert layout.labels[4:9] == tuple(f"v(3,0).vision.{k}" for k in range(5))
    assert layout.labels[-3:] == ("v(3,2).vision.2", "v(3,2).vision.3", "v(3,2).vision.4")
    assert layout.voxel_labels(6) == ("area", "velocity.x", "velocity.y")
    assert layout.offset_of(1, "vision") == 4 and layout.offset_of(2, "touch") == -1
    assert layout.voxels_with("touch") == (0, 1)
    assert layout.voxels_with("vision") == (1, 5, 9)


def test_uniform_order_is_velocity_touch_area() -> None:
    layout = parse_sensor_config("uniform", BIPED)
    assert set(layout.sensors) == {("velocity", "touch", "area")}
    assert layout.voxel_labels(0) == ("velocity.x", "velocity.y", "touch", "area")
    assert layout.offsets == tuple(range(0, 40, 4))


def test_spined_on_an_irregular_shape_uses_grid_rows_and_columns() -> None:
    # Rows top first: X.. / XXX ; the top row y = 1 has only (0, 1); the right column only (2, 0).
    shape = parse_morphology("100-111")
    layout = parse_sensor_config("spined-touch-sighted", shape)
    assert layout.sensors == (
        ("area", "touch"),
        ("area", "touch"),
        ("area", "touch", "vision"),
        ("area", "velocity"),
    )


@given(kinds=st.permutations(SENSOR_KINDS), n=st.integers(min_value=1, max_value=4))
def test_uniform_general_form(kinds: list[str], n: int) -> None:
    chosen = kinds[:n]
    layout = parse_sensor_config("uniform-" + "-".join(chosen), BIPED)
    per_voxel = sum(SENSOR_DIMENSIONS[k] for k in chosen)
    assert layout.sensors == (tuple(chosen),) * BIPED.n_voxels
    assert layout.n_readings == per_voxel * BIPED.n_voxels
    offsets = layout.offsets
    assert all(b - a == per_voxel for a, b in itertools.pairwise(offsets))


@pytest.mark.parametrize(
    ("config", "fragment"),
    [
        ("spined", "unknown sensor configuration 'spined'"),
        ("uniform-area-area", "sensor 'area' repeated"),
        ("uniform-area-smell", "unknown sensor 'smell'"),
        ("uniform-", "unknown sensor ''"),
        ("", "unknown sensor configuration ''"),
    ],
)
def test_bad_configs_are_rejected(config: str, fragment: str) -> None:
    with pytest.raises(VsrInputError) as info:
        parse_sensor_config(config, BIPED)
    message = str(info.value)
    assert fragment in message and "allowed" in message and "\n" not in message


def test_layout_validates_itself() -> None:
    with pytest.raises(VsrInputError, match="'smell'"):
        SensorLayout("x", ((0, 0),), (("smell",),))
    with pytest.raises(VsrInputError, match="one entry per voxel"):
        SensorLayout("x", ((0, 0), (1, 0)), (("area",),))
    layout = parse_sensor_config("uniform", BIPED)
    with pytest.raises(VsrInputError, match="10"):
        layout.voxel_labels(10)
    with pytest.raises(VsrInputError, match="'smell'"):
        layout.offset_of(0, "smell")
