"""A saved agent as a ``predict``-style policy on the plain env's observations.

A run folder holds ``config.json`` (:class:`~agents.config.TrainConfig`), ``model.zip`` (the
stable-baselines3 model) and ``model.obs_norm.npz`` (the observation normalisation statistics);
checkpoints are ``checkpoints/step_NNNNNNNNN.zip`` with their own ``.obs_norm.npz``.
:func:`load_policy` reads them safely (:mod:`agents.models.archive`, nothing from the files is
executed) and wraps the model in :class:`AgentPolicy`, which applies what training applied
around the network: the residual on the base controller, then the normalisation.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from agents.config import TrainConfig
from agents.envs.training_env import base_policy_of, observation_space_of, residual_action_of
from agents.models.archive import ModelLoadError, load_model
from agents.models.normalizer import ObservationNormalizer
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import PredictPolicy

__all__ = ["AgentPolicy", "applied_normalizer", "find_config", "load_policy", "stats_path"]


def stats_path(model_path: Path) -> Path:
    """Where the observation normalisation statistics of ``model_path`` (``X.zip``) live: ``X.obs_norm.npz``."""
    model_path = Path(model_path)
    return model_path.with_name(model_path.stem + ".obs_norm.npz")


def find_config(model_path: Path) -> Path:
    """``config.json`` of the run that saved ``model_path``: in its folder, or the folder above (checkpoints)."""
    model_path = Path(model_path)
    for folder in (model_path.parent, model_path.parent.parent):
        candidate = folder / "config.json"
        if candidate.is_file():
            return candidate
    raise ModelLoadError(f"no config.json next to {model_path} or in the folder above it")


def applied_normalizer(normalizer: ObservationNormalizer | None, config: TrainConfig) -> ObservationNormalizer | None:
    """The normalisation an agent of ``config`` applies, given its saved running statistics.

    With ``config.normalization`` ``"floor"`` or ``"bounds"`` the statistics pass through
    :func:`agents.envs.normalization.effective_statistics`; with ``"running"`` they are used as they are.
    """
    if normalizer is None or config.normalization == "running":
        return normalizer
    from agents.envs.normalization import effective_statistics

    mean, var = effective_statistics(
        normalizer.mean,
        normalizer.var,
        observation_space_of(config),
        config.std_floor,
        config.normalization,
        normalizer.epsilon,
    )
    return ObservationNormalizer(mean, var, normalizer.count, normalizer.clip, normalizer.epsilon)


class AgentPolicy:
    """A trained agent as a ``predict``-style policy on the plain env's observations.

    It applies what training applied around the network: in residual mode the base policy's
    action, the observation and the applied action of :class:`~pa10_gym.wrappers.ResidualAction`
    (the one residual implementation); then the observation normalisation.
    Observations may be ``(D,)`` or ``(N, D)``; ``state`` and ``episode_start`` are passed to the
    base policy.

    Args:
        model: the stable-baselines3 model.
        config: its training configuration.
        normalizer: the observation normalisation, or ``None``.
        base_policy: the residual base (residual mode only).
        action_low, action_high: bounds of the env's action, ``(n,)``.
    """

    def __init__(
        self,
        model,
        config: TrainConfig,
        normalizer: ObservationNormalizer | None,
        base_policy: PredictPolicy | None,
        action_low: np.ndarray,
        action_high: np.ndarray,
    ) -> None:
        if config.residual and base_policy is None:
            raise ConfigurationError("base_policy must be given for a residual agent, got None")
        self.model = model
        self.config = config
        self.normalizer = normalizer
        self.base_policy = base_policy
        self.action_low = np.asarray(action_low, dtype=np.float64)
        self.action_high = np.asarray(action_high, dtype=np.float64)
        space = gym.spaces.Box(self.action_low, self.action_high, dtype=np.float64)
        self.residual_action = residual_action_of(config, space) if config.residual else None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Applied actions ``(n,)`` or ``(N, n)`` (float32) and the base policy's state."""
        obs = np.asarray(observation, dtype=np.float32)
        base = None
        net_obs = obs
        if self.residual_action is not None:
            base, state = self.residual_action.base(self.base_policy, obs, state, episode_start)
            net_obs = self.residual_action.observe(obs, base)
        if self.normalizer is not None:
            net_obs = self.normalizer(net_obs)
        action, _ = self.model.predict(net_obs, deterministic=deterministic)
        if base is None:
            return np.asarray(action, dtype=np.float32), state
        return self.residual_action.applied(base, action).astype(np.float32), state


def load_policy(path: str | Path, env: gym.Env, config: TrainConfig | None = None) -> AgentPolicy:
    """A saved model ``.zip`` as a ``predict``-style policy for ``env`` (see :class:`AgentPolicy`).

    Args:
        path: the model file; its run's ``config.json`` is found with :func:`find_config` unless
            ``config`` is given, its statistics at :func:`stats_path`.
        env: the plain env or vector env the policy will act in (gives the action bounds and the
            residual base).
        config: the run's configuration, if known.

    Torch is set to the configuration's ``torch_threads`` (process-wide).

    Raises:
        ModelLoadError: if the file, its configuration or its statistics are missing or unsafe.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise ModelLoadError(f"model file {path} does not exist")
    config = config or TrainConfig.load(find_config(path))
    torch.set_num_threads(config.torch_threads)
    model = load_model(path, config)
    normalizer = None
    if config.normalize_observation:
        stats = stats_path(path)
        if not stats.is_file():
            raise ModelLoadError(f"observation statistics {stats} of {path} are missing")
        normalizer = ObservationNormalizer.load(stats)
        expected = observation_space_of(config).shape
        if normalizer.mean.shape != expected:
            raise ModelLoadError(
                f"observation statistics {stats} must have shape {expected}, got {normalizer.mean.shape}"
            )
        normalizer = applied_normalizer(normalizer, config)
    space = getattr(env, "single_action_space", env.action_space)  # a vector env's bounds are per env
    return AgentPolicy(model, config, normalizer, base_policy_of(config, env), space.low, space.high)
