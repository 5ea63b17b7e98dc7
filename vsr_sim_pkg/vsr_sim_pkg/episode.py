"""Running an episode: the 2D-VSR-Sim loop of step, sense, act, and what it measures.

The loop (docs/simulator.md §1): the robot is placed at t = 0; while t < duration the world advances
1/60 s under the current actuation (zero for the first, passive step), t accumulates 1/60 in
floating point (so 60 s has 3601 steps and 10 s has 600), the sensors read and the controller
computes the actuation for the next step. The first controller call is at t = 1/60.

A controller is any callable ``controller(t_s, readings[B, n_readings]) -> actuation[B, V]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.recording import Recorder
from vsr_sim_pkg.world import BatchWorld

Controller = Callable[[float, np.ndarray], np.ndarray]
#: Times at which ``vsr simulate`` reports the centre (when reached).
REPORT_TIMES_S = (1.0, 2.0, 5.0, 10.0)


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
) -> EpisodeResult:
    """Run every robot of ``world`` from placement until ``duration_s``; return the centres.

    ``on_step`` is called after each step's sensing, before the controller (e.g. to trigger
    pruning or to publish progress); ``recorder`` captures robot 0's (or its robot's) states.
    """
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise VsrInputError(f"bad duration {duration_s!r}: allowed is a finite number > 0 s")
    start = time.perf_counter()
    readings = world.reset()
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
