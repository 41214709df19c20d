"""The batched training envs of agents.parallel.vec: autoreset, seeds, truncation, exact restore."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.parallel.vec import ParallelEnv, ParallelVecEnv, env_task, training_seed
from pa10_gym.errors import ConfigurationError, ShapeError


def _random_actions(seed: int, steps: int, n: int, scale: float = 1.0) -> np.ndarray:
    return (scale * np.random.default_rng(seed).uniform(-1, 1, (steps, n, 7))).astype(np.float32)


def test_shapes_and_same_step_autoreset_with_truncation_apart():
    env = ParallelEnv(
        "PA10AvoidRandom-v1", 3, 2, env_kwargs={"max_episode_steps": 4, "task": env_task("PA10AvoidRandom-v1", (0, 0))}
    )
    obs = env.reset()
    assert obs.shape == (3, 107) and obs.dtype == np.float32
    for t in range(4):
        st = env.step(np.zeros((3, 7), np.float32))
        assert st.observation.shape == (3, 107) and st.reward.shape == (3,)
        if t < 3:
            assert not st.truncated.any() and np.array_equal(st.final_observation, st.observation)
    # the time limit truncates (not a terminal state); the next episode's first observation is returned at once
    assert st.truncated.all() and not st.terminated.any()
    assert not np.array_equal(st.final_observation, st.observation)
    assert env.episodes.tolist() == [2, 2, 2] and env.steps.tolist() == [0, 0, 0]
    # episode k of env i resets with its training seed: the same scenario as a single env with that seed
    single = gym.make("PA10AvoidRandom-v1", task=env_task("PA10AvoidRandom-v1", (0, 0)))
    first, _ = single.reset(seed=training_seed(2, 1, 1, 3))
    np.testing.assert_array_equal(st.observation[1], first)


def test_training_seeds_stay_in_the_run_range():
    assert training_seed(3, 5, 2, 10) == 3_000_025
    with pytest.raises(ConfigurationError, match="training episode index"):
        training_seed(0, 0, 1_000_000, 1)


def test_obstacle_count_gives_scenarios_without_obstacles():
    task = env_task("PA10AvoidMoving-v1", (0, 0))
    assert task.obstacle_count == (0, 0) and task.moving
    env = ParallelEnv("PA10AvoidMoving-v1", 4, 0, env_kwargs={"task": task})
    env.reset()
    assert all(sc.obstacles.count == 0 for sc in env.vector.unwrapped.scenarios)
    with pytest.raises(ConfigurationError, match="random task"):
        env_task("PA10Avoid-v1", (0, 0))


def test_bad_arguments_name_the_parameter():
    with pytest.raises(ConfigurationError, match="n_envs"):
        ParallelEnv("PA10AvoidRandom-v1", 0, 0)
    with pytest.raises(ConfigurationError, match="seed"):
        ParallelEnv("PA10AvoidRandom-v1", 2, 100)
    env = ParallelEnv("PA10AvoidRandom-v1", 2, 0)
    env.reset()
    with pytest.raises(ShapeError, match="actions must have shape"):
        env.step(np.zeros((3, 7), np.float32))


@pytest.mark.parametrize(("base", "staggered"), [(None, True), ("zero", True), ("dann", False)])
def test_restore_replays_every_env_exactly(base, staggered):
    """Envs with staggered episodes (collisions, a short time limit), the residual base's state included.

    The DANN avoids the collisions that random actions cause, so its envs stay in step; its
    internal state (the network's neurons) must still be replayed exactly.
    """
    kwargs = {"env_kwargs": {"max_episode_steps": 120}, "base_policy": base, "residual_scale": 1.0}
    env = ParallelEnv("PA10AvoidMoving-v1", 6, 1, **kwargs)
    env.reset()
    for batch in _random_actions(0, 170, 6):
        st = env.step(batch)
    state = env.state()
    if staggered:
        assert len(set(state["steps"].tolist())) > 1, "the test needs envs at different steps of their episodes"
    assert state["steps"].min() > 0 and state["episodes"].min() >= 2
    after = _random_actions(1, 30, 6)
    expected = [env.step(a) for a in after]

    fresh = ParallelEnv("PA10AvoidMoving-v1", 6, 1, **kwargs)
    np.testing.assert_array_equal(fresh.restore(state), st.observation)
    for a, want in zip(after, expected, strict=True):
        got = fresh.step(a)
        np.testing.assert_array_equal(got.observation, want.observation)
        np.testing.assert_array_equal(got.reward, want.reward)
        np.testing.assert_array_equal(got.terminated, want.terminated)


def test_restore_refuses_a_state_of_other_envs():
    env = ParallelEnv("PA10AvoidRandom-v1", 2, 0)
    env.reset()
    env.step(np.zeros((2, 7), np.float32))
    state = env.state()
    other = ParallelEnv("PA10AvoidRandom-v1", 3, 0)
    with pytest.raises(ConfigurationError, match="shape"):
        other.restore(state)


def test_sb3_vec_env_marks_truncations_for_bootstrapping():
    env = ParallelEnv("PA10AvoidRandom-v1", 2, 0, env_kwargs={"max_episode_steps": 3})
    venv = ParallelVecEnv(env)
    venv.reset()
    for t in range(3):
        venv.step_async(np.zeros((2, 7), np.float32))
        _obs, _rewards, dones, infos = venv.step_wait()
        if t < 2:
            assert not dones.any() and infos == [{}, {}]
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (107,)
        assert info["episode"]["l"] == 3
    state = venv.state()
    assert state["lengths"].tolist() == [0, 0]
