"""Wrappers of :class:`~pa10_gym.env.PA10AvoidEnv` for learning on top of a controller.

:class:`ResidualActionWrapper` turns any ``predict``-style policy (a controller, typically the
annealing network) into the base of a residual policy: the agent's action is a correction added
to the base action. The arithmetic lives in :func:`residual_action` and
:func:`append_base_action`, so that a trained residual agent applied outside the wrapper
(``agents.models``) computes exactly what the wrapper computed during training.

This module takes the base policy as an argument and imports nothing from the floors above.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pa10_gym.errors import ConfigurationError, check_non_negative
from pa10_gym.scoring import PredictPolicy

__all__ = ["ResidualActionWrapper", "ResidualConfig", "append_base_action", "residual_action"]


@dataclass(frozen=True)
class ResidualConfig:
    """How a residual action is combined with the base action.

    Args:
        scale: factor of the residual, ``applied = clip(base + scale * residual)``; >= 0. The
            residual lies in the env's action box ([-1, 1] per joint), so ``scale`` bounds the
            correction as a fraction of each joint's velocity limit.
        observe_base_action: append the base action (``n`` entries) to the observation.
    """

    scale: float = 0.2
    observe_base_action: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale", check_non_negative("scale", self.scale))
        if not isinstance(self.observe_base_action, (bool, np.bool_)):
            raise ConfigurationError(
                f"observe_base_action must be a bool, got {type(self.observe_base_action).__name__} "
                f"{self.observe_base_action!r}"
            )


def residual_action(
    base: np.ndarray, residual: np.ndarray, scale: float, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    """``clip(base + scale * residual, low, high)`` in float64.

    Args:
        base: base actions, ``(n,)`` or ``(N, n)``.
        residual: residual actions, same shape as ``base``.
        scale: residual factor (>= 0).
        low, high: action bounds, ``(n,)``.

    Returns:
        The applied actions, float64, shape of ``base``.
    """
    base = np.asarray(base, dtype=np.float64)
    residual = np.asarray(residual, dtype=np.float64)
    if base.shape != residual.shape:
        raise ValueError(f"residual must have the shape of the base action {base.shape}, got {residual.shape}")
    return np.clip(base + scale * residual, low, high)


def append_base_action(observation: np.ndarray, base: np.ndarray) -> np.ndarray:
    """The observation with the base action appended on the last axis, float32.

    Args:
        observation: ``(D,)`` or ``(N, D)``.
        base: ``(n,)`` or ``(N, n)``.

    Returns:
        ``(D + n,)`` or ``(N, D + n)``.
    """
    obs = np.asarray(observation, dtype=np.float32)
    return np.concatenate([obs, np.asarray(base, dtype=np.float32)], axis=-1)


class ResidualActionWrapper(gym.Wrapper):
    """Learn a correction of a base policy: the applied action is ``clip(base(obs) + scale * residual)``.

    The wrapped env's action is the residual, in the same box as the env's action. At every
    reset (including a vector env's autoreset, which calls :meth:`reset`) the base policy is
    told that a new episode starts (``episode_start = True``), so a stateful controller drops
    its state. The base policy sees the env's own observation and is called deterministically.

    ``info`` gains ``base_action`` (the base's action for the observation that this step acted
    on), ``residual_action`` (as given, float64) and ``applied_action`` (what the env received),
    each ``(n,)``; after ``reset`` only ``base_action``.

    Give each wrapped env its own base policy if the policy keeps internal per-episode state,
    e.g. ``gym.make_vec(id, n, wrappers=[lambda e: ResidualActionWrapper(e, make_base(e))])``.

    Args:
        env: the env (its action space must be a ``Box``).
        base_policy: any policy with an SB3-style ``predict``.
        scale: residual factor, see :class:`ResidualConfig`.
        observe_base_action: append the base action to the observation (the observation space
            grows by ``n`` entries bounded by the action box).
    """

    def __init__(
        self, env: gym.Env, base_policy: PredictPolicy, scale: float = 0.2, observe_base_action: bool = False
    ) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, spaces.Box):
            raise ConfigurationError(f"env.action_space must be a Box, got {type(env.action_space).__name__}")
        if not callable(getattr(base_policy, "predict", None)):
            raise ConfigurationError(
                f"base_policy must have a predict(observation, state, episode_start, deterministic) method, "
                f"got {type(base_policy).__name__}"
            )
        self.config = ResidualConfig(scale, observe_base_action)
        self.base_policy = base_policy
        self._low = env.action_space.low.astype(np.float64)
        self._high = env.action_space.high.astype(np.float64)
        if observe_base_action:
            obs_space = env.observation_space
            if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
                raise ConfigurationError(
                    f"observe_base_action needs a flat Box observation space, got {env.observation_space}"
                )
            self.observation_space = spaces.Box(
                np.concatenate([obs_space.low, env.action_space.low]).astype(np.float32),
                np.concatenate([obs_space.high, env.action_space.high]).astype(np.float32),
                dtype=np.float32,
            )
        self._base_action: np.ndarray | None = None
        self._base_state: Any = None

    @property
    def scale(self) -> float:
        """The residual factor."""
        return self.config.scale

    @property
    def base_action(self) -> np.ndarray:
        """The base action for the current observation, ``(n,)`` float64."""
        if self._base_action is None:
            raise gym.error.ResetNeeded("base_action is set by reset(); call reset() first")
        return self._base_action.copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Reset the env and the base policy's episode state."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._base_state = None
        self._query_base(obs, episode_start=True)
        info["base_action"] = self._base_action.copy()
        return self._observe(obs), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply ``clip(base + scale * action)``; ``action`` is the residual."""
        if self._base_action is None:
            raise gym.error.ResetNeeded("step() called before reset(); call reset() first")
        residual = np.asarray(action, dtype=np.float64)
        base = self._base_action
        applied = residual_action(base, residual, self.config.scale, self._low, self._high)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        info["base_action"] = base.copy()
        info["residual_action"] = residual.copy()
        info["applied_action"] = applied.copy()
        self._query_base(obs, episode_start=False)
        return self._observe(obs), reward, terminated, truncated, info

    def _query_base(self, obs: np.ndarray, episode_start: bool) -> None:
        action, self._base_state = self.base_policy.predict(
            obs, state=self._base_state, episode_start=np.array([episode_start]), deterministic=True
        )
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self._low.shape:
            raise ValueError(f"base_policy must return actions of shape {self._low.shape}, got {action.shape}")
        self._base_action = action

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        if self.config.observe_base_action:
            return append_base_action(obs, self._base_action)
        return obs
