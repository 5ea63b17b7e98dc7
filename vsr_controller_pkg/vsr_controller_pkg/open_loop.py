"""Open-loop controllers: constant actuation and a travelling sine wave.

They ignore the sensors, so they are the baseline for the physics checks (docs/simulator.md §9 uses
constant f on every voxel) and for timing the simulator without a neural network. Both follow
the controller protocol of :mod:`vsr_sim_pkg.episode`: called with the time and the readings
``[B, n_readings]``, they return the actuation ``[B, n_voxels]`` for the next step. Since they
never read the sensors, a whole episode's actuation can be computed before it starts, by the very
same calls, and the episode then runs in one compiled call (:meth:`OpenLoop.run_compiled`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import Morphology
from vsr_sim_pkg.stepping import scheduled_run
from vsr_sim_pkg.world import BatchWorld, control_times

_ALLOWED = "constant:F (F in [-1, 1]) or sinusoid:FREQ:PHASE_PER_COLUMN"


class OpenLoop:
    """What the open-loop controllers share: the compiled episode of :mod:`vsr_sim_pkg.episode`.

    The actuation the controller returns after every step k = 1 … n − 1 (at t_k, with no
    readings) is computed first, then :func:`vsr_sim_pkg.stepping.scheduled_run` steps the
    world under it: the same floats as the step-by-step loop, without a Python call per step.
    """

    def __call__(self, t_s: float, readings: np.ndarray) -> np.ndarray:
        """The actuation ``[B, n_voxels]`` at ``t_s``: the schedule of that one time."""
        return self.schedule(np.array([t_s], dtype=np.float64), readings.shape[0])[0]

    def schedule(self, times: np.ndarray, n_robots: int) -> np.ndarray:
        """The actuations ``[len(times), n_robots, n_voxels]`` at ``times``, computed at once:
        every element by the same operations whatever the number of times, so one call per step
        and one call per episode give the same floats."""
        raise NotImplementedError

    def run_compiled(self, world: BatchWorld, n_steps: int, centres: np.ndarray) -> bool:
        """Step the freshly reset ``world`` to ``n_steps``, the centres into ``centres[k]``."""
        if not world.noiseless:  # the step-by-step loop draws the noise (unused but drawn)
            return False
        shape = (world.n_robots, world.model.n_voxels)
        schedule = np.zeros((n_steps, *shape))
        schedule[1:] = self.schedule(control_times(n_steps)[1:], world.n_robots)
        applied = np.zeros(shape)
        state, seg, touched, model, sensing, obs_index, obs = world.kernel_arguments()
        outcome, step = scheduled_run(state, seg, touched, model, sensing, obs_index, obs,
                                      world.steps, n_steps, schedule, applied, centres)  # fmt: skip
        world.kernel_stepped(step, applied, outcome)
        return True


@dataclass(frozen=True)
class ConstantController(OpenLoop):
    """The same actuation ``f`` on every voxel (+1 contracts, -1 expands)."""

    value: float
    n_voxels: int

    def schedule(self, times: np.ndarray, n_robots: int) -> np.ndarray:
        return np.full((len(times), n_robots, self.n_voxels), self.value)


@dataclass(frozen=True)
class SinusoidController(OpenLoop):
    """Voxel in grid column x gets sin(2π·freq·t − phase·x): a wave travelling along the body."""

    freq_hz: float
    phase_per_column: float
    columns: np.ndarray  # [n_voxels] grid x of each voxel

    def schedule(self, times: np.ndarray, n_robots: int) -> np.ndarray:
        # each element is (2π·f)·t − φ·x and one np.sin, whose SIMD loops treat every element
        # alike whatever the array's length
        t = np.asarray(times, dtype=np.float64)
        rows = np.sin(
            2.0 * math.pi * self.freq_hz * t[:, None] - self.phase_per_column * self.columns
        )
        return np.broadcast_to(rows[:, None, :], (rows.shape[0], n_robots, rows.shape[1]))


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
