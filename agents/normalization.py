"""Observation normalisation that cannot saturate on inputs that were constant in training.

stable-baselines3's ``VecNormalize`` divides by ``sqrt(var + 1e-8)``: an input that never varied
in training (the obstacle velocities of a static-obstacle task: variance ~1e-10 after 400k
samples) is blown up by ~1e4 and clipped to +-10 as soon as it moves. Here each input ``i`` gets a
scale of at least ``std_floor[i]``:

- ``"floor"``: running mean and variance, with ``var_i`` replaced by ``max(var_i, std_floor_i^2)``;
- ``"bounds"``: inputs whose observation bounds are finite use the fixed centre ``(low + high) / 2``
  and scale ``(high - low) / 2``; the others are normalised as in ``"floor"``.

With the default floor of 0.01 (in the observation's units: 1 cm, 1 cm/s, 0.01 rad) an obstacle
moving at the random tasks' largest speed, 0.05 m/s, maps to 5 after training on static
obstacles, inside the clip of 10.

:meth:`FlooredVecNormalize.statistics` returns the effective statistics as an
:class:`~agents.models.ObservationNormalizer`, which computes exactly what training computed.
"""

from __future__ import annotations

from typing import Literal

import gymnasium as gym
import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from agents.models import ObservationNormalizer
from pa10_gym.errors import ConfigurationError

__all__ = ["NORMALIZATIONS", "FlooredVecNormalize", "statistics_from_data", "std_floor_for"]

Normalization = Literal["floor", "bounds"]
#: The accepted normalisation kinds.
NORMALIZATIONS: tuple[str, ...] = ("floor", "bounds")


def std_floor_for(space: gym.spaces.Box, min_std: float = 0.01, bound_fraction: float = 0.01) -> np.ndarray:
    """Per-input floors of the normalisation scale: ``max(min_std, bound_fraction * (high - low))``.

    Args:
        space: the observation space, ``(D,)``.
        min_std: floor of every input (observation units), > 0.
        bound_fraction: fraction of the bound range added as a floor where the bounds are finite, >= 0.

    Returns:
        ``(D,)`` float64 floors, all >= ``min_std``.
    """
    if not (np.isfinite(min_std) and min_std > 0):
        raise ConfigurationError(f"min_std must be a finite number > 0, got {min_std!r}")
    if not (np.isfinite(bound_fraction) and bound_fraction >= 0):
        raise ConfigurationError(f"bound_fraction must be a finite number >= 0, got {bound_fraction!r}")
    low, high = np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)
    finite = np.isfinite(low) & np.isfinite(high)
    width = np.where(finite, high - low, 0.0)
    return np.maximum(min_std, bound_fraction * width)


def statistics_from_data(
    observations: np.ndarray, std_floor: float | np.ndarray = 0.01, clip: float = 10.0, epsilon: float = 1e-8
) -> ObservationNormalizer:
    """Fixed statistics of a data set: its mean and its variance floored at ``std_floor^2``.

    Args:
        observations: ``(M, D)``, M >= 1.
        std_floor: scale floor per input, ``(D,)`` or a scalar, > 0.
        clip: bound of the normalised observation.
        epsilon: added to the variance (as ``VecNormalize``).
    """
    obs = np.asarray(observations, dtype=np.float64)
    if obs.ndim != 2 or len(obs) < 1:
        raise ConfigurationError(f"observations must have shape (M, D) with M >= 1, got {obs.shape}")
    floor = np.broadcast_to(np.asarray(std_floor, dtype=np.float64), obs.shape[1:])
    if not np.all(np.isfinite(floor) & (floor > 0)):
        raise ConfigurationError(f"std_floor must be finite and > 0 for every input, got {std_floor!r}")
    var = np.maximum(obs.var(axis=0), floor**2 - epsilon)
    return ObservationNormalizer(obs.mean(axis=0), var, float(len(obs)), float(clip), float(epsilon))


class FlooredVecNormalize(VecNormalize):
    """``VecNormalize`` whose observation scale never falls below a floor (see the module docstring).

    Rewards are normalised as by ``VecNormalize``.

    Args:
        venv: the vectorised env.
        std_floor: scale floor per input, ``(D,)`` or a scalar, > 0 (observation units).
        kind: ``"floor"`` or ``"bounds"``.
        **kwargs: ``VecNormalize``'s keyword arguments (``norm_obs``, ``norm_reward``, ``clip_obs``,
            ``gamma``, ...).
    """

    def __init__(
        self, venv: VecEnv, std_floor: float | np.ndarray = 0.01, kind: Normalization = "floor", **kwargs
    ) -> None:
        super().__init__(venv, **kwargs)
        space = venv.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ConfigurationError(f"venv.observation_space must be a flat Box, got {space}")
        if kind not in NORMALIZATIONS:
            raise ConfigurationError(f"kind must be one of {NORMALIZATIONS}, got {kind!r}")
        floor = np.broadcast_to(np.asarray(std_floor, dtype=np.float64), space.shape).copy()
        if not np.all(np.isfinite(floor) & (floor > 0)):
            raise ConfigurationError(f"std_floor must be finite and > 0 for every input, got {std_floor!r}")
        self.std_floor = floor
        self.kind = kind
        low, high = np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)
        self.fixed = (
            (np.isfinite(low) & np.isfinite(high) & (high > low)) if kind == "bounds" else np.zeros_like(floor, bool)
        )
        safe_low, safe_high = np.where(self.fixed, low, -1.0), np.where(self.fixed, high, 1.0)
        self.fixed_mean = np.where(self.fixed, (safe_low + safe_high) / 2, 0.0)
        half = (safe_high - safe_low) / 2
        self.fixed_var = np.maximum(half, floor) ** 2 - self.epsilon

    def effective(self, obs_rms: RunningMeanStd | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The ``(mean, var)`` the normalisation uses, each ``(D,)``; ``obs / sqrt(var + epsilon)`` is >= the floor."""
        rms = self.obs_rms if obs_rms is None else obs_rms
        mean = np.where(self.fixed, self.fixed_mean, rms.mean)
        var = np.where(self.fixed, self.fixed_var, np.maximum(rms.var, self.std_floor**2 - self.epsilon))
        return mean, var

    def _normalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        mean, var = self.effective(obs_rms)
        return np.clip((obs - mean) / np.sqrt(var + self.epsilon), -self.clip_obs, self.clip_obs)

    def _unnormalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        mean, var = self.effective(obs_rms)
        return obs * np.sqrt(var + self.epsilon) + mean

    def statistics(self) -> ObservationNormalizer:
        """The effective statistics, frozen: applied to an observation it gives what this wrapper gives."""
        mean, var = self.effective()
        return ObservationNormalizer(mean, var, float(self.obs_rms.count), float(self.clip_obs), float(self.epsilon))
