"""``agents.envs.normalization`` (floored observation scales) and ``agents.envs.tasks`` (the mixed task)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import pa10_gym  # noqa: F401
from agents.envs.normalization import FlooredVecNormalize, effective_statistics, floored_moments, std_floor_for
from agents.envs.tasks import MixedTask, training_task
from agents.models.normalizer import ObservationNormalizer
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError


def _venv(env_id: str = "PA10AvoidRandom-v1", n: int = 2) -> DummyVecEnv:
    venv = DummyVecEnv([lambda: gym.make(env_id) for _ in range(n)])
    venv.seed(3)
    return venv


def _fit(norm, steps: int) -> None:
    norm.reset()
    zero = np.zeros((norm.num_envs, 7), dtype=np.float32)
    for _ in range(steps):
        norm.step(zero)


def test_constant_inputs_do_not_saturate_after_static_training():
    """Obstacle velocities are 0 on the static task: VecNormalize clips a real velocity, the floor does not."""
    layout = gym.make("PA10AvoidRandom-v1").unwrapped.layout
    plain = VecNormalize(_venv(), norm_reward=False, clip_obs=10.0)
    floored = FlooredVecNormalize(_venv(), std_floor=0.01, norm_reward=False, clip_obs=10.0)
    _fit(plain, 200)
    _fit(floored, 200)
    moving = gym.make("PA10AvoidMoving-v1")
    obs, _ = moving.reset(seed=5)
    positions = layout.decode(np.arange(obs.size, dtype=float)).obstacle_velocity.astype(int).ravel()
    index = positions[np.abs(obs[positions]) > 1e-3]
    assert index.size
    assert np.abs(obs[index]).max() <= 0.2 + 1e-6  # the moving task's top speed
    assert np.abs(plain.normalize_obs(obs[None])[0, index]).max() == pytest.approx(10.0)
    floor = std_floor_for(moving.observation_space, min_std=0.01)[index]
    np.testing.assert_allclose(floor, 0.04)  # 1 % of the velocity bounds' range, +-2 m/s
    expected = (obs[index] - floored.obs_rms.mean[index]) / floor
    np.testing.assert_allclose(floored.normalize_obs(obs[None])[0, index], expected, rtol=1e-5)
    assert np.abs(expected).max() < 10.0


def test_varying_inputs_are_normalised_as_by_vecnormalize():
    """Where the running std exceeds the floor the two normalisations agree."""
    plain = VecNormalize(_venv(), norm_reward=False)
    floored = FlooredVecNormalize(_venv(), std_floor=1e-12, norm_reward=False)
    _fit(plain, 50)
    _fit(floored, 50)
    obs = np.random.default_rng(0).normal(size=(3, plain.observation_space.shape[0]))
    floor = std_floor_for(plain.observation_space, min_std=1e-12)
    above = np.sqrt(plain.obs_rms.var + plain.epsilon) > floor
    assert above.sum() >= 10 and not above.all()  # the floor binds on the inputs that stayed constant
    np.testing.assert_allclose(
        floored.normalize_obs(obs)[:, above], plain.normalize_obs(obs)[:, above], rtol=1e-5, atol=1e-6
    )
    assert np.all(np.abs(floored.normalize_obs(obs)[:, ~above]) <= np.abs(plain.normalize_obs(obs)[:, ~above]) + 1e-6)


def test_statistics_reproduce_the_wrapper_and_unnormalise_inverts():
    floored = FlooredVecNormalize(_venv(), std_floor=0.05, kind="bounds", norm_reward=False, clip_obs=1e9)
    _fit(floored, 30)
    obs = np.random.default_rng(1).normal(size=(4, floored.observation_space.shape[0])).astype(np.float32)
    mean, var = effective_statistics(
        floored.obs_rms.mean, floored.obs_rms.var, floored.observation_space, 0.05, "bounds", floored.epsilon
    )
    frozen = ObservationNormalizer(mean, var, 1.0, clip=1e9, epsilon=floored.epsilon)
    np.testing.assert_allclose(frozen(obs), floored.normalize_obs(obs), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(floored.unnormalize_obs(floored.normalize_obs(obs)), obs, rtol=1e-5, atol=1e-5)


def test_bounds_kind_uses_fixed_scales_where_bounds_are_finite():
    space = gym.make("PA10AvoidRandom-v1").observation_space
    floored = FlooredVecNormalize(_venv(), kind="bounds", norm_reward=False)
    _fit(floored, 20)
    assert np.all(np.isfinite(space.low) & np.isfinite(space.high))  # the v1 scene box bounds every entry
    mean, var = floored.effective()
    np.testing.assert_allclose(mean, (space.low + space.high) / 2)
    np.testing.assert_allclose(np.sqrt(var + floored.epsilon), (space.high - space.low) / 2, rtol=1e-6)
    assert np.all(floored.normalize_obs(space.high[None].astype(np.float64))[0] == pytest.approx(1.0))


def test_bounds_kind_keeps_running_statistics_where_bounds_are_infinite():
    space = gym.spaces.Box(np.array([-1.0, -np.inf], np.float32), np.array([3.0, np.inf], np.float32))
    mean, var = effective_statistics(np.array([0.5, 7.0]), np.array([4.0, 9.0]), space, 0.01, "bounds", 0.0)
    np.testing.assert_allclose(mean, [1.0, 7.0])
    np.testing.assert_allclose(var, [4.0, 9.0])
    _, floored = effective_statistics(np.zeros(2), np.zeros(2), space, 0.01, "floor", 0.0)
    np.testing.assert_allclose(floored, [0.04**2, 0.01**2])  # 1 % of the finite range, else std_floor


def test_floored_moments():
    data = np.array([[1.0, 5.0], [3.0, 5.0]])
    mean, var = floored_moments(data, std_floor=0.1, epsilon=0.0)
    np.testing.assert_allclose(mean, [2.0, 5.0])
    np.testing.assert_allclose(var, [1.0, 0.01])


def test_std_floor_for_space():
    space = gym.spaces.Box(np.array([-1.0, -np.inf], np.float32), np.array([3.0, np.inf], np.float32))
    np.testing.assert_allclose(std_floor_for(space, min_std=0.01, bound_fraction=0.1), [0.4, 0.01])
    with pytest.raises(ConfigurationError, match="min_std"):
        std_floor_for(space, min_std=0.0)
    with pytest.raises(ConfigurationError, match="std_floor"):
        FlooredVecNormalize(_venv(), std_floor=-1.0)
    with pytest.raises(ConfigurationError, match="kind"):
        FlooredVecNormalize(_venv(), kind="box")


def _moves(scenario) -> bool:
    obstacles = scenario.obstacles
    return bool(np.any(obstacles.velocities != 0) or np.any(obstacles.amplitudes != 0))


def test_mixed_task_draws_both_kinds_reproducibly():
    task = MixedTask(moving_fraction=0.5)
    rng = np.random.default_rng(0)
    moving = [bool(_moves(task.sample(rng))) for _ in range(40)]
    assert 8 < sum(moving) < 32
    again = np.random.default_rng(0)
    assert moving == [bool(_moves(task.sample(again))) for _ in range(40)]
    assert not any(_moves(MixedTask(moving_fraction=0.0).sample(rng)) for _ in range(5))


def test_mixed_task_in_the_env_and_the_vector_env():
    env = gym.make("PA10AvoidRandom-v1", task=MixedTask(moving_fraction=1.0))
    layout = env.unwrapped.layout
    obs, _ = env.reset(seed=2)
    assert np.abs(layout.decode(obs).obstacle_velocity).max() > 0
    venv = gym.make_vec("PA10AvoidRandom-v1", num_envs=2, vectorization_mode="vector_entry_point", task=MixedTask())
    obs, _ = venv.reset(seed=2)
    action, _ = make_policy("zero", venv).predict(obs)
    assert venv.step(action)[0].shape == obs.shape
    assert training_task("env") is None
    with pytest.raises(ConfigurationError, match="training_task"):
        training_task("both")
    with pytest.raises(ConfigurationError, match="moving_fraction"):
        MixedTask(moving_fraction=1.5)
