"""``run_vector_episodes`` gives, env by env, the records ``run_episode`` gives on single envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the envs)
from baselines.policy import make_policy
from pa10_gym.scoring import run_episode, run_vector_episodes
from tests.crash_policy import CrashPolicy

SEEDS = [3, 4, 5, 6]


@pytest.mark.parametrize("policy_of", [CrashPolicy, lambda env: make_policy("dann", env)], ids=["crash", "dann"])
def test_vector_records_equal_single_env_records(policy_of):
    vec = gym.make_vec("PA10AvoidRandom-v2", num_envs=len(SEEDS), vectorization_mode="vector_entry_point")
    batched = run_vector_episodes(vec, policy_of(vec), SEEDS)
    vec.close()
    lengths = set()
    for seed, record in zip(SEEDS, batched, strict=True):
        env = gym.make("PA10AvoidRandom-v2")
        single, _ = run_episode(env, policy_of(env), seed=seed)
        env.close()
        lengths.add(len(single.rewards))
        assert (record.terminated, record.truncated, record.horizon) == (
            single.terminated,
            single.truncated,
            single.horizon,
        )
        ours, theirs = record.arrays(), single.arrays()
        assert sorted(ours) == sorted(theirs)
        for key in ours:
            if key != "compute_time":
                assert ours[key].dtype == theirs[key].dtype, key
                np.testing.assert_allclose(ours[key], theirs[key], rtol=1e-6, atol=1e-9, err_msg=key)
        assert record.compute_time.shape == single.compute_time.shape
    if policy_of is CrashPolicy:
        assert len(lengths) > 1, "the crash policy's episodes should end at different steps"
