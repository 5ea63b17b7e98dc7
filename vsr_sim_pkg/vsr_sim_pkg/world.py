"""A batch of robots in their own worlds, stepped together: the simulator's narrow contract.

``BatchWorld(morphology, sensors, terrains)`` holds B robots of one morphology, each on its own
terrain (the ES evaluates its population as one batch, each robot on a fresh hilly terrain).
Like a Gymnasium vector env: ``reset()`` places the robots and returns the readings
``[B, n_readings]``; ``step(actuation[B, n_voxels])`` advances 1/60 s and returns the new readings.
The actuation given to ``step`` acts during that step (2D-VSR-Sim: the controller's output at t
takes effect in the next physics step). Controllers, pruning and evolution never reach further in.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vsr_sim_pkg import physics
from vsr_sim_pkg.arrays import aligned_zeros
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.limits import DURATION_S, SUBSTEPS
from vsr_sim_pkg.morphology import Morphology
from vsr_sim_pkg.sensors import SensorLayout
from vsr_sim_pkg.terrain import Terrain
from vsr_sim_pkg.voxel_model import RobotModel, VoxelParams, build_robot_model

CONTROL_DT_S = 1.0 / 60.0
_CONTROL_TIMES = np.zeros(1)
_CONTROL_TIMES_LOCK = threading.Lock()  # threads evaluating slices of a batch grow it at once
#: The largest control step of any episode (the longest duration, limits.DURATION_S): a larger
#: one in a message or a bag is refused rather than a table of it built.
MAX_CONTROL_STEP = int(DURATION_S[1] / CONTROL_DT_S) + 2


def control_time(step: int) -> float:
    """The sim time ``BatchWorld.t`` holds after ``step`` control steps, exactly.

    The world accumulates ``t += CONTROL_DT_S``, so its t_k is not ``k * CONTROL_DT_S`` in
    floating point; messages carry the integer step, and every reader turns it back into the
    very float the simulator had (a table, grown on demand by ``np.add.accumulate``, which adds
    in sequence as the world does), so controllers and bag readers compute with the same t as
    ``vsr simulate``.
    """
    global _CONTROL_TIMES
    k = int(step)
    if not 0 <= k <= MAX_CONTROL_STEP:
        raise ValueError(f"step {k}: allowed is an integer in [0, {MAX_CONTROL_STEP}]")
    if len(_CONTROL_TIMES) <= k:
        with _CONTROL_TIMES_LOCK:
            times = _CONTROL_TIMES
            if len(times) <= k:
                grow = max(k + 1 - len(times), len(times))  # doubling: amortised O(1) a step
                steps = np.full(grow + 1, CONTROL_DT_S)
                steps[0] = times[-1]
                _CONTROL_TIMES = np.concatenate([times, np.add.accumulate(steps)[1:]])
    return float(_CONTROL_TIMES[k])


def control_times(n_steps: int) -> np.ndarray:
    """``[control_time(k) for k in range(n_steps)]`` as one array (a copy of the table)."""
    control_time(max(int(n_steps) - 1, 0))  # grows the table to hold them
    return _CONTROL_TIMES[: int(n_steps)].copy()


def control_steps(duration_s: float) -> int:
    """How many control steps an episode of ``duration_s`` has: the first k with t_k ≥ duration
    (3601 for 60 s: t_3600 falls just short of 60 in floating point)."""
    k = max(0, int(duration_s / CONTROL_DT_S) - 2)
    while control_time(k) < duration_s:
        k += 1
    return k


def control_step(t: float) -> int:
    """The control step whose time is (nearest to) ``t``: the inverse of :func:`control_time`."""
    return round(float(t) / CONTROL_DT_S)


def step_time(step: int, stamp_ns: int) -> float:
    """The exact sim time of a message stamped ``stamp_ns`` at ``step``.

    :func:`control_time` of the step when it agrees with the stamp (every message of the
    simulator and the graph), else the stamp itself (a message from elsewhere, e.g. a
    hand-made recording whose times are not control steps).
    """
    t = control_time(step)
    return t if round(t * 1e9) == int(stamp_ns) else int(stamp_ns) / 1e9


#: Vision ray directions relative to the voxel's x-axis: the paper's, and 2D-VSR-Sim's ``l5``.
VISION_ANGLES = {
    "paper": tuple(a * math.pi for a in (-0.25, -0.125, 0.0, 0.125, 0.25)),
    "2d-vsr-sim": tuple(math.radians(a) for a in (-36.0, -18.0, 0.0, 18.0, 36.0)),
}
_SLOTS = {
    "area": (physics.SLOT_AREA,),
    "touch": (physics.SLOT_TOUCH,),
    "velocity": (physics.SLOT_VEL_X, physics.SLOT_VEL_Y),
    "vision": tuple(physics.SLOT_VISION + r for r in range(physics.N_RAYS)),
}


#: The spring models (:data:`~vsr_sim_pkg.fidelity.SPRING_MODELS`): name -> (default substeps,
#: Gauss-Seidel passes per substep).
SPRINGS = {
    "explicit": (2, physics.N_ITERATIONS),
    "soft": (1, physics.N_ITERATIONS_SOFT),
    "dyn4j": (1, physics.N_ITERATIONS_SOFT),
}
#: How the corner squares are bodies (:data:`~vsr_sim_pkg.fidelity.BODY_MODELS`): the welded
#: squares of a grid vertex as one rigid body, or every square its own body (the squares model).
BODIES = ("vertices", "squares")


@dataclass(frozen=True)
class SimOptions:
    """Numerical settings and the named switches where 2D-VSR-Sim differs from the paper.

    Defaults follow the paper; each switch names the 2D-VSR-Sim behaviour it turns on.
    """

    #: physics substeps per 1/60 s control step; None: the springs' own (2 explicit, 1 soft or
    #: dyn4j)
    substeps: int | None = None  # type: ignore[assignment]  (an int after __post_init__)
    #: "explicit" spring-damper forces, or "soft": dyn4j's soft distance joints among the
    #: impulses, as 2D-VSR-Sim solves its voxels (docs/simulator.md §2), or "dyn4j": the same
    #: solver over all 18 of 2D-VSR-Sim's joints per voxel, each with the stiffness dyn4j 3.3
    #: derives from its effective mass at every step
    springs: str = "explicit"
    #: "vertices": the welded corner squares of a grid vertex are one rigid body; "squares":
    #: every square its own body, as 2D-VSR-Sim's, solved in dyn4j's island order (with soft
    #: springs; docs/simulator.md §2)
    bodies: str = "vertices"
    vision_angles: str = "paper"  # or "2d-vsr-sim" (±36°, ±18°, 0°)
    touch_window_s: float = 0.0  # 2D-VSR-Sim averages touch over 0.25 s; the paper reads 0/1
    velocity_window_s: float = 0.5
    vision_range_m: float = 10.0
    sensor_noise_sigma: float = 0.0  # 2D-VSR-Sim's configurations use 0.01 (× |domain| = 1)
    noise_seed: int = 0
    placement_x_m: float = 11.0  # the robot's bounding box starts here
    placement_gap_m: float = 1.0  # smallest gap between a voxel's bottom and the terrain

    def __post_init__(self) -> None:
        if self.springs not in SPRINGS:
            raise VsrInputError(
                f"unknown springs {self.springs!r}: allowed are {', '.join(SPRINGS)} (explicit: "
                "spring forces over substeps; soft: dyn4j's soft joints, as 2D-VSR-Sim; dyn4j: "
                "its 18 joints a voxel, with dyn4j's stiffness from their effective masses)"
            )
        if self.bodies not in BODIES:
            raise VsrInputError(
                f"unknown bodies {self.bodies!r}: allowed are {', '.join(BODIES)} "
                "(vertices: the welded squares of a vertex as one body; squares: every square "
                "its own body)"
            )
        if self.bodies == "squares" and self.springs == "explicit":
            raise VsrInputError(
                "bodies 'squares' needs springs 'soft' or 'dyn4j', not 'explicit': the welds "
                "are joints solved among dyn4j's soft joints"
            )
        if self.substeps is None:
            object.__setattr__(self, "substeps", SPRINGS[self.springs][0])
        lo, hi = SUBSTEPS
        if self.springs != "explicit":
            lo = 1  # soft joints are implicit: stable at h = 1/60 s (2D-VSR-Sim's step)
        if not (isinstance(self.substeps, int) and lo <= self.substeps <= hi):
            raise VsrInputError(
                f"bad substeps {self.substeps!r}: allowed is an integer {lo}..{hi}"
                + (" (1 diverges: the explicit springs are unstable at h = 1/60 s; soft springs "
                   "allow 1)" if lo > 1 else "")
            )  # fmt: skip
        if self.vision_angles not in VISION_ANGLES:
            raise VsrInputError(
                f"unknown vision angles {self.vision_angles!r}: allowed are "
                + ", ".join(VISION_ANGLES)
            )
        for name in ("touch_window_s", "velocity_window_s", "sensor_noise_sigma"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise VsrInputError(f"bad {name} {value!r}: allowed is a finite number >= 0")


def _refuse_actuation(actuation: np.ndarray, bad: int) -> None:
    """The error for the kernels' outcome ``bad`` (-1: fine; else the flat index of the first
    non-finite actuation value, the step not taken)."""
    if bad >= 0:
        value = actuation.reshape(-1)[bad]
        raise VsrInputError(f"actuation value {value}: allowed are finite numbers in [-1, 1]")


def _window_steps(window_s: float) -> int:
    return max(1, round(window_s / CONTROL_DT_S))


class BatchWorld:
    """B robots of one morphology and sensor layout, each on its own terrain."""

    def __init__(
        self,
        morphology: Morphology,
        sensors: SensorLayout,
        terrains: Sequence[Terrain],
        options: SimOptions | None = None,
        params: VoxelParams | None = None,
        start_shifts_m: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        if len(terrains) < 1:
            raise VsrInputError("a world needs at least one terrain (one per robot)")
        if sensors.voxels != morphology.voxels:
            raise VsrInputError(
                f"sensor layout {sensors.name!r} was made for another morphology than "
                f"{morphology.name!r}"
            )
        self.morphology = morphology
        self.sensors = sensors
        self.terrains = tuple(terrains)
        self.options = options or SimOptions()
        self.model: RobotModel = build_robot_model(
            morphology,
            params,
            squares=self.options.bodies == "squares",
            side_cross=self.options.springs == "dyn4j",
        )
        self.n_robots = len(self.terrains)
        shifts = (
            np.zeros(self.n_robots)
            if start_shifts_m is None
            else np.array(start_shifts_m, dtype=np.float64)
        )
        if shifts.shape != (self.n_robots,) or not np.all(np.isfinite(shifts)):
            raise VsrInputError(
                f"start shifts must be {self.n_robots} finite numbers of metres (one per robot): "
                f"got shape {list(shifts.shape)}"
            )
        #: Per robot, metres added to the placement x (ensembles of perturbed starts).
        self.start_shifts_m = shifts
        self._build_terrain_arrays()
        self._phys = self._pack_params()
        m = self.model
        #: each soft joint's accumulated impulse, the next substep's warm start (zeroed on reset)
        #: (then each weld's three, in the squares model)
        self._impulse = aligned_zeros((m.spring_k.shape[0] + 3 * m.weld_a.shape[0], self.n_robots))
        work = physics.advance_work(
            m.n_bodies, m.n_members, m.spring_k.shape[0], m.rope_a.shape[0], self.n_robots,
            m.joint_list.shape[0] // 2, m.diagonal_a.shape[0], self.options.springs == "dyn4j",
            m.weld_a.shape[0],
        )  # fmt: skip
        #: physics.advance's arguments after the actuation: tables, terrain, parameters,
        #: substeps, the soft joints' impulses, scratch
        self._model = (
            m.member_body, m.member_offset, m.body_inv_mass, m.body_inv_inertia,
            m.spring_body_a, m.spring_off_a, m.spring_body_b, m.spring_off_b, m.spring_voxel,
            m.spring_len, m.spring_k, m.spring_c, m.n_paired_springs, m.rope_a, m.rope_b, m.island,
            self._tx, self._ty, self._t_lo, self._t_hi, self._phys, self.options.substeps,
            self._impulse, work,
        )  # fmt: skip
        self._obs_index = self._observation_index()
        self._voxel_sensors = np.array(
            [[kind in kinds for kind in _SLOTS] for kinds in sensors.sensors], dtype=np.bool_
        )
        angles = np.array(VISION_ANGLES[self.options.vision_angles])
        self._ray_dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        self._noise = np.random.default_rng(self.options.noise_seed)
        self.reset()

    # ----------------------------------------------------------------------------- set-up
    def _build_terrain_arrays(self) -> None:
        xs, ys, lo, hi = [], [], [], []
        start = 0
        for terrain in self.terrains:
            tx = terrain.points[:, 0]
            ty = terrain.points[:, 1]
            xs.append(tx)
            ys.append(ty)
            lo.append(start)
            hi.append(start + len(tx) - 1)
            start += len(tx)
        self._tx = np.concatenate(xs)
        self._ty = np.concatenate(ys)
        self._t_lo = np.array(lo, dtype=np.int64)
        self._t_hi = np.array(hi, dtype=np.int64)

    def _pack_params(self) -> np.ndarray:
        p = self.model.params
        phys = np.zeros(physics.N_PHYS)
        phys[physics.P_H] = CONTROL_DT_S / self.options.substeps
        phys[physics.P_GRAVITY] = p.gravity_m_s2
        phys[physics.P_LIN_DAMP] = p.linear_damping
        phys[physics.P_ANG_DAMP] = p.angular_damping
        phys[physics.P_MU] = p.friction
        phys[physics.P_RESTITUTION] = p.restitution
        phys[physics.P_REST_THRESHOLD] = p.restitution_threshold_m_s
        phys[physics.P_RADIUS] = p.mass_side_m / 2.0
        phys[physics.P_MARGIN] = physics.CONTACT_MARGIN_M
        phys[physics.P_BAUMGARTE] = 0.2
        phys[physics.P_MAX_PUSH] = 2.0
        phys[physics.P_ROPE_MIN] = p.mass_side_m
        phys[physics.P_VISION_RANGE] = self.options.vision_range_m
        phys[physics.P_SIDE] = p.side_m
        phys[physics.P_MASS_HALF] = p.mass_side_m / 2.0
        phys[physics.P_SPRINGS] = {
            "explicit": physics.SPRINGS_EXPLICIT,
            "soft": physics.SPRINGS_SOFT,
            "dyn4j": physics.SPRINGS_DYN4J,
        }[self.options.springs]
        phys[physics.P_ITERATIONS] = SPRINGS[self.options.springs][1]
        return phys

    def _observation_index(self) -> np.ndarray:
        """Flat indices into the [n_voxels·N_SLOTS] sensor table, in input-vector order."""
        index = [
            v * physics.N_SLOTS + slot
            for v, kinds in enumerate(self.sensors.sensors)
            for kind in kinds
            for slot in _SLOTS[kind]
        ]
        assert len(index) == self.sensors.n_readings
        return np.array(index, dtype=np.int64)

    # ----------------------------------------------------------------------------- episode
    def reset(self) -> np.ndarray:
        """Place every robot (docs/simulator.md §4), at rest, t = 0; return the readings."""
        m = self.model
        B, nb, nm, nv = self.n_robots, m.n_bodies, m.n_members, m.n_voxels
        side = m.params.side_m
        # body state, [field, body, robot] (the kernel's batch-innermost layout)
        self.state = aligned_zeros((physics.N_STATE, nb, B))
        self.state[physics.S_COS] = 1.0
        vox = np.array(self.morphology.voxels, dtype=np.float64)
        for b, terrain in enumerate(self.terrains):
            x0 = self.options.placement_x_m + self.start_shifts_m[b]
            ground = terrain.height_at((vox[:, 0] + 0.5) * side + x0)
            # lift so that the smallest (voxel bottom - ground under its centre) is the gap
            dy = self.options.placement_gap_m - np.min(vox[:, 1] * side - ground)
            self.state[physics.S_PX, :, b] = m.body_rest_pos[:, 0] + x0
            self.state[physics.S_PY, :, b] = m.body_rest_pos[:, 1] + dy
        self.seg = aligned_zeros((nm, B), dtype=np.int64)
        member_x = self.state[physics.S_PX][m.member_body] + m.member_offset[:, 0, None]
        for b in range(B):
            lo, hi = self._t_lo[b], self._t_hi[b]
            idx = np.searchsorted(self._tx[lo : hi + 1], member_x[:, b], side="right") - 1
            self.seg[:, b] = lo + np.clip(idx, 0, hi - lo - 1)
        self.touched = aligned_zeros((nm, B))
        self._impulse[:] = 0.0
        self._vel_hist = aligned_zeros((nv, _window_steps(self.options.velocity_window_s), 2, B))
        n_touch = _window_steps(self.options.touch_window_s) if self.options.touch_window_s else 1
        self._touch_hist = aligned_zeros((nv, n_touch, B))
        # sensing outputs, batch-innermost as the kernel writes them (public views below)
        self._table = aligned_zeros((nv, physics.N_SLOTS, B))
        self._corners = aligned_zeros((2, nm, B))
        self._voxel_centre = aligned_zeros((2, nv, B))
        self._centre = aligned_zeros((2, B))
        self._actuation = aligned_zeros((B, nv))
        self._obs = aligned_zeros((B, self.sensors.n_readings))
        self._sensing = (
            m.member_body, m.member_offset, self._tx, self._ty, self._t_lo, self._t_hi,
            self._phys, self._voxel_sensors, self._ray_dirs, self._vel_hist, self._touch_hist,
            self._table, self._corners, self._voxel_centre, self._centre,
            *physics.sense_work(nm, B),
        )  # fmt: skip
        self.t = 0.0
        self.steps = 0
        self._sense()
        return self.observations()

    def step(self, actuation: np.ndarray) -> np.ndarray:
        """Advance every robot by one control step under ``actuation[B, n_voxels]``; sense."""
        self.advance(actuation)
        return self.sense()

    def advance(self, actuation: np.ndarray) -> None:
        """The physics half of :meth:`step` (separate so that benchmarks can time it)."""
        act = np.asarray(actuation, dtype=np.float64)
        if not (act.flags.c_contiguous and act.flags.writeable):
            # one kernel signature (C-contiguous, writeable): a read-only or strided view would
            # compile the kernel again (tens of seconds) on a path `vsr warmup` did not take
            act = np.array(act, order="C")
        if act.shape != (self.n_robots, self.model.n_voxels):
            raise VsrInputError(
                f"actuation of shape {act.shape}: allowed is "
                f"({self.n_robots}, {self.model.n_voxels}) (robots, voxels)"
            )
        bad = physics.advance(self.state, self.seg, self.touched, act, *self._model)
        _refuse_actuation(act, bad)
        self._actuation = act
        self.t += CONTROL_DT_S
        self.steps += 1

    def sense(self) -> np.ndarray:
        """The sensing half of :meth:`step`: read the sensors, return the readings."""
        self._sense()
        return self.observations()

    def _sense(self) -> None:
        physics.sense(
            self.state, self.seg, self.touched, self._sensing, self.steps, self._obs_index,
            self._obs,
        )  # fmt: skip

    # ----------------------------------------------------------------- compiled episode loops
    @property
    def noiseless(self) -> bool:
        """Whether readings are the sensors' values (no noise drawn in Python), so that a
        compiled loop (which draws no noise) may step this world."""
        return self.options.sensor_noise_sigma == 0.0

    def kernel_arguments(self) -> tuple:
        """What a compiled loop steps, as ``physics.advance`` and ``physics.sense``
        take it: ``(state, seg, touched, model, sensing, obs_index, obs)``, every array the
        world's own (updated in place); ``obs`` holds the last readings."""
        return (self.state, self.seg, self.touched, self._model, self._sensing, self._obs_index,
                self._obs)  # fmt: skip

    def kernel_stepped(self, steps: int, actuation: np.ndarray, bad: int = -1) -> None:
        """Account for a compiled loop that has stepped the world to control step ``steps``,
        the last step under ``actuation`` (t is the same float :meth:`advance` accumulates);
        ``bad`` >= 0, the kernel's flat index of a non-finite actuation value, is refused as
        :meth:`advance` refuses it."""
        self.steps = int(steps)
        self.t = control_time(self.steps)
        self._actuation = np.array(actuation, dtype=np.float64)
        _refuse_actuation(actuation, bad)

    def observations(self) -> np.ndarray:
        """Sensor readings ``[B, n_readings]`` in the centralized input-vector order."""
        obs = self._obs.copy()
        sigma = self.options.sensor_noise_sigma
        if sigma > 0.0:
            obs = obs + self._noise.normal(0.0, sigma, size=obs.shape)
        return obs

    @property
    def actuation(self) -> np.ndarray:
        """The actuation ``[B, n_voxels]`` that acted during the last step (clipped to [-1, 1])."""
        return np.clip(self._actuation, -1.0, 1.0)

    @property
    def centre(self) -> np.ndarray:
        """Robot centres ``[B, 2]`` (mean of the voxel centres)."""
        return self._centre.T

    @property
    def voxel_centre(self) -> np.ndarray:
        """Voxel centres ``[B, n_voxels, 2]`` (mean of each voxel's corner-mass centres)."""
        return self._voxel_centre.transpose(2, 1, 0)

    @property
    def corners(self) -> np.ndarray:
        """Outer corners ``[B, n_voxels, 4 (BL, BR, TR, TL), 2]`` of every voxel."""
        nv = self.model.n_voxels
        return self._corners.reshape(2, nv, 4, self.n_robots).transpose(3, 1, 2, 0)

    def area_ratios(self) -> np.ndarray:
        """Current area / rest area per voxel ``[B, n_voxels]`` (from the outer corners)."""
        c = self.corners
        x, y = c[..., 0], c[..., 1]
        area2 = (x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y).sum(axis=-1)
        return 0.5 * area2 / self.model.params.side_m**2

    def member_positions(self) -> np.ndarray:
        """World positions of the corner masses ``[B, n_members, 2]``."""
        m = self.model
        st = self.state[:, m.member_body]  # [field, member, robot]
        ox = m.member_offset[:, 0, None]
        oy = m.member_offset[:, 1, None]
        x = st[physics.S_PX] + st[physics.S_COS] * ox - st[physics.S_SIN] * oy
        y = st[physics.S_PY] + st[physics.S_SIN] * ox + st[physics.S_COS] * oy
        return np.stack([x.T, y.T], axis=-1)

    def penetration_depth(self) -> np.ndarray:
        """How deep each corner mass's disc is sunk into the terrain ``[B, n_members]`` (>= 0).

        A diagnostic (tests, validation): the true distance to the polyline, not a vertical one.
        """
        m = self.model
        gaps = physics.member_gaps(
            self.state, self.seg, m.member_body, m.member_offset,
            self._tx, self._ty, self._t_lo, self._t_hi, m.params.mass_side_m / 2.0,
        )  # fmt: skip
        return np.maximum(-gaps, 0.0).T

    def voxel_touch(self) -> np.ndarray:
        """1 where any corner mass of the voxel touched the terrain during the last step."""
        touched = self.touched.T.reshape(self.n_robots, self.model.n_voxels, 4)
        return touched.max(axis=2)
