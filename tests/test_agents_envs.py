"""``agents.envs``: training seeds and the batched residual VecEnv against the per-env wrapper."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401
from agents.config import TEST_SEED, VALIDATION_SEED, TrainConfig
from agents.envs.training_env import TrainingSeeds, TrainingSeedsVector, VecResidualAction, make_training_env
from pa10_gym.errors import ConfigurationError
from pa10_gym.robot import PA10_7C
from pa10_gym.wrappers import ResidualAction, ResidualActionWrapper, ResidualConfig

LAYOUT = gym.make("PA10Avoid-v1").unwrapped.layout


class BatchedTracker:
    """A batched, stateful test controller: resolved-rate tracking plus a per-env, per-episode wobble."""

    def __init__(self) -> None:
        self.steps: np.ndarray | None = None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        start = np.ones(len(obs), bool) if episode_start is None else np.asarray(episode_start, bool).reshape(-1)
        if self.steps is None or len(self.steps) != len(obs):
            self.steps = np.zeros(len(obs))
        self.steps[start] = 0
        fields = LAYOUT.decode(obs)
        jac = PA10_7C.end_effector_jacobian(PA10_7C.forward(fields.q))
        velocity = fields.target_velocity + 5.0 * fields.tracking_error
        q_dot = np.einsum("bij,bj->bi", np.linalg.pinv(jac), velocity)
        wobble = 0.05 * np.sin(0.1 * self.steps[:, None] + np.arange(7))
        self.steps += 1
        action = np.clip(q_dot / PA10_7C.velocity_limits + wobble, -1.0, 1.0).astype(np.float32)
        return (action[0] if single else action), state


def test_training_seeds_follow_the_run_range_and_stay_disjoint_from_held_out_seeds():
    config = TrainConfig(seed=3, n_envs=2, eval_episodes=5)
    assert config.training_seed(0, 0) == 3_000_000 and config.training_seed(1, 2) == 3_000_005
    assert max(config.training_seed(1, 10_000), 3_000_000) < VALIDATION_SEED
    assert all(VALIDATION_SEED <= s < TEST_SEED for s in config.validation_seeds())
    env = TrainingSeeds(gym.make("PA10AvoidRandom-v1"), config, env_index=1)
    first, _ = env.reset()
    second, _ = env.reset()
    reference = gym.make("PA10AvoidRandom-v1")
    np.testing.assert_array_equal(first, reference.reset(seed=3_000_001)[0])
    np.testing.assert_array_equal(second, reference.reset(seed=3_000_003)[0])
    explicit, _ = env.reset(seed=7)
    np.testing.assert_array_equal(explicit, reference.reset(seed=7)[0])


def test_batched_residual_vec_env_matches_the_per_env_wrapper():
    from stable_baselines3.common.vec_env import DummyVecEnv

    def plain(seed):
        return lambda: gym.make("PA10AvoidMoving-v1", max_episode_steps=6)

    def wrapped(seed):
        return lambda: ResidualActionWrapper(
            gym.make("PA10AvoidMoving-v1", max_episode_steps=6), BatchedTracker(), 0.3, True
        )

    plain_envs = DummyVecEnv([plain(i) for i in range(3)])
    rule = ResidualAction(ResidualConfig(0.3, True), plain_envs.action_space)
    batched = VecResidualAction(plain_envs, BatchedTracker(), rule)
    reference = DummyVecEnv([wrapped(i) for i in range(3)])
    for venv in (batched, reference):
        venv.seed(5)
    obs_a, obs_b = batched.reset(), reference.reset()
    np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(14):
        residual = rng.uniform(-1, 1, (3, 7)).astype(np.float32)
        obs_a, rew_a, done_a, info_a = batched.step(residual)
        obs_b, rew_b, done_b, info_b = reference.step(residual)
        np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
        np.testing.assert_allclose(rew_a, rew_b, rtol=1e-6)
        np.testing.assert_array_equal(done_a, done_b)
        for a, b in zip(info_a, info_b, strict=True):
            np.testing.assert_allclose(a["applied_action"], b["applied_action"], atol=1e-6)
        finished += int(done_a.sum())
    assert finished == 6  # two autoresets per env, each resetting the base policy's per-env state


def test_residual_training_env_has_the_extended_observation():
    config = TrainConfig(mode="residual", base_policy="zero", n_envs=2)
    venv = make_training_env(config)
    obs = venv.reset()
    assert obs.shape == (2, LAYOUT.size + 7)
    np.testing.assert_array_equal(obs[:, -7:], 0.0)
    with pytest.raises(ConfigurationError, match=r"base_policy must be one of \('dann', .*\), got 'telepathy'"):
        TrainConfig(mode="residual", base_policy="telepathy", n_envs=1)


def _first_observation(env_id: str, seed: int) -> np.ndarray:
    return gym.make(env_id).reset(seed=seed)[0]


@pytest.mark.parametrize("mode", ["scratch", "residual"])
def test_native_training_env_gives_every_episode_of_every_env_its_training_seed(mode):
    """Episode k of env i starts from training_seed(i, k), the first one (after SB3's seed call) included."""
    from stable_baselines3.common.vec_env import VecMonitor

    config = TrainConfig(seed=3, n_envs=3, mode=mode, base_policy="zero")
    venv = make_training_env(config, max_episode_steps=4)
    assert isinstance(venv.venv if mode == "residual" else venv, VecMonitor)
    venv.seed(config.seed)  # as SB3 does when it builds a model: must not replace the training seeds
    obs = venv.reset()
    width = LAYOUT.size
    expected = [[config.training_seed(i, 0)] for i in range(3)]
    started = [[obs[i, :width]] for i in range(3)]
    rng = np.random.default_rng(1)
    for step in range(13):
        if step == 6:
            venv.seed(config.seed)  # as SB3 does when it loads a model onto running envs: no effect before a reset
        obs, _, dones, infos = venv.step(rng.uniform(-1, 1, (3, 7)).astype(np.float32))
        for i in np.flatnonzero(dones):
            expected[i].append(config.training_seed(int(i), len(expected[i])))
            started[i].append(obs[i, :width])
            assert infos[i]["episode"]["l"] == 4 and "cost" in infos[i]
    for i in range(3):
        assert len(started[i]) == 4  # 13 steps of 4-step episodes: three resets after the first
        for seed, first in zip(expected[i], started[i], strict=True):
            np.testing.assert_allclose(first, _first_observation(config.env_id, seed), rtol=0, atol=1e-6)
    assert all(s < 4_000_000 for seeds in expected for s in seeds)  # inside run 3's training range
    assert len({s for seeds in expected for s in seeds}) == 12  # no scenario twice


def test_vector_training_seeds_count_masked_resets_per_env():
    config = TrainConfig(seed=2, n_envs=3)
    vector = TrainingSeedsVector(
        gym.make_vec(config.env_id, num_envs=3, vectorization_mode="vector_entry_point"), config
    )
    vector.reset()
    obs, _ = vector.reset(options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(vector.episodes, [1, 2, 1])
    np.testing.assert_allclose(obs[1], _first_observation(config.env_id, config.training_seed(1, 1)), atol=1e-6)
    obs, _ = vector.reset(options={"reset_mask": np.array([True, False, True])})
    np.testing.assert_allclose(obs[0], _first_observation(config.env_id, config.training_seed(0, 1)), atol=1e-6)
    np.testing.assert_allclose(obs[2], _first_observation(config.env_id, config.training_seed(2, 1)), atol=1e-6)
    explicit, _ = vector.reset(seed=[7, None, None], options={"reset_mask": np.array([True, False, False])})
    np.testing.assert_allclose(explicit[0], _first_observation(config.env_id, 7), atol=1e-6)
    np.testing.assert_array_equal(vector.episodes, [2, 2, 2])  # an explicit seed counts no episode
    vector.restart()
    np.testing.assert_array_equal(vector.episodes, [0, 0, 0])
    with pytest.raises(ConfigurationError, match=r"env.num_envs must be config.n_envs = 3, got 2"):
        TrainingSeedsVector(gym.make_vec(config.env_id, num_envs=2, vectorization_mode="vector_entry_point"), config)
