"""PA10AvoidVectorEnv: equivalence with single envs, autoreset, seeding, infos, rendering."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import pa10_gym
from pa10_gym.errors import ConfigurationError
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION
from pa10_gym.simulation import INFO_KEYS
from pa10_gym.vector_env import PA10AvoidVectorEnv


def _single_reference(env_id, n, seed, actions, **kwargs):
    """``n`` single envs under TimeLimit, driven with next-step autoreset by hand."""
    envs = [gym.make(env_id, **kwargs) for _ in range(n)]
    first = [env.reset(seed=seed + i) for i, env in enumerate(envs)]
    done = np.zeros(n, bool)
    steps = []
    for a in actions:
        rows = []
        for i, env in enumerate(envs):
            if done[i]:
                obs, info = env.reset()
                rows.append((obs, 0.0, False, False, info))
            else:
                rows.append(env.step(a[i]))
        done = np.array([r[2] or r[3] for r in rows])
        steps.append(rows)
    return first, steps


def _compare_info(vector_info, single_infos, atol=1e-12):
    for key in INFO_KEYS:
        expected = np.array([info[key] for info in single_infos])
        np.testing.assert_allclose(vector_info[key], expected, rtol=0, atol=atol, err_msg=key)
        assert vector_info[f"_{key}"].all()
    assert set(vector_info) == {*INFO_KEYS, *(f"_{key}" for key in INFO_KEYS)}  # flat, as the single env


@pytest.mark.parametrize("env_id", pa10_gym.ENV_IDS)
def test_vector_env_equals_single_envs_across_episodes_and_resets(env_id):
    n, steps = 4, 130
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1.2, 1.2, size=(steps, n, 7)).astype(np.float32)
    # Short episodes (and collisions on the moving task) exercise the autoreset path.
    first, reference = _single_reference(env_id, n, 100, actions, max_episode_steps=50)
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=50)
    obs, infos = vec.reset(seed=100)
    np.testing.assert_allclose(obs, np.stack([f[0] for f in first]), rtol=0, atol=1e-12)
    _compare_info(infos, [f[1] for f in first])
    resets = 0
    for a, rows in zip(actions, reference, strict=True):
        obs, rewards, terminated, truncated, infos = vec.step(a)
        np.testing.assert_allclose(obs, np.stack([r[0] for r in rows]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(rewards, [r[1] for r in rows], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(terminated, [r[2] for r in rows])
        np.testing.assert_array_equal(truncated, [r[3] for r in rows])
        _compare_info(infos, [r[4] for r in rows])
        resets += int(np.sum(terminated | truncated))
    assert resets >= 2 * n  # several episodes per env were compared


def test_registration_provides_the_vector_entry_point_with_its_metadata():
    vec = gym.make_vec("PA10Avoid-v1", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(vec.unwrapped, PA10AvoidVectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vec.unwrapped.max_episode_steps == 1000
    assert vec.observation_space.shape == (3, 107) and vec.action_space.shape == (3, 7)
    obs, _ = vec.reset(seed=0)
    assert vec.observation_space.contains(obs)


def test_per_env_seeding_lists_and_reseeding():
    vec = PA10AvoidVectorEnv(3, "random")
    a, _ = vec.reset(seed=[5, 6, 7])
    b, _ = vec.reset(seed=5)  # 5, 6, 7 again
    np.testing.assert_array_equal(a, b)
    c, _ = vec.reset()  # generators continue: new scenarios
    assert not np.array_equal(a, c)
    with pytest.raises(ConfigurationError, match="a list of 3 seeds, got 2"):
        vec.reset(seed=[1, 2])


def test_partial_reset_with_a_mask_resets_only_those_envs():
    vec = PA10AvoidVectorEnv(3, "random")
    vec.reset(seed=0)
    for _ in range(5):
        obs, *_ = vec.step(np.full((3, 7), 0.3, np.float32))
    fresh, _ = vec.reset(options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(fresh[[0, 2]], obs[[0, 2]])
    assert vec.layout.decode(fresh[1]).phase == 0.0


def test_reset_options_apply_to_every_env():
    vec = PA10AvoidVectorEnv(2, "paper")
    q0 = PAPER_INITIAL_CONFIGURATION + 0.05
    _obs, infos = vec.reset(seed=0, options={"initial_configuration": q0})
    np.testing.assert_array_equal(infos["q"], np.stack([q0, q0]))
    np.testing.assert_allclose(infos["ee_position"], np.stack([PA10_7C.end_effector_position(q0)] * 2))


def test_bad_actions_and_arguments_are_rejected_clearly():
    vec = PA10AvoidVectorEnv(2)
    with pytest.raises(gym.error.ResetNeeded):
        vec.step(np.zeros((2, 7), np.float32))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(2, 7\), got \(7,\)"):
        vec.step(np.zeros(7, np.float32))
    with pytest.raises(ValueError, match="action must be finite"):
        vec.step(np.full((2, 7), np.nan, np.float32))
    with pytest.raises(ConfigurationError, match=r"num_envs must be an integer in \[1, 262144\]"):
        PA10AvoidVectorEnv(0)
    with pytest.raises(ConfigurationError, match=r"dt must lie in \[1e-05, 0.5\] s, got -1.0"):
        PA10AvoidVectorEnv(2, dt=-1.0)


def test_render_draws_the_chosen_env():
    vec = PA10AvoidVectorEnv(
        3, "random", render_mode="rgb_array", render_env_index=2, render_width=200, render_height=160
    )
    vec.reset(seed=0)
    vec.step(np.zeros((3, 7), np.float32))
    frame = vec.render()
    assert frame.shape == (160, 200, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20
    vec.close()
