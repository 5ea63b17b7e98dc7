"""Per-step recording of one robot's episode: what behaviour analysis, rendering and bags read.

A :class:`Recording` holds, for every control step (docs/simulator.md §7): the time, the robot
centre, every voxel's four outer corners (a "snapshot"), area ratios, touch, the sensor readings and
the actuation applied during the step. It is filled from a :class:`~vsr_sim_pkg.world.BatchWorld`
(one robot of the batch) by :class:`Recorder`, and saved/loaded as a compressed ``.npz``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.files import atomic_write
from vsr_sim_pkg.morphology import Morphology, parse_morphology
from vsr_sim_pkg.terrain import Terrain


@dataclass
class Recording:
    """Arrays indexed by step ``k`` (row 0 is the placement at t = 0)."""

    morphology: Morphology
    terrain: Terrain
    sensor_config: str
    t: np.ndarray  # [T] s
    centre: np.ndarray  # [T, 2]
    corners: np.ndarray  # [T, n_voxels, 4, 2] (BL, BR, TR, TL outer corners)
    area_ratio: np.ndarray  # [T, n_voxels]
    touch: np.ndarray  # [T, n_voxels] 0/1
    readings: np.ndarray  # [T, n_readings]
    actuation: np.ndarray  # [T, n_voxels] acting during the step that ended at t (0 at t = 0)
    events: list[tuple[float, str]] = field(default_factory=list)  # e.g. (20.0, "pruning")
    metadata: dict = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz`` (arrays + JSON metadata)."""
        path = Path(path)
        meta = {
            "morphology": self.morphology.to_grid_string(),
            "morphology_name": self.morphology.name,
            "terrain": self.terrain.name,
            "sensor_config": self.sensor_config,
            "events": self.events,
            "metadata": self.metadata,
        }
        arrays = dict(
            t=self.t, centre=self.centre, corners=self.corners, area_ratio=self.area_ratio,
            touch=self.touch, readings=self.readings, actuation=self.actuation,
            terrain_points=self.terrain.points, meta=np.array(json.dumps(meta)),
        )  # fmt: skip
        return atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays), mode="wb")

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        """Read a recording written by :meth:`save`; a clear error for anything else."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (FileNotFoundError, IsADirectoryError):
            raise
        except Exception as exc:  # empty, cut, flipped: zipfile, zlib, EOF and format errors
            detail = " ".join(str(exc).split()) or type(exc).__name__
            raise VsrInputError(f"cannot read recording {str(path)!r}: {detail}") from None
        try:
            meta = json.loads(str(arrays["meta"]))
            morphology = parse_morphology(meta["morphology"])
            morphology = Morphology(meta["morphology_name"], morphology.grid)
            n, v = arrays["t"].shape[0], morphology.n_voxels
            shapes = {"centre": (n, 2), "corners": (n, v, 4, 2), "area_ratio": (n, v),
                      "touch": (n, v), "actuation": (n, v)}  # fmt: skip
            for name, shape in shapes.items():
                if arrays[name].shape != shape:
                    raise ValueError(f"{name} has shape {arrays[name].shape}, not {shape}")
            if arrays["readings"].ndim != 2 or arrays["readings"].shape[0] != n:
                raise ValueError(f"readings has shape {arrays['readings'].shape}")
            return cls(
                morphology=morphology,
                terrain=Terrain(meta["terrain"], arrays["terrain_points"]),
                sensor_config=meta["sensor_config"],
                t=arrays["t"], centre=arrays["centre"], corners=arrays["corners"],
                area_ratio=arrays["area_ratio"], touch=arrays["touch"],
                readings=arrays["readings"], actuation=arrays["actuation"],
                events=[(float(t), str(e)) for t, e in meta["events"]],
                metadata=meta["metadata"],
            )  # fmt: skip
        except KeyError as exc:
            raise VsrInputError(f"{str(path)!r} is not a vsr recording: missing {exc}") from None
        except (ValueError, TypeError, AttributeError, IndexError, RecursionError) as exc:
            detail = " ".join(str(exc).split()) or type(exc).__name__
            raise VsrInputError(f"{str(path)!r} is not a vsr recording: {detail}") from None


class Recorder:
    """Collects one robot of a world, step by step (cheap: a few array copies per step)."""

    def __init__(self, world, robot: int = 0) -> None:  # world: BatchWorld (no import cycle)
        self.world = world
        self.robot = robot
        self._rows: dict[str, list[np.ndarray]] = {
            k: [] for k in ("t", "centre", "corners", "area", "touch", "readings", "actuation")
        }
        self.events: list[tuple[float, str]] = []

    def capture(self, readings: np.ndarray) -> None:
        """Record the world's current state (call after ``reset`` and after every ``step``)."""
        w, b = self.world, self.robot
        rows = self._rows
        rows["t"].append(np.array(w.t))
        rows["centre"].append(w.centre[b].copy())
        rows["corners"].append(w.corners[b].copy())
        rows["area"].append(w.area_ratios()[b])
        rows["touch"].append(w.voxel_touch()[b])
        rows["readings"].append(np.asarray(readings)[b].copy())
        rows["actuation"].append(w.actuation[b].copy())

    def event(self, name: str) -> None:
        """Mark a moment of the episode (for example the pruning) at the world's current time."""
        self.events.append((float(self.world.t), name))

    def recording(self, metadata: dict | None = None) -> Recording:
        w, rows = self.world, self._rows
        return Recording(
            morphology=w.morphology,
            terrain=w.terrains[self.robot],
            sensor_config=w.sensors.name,
            t=np.array(rows["t"]),
            centre=np.array(rows["centre"]),
            corners=np.array(rows["corners"]),
            area_ratio=np.array(rows["area"]),
            touch=np.array(rows["touch"]),
            readings=np.array(rows["readings"]),
            actuation=np.array(rows["actuation"]),
            events=list(self.events),
            metadata=dict(metadata or {}),
        )
