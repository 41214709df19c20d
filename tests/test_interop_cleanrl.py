"""CleanRL's continuous-action environment setup (ppo_continuous_action.py) on the pa10-gym ids.

The env stack and the episode-statistics reading below are those of CleanRL's script under
Gymnasium 1.x, with the changes the README lists (``import pa10_gym``; ``TransformObservation``
given its observation space); the returns it reports must be the episodes' undiscounted returns.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import pa10_gym  # noqa: F401  (the one import CleanRL's script needs)

HORIZON = 12


def make_env(env_id, gamma):
    def thunk():
        env = gym.make(env_id, max_episode_steps=HORIZON)
        env = gym.wrappers.FlattenObservation(env)
        env = gym.wrappers.RecordEpisodeStatistics(env)
        env = gym.wrappers.ClipAction(env)
        env = gym.wrappers.NormalizeObservation(env)
        env = gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -10, 10), env.observation_space)
        env = gym.wrappers.NormalizeReward(env, gamma=gamma)
        env = gym.wrappers.TransformReward(env, lambda reward: np.clip(reward, -10, 10))
        return env

    return thunk


def test_cleanrl_env_setup_reports_the_episodic_returns():
    n = 2
    envs = gym.vector.SyncVectorEnv(
        [make_env("PA10AvoidRandom-v1", 0.99) for _ in range(n)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
    )
    raw = [gym.make("PA10AvoidRandom-v1", max_episode_steps=HORIZON) for _ in range(n)]
    envs.reset(seed=5)
    for i, env in enumerate(raw):
        env.reset(seed=5 + i)
    rng = np.random.default_rng(0)
    returns, reported = np.zeros(n), []
    for _ in range(2 * HORIZON):
        actions = rng.uniform(-1.5, 1.5, size=(n, 7)).astype(np.float32)
        *_, infos = envs.step(actions)
        for i, env in enumerate(raw):  # the same episodes without wrappers (actions clipped as ClipAction does)
            _, reward, term, trunc, _ = env.step(np.clip(actions[i], -1, 1))
            returns[i] += reward
            if term or trunc:
                env.reset()
        if "final_info" in infos:  # CleanRL's reading of the episode statistics
            episodes_over = np.nonzero(infos["final_info"]["_episode"])[0]
            for i in episodes_over:
                reported.append((infos["final_info"]["episode"]["r"][i], infos["final_info"]["episode"]["l"][i]))
                np.testing.assert_allclose(reported[-1][0], returns[i], rtol=1e-6)
                returns[i] = 0.0
    assert len(reported) == 2 * n and all(length == HORIZON for _, length in reported)
