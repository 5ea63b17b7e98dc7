"""Gymnasium environments over the batched world: locomotion of a voxel-based soft robot.

``VsrLocomotion-v0`` is the paper's task as RL and ES libraries expect it: the observation is a
robot's sensor readings (the centralized controller's input vector), the action its actuation
(one value per voxel in [-1, 1], acting during the next 1/60 s step), the reward the distance
its centre moved along x in that step (so an episode's return / t_f is v_x), and the episode
ends at t_f (``truncated``: a time limit, Gymnasium's convention; nothing terminates earlier).

:class:`VsrLocomotionVectorEnv` is the native form: ``num_envs`` robots in one
:class:`~vsr_sim_pkg.world.BatchWorld`, stepped by one kernel call (what makes population-based
methods fast), each on its own terrain. :class:`VsrLocomotionEnv` is the single-robot form.
Importing this module registers both under the id::

    import gymnasium as gym
    import vsr_sim_pkg.envs  # noqa: F401  (or: gym.make("vsr_sim_pkg.envs:VsrLocomotion-v0"))
    env = gym.make("VsrLocomotion-v0", terrain="hilly-1-10-rnd", duration=30.0)
    envs = gym.make_vec("VsrLocomotion-v0", num_envs=48, vectorization_mode="vector_entry_point")

Determinism: ``reset(seed=S)`` fixes the random terrains (one per robot, drawn from S); the
physics is deterministic, so the same seed and actions give the same floats.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain, is_random_terrain
from vsr_sim_pkg.world import CONTROL_DT_S, BatchWorld, SimOptions

ENV_ID = "VsrLocomotion-v0"
__all__ = ["ENV_ID", "VsrLocomotionEnv", "VsrLocomotionVectorEnv"]


class VsrLocomotionVectorEnv(VectorEnv):
    """``num_envs`` robots of one morphology walking, each on its own terrain, in lockstep.

    Every robot's episode lasts ``duration`` s, so all of them end on the same step; the next
    ``step`` then starts new episodes for all of them (``autoreset_mode`` next-step, whose
    first observation is returned with zero reward).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": [],
    }

    def __init__(
        self,
        num_envs: int = 1,
        *,
        morphology: str = "biped-4x3",
        sensors: str = "spined-touch-sighted",
        terrain: str = "flat",
        duration: float = 60.0,
        options: SimOptions | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise VsrInputError(f"bad num_envs {num_envs!r}: allowed is an integer >= 1")
        if not (isinstance(duration, int | float) and np.isfinite(duration) and duration > 0):
            raise VsrInputError(f"bad duration {duration!r}: allowed is a finite number > 0 s")
        self.num_envs = num_envs
        self.morphology = parse_morphology(morphology)
        self.sensors = parse_sensor_config(sensors, self.morphology)
        self.terrain = terrain
        self._random_terrain = is_random_terrain(terrain)  # validates the name too
        self.duration = float(duration)
        self.options = options or SimOptions()
        self.max_steps = int(np.ceil(self.duration / CONTROL_DT_S - 1e-9))
        self.world = self._build_world(np.random.default_rng(0))
        n_obs = self.world.observations().shape[1]
        n_act = self.world.model.n_voxels
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float64)
        self.single_action_space = spaces.Box(-1.0, 1.0, (n_act,), np.float64)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._needs_reset = True

    def _build_world(self, rng: np.random.Generator) -> BatchWorld:
        seeds = rng.integers(0, 2**31, size=self.num_envs)
        terrains = [
            build_terrain(self.terrain, seed=int(s) if self._random_terrain else None)
            for s in seeds
        ]
        return BatchWorld(self.morphology, self.sensors, terrains, self.options)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """New episodes for every robot (new random terrains when the terrain is ``…-rnd``)."""
        super().reset(seed=seed)
        if self._random_terrain:
            self.world = self._build_world(self.np_random)
        obs = self.world.reset()
        self._needs_reset = False
        return obs, self._terrain_info()

    def _terrain_info(self) -> dict[str, Any]:
        """Each robot's terrain name, in the vector-info form (values + ``_``-mask)."""
        names = np.array([t.name for t in self.world.terrains], dtype=object)
        return {"terrain": names, "_terrain": np.ones(self.num_envs, dtype=np.bool_)}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One 1/60 s step of every robot under ``actions [num_envs, n_voxels]``."""
        if self._needs_reset:  # next-step autoreset: the step after the last one starts anew
            obs, info = self.reset()
            zeros = np.zeros(self.num_envs)
            false = np.zeros(self.num_envs, dtype=np.bool_)
            return obs, zeros, false, false, info
        actions = np.ascontiguousarray(actions, dtype=np.float64).reshape(self.num_envs, -1)
        x0 = self.world.centre[:, 0].copy()
        obs = self.world.step(actions)
        reward = self.world.centre[:, 0] - x0
        truncated = np.full(self.num_envs, self.world.steps >= self.max_steps)
        self._needs_reset = bool(truncated[0])
        terminated = np.zeros(self.num_envs, dtype=np.bool_)
        return obs, reward, terminated, truncated, {}


class VsrLocomotionEnv(gym.Env):
    """One robot walking: the single-environment form of :class:`VsrLocomotionVectorEnv`."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, **kwargs: Any) -> None:
        self._vec = VsrLocomotionVectorEnv(1, **kwargs)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space

    @property
    def world(self) -> BatchWorld:
        """The one-robot world (for inspection: centre, corners, time)."""
        return self._vec.world

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self._vec.reset(seed=int(self.np_random.integers(2**31)))
        return obs[0], {"terrain": str(info["terrain"][0])}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._vec._needs_reset:
            raise gym.error.ResetNeeded("the episode has ended: call reset() first")
        obs, reward, terminated, truncated, _ = self._vec.step(np.asarray(action)[None, :])
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), {}


if ENV_ID not in gym.registry:
    gym.register(
        ENV_ID,
        entry_point=f"{__name__}:VsrLocomotionEnv",
        vector_entry_point=f"{__name__}:VsrLocomotionVectorEnv",
    )
