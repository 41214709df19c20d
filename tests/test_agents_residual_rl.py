"""``agents.methods.residual_sac``: critic burn-in, base-policy warm-up and a small initial residual std for SAC."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

import pa10_gym  # noqa: F401
from agents.envs.training_env import VecResidualAction
from agents.methods.residual_sac import ResidualRLConfig, ResidualSAC, set_initial_log_std
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.wrappers import ResidualAction, ResidualConfig

torch.set_num_threads(1)


def residual_venv(n_envs: int = 1):
    venv = DummyVecEnv([lambda: gym.make("PA10AvoidRandom-v1") for _ in range(n_envs)])
    venv.seed(7)
    residual = ResidualAction(ResidualConfig(0.1, observe_base_action=True), venv.action_space)
    return VecResidualAction(venv, make_policy("dann", venv), residual)


def sac(venv, **kwargs) -> ResidualSAC:
    options = {"learning_starts": 20, "batch_size": 16, "buffer_size": 1000, "train_freq": 1, "gradient_steps": 1}
    return ResidualSAC("MlpPolicy", venv, policy_kwargs={"net_arch": [16]}, seed=0, device="cpu", **options, **kwargs)


class Watch(BaseCallback):
    """Records the applied and base actions, and the actor and critic parameters, at every step."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[tuple[int, np.ndarray, np.ndarray]] = []
        self.actor: list[torch.Tensor] = []
        self.critic: list[torch.Tensor] = []

    def _on_step(self) -> bool:
        info = self.locals["infos"][0]
        self.rows.append((self.num_timesteps, info["applied_action"], info["base_action"]))
        self.actor.append(torch.nn.utils.parameters_to_vector(self.model.actor.parameters()).detach().clone())
        self.critic.append(torch.nn.utils.parameters_to_vector(self.model.critic.parameters()).detach().clone())
        return True


def test_burn_in_applies_the_base_action_and_trains_only_the_critic():
    model = sac(residual_venv(), burn_in_steps=60, warmup_noise=0.0)
    set_initial_log_std(model, -3.0)
    watch = Watch()
    model.learn(100, callback=watch)
    burn = [i for i, (t, _, _) in enumerate(watch.rows) if t <= 60]
    after = [i for i, (t, _, _) in enumerate(watch.rows) if t > 61]
    for i in burn:
        np.testing.assert_array_equal(watch.rows[i][1], watch.rows[i][2])
    assert all(np.abs(watch.rows[i][1] - watch.rows[i][2]).max() > 0 for i in after)
    # Updates start at learning_starts = 20: the critic moves, the actor does not until burn-in ends.
    assert not torch.equal(watch.critic[25], watch.critic[55])
    assert torch.equal(watch.actor[0], watch.actor[burn[-1]])
    assert not torch.equal(watch.actor[burn[-1]], watch.actor[-1])


def test_warm_up_draws_small_residuals_not_uniform_ones():
    model = sac(residual_venv(), burn_in_steps=0, warmup_noise=0.1)
    model.learning_starts = 400
    model.learn(400)
    residuals = model.replay_buffer.actions[: model.replay_buffer.pos, 0]
    assert residuals.std() == pytest.approx(0.1, rel=0.1)  # uniform residuals would have std 0.58
    assert np.abs(residuals.mean()) < 0.02


def test_initial_residual_std_is_the_one_set():
    venv = residual_venv()
    model = sac(venv)
    set_initial_log_std(model, -3.0)
    obs = torch.as_tensor(
        np.random.default_rng(0).normal(size=(5, venv.observation_space.shape[0])), dtype=torch.float32
    )
    _, log_std, _ = model.actor.get_action_dist_params(obs)
    np.testing.assert_allclose(log_std.detach().numpy(), -3.0)
    ppo = PPO("MlpPolicy", venv, policy_kwargs={"net_arch": [8]}, device="cpu")
    set_initial_log_std(ppo, -2.5)
    np.testing.assert_allclose(ppo.policy.log_std.detach().numpy(), -2.5)


def test_saved_model_loads_as_plain_sac(tmp_path):
    model = sac(residual_venv(), burn_in_steps=10, warmup_noise=0.1)
    model.learn(30)
    model.save(tmp_path / "model.zip")
    loaded = SAC.load(tmp_path / "model.zip", device="cpu")
    obs = np.zeros((1, model.observation_space.shape[0]), dtype=np.float32)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_configuration_errors():
    with pytest.raises(ConfigurationError, match="burn_in_steps"):
        ResidualRLConfig(burn_in_steps=-1)
    with pytest.raises(ConfigurationError, match="warmup_noise"):
        ResidualRLConfig(warmup_noise=-0.1)
    with pytest.raises(ConfigurationError, match="log_std_init"):
        ResidualRLConfig(log_std_init=5.0)
