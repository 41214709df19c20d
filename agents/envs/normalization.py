"""Observation normalisation that cannot saturate on inputs that were constant in training.

stable-baselines3's ``VecNormalize`` divides by ``sqrt(var + 1e-8)``: an input that never varied
in training (the obstacle velocities of a static-obstacle task: variance ~1e-10 after 400k
samples) is blown up by ~1e4 and clipped to +-10 as soon as it moves. Here each input ``i`` gets a
scale of at least ``std_floor[i]``:

- ``"floor"``: running mean and variance, with ``var_i`` replaced by ``max(var_i, std_floor_i^2)``;
- ``"bounds"``: inputs whose observation bounds are finite use the fixed centre ``(low + high) / 2``
  and scale ``(high - low) / 2``; the others are normalised as in ``"floor"``.

The floor of an input is the larger of ``std_floor`` (default 0.01, in the observation's units:
1 cm, 1 cm/s, 0.01 rad) and :data:`BOUND_FRACTION` of its bound range where that is finite (every
entry of the v1 observation is bounded by the scene box). An obstacle velocity (bounds +-2 m/s) so
has a floor of 0.04 m/s, and an obstacle moving at the moving task's top speed, 0.2 m/s, maps to 5
after training on static obstacles, inside the clip of 10.

:func:`effective_statistics` turns the running statistics (saved as they are, so that a
resumed run continues exactly) into the ones applied; a loaded agent applies them the same way.
"""

from __future__ import annotations

from typing import Literal

import gymnasium as gym
import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from pa10_gym.errors import ConfigurationError

__all__ = [
    "BOUND_FRACTION",
    "NORMALIZATIONS",
    "FlooredVecNormalize",
    "effective_statistics",
    "floored_moments",
    "std_floor_for",
]

Normalization = Literal["floor", "bounds"]
#: The accepted normalisation kinds.
NORMALIZATIONS: tuple[str, ...] = ("floor", "bounds")
#: Fraction of an input's finite bound range that its normalisation scale never falls below.
BOUND_FRACTION = 0.01


def std_floor_for(space: gym.spaces.Box, min_std: float = 0.01, bound_fraction: float = BOUND_FRACTION) -> np.ndarray:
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


def floored_moments(
    observations: np.ndarray, std_floor: float | np.ndarray = 0.01, epsilon: float = 1e-8
) -> tuple[np.ndarray, np.ndarray]:
    """Fixed statistics of a data set: its mean and its variance floored so the scale is >= ``std_floor``.

    Args:
        observations: ``(M, D)``, M >= 1.
        std_floor: scale floor per input, ``(D,)`` or a scalar, > 0.
        epsilon: added to the variance by the normalisation (as ``VecNormalize``).

    Returns:
        ``(mean, var)``, each ``(D,)``, with ``sqrt(var + epsilon) >= std_floor``.
    """
    obs = np.asarray(observations, dtype=np.float64)
    if obs.ndim != 2 or len(obs) < 1:
        raise ConfigurationError(f"observations must have shape (M, D) with M >= 1, got {obs.shape}")
    floor = _floor(std_floor, obs.shape[1:])
    return obs.mean(axis=0), np.maximum(obs.var(axis=0), floor**2 - epsilon)


def _floor(std_floor: float | np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    floor = np.broadcast_to(np.asarray(std_floor, dtype=np.float64), shape).copy()
    if not np.all(np.isfinite(floor) & (floor > 0)):
        raise ConfigurationError(f"std_floor must be finite and > 0 for every input, got {std_floor!r}")
    return floor


def effective_statistics(
    mean: np.ndarray,
    var: np.ndarray,
    space: gym.spaces.Box,
    std_floor: float | np.ndarray = 0.01,
    kind: Normalization = "floor",
    epsilon: float = 1e-8,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``(mean, var)`` that the normalisation ``kind`` uses given running statistics ``(mean, var)``.

    ``(obs - mean) / sqrt(var + epsilon)`` with these is the normalisation of the module docstring:
    ``sqrt(var + epsilon) >= floor`` everywhere, with ``floor = max(std_floor, BOUND_FRACTION (high - low))``
    where the bounds are finite and ``std_floor`` elsewhere; with ``"bounds"`` the inputs with finite
    bounds get centre ``(low + high) / 2`` and scale ``max((high - low) / 2, floor)``.

    Args:
        mean, var: running statistics, ``(D,)``.
        space: the observation space, ``(D,)``.
        std_floor: scale floor per input, ``(D,)`` or a scalar, > 0.
        kind: ``"floor"`` or ``"bounds"``.
        epsilon: added to the variance by the normalisation.
    """
    if kind not in NORMALIZATIONS:
        raise ConfigurationError(f"kind must be one of {NORMALIZATIONS}, got {kind!r}")
    mean, var = np.asarray(mean, dtype=np.float64), np.asarray(var, dtype=np.float64)
    low, high = np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)
    if low.shape != mean.shape:
        raise ConfigurationError(f"space must have shape {mean.shape}, got {low.shape}")
    floor = np.maximum(_floor(std_floor, mean.shape), std_floor_for(space, min_std=np.finfo(float).tiny))
    fixed = np.isfinite(low) & np.isfinite(high) & (high > low) if kind == "bounds" else np.zeros(mean.shape, bool)
    safe_low, safe_high = np.where(fixed, low, -1.0), np.where(fixed, high, 1.0)
    fixed_var = np.maximum((safe_high - safe_low) / 2, floor) ** 2 - epsilon
    out_mean = np.where(fixed, (safe_low + safe_high) / 2, mean)
    out_var = np.where(fixed, fixed_var, np.maximum(var, floor**2 - epsilon))
    return out_mean, out_var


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
        self.std_floor = _floor(std_floor, space.shape)
        self.kind = kind

    def effective(self, obs_rms: RunningMeanStd | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The ``(mean, var)`` the normalisation uses (:func:`effective_statistics` of the running ones)."""
        rms = self.obs_rms if obs_rms is None else obs_rms
        return effective_statistics(rms.mean, rms.var, self.observation_space, self.std_floor, self.kind, self.epsilon)

    def _normalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        mean, var = self.effective(obs_rms)
        return np.clip((obs - mean) / np.sqrt(var + self.epsilon), -self.clip_obs, self.clip_obs)

    def _unnormalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        mean, var = self.effective(obs_rms)
        return obs * np.sqrt(var + self.epsilon) + mean
