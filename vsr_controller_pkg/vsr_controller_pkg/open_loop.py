"""Open-loop controllers: constant actuation and a travelling sine wave.

They ignore the sensors, so they are the baseline for the physics checks (docs/simulator.md §9 uses
constant f on every voxel) and for timing the simulator without a neural network. Both follow
the controller protocol of :mod:`vsr_sim_pkg.episode`: called with the time and the readings
``[B, n_readings]``, they return the actuation ``[B, n_voxels]`` for the next step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import Morphology

_ALLOWED = "constant:F (F in [-1, 1]) or sinusoid:FREQ:PHASE_PER_COLUMN"


@dataclass(frozen=True)
class ConstantController:
    """The same actuation ``f`` on every voxel (+1 contracts, -1 expands)."""

    value: float
    n_voxels: int

    def __call__(self, t_s: float, readings: np.ndarray) -> np.ndarray:
        return np.full((readings.shape[0], self.n_voxels), self.value)


@dataclass(frozen=True)
class SinusoidController:
    """Voxel in grid column x gets sin(2π·freq·t − phase·x): a wave travelling along the body."""

    freq_hz: float
    phase_per_column: float
    columns: np.ndarray  # [n_voxels] grid x of each voxel

    def __call__(self, t_s: float, readings: np.ndarray) -> np.ndarray:
        row = np.sin(2.0 * math.pi * self.freq_hz * t_s - self.phase_per_column * self.columns)
        return np.broadcast_to(row, (readings.shape[0], row.shape[0]))


def _number(text: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise VsrInputError(
            f"bad controller {spec!r}: {text!r} is not a number; allowed are {_ALLOWED}"
        ) from None
    if not math.isfinite(value):
        raise VsrInputError(
            f"bad controller {spec!r}: {text!r} is not finite; allowed are {_ALLOWED}"
        )
    return value


def is_open_loop(spec: str) -> bool:
    """True for ``constant:…`` and ``sinusoid:…`` specs."""
    return spec.split(":", 1)[0] in ("constant", "sinusoid")


def parse_open_loop(spec: str, morphology: Morphology) -> ConstantController | SinusoidController:
    """Build the controller named by ``constant:F`` or ``sinusoid:FREQ:PHASE_PER_COLUMN``."""
    kind, *args = spec.split(":")
    if kind == "constant" and len(args) == 1:
        value = _number(args[0], spec)
        if not -1.0 <= value <= 1.0:
            raise VsrInputError(f"bad controller {spec!r}: F = {value} is outside [-1, 1]")
        return ConstantController(value, morphology.n_voxels)
    if kind == "sinusoid" and len(args) == 2:
        columns = np.array([x for x, _ in morphology.voxels], dtype=np.float64)
        return SinusoidController(_number(args[0], spec), _number(args[1], spec), columns)
    raise VsrInputError(f"bad controller {spec!r}: allowed are {_ALLOWED}")
