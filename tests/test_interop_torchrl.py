"""torchrl: ``check_env_specs`` on the native vector env and on torchrl's own ``GymEnv`` of the ids."""

from __future__ import annotations

import gymnasium as gym
import pytest
from gymnasium.vector import AutoresetMode

import pa10_gym  # noqa: F401  (registers the ids)

torchrl_gym = pytest.importorskip(
    "torchrl.envs.libs.gym", reason="torchrl is not installed (pip install -e '.[interop]')"
)
from torchrl.envs.utils import check_env_specs  # noqa: E402


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_gym_wrapper_of_the_native_vector_env_passes_check_env_specs(mode):
    vec = gym.make_vec(
        "PA10AvoidRandom-v1",
        num_envs=4,
        vectorization_mode="vector_entry_point",
        max_episode_steps=5,
        autoreset_mode=mode,
    )
    env = torchrl_gym.GymWrapper(vec)
    assert tuple(env.batch_size) == (4,)
    check_env_specs(env, seed=0)
    rollout = env.rollout(12, break_when_any_done=False)  # crosses two episode ends per env
    assert tuple(rollout.batch_size) == (4, 12)
    assert rollout["next", "done"].sum().item() == 4 * 2
    env.close()


def test_gym_env_with_num_envs_passes_check_env_specs():
    env = torchrl_gym.GymEnv("pa10_gym:PA10Avoid-v1", num_envs=4)
    try:
        assert tuple(env.batch_size) == (4,)
        check_env_specs(env, seed=0)
    finally:
        env.close()
