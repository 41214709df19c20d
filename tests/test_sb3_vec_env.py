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


def test_ppo_on_the_batched_env_learns_exactly_what_it_learns_on_sb3s_dummy_vec_env():
    """Same seed, same steps (episodes of 100 steps, so autoresets happen): the same parameters."""
    import torch

    def trained(venv):
        model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, n_epochs=2, seed=0, device="cpu")
        initial = torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach().clone()
        model.learn(total_timesteps=2048)
        return model, initial, torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach()

    ours, initial, learned = trained(SB3VecEnv(_vec(8, max_episode_steps=100)))
    _, _, reference = trained(DummyVecEnv([lambda: gym.make("PA10AvoidRandom-v1", max_episode_steps=100)] * 8))
    assert torch.max(torch.abs(learned - initial)) > 1e-3  # training moved the parameters
    torch.testing.assert_close(learned, reference, rtol=0, atol=1e-6)
    obs = ours.get_env().reset()
    actions, _ = ours.predict(obs, deterministic=True)
    assert actions.shape == (8, 7)
