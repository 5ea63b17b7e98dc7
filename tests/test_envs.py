"""The Gymnasium environments: the checker passes, and they are the simulator's own episodes."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from vsr_controller_pkg.open_loop import parse_open_loop  # noqa: E402
from vsr_sim_pkg.envs import ENV_ID, VsrLocomotionEnv, VsrLocomotionVectorEnv  # noqa: E402
from vsr_sim_pkg.episode import run_episode  # noqa: E402
from vsr_sim_pkg.errors import VsrInputError  # noqa: E402
from vsr_sim_pkg.morphology import parse_morphology  # noqa: E402
from vsr_sim_pkg.sensors import parse_sensor_config  # noqa: E402
from vsr_sim_pkg.terrain import build_terrain  # noqa: E402
from vsr_sim_pkg.world import BatchWorld  # noqa: E402


def test_registered_and_the_checker_passes() -> None:
    assert ENV_ID.startswith("Vsr") and ENV_ID in gym.registry
    env = gym.make(ENV_ID, terrain="hilly-1-10-rnd", duration=1.0)
    check_env(env.unwrapped)  # raises on any violation of the Env API
    obs, info = env.reset(seed=5)
    assert env.observation_space.contains(obs)
    assert info["terrain"].startswith("hilly-1-10-")
    envs = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs, VsrLocomotionVectorEnv)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, envs.single_observation_space.shape[0])
    assert envs.single_action_space.shape == (10,)  # the biped's voxels
    assert envs.observation_space.contains(obs)


def _sinusoid_run(duration: float, seed: int) -> tuple[np.ndarray, float]:
    """Robot 0's positions under run_episode and the reference controller."""
    morph = parse_morphology("biped-4x3")
    sensors = parse_sensor_config("spined-touch-sighted", morph)
    world = BatchWorld(morph, sensors, [build_terrain("hilly-1-10-rnd", seed=seed)])
    result = run_episode(world, parse_open_loop("sinusoid:1.0:0.5", morph), duration)
    return result.centre[:, 0, 0], world.terrains[0].name


def test_the_vector_env_is_run_episode_step_for_step() -> None:
    """Same terrain, same actuation schedule -> the same floats as the simulator's episode."""
    controller = parse_open_loop("sinusoid:1.0:0.5", parse_morphology("biped-4x3"))
    env = VsrLocomotionVectorEnv(2, terrain="hilly-1-10-rnd", duration=1.0)
    obs, info = env.reset(seed=11)
    seed = int(info["terrain"][1].rsplit("-", 1)[1])
    xs, name = _sinusoid_run(1.0, seed)
    assert name == info["terrain"][1]
    # run_episode's controller answers the readings at t with the actuation for the next step
    t, returns, x = 0.0, np.zeros(2), [env.world.centre[1, 0]]
    actuation = np.zeros((2, 10))
    done = False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(actuation)
        t = env.world.t
        returns += reward
        x.append(env.world.centre[1, 0])
        actuation = np.array(controller(t, obs))
        assert not terminated.any()
        done = bool(truncated.all())
    assert np.array_equal(np.array(x), xs)  # bit for bit
    assert returns[1] == pytest.approx(xs[-1] - xs[0], abs=1e-12)
    assert env.world.steps == 60
    # next-step autoreset: the step after t_f starts new episodes, with zero reward
    obs, reward, terminated, truncated, info = env.step(actuation)
    assert env.world.t == 0.0 and not reward.any() and not truncated.any()
    assert info["_terrain"].all()


def test_seeded_resets_are_reproducible_and_terrains_differ() -> None:
    env = VsrLocomotionEnv(terrain="hilly-1-10-rnd", duration=0.5)
    a = [env.reset(seed=3)[0]] + [env.step(np.full(10, 0.5))[0] for _ in range(10)]
    b = [env.reset(seed=3)[0]] + [env.step(np.full(10, 0.5))[0] for _ in range(10)]
    assert all(np.array_equal(u, v) for u, v in zip(a, b))
    vec = VsrLocomotionVectorEnv(4, terrain="hilly-1-10-rnd", duration=0.5)
    _, info = vec.reset(seed=3)
    assert len(set(info["terrain"])) == 4
    with pytest.raises(gym.error.ResetNeeded):
        for _ in range(31):
            env.step(np.zeros(10))


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"num_envs": 0}, "num_envs 0"),
        ({"duration": 0.0}, "duration 0.0"),
        ({"terrain": "bumpy"}, "bumpy"),
        ({"morphology": "blob"}, "blob"),
    ],
)
def test_bad_arguments_name_the_value(kwargs: dict, words: str) -> None:
    with pytest.raises(VsrInputError, match=words):
        VsrLocomotionVectorEnv(**kwargs)
