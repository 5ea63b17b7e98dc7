"""Which sensors each voxel carries, and where their readings sit in the input vector.

A :class:`SensorLayout` is the single source of truth for the centralized input vector
(docs/simulator.md §5): voxels in voxel order, within a voxel its sensors in configuration order,
each sensor's values in order. The simulator writes readings at :attr:`SensorLayout.offsets`, the
controllers size their networks by :attr:`SensorLayout.n_readings`, and the ROS topics describe
themselves with :meth:`SensorLayout.voxel_labels`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from numbers import Integral

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import Morphology

#: Number of values (m) each sensor kind reads.
SENSOR_DIMENSIONS: dict[str, int] = {"area": 1, "touch": 1, "velocity": 2, "vision": 5}
SENSOR_KINDS: tuple[str, ...] = tuple(SENSOR_DIMENSIONS)
#: The name of each value of each kind, as shown in labels.
SENSOR_LABELS: dict[str, tuple[str, ...]] = {
    "area": ("area",),
    "touch": ("touch",),
    "velocity": ("velocity.x", "velocity.y"),
    "vision": tuple(f"vision.{k}" for k in range(5)),
}
#: Kinds of the plain ``uniform`` configuration (for the homo-distributed controller), in order.
UNIFORM_KINDS: tuple[str, ...] = ("velocity", "touch", "area")

_ALLOWED = "spined-touch-sighted, uniform, uniform-K1-K2-… with K among " + ", ".join(SENSOR_KINDS)


@dataclass(frozen=True)
class SensorLayout:
    """Per voxel (in voxel order) its (x, y) and the sensor kinds it carries, in reading order."""

    name: str
    voxels: tuple[tuple[int, int], ...]
    sensors: tuple[tuple[str, ...], ...]

    def __post_init__(self) -> None:
        """Reject layouts that would make the input vector ambiguous."""
        if len(self.voxels) != len(self.sensors):
            raise VsrInputError(
                f"sensor layout {self.name!r} lists {len(self.sensors)} voxels' sensors for "
                f"{len(self.voxels)} voxels: allowed is one entry per voxel"
            )
        for kinds in self.sensors:
            _check_kinds(kinds, self.name)

    @property
    def n_voxels(self) -> int:
        """Number of voxels."""
        return len(self.voxels)

    @cached_property
    def readings_per_voxel(self) -> tuple[int, ...]:
        """How many values each voxel reads."""
        return tuple(sum(SENSOR_DIMENSIONS[k] for k in kinds) for kinds in self.sensors)

    @cached_property
    def offsets(self) -> tuple[int, ...]:
        """Where each voxel's readings start in the centralized input vector."""
        starts, total = [], 0
        for count in self.readings_per_voxel:
            starts.append(total)
            total += count
        return tuple(starts)

    @property
    def n_readings(self) -> int:
        """Length of the centralized input vector."""
        return sum(self.readings_per_voxel)

    def offset_of(self, i: int, kind: str) -> int:
        """Index in the input vector of the first value of voxel ``i``'s ``kind``, or -1."""
        if kind not in SENSOR_DIMENSIONS:
            raise VsrInputError(f"unknown sensor {kind!r}: allowed are {', '.join(SENSOR_KINDS)}")
        kinds = self.sensors[self._check_index(i)]
        if kind not in kinds:
            return -1
        return self.offsets[i] + sum(SENSOR_DIMENSIONS[k] for k in kinds[: kinds.index(kind)])

    def voxels_with(self, kind: str) -> tuple[int, ...]:
        """Indices of the voxels that carry ``kind``, in voxel order."""
        return tuple(i for i in range(self.n_voxels) if self.offset_of(i, kind) >= 0)

    def voxel_labels(self, i: int) -> tuple[str, ...]:
        """Labels of voxel ``i``'s values, e.g. ('area', 'touch', 'velocity.x', …)."""
        kinds = self.sensors[self._check_index(i)]
        return tuple(label for kind in kinds for label in SENSOR_LABELS[kind])

    def _check_index(self, i: int) -> int:
        """``i`` if it is a voxel index of this layout, else VsrInputError."""
        if isinstance(i, bool) or not isinstance(i, Integral) or not 0 <= i < self.n_voxels:
            raise VsrInputError(f"bad voxel index {i!r}: allowed are 0 to {self.n_voxels - 1}")
        return int(i)

    @cached_property
    def labels(self) -> tuple[str, ...]:
        """Labels of the whole input vector, e.g. 'v(3,0).vision.2' for voxel (3, 0)."""
        return tuple(
            f"v({x},{y}).{label}"
            for i, (x, y) in enumerate(self.voxels)
            for label in self.voxel_labels(i)
        )


def _check_kinds(kinds: tuple[str, ...], config: str) -> None:
    """Every kind known, none repeated (a repeat would read the same values twice)."""
    for kind in kinds:
        if kind not in SENSOR_DIMENSIONS:
            raise VsrInputError(
                f"unknown sensor {kind!r} in {config!r}: allowed are {', '.join(SENSOR_KINDS)}"
            )
    if len(set(kinds)) != len(kinds):
        repeated = next(k for k in kinds if kinds.count(k) > 1)
        raise VsrInputError(
            f"sensor {repeated!r} repeated in {config!r}: allowed is each kind at most once"
        )


def _spined_touch_sighted(x: int, y: int, morphology: Morphology) -> tuple[str, ...]:
    """Area everywhere, touch on the bottom row, velocity on the top row, vision at the front."""
    kinds = ["area"]
    if y == 0:
        kinds.append("touch")
    if y == morphology.height - 1:
        kinds.append("velocity")
    if x == morphology.width - 1:
        kinds.append("vision")
    return tuple(kinds)


def parse_sensor_config(name: str, morphology: Morphology) -> SensorLayout:
    """The layout of configuration ``name`` on ``morphology``.

    ``spined-touch-sighted`` (the paper's centralized setting), ``uniform`` (velocity, touch and
    area on every voxel) or ``uniform-K1-K2-…`` (the listed kinds on every voxel, in that order).
    """
    if name == "spined-touch-sighted":
        sensors = tuple(_spined_touch_sighted(x, y, morphology) for x, y in morphology.voxels)
    elif name == "uniform" or (isinstance(name, str) and name.startswith("uniform-")):
        kinds = UNIFORM_KINDS if name == "uniform" else tuple(name.split("-")[1:])
        _check_kinds(kinds, name)
        sensors = (kinds,) * morphology.n_voxels
    else:
        raise VsrInputError(f"unknown sensor configuration {name!r}: allowed are {_ALLOWED}")
    return SensorLayout(name, morphology.voxels, sensors)
