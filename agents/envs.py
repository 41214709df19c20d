"""Envs for training: scenario seeds from the run's training range, the residual wrapper, monitoring.

The DANN default of the residual base is supplied here (``pa10_gym`` takes the base as an
argument and never imports the controllers).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import pa10_gym  # noqa: F401  (registers the env ids)
from agents.config import TrainConfig
from baselines.policy import POLICY_NAMES, make_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import PredictPolicy, ZeroPolicy
from pa10_gym.wrappers import ResidualActionWrapper, append_base_action, residual_action

__all__ = [
    "TrainingSeeds",
    "make_base_policy",
    "make_training_env",
    "make_vec_residual",
    "make_wrapped_env",
    "observation_space_of",
]


def make_base_policy(name: str, env: gym.Env) -> PredictPolicy:
    """The residual base policy ``name`` for ``env``: ``"zero"`` or a controller of :mod:`baselines`.

    Raises:
        ConfigurationError: if the name is unknown.
    """
    if name == "zero":
        return ZeroPolicy(env.action_space.shape[0])
    if name not in POLICY_NAMES:
        raise ConfigurationError(f"base_policy must be 'zero' or one of {POLICY_NAMES}, got {name!r}")
    return make_policy(name, env)


class TrainingSeeds(gym.Wrapper):
    """Reset every episode with the next scenario seed of the run's training range.

    Episode ``k`` of training env ``i`` uses ``config.training_seed(i, first_episode + k)``, so the
    training scenarios are reproducible and never overlap the validation or test seeds. A reset
    with an explicit seed is passed through unchanged.

    Args:
        env: the env.
        config: the run's configuration.
        env_index: index of this env among the run's parallel envs.
        first_episode: episode index to start from (a resumed run continues past the episodes done).
    """

    def __init__(self, env: gym.Env, config: TrainConfig, env_index: int, first_episode: int = 0) -> None:
        super().__init__(env)
        self._config = config
        self._env_index = env_index
        self._episode = first_episode

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset with the next training seed unless ``seed`` is given."""
        if seed is None:
            seed = self._config.training_seed(self._env_index, self._episode)
            self._episode += 1
        return self.env.reset(seed=seed, options=options)


def make_wrapped_env(config: TrainConfig, base_factory: Callable[[gym.Env], PredictPolicy] | None = None) -> gym.Env:
    """The env an agent of ``config`` acts in (without seeding or monitoring).

    In residual mode the env is wrapped in :class:`ResidualActionWrapper` with a fresh base
    policy (``base_factory(env)``, by default :func:`make_base_policy` of ``config.base_policy``).
    """
    env = gym.make(config.env_id)
    if config.residual:
        factory = base_factory or (lambda e: make_base_policy(config.base_policy, e))
        env = ResidualActionWrapper(env, factory(env), config.residual_scale, config.observe_base_action)
    return env


def make_vec_residual(venv, base_policy: PredictPolicy, scale: float, observe_base_action: bool):
    """A stable-baselines3 ``VecEnv`` whose action is a residual on ``base_policy``, queried once per batch.

    The same arithmetic as :class:`~pa10_gym.wrappers.ResidualActionWrapper` (it calls
    :func:`~pa10_gym.wrappers.residual_action` and :func:`~pa10_gym.wrappers.append_base_action`),
    but the base policy sees the ``(N, D)`` observations of all envs in one call, with
    ``episode_start`` true for the envs that were just reset, so a batched controller runs once per
    step instead of ``N`` times. ``infos`` gain ``base_action``, ``residual_action`` and
    ``applied_action``. The ``terminal_observation`` of a finished episode is given the base
    action of its last step (the base is not asked about an observation no action follows).

    Args:
        venv: a ``VecEnv`` of plain envs.
        base_policy: a batched ``predict``-style policy keeping per-env state across calls.
        scale: residual factor.
        observe_base_action: append the base action to the observations.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class VecResidualAction(VecEnvWrapper):
        def __init__(self) -> None:
            space = venv.observation_space
            if observe_base_action:
                low = np.concatenate([space.low, venv.action_space.low]).astype(np.float32)
                high = np.concatenate([space.high, venv.action_space.high]).astype(np.float32)
                space = gym.spaces.Box(low, high, dtype=np.float32)
            super().__init__(venv, observation_space=space)
            self.base_policy = base_policy
            self.scale = float(scale)
            self.low = venv.action_space.low.astype(np.float64)
            self.high = venv.action_space.high.astype(np.float64)
            self.base = np.zeros((venv.num_envs, venv.action_space.shape[0]))
            self.base_state = None
            self.applied = self.residual = self.base

        def _query(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
            action, self.base_state = self.base_policy.predict(
                obs, state=self.base_state, episode_start=episode_start, deterministic=True
            )
            self.base = np.asarray(action, dtype=np.float64).reshape(self.base.shape)
            return append_base_action(obs, self.base) if observe_base_action else obs

        def reset(self):
            obs = self.venv.reset()
            self.base_state = None
            return self._query(obs, np.ones(self.num_envs, dtype=bool))

        def step_async(self, actions: np.ndarray) -> None:
            self.residual = np.asarray(actions, dtype=np.float64).reshape(self.base.shape)
            self.applied = residual_action(self.base, self.residual, self.scale, self.low, self.high)
            self.venv.step_async(self.applied)

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            for i, info in enumerate(infos):
                info["base_action"] = self.base[i].copy()
                info["residual_action"] = self.residual[i].copy()
                info["applied_action"] = self.applied[i].copy()
                if observe_base_action and "terminal_observation" in info:
                    info["terminal_observation"] = append_base_action(info["terminal_observation"], self.base[i])
            return self._query(obs, np.asarray(dones, dtype=bool)), rewards, dones, infos

    return VecResidualAction()


def make_training_env(config: TrainConfig, first_episode: int = 0):
    """The run's vectorised training env: ``n_envs`` seeded, monitored envs in SB3's ``DummyVecEnv``.

    In residual mode the envs are plain and :func:`make_vec_residual` adds the base policy (one
    batched instance for all envs) on top.
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def factory(index: int) -> Callable[[], gym.Env]:
        def build() -> gym.Env:
            env = TrainingSeeds(gym.make(config.env_id), config, index, first_episode)
            return Monitor(env)

        return build

    venv = DummyVecEnv([factory(i) for i in range(config.n_envs)])
    if not config.residual:
        return venv
    base = make_base_policy(config.base_policy, venv.envs[0])
    return make_vec_residual(venv, base, config.residual_scale, config.observe_base_action)


def observation_space_of(config: TrainConfig) -> gym.spaces.Box:
    """The agent's observation space for ``config`` (the env's, plus the base action if observed)."""
    env = gym.make(config.env_id)
    space = env.observation_space
    if config.residual and config.observe_base_action:
        low = np.concatenate([space.low, env.action_space.low]).astype(np.float32)
        high = np.concatenate([space.high, env.action_space.high]).astype(np.float32)
        space = gym.spaces.Box(low, high, dtype=np.float32)
    env.close()
    return space
