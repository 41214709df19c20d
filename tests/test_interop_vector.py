"""The native vector env against Gymnasium's own ``SyncVectorEnv`` in each autoreset mode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import pa10_gym  # noqa: F401  (registers the ids)
from pa10_gym.errors import ConfigurationError

N, HORIZON, STEPS = 3, 40, 100


def _assert_info_matches(ours: dict, ref: dict, where: str = "info") -> None:
    """Every entry Gymnasium marks present is present in ``ours`` with the same value."""
    for key, value in ref.items():
        if key.startswith("_"):
            continue
        mask = ref[f"_{key}"]
        assert key in ours, f"{where}[{key!r}] missing"
        assert ours[f"_{key}"][mask].all(), f"{where}[{key!r}] mask"
        if isinstance(value, dict):
            _assert_info_matches(ours[key], value, f"{where}[{key!r}]")
        elif value.dtype == object:
            for i in np.flatnonzero(mask):
                np.testing.assert_allclose(ours[key][i], value[i], rtol=0, atol=1e-12, err_msg=f"{where}[{key!r}]")
        else:
            np.testing.assert_allclose(ours[key][mask], value[mask], rtol=0, atol=1e-12, err_msg=f"{where}[{key!r}]")
    for key in ("final_obs", "final_info"):  # present, and marking the same envs, exactly when Gymnasium's are
        assert (key in ours) == (key in ref), f"{where}[{key!r}] presence"
        if key in ref:
            np.testing.assert_array_equal(ours[f"_{key}"], ref[f"_{key}"])


def _pair(env_id: str, mode: AutoresetMode):
    ours = gym.make_vec(
        env_id, num_envs=N, vectorization_mode="vector_entry_point", max_episode_steps=HORIZON, autoreset_mode=mode
    )
    ref = SyncVectorEnv([lambda: gym.make(env_id, max_episode_steps=HORIZON) for _ in range(N)], autoreset_mode=mode)
    return ours, ref


@pytest.mark.parametrize("mode", list(AutoresetMode))
@pytest.mark.parametrize("env_id", ["PA10AvoidRandom-v1", "PA10AvoidMoving-v1"])
def test_every_autoreset_mode_matches_sync_vector_env_of_single_envs(env_id, mode):
    ours, ref = _pair(env_id, mode)
    assert ours.autoreset_mode == mode == ours.metadata["autoreset_mode"]
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1.2, 1.2, size=(STEPS, N, 7)).astype(np.float32)
    obs, info = ours.reset(seed=11)
    obs_ref, info_ref = ref.reset(seed=11)
    np.testing.assert_allclose(obs, obs_ref, rtol=0, atol=1e-12)
    _assert_info_matches(info, info_ref)
    ended = 0
    for a in actions:
        step, step_ref = ours.step(a), ref.step(a)
        for got, expected in zip(step[:4], step_ref[:4], strict=True):
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
        _assert_info_matches(step[4], step_ref[4])
        done = step[2] | step[3]
        ended += int(done.sum())
        if mode == AutoresetMode.DISABLED and done.any():
            obs, info = ours.reset(options={"reset_mask": done.copy()})
            obs_ref, info_ref = ref.reset(options={"reset_mask": done.copy()})
            np.testing.assert_allclose(obs[done], obs_ref[done], rtol=0, atol=1e-12)
            _assert_info_matches(info, info_ref)
    assert ended >= 2 * N  # several episode ends per env went through the autoreset path


def _paper_vec(max_episode_steps: int, autoreset_mode: str):
    """Two envs of the native vector env on the paper task, ending after ``max_episode_steps``."""
    return gym.make_vec("PA10Avoid-v1", num_envs=2, vectorization_mode="vector_entry_point",
                        max_episode_steps=max_episode_steps, autoreset_mode=autoreset_mode)  # fmt: skip


def test_same_step_returns_the_next_first_observation_and_keeps_the_last_one_in_the_info():
    vec = _paper_vec(3, "SameStep")
    single = gym.make("PA10Avoid-v1", max_episode_steps=3)
    first, _ = vec.reset(seed=0)
    single.reset(seed=0)
    actions = np.full((2, 7), 0.3, np.float32)
    for _ in range(2):
        _, _, _, truncated, info = vec.step(actions)
        single.step(actions[0])
        assert not truncated.any() and "final_obs" not in info
    obs, _, terminated, truncated, info = vec.step(actions)
    last, _, _, single_truncated, single_info = single.step(actions[0])
    assert truncated.all() and single_truncated and not terminated.any()
    np.testing.assert_allclose(obs, first, rtol=0, atol=1e-12)  # the paper scenario restarts where it began
    assert info["_final_obs"].all() and info["_final_info"].all()
    np.testing.assert_allclose(np.stack(info["final_obs"]), [last, last], rtol=0, atol=1e-12)
    assert not np.allclose(last, first[0])
    np.testing.assert_allclose(info["final_info"]["tracking_error"], single_info["tracking_error"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(info["tracking_error"], 0.0, atol=1e-12)  # the reset info of the new episode


def test_disabled_mode_refuses_to_step_an_ended_episode_until_it_is_reset():
    vec = _paper_vec(2, "Disabled")
    vec.reset(seed=0)
    zero = np.zeros((2, 7), np.float32)
    vec.step(zero)
    _, _, _, truncated, _ = vec.step(zero)
    assert truncated.all()
    with pytest.raises(gym.error.ResetNeeded, match=r"envs \[0, 1\].*reset_mask"):
        vec.step(zero)
    vec.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(gym.error.ResetNeeded, match=r"envs \[1\]"):
        vec.step(zero)
    vec.reset(options={"reset_mask": np.array([False, True])})
    _, _, _, truncated, _ = vec.step(zero)
    assert not truncated.any()


def test_a_bad_autoreset_mode_is_rejected_with_the_accepted_values():
    with pytest.raises(ConfigurationError, match=r"autoreset_mode .*'NextStep', 'SameStep', 'Disabled'.*got 'same'"):
        gym.make_vec("PA10Avoid-v1", num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode="same")
