"""Saving and loading trained agents, and the ``predict``-style policy of a saved agent.

A run folder holds ``config.json`` (:class:`~agents.config.TrainConfig`), ``model.zip`` (the
stable-baselines3 model) and ``model.obs_norm.npz`` (the observation normalisation statistics);
checkpoints are ``checkpoints/step_NNNNNNNNN.zip`` with their own ``.obs_norm.npz``.

What loading executes: stable-baselines3 stores a model as a zip of a JSON ``data`` file, whose
entries that JSON cannot express (classes, spaces, schedules, buffers) are ``cloudpickle``
blobs, and of ``.pth`` tensor files. ``BaseAlgorithm.load`` unpickles the blobs (which can run
arbitrary code) unless each is replaced by ``custom_objects``, and reads the tensors with
``torch.load(weights_only=True)`` (tensors only, no code). :func:`load_model` replaces every
pickled entry with an object rebuilt from the run's configuration and the env, and refuses a
file with a pickled entry it does not know, so loading runs no code from the file; the
normalisation statistics are plain arrays read with ``allow_pickle=False``; ``config.json`` is
JSON.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.config import TrainConfig
from agents.envs import base_policy_of, observation_space_of, residual_action_of
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import PredictPolicy

__all__ = [
    "AgentPolicy",
    "ModelLoadError",
    "ObservationNormalizer",
    "algorithm_class",
    "find_config",
    "load_model",
    "load_policy",
    "stats_path",
]


class ModelLoadError(ValueError):
    """A saved model cannot be loaded safely or does not match its configuration."""


def algorithm_class(algo: str):
    """The stable-baselines3 class of ``algo``."""
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise ConfigurationError(f"algo must be one of {tuple(classes)}, got {algo!r}")
    return classes[algo]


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


@dataclass(frozen=True, eq=False)
class ObservationNormalizer:
    """``clip((obs - mean) / sqrt(var + epsilon), -clip, clip)``, as stable-baselines3's ``VecNormalize``.

    Attributes:
        mean, var: running statistics, ``(D,)``.
        count: samples behind the statistics.
        clip: bound of the normalised observation.
        epsilon: added to the variance.
    """

    mean: np.ndarray
    var: np.ndarray
    count: float
    clip: float = 10.0
    epsilon: float = 1e-8

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Normalise ``(D,)`` or ``(N, D)`` observations (float32)."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.shape[-1:] != self.mean.shape:
            raise ConfigurationError(f"observation must have shape (..., {self.mean.shape[0]}), got {obs.shape}")
        out = np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip, self.clip)
        return out.astype(np.float32)

    @classmethod
    def from_vec_normalize(cls, venv) -> ObservationNormalizer:
        """A frozen copy of the statistics of a ``VecNormalize``."""
        rms = venv.obs_rms
        mean, var = np.array(rms.mean, dtype=np.float64), np.array(rms.var, dtype=np.float64)
        return cls(mean, var, float(rms.count), float(venv.clip_obs), float(venv.epsilon))

    def save(self, path: Path) -> None:
        """Write the statistics as a plain ``.npz``."""
        np.savez(path, mean=self.mean, var=self.var, count=self.count, clip=self.clip, epsilon=self.epsilon)

    @classmethod
    def load(cls, path: Path) -> ObservationNormalizer:
        """Read statistics written by :meth:`save` (no pickles)."""
        with np.load(path, allow_pickle=False) as data:
            return cls(data["mean"], data["var"], float(data["count"]), float(data["clip"]), float(data["epsilon"]))

    def copy_into(self, venv) -> None:
        """Set a ``VecNormalize``'s running statistics to these."""
        venv.obs_rms.mean = self.mean.copy()
        venv.obs_rms.var = self.var.copy()
        venv.obs_rms.count = self.count


def _replacement_objects(config: TrainConfig, observation_space: gym.spaces.Box, action_space: gym.spaces.Box):
    """Objects for every entry that stable-baselines3 pickles in a saved model of ``config``."""
    cls = algorithm_class(config.algo)
    kwargs = config.algorithm_kwargs()
    objects: dict[str, Any] = {
        "policy_class": cls.policy_aliases["MlpPolicy"],
        "observation_space": observation_space,
        "action_space": action_space,
        "lr_schedule": None,  # rebuilt from the stored learning rate by _setup_model
        "_last_obs": None,
        "_last_episode_starts": None,
        "_last_original_obs": None,
        "ep_info_buffer": None,
        "ep_success_buffer": None,
        "rollout_buffer_class": None,
        "replay_buffer_class": None,
    }
    if config.algo == "ppo":
        objects["clip_range"] = float(kwargs["clip_range"])
    else:
        objects["train_freq"] = int(kwargs["train_freq"])
        objects["action_noise"] = action_noise(config, action_space)
    return objects


def action_noise(config: TrainConfig, action_space: gym.spaces.Box):
    """The exploration noise of TD3 (Gaussian, ``sigma = 0.1`` of the action range), ``None`` otherwise."""
    if config.algo != "td3":
        return None
    from stable_baselines3.common.noise import NormalActionNoise

    n = action_space.shape[0]
    return NormalActionNoise(np.zeros(n), 0.1 * np.ones(n))


def load_model(path: Path, config: TrainConfig, env=None):
    """Load a stable-baselines3 model of ``config`` without unpickling anything from the file.

    Args:
        path: the model ``.zip``.
        config: the run's configuration (gives the algorithm and what to rebuild).
        env: a VecEnv to continue training in, or ``None`` for prediction only.

    Raises:
        ModelLoadError: if the file holds a pickled entry this function cannot rebuild.
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode())
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as error:
        raise ModelLoadError(f"{path} is not a stable-baselines3 model zip ({error})") from error
    pickled = {k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}
    action_space = gym.make(config.env_id).action_space
    objects = _replacement_objects(config, observation_space_of(config), action_space)
    unknown = pickled - set(objects)
    if unknown:
        raise ModelLoadError(f"{path} holds pickled entries {sorted(unknown)} that load_model will not unpickle")
    cls = algorithm_class(config.algo)
    return cls.load(path, env=env, device="cpu", custom_objects={k: objects[k] for k in pickled})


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
        env: the plain env the policy will act in (gives the action bounds and the residual base).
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
    return AgentPolicy(
        model, config, normalizer, base_policy_of(config, env), env.action_space.low, env.action_space.high
    )
