"""Running an episode: the 2D-VSR-Sim loop of step, sense, act, and what it measures.

The loop (docs/simulator.md §1): the robot is placed at t = 0; while t < duration the world advances
1/60 s under the current actuation (zero for the first, passive step), t accumulates 1/60 in
floating point (so 60 s has 3601 steps and 10 s has 600), the sensors read and the controller
computes the actuation for the next step. The first controller call is at t = 1/60.

A controller is any callable ``controller(t_s, readings[B, n_readings]) -> actuation[B, V]``.
One that can also run the whole loop in compiled code offers ``run_compiled(world, n_steps,
centres) -> bool`` (:class:`CompiledController`; the neural controllers of
``vsr_controller_pkg``): the loop is then one call instead of one Python round trip per step,
with the same floats, and this module uses it whenever nothing has to see the individual steps
(no recorder, no ``on_step``) and the readings carry no noise. ``compiled=False`` forces the
step-by-step loop (the reference the compiled one is tested against).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.recording import Recorder
from vsr_sim_pkg.world import BatchWorld, control_steps, control_time

Controller = Callable[[float, np.ndarray], np.ndarray]
#: Times at which ``vsr simulate`` reports the centre (when reached).
REPORT_TIMES_S = (1.0, 2.0, 5.0, 10.0)
#: Longest episode run by a compiled loop (its centres are preallocated); longer ones step.
COMPILED_MAX_S = 3600.0


@runtime_checkable
class CompiledController(Protocol):
    """A controller that can run a whole episode loop in compiled code."""

    def run_compiled(self, world: BatchWorld, n_steps: int, centres: np.ndarray) -> bool:
        """Step the freshly reset ``world`` to control step ``n_steps``, writing the centres
        ``[B, 2]`` after step k into ``centres[k]``; False (nothing done) where it cannot."""
        ...


@dataclass(frozen=True)
class EpisodeResult:
    """Robot centres at every step of a batch episode (row 0: placement at t = 0)."""

    t: np.ndarray  # [T + 1] s
    centre: np.ndarray  # [T + 1, B, 2]
    wall_s: float

    @property
    def steps(self) -> int:
        return int(self.t.shape[0]) - 1

    def index_at(self, t_s: float) -> int:
        """The step whose time is closest to ``t_s`` (step times are multiples of 1/60 s)."""
        if not 0.0 <= t_s <= self.t[-1] + 1e-9:
            raise VsrInputError(
                f"time {t_s} s is outside the episode: allowed is 0 .. {self.t[-1]:.3f} s"
            )
        return int(np.argmin(np.abs(self.t - t_s)))

    def centre_at(self, t_s: float) -> np.ndarray:
        """Centres ``[B, 2]`` at time ``t_s``."""
        return self.centre[self.index_at(t_s)]

    def velocity_x(self, t0_s: float, t1_s: float | None = None) -> np.ndarray:
        """v_x = (x(t1) - x(t0)) / (t1 - t0) per robot; t1 defaults to the end."""
        i0 = self.index_at(t0_s)
        i1 = self.steps if t1_s is None else self.index_at(t1_s)
        if i1 <= i0:
            raise VsrInputError(
                f"velocity window [{t0_s}, {t1_s}] s is empty: allowed is t0 < t1 <= duration"
            )
        dt = self.t[i1] - self.t[i0]
        return (self.centre[i1, :, 0] - self.centre[i0, :, 0]) / dt


def run_episode(
    world: BatchWorld,
    controller: Controller,
    duration_s: float,
    *,
    recorder: Recorder | None = None,
    on_step: Callable[[BatchWorld], None] | None = None,
    compiled: bool = True,
) -> EpisodeResult:
    """Run every robot of ``world`` from placement until ``duration_s``; return the centres.

    ``on_step`` is called after each step's sensing, before the controller (e.g. to trigger
    pruning or to publish progress); ``recorder`` captures robot 0's (or its robot's) states.
    """
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise VsrInputError(f"bad duration {duration_s!r}: allowed is a finite number > 0 s")
    start = time.perf_counter()
    readings = world.reset()
    if (
        compiled
        and recorder is None
        and on_step is None
        and duration_s <= COMPILED_MAX_S
        and isinstance(controller, CompiledController)
    ):
        n_steps = control_steps(duration_s)
        centres = np.empty((n_steps + 1, world.n_robots, 2))
        centres[0] = world.centre
        if controller.run_compiled(world, n_steps, centres):
            times = np.array([control_time(k) for k in range(n_steps + 1)])
            return EpisodeResult(times, centres, time.perf_counter() - start)
    times = [world.t]
    centres = [world.centre.copy()]
    if recorder is not None:
        recorder.capture(readings)
    actuation = np.zeros((world.n_robots, world.model.n_voxels))
    while world.t < duration_s:
        readings = world.step(actuation)
        times.append(world.t)
        centres.append(world.centre.copy())
        if recorder is not None:
            recorder.capture(readings)
        if on_step is not None:
            on_step(world)
        actuation = np.asarray(controller(world.t, readings), dtype=np.float64)
        if actuation.shape != (world.n_robots, world.model.n_voxels):
            raise VsrInputError(
                f"controller returned actuation of shape {actuation.shape}: allowed is "
                f"({world.n_robots}, {world.model.n_voxels})"
            )
    return EpisodeResult(np.array(times), np.array(centres), time.perf_counter() - start)


def run_sliced(
    n_robots: int, threads: int, run_slice: Callable[[np.ndarray], EpisodeResult]
) -> EpisodeResult:
    """One batch episode of ``n_robots`` robots run as ``threads`` slices at once.

    ``run_slice(rows)`` runs the episode of the robots ``rows`` (contiguous indices) in a world
    and controller of their own. A robot's episode does not depend on its batch, so the merged
    result is the same, bit for bit, for any number of threads; the compiled loop releases the
    GIL, so the slices run on separate cores. ``wall_s`` is the slowest slice's.
    """
    slices = [rows for rows in np.array_split(np.arange(n_robots), threads) if rows.size]
    if len(slices) == 1:
        return run_slice(slices[0])
    with ThreadPoolExecutor(len(slices)) as pool:
        parts = list(pool.map(run_slice, slices))
    return EpisodeResult(
        parts[0].t, np.concatenate([r.centre for r in parts], axis=1), max(r.wall_s for r in parts)
    )
