"""``pa10_gym.wrappers``: residual action arithmetic, zero-residual equivalence, vector autoreset."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError, ShapeError
from pa10_gym.robot import PA10_7C
from pa10_gym.scoring import run_episode
from pa10_gym.wrappers import ResidualAction, ResidualActionWrapper, ResidualConfig


class ResolvedRatePolicy:
    """A stateful test controller: resolved-rate tracking plus a per-episode oscillation.

    The oscillation's phase counts the steps since ``episode_start``, so a policy whose state is
    not reset at the start of an episode acts differently from a fresh one.
    """

    def __init__(self, gain: float = 5.0) -> None:
        self.gain = gain
        self.steps = 0
        self.episode_starts = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and bool(np.asarray(episode_start).ravel()[0]):
            self.steps = 0
            self.episode_starts += 1
        obs = np.asarray(observation, dtype=np.float64)
        fields = PA10_7C_LAYOUT.decode(obs)
        kin = PA10_7C.forward(fields.q)
        jac = PA10_7C.end_effector_jacobian(kin)
        velocity = fields.target_velocity + self.gain * fields.tracking_error
        q_dot = np.linalg.pinv(jac) @ velocity
        wobble = 0.05 * np.sin(0.1 * self.steps + np.arange(7))
        self.steps += 1
        return np.clip(q_dot / PA10_7C.velocity_limits + wobble, -1.0, 1.0).astype(np.float32), state


PA10_7C_LAYOUT = gym.make("PA10Avoid-v1").unwrapped.layout


def _rule(scale: float, observe: bool = False, n: int = 3) -> ResidualAction:
    return ResidualAction(ResidualConfig(scale, observe), gym.spaces.Box(-1.0, 1.0, (n,), np.float32))


def test_residual_action_is_the_clipped_sum():
    base = np.array([0.5, -0.9, 0.0])
    residual = np.array([1.0, -1.0, 0.25])
    np.testing.assert_allclose(_rule(0.2).applied(base, residual), [0.7, -1.0, 0.05])
    np.testing.assert_allclose(_rule(2.0).applied(base, residual), [1.0, -1.0, 0.5])
    batch = _rule(0.5).applied(np.stack([base, -base]), np.stack([residual, residual]))
    np.testing.assert_allclose(batch, [[1.0, -1.0, 0.125], [0.0, 0.4, 0.125]])
    with pytest.raises(ShapeError, match=r"residual must have the shape of the base action \(3,\), got \(2,\)"):
        _rule(0.2).applied(base, residual[:2])


def test_the_base_action_is_clipped_to_the_box_and_checked_for_shape():
    class Fixed:
        def __init__(self, action):
            self.action = np.asarray(action)

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return self.action, state

    base, _ = _rule(0.2).base(Fixed([1.5, -0.3, -2.0]), np.zeros(5), None, np.array([True]))
    np.testing.assert_array_equal(base, [1.0, -0.3, -1.0])
    with pytest.raises(ShapeError, match=r"base_policy must return actions of shape \(2, 3\), got \(3,\)"):
        _rule(0.2).base(Fixed([0.0, 0.0, 0.0]), np.zeros((2, 5)), None, np.ones(2, bool))


def test_observing_the_base_action_concatenates_on_the_last_axis_and_grows_the_space():
    obs = np.arange(6, dtype=np.float32).reshape(2, 3)
    out = _rule(0.2, observe=True, n=2).observe(obs, np.ones((2, 2)))
    assert out.dtype == np.float32 and out.shape == (2, 5)
    np.testing.assert_array_equal(out[:, 3:], 1.0)
    assert _rule(0.2, observe=False, n=2).observe(obs, np.ones((2, 2))) is obs
    space = _rule(0.2, observe=True, n=2).observation_space(gym.spaces.Box(-5.0, 5.0, (3,), np.float32))
    np.testing.assert_array_equal(space.low, [-5, -5, -5, -1, -1])
    np.testing.assert_array_equal(space.high, [5, 5, 5, 1, 1])
    with pytest.raises(ConfigurationError, match="observe_base_action needs a flat Box observation space"):
        _rule(0.2, observe=True).observation_space(gym.spaces.Discrete(3))


def test_config_is_validated():
    with pytest.raises(ConfigurationError, match="scale must be >= 0"):
        ResidualConfig(scale=-0.1)
    with pytest.raises(ConfigurationError, match="observe_base_action must be a bool"):
        ResidualConfig(observe_base_action="yes")
    with pytest.raises(ConfigurationError, match="predict"):
        ResidualActionWrapper(gym.make("PA10Avoid-v1"), object())


def test_info_records_base_residual_and_applied_actions():
    env = ResidualActionWrapper(gym.make("PA10AvoidRandom-v1"), ResolvedRatePolicy(), scale=0.5)
    _, info = env.reset(seed=3)
    base = info["base_action"]
    residual = np.linspace(-1.0, 1.0, 7).astype(np.float32)
    _, _, _, _, info = env.step(residual)
    np.testing.assert_array_equal(info["base_action"], base)
    np.testing.assert_array_equal(info["residual_action"], residual.astype(np.float64))
    np.testing.assert_allclose(info["applied_action"], np.clip(base + 0.5 * residual, -1.0, 1.0))
    assert not np.array_equal(info["applied_action"], base)


@pytest.mark.parametrize("env_id", ["PA10Avoid-v1", "PA10AvoidMoving-v1"])
def test_zero_residual_behaves_exactly_like_the_base_policy(env_id):
    steps = 150
    plain_record, _ = run_episode(gym.make(env_id), ResolvedRatePolicy(), seed=11, max_steps=steps)
    wrapped = ResidualActionWrapper(gym.make(env_id), ResolvedRatePolicy(), scale=0.3)
    _, info = wrapped.reset(seed=11)
    qs, rewards, applied = [info["q"]], [], []
    for _ in range(steps):
        _, reward, terminated, truncated, info = wrapped.step(np.zeros(7, dtype=np.float32))
        qs.append(info["q"])
        rewards.append(reward)
        applied.append(info["applied_action"])
        if terminated or truncated:
            break
    np.testing.assert_array_equal(np.array(qs), plain_record.q)
    np.testing.assert_array_equal(np.array(rewards), plain_record.rewards)
    np.testing.assert_array_equal(np.array(applied), plain_record.actions)
    assert np.max(np.abs(plain_record.actions)) > 0.01


def test_observed_base_action_extends_the_observation_space():
    env = ResidualActionWrapper(gym.make("PA10Avoid-v1"), ResolvedRatePolicy(), observe_base_action=True)
    obs, info = env.reset(seed=0)
    assert env.observation_space.shape == (PA10_7C_LAYOUT.size + 7,)
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    np.testing.assert_allclose(obs[-7:], info["base_action"], atol=1e-7)
    obs, *_ = env.step(np.zeros(7, dtype=np.float32))
    assert env.observation_space.contains(obs)


def test_vector_autoreset_resets_the_base_policy_state():
    policies = []

    def wrap(env):
        policies.append(ResolvedRatePolicy())
        return ResidualActionWrapper(env, policies[-1], scale=0.1, observe_base_action=True)

    envs = gym.make_vec("PA10Avoid-v1", 2, vectorization_mode="sync", wrappers=[wrap], max_episode_steps=4)
    obs, _ = envs.reset(seed=0)
    first_obs = obs.copy()
    for _ in range(4):
        obs, _, terminated, truncated, _ = envs.step(np.zeros((2, 7), dtype=np.float32))
    assert np.all(truncated) and not np.any(terminated)
    obs, *_ = envs.step(np.zeros((2, 7), dtype=np.float32))  # the autoreset step
    assert [p.episode_starts for p in policies] == [2, 2]
    np.testing.assert_array_equal(obs, first_obs)


def test_zero_base_with_residual_acts_like_the_scaled_residual():
    inner = gym.make("PA10Avoid-v1")
    env = ResidualActionWrapper(inner, make_policy("zero", inner), scale=0.25)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.full(7, 0.8, dtype=np.float32))
    np.testing.assert_allclose(info["applied_action"], 0.2)
    np.testing.assert_allclose(
        info["q"] - env.unwrapped.scenario.initial_configuration, 0.2 * 0.01 * PA10_7C.velocity_limits
    )
