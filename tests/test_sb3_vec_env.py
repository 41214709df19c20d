"""SB3 on the native vector env: the VecEnv adapter's autoreset, frames, episode infos and a short PPO training."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from agents.envs.sb3_vec_env import SB3VecEnv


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


def test_get_images_gives_one_frame_per_env_and_sb3_tiles_them():
    n = 3
    venv = SB3VecEnv(_vec(n, render_mode="rgb_array", render_width=96, render_height=80))
    venv.seed(4)
    venv.reset()
    venv.step(np.zeros((n, 7), np.float32))
    frames = venv.get_images()
    assert len(frames) == n
    assert all(f.shape == (80, 96, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])  # each env its own scene (random tasks differ)
    np.testing.assert_array_equal(frames[2], venv.vector_env.unwrapped.render_env(2))
    tiled = venv.render()  # what VecVideoRecorder records: SB3's tile_images of all frames
    assert tiled.shape == (2 * 80, 2 * 96, 3)
    np.testing.assert_array_equal(tiled[:80, :96], frames[0])
    venv.close()


def test_get_images_without_rgb_array_render_mode_is_a_clear_error():
    venv = SB3VecEnv(_vec(2))
    venv.reset()
    with pytest.raises(ValueError, match=r"render_mode='rgb_array'.*got render_mode=None"):
        venv.get_images()


def test_vec_video_recorder_records_every_env(tmp_path):
    pytest.importorskip("moviepy", reason="SB3's VecVideoRecorder needs moviepy (not installed)")
    from stable_baselines3.common.vec_env import VecVideoRecorder

    venv = SB3VecEnv(_vec(2, render_mode="rgb_array", render_width=64, render_height=64))
    recorder = VecVideoRecorder(venv, str(tmp_path), record_video_trigger=lambda step: step == 0, video_length=5)
    recorder.reset()
    for _ in range(6):
        recorder.step(np.zeros((2, 7), np.float32))
    recorder.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0


def test_episode_info_matches_sb3s_vec_monitor():
    """``info["episode"]`` r and l as SB3's VecMonitor over DummyVecEnv of single envs gives them."""
    n = 2
    ours = SB3VecEnv(_vec(n, max_episode_steps=7))
    theirs = VecMonitor(DummyVecEnv([lambda: gym.make("PA10AvoidRandom-v1", max_episode_steps=7) for _ in range(n)]))
    ours.seed(3)
    theirs.seed(3)
    ours.reset()
    theirs.reset()
    rng = np.random.default_rng(2)
    episodes = 0
    for _ in range(20):
        a = rng.uniform(-1, 1, size=(n, 7)).astype(np.float32)
        _, _, d1, i1 = ours.step(a)
        _, _, d2, i2 = theirs.step(a)
        np.testing.assert_array_equal(d1, d2)
        for mine, ref in zip(i1, i2, strict=True):
            assert ("episode" in mine) == ("episode" in ref)
            if "episode" in ref:
                episodes += 1
                assert mine["episode"]["l"] == ref["episode"]["l"] == 7
                assert mine["episode"]["r"] == pytest.approx(ref["episode"]["r"], abs=1e-5)
                assert 0 <= mine["episode"]["t"] <= 60
    assert episodes == 2 * n


def test_sb3_logs_episode_returns_without_a_monitor_wrapper():
    venv = SB3VecEnv(_vec(2, max_episode_steps=16))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=64)
    assert len(model.ep_info_buffer) == 2 * 64 // (2 * 16)
    assert all(info["l"] == 16 and np.isfinite(info["r"]) for info in model.ep_info_buffer)
