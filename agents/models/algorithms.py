"""The stable-baselines3 algorithm of a :class:`~agents.config.TrainConfig`: its class and its keyword arguments.

Building a fresh model (:func:`agents.training.build.build_model`) and rebuilding a saved one
(:func:`agents.models.archive.load_model`) both take these, so a saved model is rebuilt with
exactly the network and noise it was trained with.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from agents.config import TrainConfig
from pa10_gym.errors import ConfigurationError

__all__ = ["action_noise", "algorithm_class", "policy_kwargs"]


def algorithm_class(algo: str):
    """The stable-baselines3 class of ``algo``."""
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise ConfigurationError(f"algo must be one of {tuple(classes)}, got {algo!r}")
    return classes[algo]


def policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    """The ``policy_kwargs`` of a stable-baselines3 model of ``config`` (network sizes, initial log std)."""
    arch = list(config.net_arch)
    if config.algo == "ppo":
        return {"net_arch": {"pi": arch, "vf": arch}, "log_std_init": config.log_std_init}
    return {"net_arch": arch}


def action_noise(config: TrainConfig, action_space: gym.spaces.Box):
    """The exploration noise of TD3 (Gaussian, ``sigma = 0.1`` of the action range), ``None`` otherwise."""
    if config.algo != "td3":
        return None
    from stable_baselines3.common.noise import NormalActionNoise

    n = action_space.shape[0]
    return NormalActionNoise(np.zeros(n), 0.1 * np.ones(n))
