"""``agents.methods.lagrangian``: PPO-Lagrangian on ``info["cost"]``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import pa10_gym  # noqa: F401
from agents.methods.lagrangian import (
    LagrangeMultiplier,
    LagrangianCallback,
    LagrangianConfig,
    PIDLagrangeMultiplier,
    combine_advantages,
)
from pa10_gym.errors import ConfigurationError

torch.set_num_threads(1)


class ConstantCost(gym.Wrapper):
    """Replace the env's cost by a constant per step."""

    def __init__(self, env: gym.Env, cost: float) -> None:
        super().__init__(env)
        self.cost = cost

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "cost": self.cost}


class Recorder(KVWriter):
    """Keeps every dumped key-value set."""

    def __init__(self) -> None:
        self.rows: list[dict] = []

    def write(self, key_values, key_excluded, step=0) -> None:
        self.rows.append(dict(key_values))


def _train(
    cost: float, config: LagrangianConfig, steps: int = 256, writer: KVWriter | None = None
) -> LagrangianCallback:
    venv = DummyVecEnv([lambda: ConstantCost(gym.make("PA10Avoid-v1", max_episode_steps=20), cost) for _ in range(2)])
    model = PPO(
        "MlpPolicy",
        VecNormalize(venv, norm_reward=False),
        n_steps=32,
        batch_size=32,
        n_epochs=1,
        policy_kwargs={"net_arch": [8]},
        seed=0,
        device="cpu",
    )
    if writer is not None:
        model.set_logger(Logger(folder=None, output_formats=[writer]))
    callback = LagrangianCallback(config)
    model.learn(steps, callback=callback)
    return callback


def test_multiplier_rises_while_the_cost_exceeds_the_limit():
    """Cost 1 per step, 20-step episodes: J_c = 20 > d = 5, so lambda grows by lr * 15 per rollout."""
    callback = _train(1.0, LagrangianConfig(cost_limit=5.0, multiplier_lr=0.01))
    costs = [c for _, c, _ in callback.history]
    values = [m for _, _, m in callback.history]
    assert len(values) >= 3
    np.testing.assert_allclose(costs, 20.0)
    np.testing.assert_allclose(values, 0.15 * np.arange(1, len(values) + 1), rtol=1e-9)


def test_multiplier_falls_to_zero_below_the_limit():
    callback = _train(0.0, LagrangianConfig(cost_limit=5.0, multiplier_lr=0.1, initial_multiplier=1.2))
    values = [m for _, _, m in callback.history]
    np.testing.assert_allclose(values[:2], [0.7, 0.2])
    assert values[-1] == 0.0 and np.all(np.diff(values) <= 0)


def test_the_multiplier_is_logged():
    recorder = Recorder()
    callback = _train(1.0, LagrangianConfig(cost_limit=0.0, multiplier_lr=0.01), steps=128, writer=recorder)
    logged = [row["safe/lagrange_multiplier"] for row in recorder.rows if "safe/lagrange_multiplier" in row]
    np.testing.assert_allclose(logged, [m for _, _, m in callback.history])
    assert [row["safe/episode_cost"] for row in recorder.rows] == [20.0] * len(logged)


def test_projected_ascent_and_combined_advantage():
    lam = LagrangeMultiplier(cost_limit=10.0, lr=0.5)
    assert lam.update(14.0) == 2.0 and lam.update(12.0) == 3.0 and lam.update(0.0) == 0.0
    rng = np.random.default_rng(0)
    a_r, a_c = rng.normal(3.0, 2.0, 50), rng.normal(-1.0, 5.0, 50)
    std = lambda x: (x - x.mean()) / x.std()  # noqa: E731
    np.testing.assert_allclose(combine_advantages(a_r, a_c, 0.0), std(a_r), atol=1e-6)
    np.testing.assert_allclose(combine_advantages(a_r, a_c, 3.0), (std(a_r) - 3.0 * std(a_c)) / 4.0, atol=1e-6)
    # A large multiplier makes the update follow -A_c: the cost dominates.
    assert np.corrcoef(combine_advantages(a_r, a_c, 1e6), -a_c)[0, 1] > 0.999


def test_configuration_errors():
    with pytest.raises(ConfigurationError, match="cost_limit"):
        LagrangianConfig(cost_limit=-1.0)
    with pytest.raises(ConfigurationError, match="multiplier_lr"):
        LagrangianConfig(multiplier_lr=0.0)
    with pytest.raises(ConfigurationError, match="cost_gamma"):
        LagrangianConfig(cost_gamma=1.5)
    with pytest.raises(ValueError, match="shape"):
        combine_advantages(np.zeros(3), np.zeros(4), 1.0)


class Advantages(BaseCallback):
    """Records the rollout buffer's advantages at the end of each rollout."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[np.ndarray] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.seen.append(self.model.rollout_buffer.advantages.copy())


@pytest.mark.parametrize("initial", [0.0, 2.0])
def test_ppo_updates_on_the_combined_advantage(initial):
    """The buffer PPO trains on holds (std(A_r) - lambda std(A_c)) / (1 + lambda), with A_c from the cost."""
    venv = DummyVecEnv([lambda: gym.make("PA10Avoid-v1", max_episode_steps=20) for _ in range(2)])
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, policy_kwargs={"net_arch": [8]}, seed=0)
    before, after = Advantages(), Advantages()
    lagrangian = LagrangianCallback(LagrangianConfig(cost_limit=1e6, multiplier_lr=1e-9, initial_multiplier=initial))
    model.learn(64, callback=[before, lagrangian, after])
    for raw, used in zip(before.seen, after.seen, strict=True):
        standardized = (raw - raw.mean()) / (raw.std() + 1e-8)
        if initial == 0.0:
            np.testing.assert_allclose(used, standardized, atol=1e-5)
        else:
            implied_cost = (standardized - (1 + lagrangian.multiplier) * used) / lagrangian.multiplier
            assert abs(implied_cost.mean()) < 1e-4 and implied_cost.std() == pytest.approx(1.0, abs=1e-3)


def test_pid_multiplier_reduces_to_gradient_ascent_and_reacts_proportionally():
    costs = [30.0, 28.0, 40.0, 5.0, 0.0, 0.0, 26.0]
    ascent, pid = LagrangeMultiplier(25.0, 0.1, 0.5), PIDLagrangeMultiplier(25.0, 0.0, 0.1, 0.0, 0.5)
    np.testing.assert_allclose([pid.update(c) for c in costs], [ascent.update(c) for c in costs], atol=1e-12)
    fast = PIDLagrangeMultiplier(25.0, kp=0.2, ki=0.1, kd=0.5)
    assert fast.update(35.0) == pytest.approx(0.2 * 10 + 0.1 * 10)
    assert fast.update(45.0) == pytest.approx(0.2 * 20 + 0.1 * 30 + 0.5 * 10)
    assert fast.update(0.0) == 0.0  # the proportional term pulls it down at once; I = max(0, 30 - 25) = 5
    assert fast.integral == 5.0


def test_pid_rule_in_training():
    callback = _train(1.0, LagrangianConfig(cost_limit=5.0, multiplier_lr=0.01, multiplier_method="pid", pid_kp=0.1))
    values = [m for _, _, m in callback.history]
    n = np.arange(1, len(values) + 1)
    np.testing.assert_allclose(values, 0.1 * 15.0 + 0.01 * 15.0 * n, rtol=1e-9)
    with pytest.raises(ConfigurationError, match="multiplier_method"):
        LagrangianConfig(multiplier_method="ascent")
