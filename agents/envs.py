"""Envs for training: scenario seeds from the run's training range, the residual action, monitoring.

The residual base is a controller of :mod:`baselines` named by ``TrainConfig.base_policy`` (the
DANN by default; ``pa10_gym`` takes the base as an argument and never imports the controllers).
The residual arithmetic and the agent's observation space are
:class:`~pa10_gym.wrappers.ResidualAction`'s, the same as the per-env wrapper's and a loaded agent's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

import pa10_gym  # noqa: F401  (registers the env ids)
from agents.config import TrainConfig
from agents.training_tasks import training_task
from baselines.policy import ControllerPolicy, make_policy
from pa10_gym.scoring import PredictPolicy
from pa10_gym.wrappers import ResidualAction, ResidualConfig

__all__ = [
    "TrainingSeeds",
    "VecResidualAction",
    "base_policy_of",
    "make_training_env",
    "observation_space_of",
    "residual_action_of",
    "training_env_kwargs",
]


def base_policy_of(config: TrainConfig, env: Any) -> ControllerPolicy | None:
    """The residual base of ``config`` as a policy of ``env`` (any env or vector env), ``None`` in scratch mode."""
    return make_policy(config.base_policy, env) if config.residual else None


def residual_action_of(config: TrainConfig, action_space: gym.spaces.Box) -> ResidualAction:
    """The residual arithmetic of ``config`` on ``action_space``."""
    return ResidualAction(ResidualConfig(config.residual_scale, config.observe_base_action), action_space)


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


class VecResidualAction(VecEnvWrapper):
    """A stable-baselines3 ``VecEnv`` whose action is a residual on ``base_policy``, queried once per batch.

    The arithmetic of :class:`~pa10_gym.wrappers.ResidualActionWrapper` (both call ``residual``, a
    :class:`~pa10_gym.wrappers.ResidualAction`), but the base policy sees the ``(N, D)``
    observations of all envs in one call, with ``episode_start`` true for the envs that were just
    reset, so a batched controller runs once per step instead of ``N`` times. ``infos`` gain
    ``base_action``, ``residual_action`` and ``applied_action``. The ``terminal_observation`` of a
    finished episode is given the base action of its last step (the base is not asked about an
    observation no action follows).

    Args:
        venv: a ``VecEnv`` of plain envs.
        base_policy: a batched ``predict``-style policy keeping per-env state across calls.
        residual: the residual arithmetic on ``venv``'s action space.
    """

    def __init__(self, venv: VecEnv, base_policy: PredictPolicy, residual: ResidualAction) -> None:
        super().__init__(venv, observation_space=residual.observation_space(venv.observation_space))
        self.base_policy = base_policy
        self.residual_action = residual
        self.base = np.zeros((venv.num_envs, venv.action_space.shape[0]))
        self.base_state: Any = None
        self.applied = self.residual = self.base

    def _query(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        self.base, self.base_state = self.residual_action.base(self.base_policy, obs, self.base_state, episode_start)
        return self.residual_action.observe(obs, self.base)

    def reset(self) -> np.ndarray:
        """Reset every env and the base policy's state."""
        obs = self.venv.reset()
        self.base_state = None
        return self._query(obs, np.ones(self.num_envs, dtype=bool))

    def step_async(self, actions: np.ndarray) -> None:
        """Send ``clip(base + scale * actions)`` to the envs; ``actions`` are the residuals, ``(N, n)``."""
        self.residual = np.asarray(actions, dtype=np.float64).reshape(self.base.shape)
        self.applied = self.residual_action.applied(self.base, self.residual)
        self.venv.step_async(self.applied)

    def step_wait(self):
        """The envs' step, with the next base actions queried (and observed, if configured)."""
        obs, rewards, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            info["base_action"] = self.base[i].copy()
            info["residual_action"] = self.residual[i].copy()
            info["applied_action"] = self.applied[i].copy()
            if "terminal_observation" in info:
                info["terminal_observation"] = self.residual_action.observe(info["terminal_observation"], self.base[i])
        return self._query(obs, np.asarray(dones, dtype=bool)), rewards, dones, infos


def training_env_kwargs(config: TrainConfig) -> dict[str, Any]:
    """Keyword arguments of the training envs: the task of ``config.training_task`` (none for ``"env"``)."""
    task = training_task(config.training_task)
    return {} if task is None else {"task": task}


def make_training_env(config: TrainConfig, first_episode: int = 0):
    """The run's vectorised training env: ``n_envs`` seeded, monitored envs in SB3's ``DummyVecEnv``.

    In residual mode the envs are plain and :class:`VecResidualAction` adds the base policy (one
    batched instance for all envs) on top.
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def factory(index: int) -> Callable[[], gym.Env]:
        def build() -> gym.Env:
            env = TrainingSeeds(gym.make(config.env_id, **training_env_kwargs(config)), config, index, first_episode)
            return Monitor(env)

        return build

    venv = DummyVecEnv([factory(i) for i in range(config.n_envs)])
    if not config.residual:
        return venv
    return VecResidualAction(venv, base_policy_of(config, venv.envs[0]), residual_action_of(config, venv.action_space))


def observation_space_of(config: TrainConfig) -> gym.spaces.Space:
    """The agent's observation space for ``config`` (the env's, plus the base action if observed)."""
    env = gym.make(config.env_id)
    space = env.observation_space
    if config.residual:
        space = residual_action_of(config, env.action_space).observation_space(space)
    env.close()
    return space
