"""SB3 on the native vector env: the VecEnv adapter's autoreset and a short PPO training."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.sb3_vec_env import SB3VecEnv


def _vec(n, **kwargs):
    return gym.make_vec("PA10AvoidRandom-v1", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def test_adapter_matches_sb3s_own_dummy_vec_env():
    """Same seeds and actions: the adapter and SB3's DummyVecEnv over single envs agree, resets included."""
    n = 3
    ours = SB3VecEnv(_vec(n, max_episode_steps=20))
    theirs = DummyVecEnv([lambda: gym.make("PA10AvoidRandom-v1", max_episode_steps=20) for _ in range(n)])
    ours.seed(9)
    theirs.seed(9)
    np.testing.assert_allclose(ours.reset(), theirs.reset(), rtol=0, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(45):
        a = rng.uniform(-1, 1, size=(n, 7)).astype(np.float32)
        o1, r1, d1, i1 = ours.step(a)
        o2, r2, d2, i2 = theirs.step(a)
        np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r1, r2, rtol=0, atol=1e-5)  # DummyVecEnv stores float32
        np.testing.assert_array_equal(d1, d2)
        for a_info, b_info, done in zip(i1, i2, d1, strict=True):
            if done:
                np.testing.assert_allclose(a_info["terminal_observation"], b_info["terminal_observation"], atol=1e-12)
                assert a_info["TimeLimit.truncated"] == b_info["TimeLimit.truncated"]


def test_ppo_trains_on_the_batched_env():
    venv = SB3VecEnv(_vec(8))
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=4096)
    assert model.num_timesteps >= 4096
    obs = venv.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (8, 7) and np.all(np.abs(actions) <= 1.0)
