"""Wrappers of :class:`~pa10_gym.env.PA10AvoidEnv` for learning on top of a controller.

:class:`ResidualActionWrapper` turns any ``predict``-style policy (a controller, typically the
annealing network) into the base of a residual policy: the agent's action is a correction added
to the base action. The arithmetic and the agent's observation space live in
:class:`ResidualAction`, the one implementation that the wrapper, the batched training env
(``agents.envs``) and a loaded residual agent (``agents.models``) all call, so that an agent
applied outside the wrapper computes exactly what the wrapper computed during training.

This module takes the base policy as an argument and imports nothing from the floors above.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pa10_gym.errors import ConfigurationError, ShapeError, check_non_negative
from pa10_gym.scoring import PredictPolicy

__all__ = ["ResidualAction", "ResidualActionWrapper", "ResidualConfig"]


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


class ResidualAction:
    """The residual formulation on an action box: what the wrapper, training and a loaded agent compute.

    The base action is the base policy's action clipped to the box (the part of it the env would
    apply); the applied action is ``clip(base + scale * residual, low, high)``; the agent observes
    the env's observation, with the base action appended if ``config.observe_base_action``.

    Args:
        config: scale and whether the base action is observed.
        action_space: the env's action box, shape ``(n,)``.
    """

    def __init__(self, config: ResidualConfig, action_space: spaces.Space) -> None:
        if not isinstance(config, ResidualConfig):
            raise ConfigurationError(f"config must be a ResidualConfig, got {type(config).__name__}")
        if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
            raise ConfigurationError(f"action_space must be a flat Box, got {action_space}")
        self.config = config
        self.action_space = action_space
        self.low = action_space.low.astype(np.float64)
        self.high = action_space.high.astype(np.float64)

    def observation_space(self, observation_space: spaces.Space) -> spaces.Space:
        """The agent's observation space: ``observation_space``, grown by the action box if observed.

        Raises:
            ConfigurationError: if the base action is observed and ``observation_space`` is not a flat Box.
        """
        if not self.config.observe_base_action:
            return observation_space
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ConfigurationError(f"observe_base_action needs a flat Box observation space, got {observation_space}")
        return spaces.Box(
            np.concatenate([observation_space.low, self.action_space.low]).astype(np.float32),
            np.concatenate([observation_space.high, self.action_space.high]).astype(np.float32),
            dtype=np.float32,
        )

    def base(
        self, policy: PredictPolicy, observation: np.ndarray, state: Any, episode_start: np.ndarray
    ) -> tuple[np.ndarray, Any]:
        """The base action for ``observation`` (``(D,)`` or ``(N, D)``), float64 in the box, and the policy's state.

        Raises:
            ShapeError: if the policy's action is not ``observation.shape[:-1] + (n,)``.
        """
        action, state = policy.predict(observation, state=state, episode_start=episode_start, deterministic=True)
        action = np.asarray(action, dtype=np.float64)
        expected = np.shape(observation)[:-1] + self.low.shape
        if action.shape != expected:
            raise ShapeError(f"base_policy must return actions of shape {expected}, got {action.shape}")
        return np.clip(action, self.low, self.high), state

    def applied(self, base: np.ndarray, residual: np.ndarray) -> np.ndarray:
        """``clip(base + scale * residual, low, high)``, float64, the shape of ``base`` (``(n,)`` or ``(N, n)``).

        Raises:
            ShapeError: if ``residual`` does not have the shape of ``base``.
        """
        base = np.asarray(base, dtype=np.float64)
        residual = np.asarray(residual, dtype=np.float64)
        if base.shape != residual.shape:
            raise ShapeError(f"residual must have the shape of the base action {base.shape}, got {residual.shape}")
        return np.clip(base + self.config.scale * residual, self.low, self.high)

    def observe(self, observation: np.ndarray, base: np.ndarray) -> np.ndarray:
        """What the agent observes: ``observation`` (``(D,)`` or ``(N, D)``), with ``base`` appended
        on the last axis (float32, ``D + n`` entries) if the base action is observed."""
        if not self.config.observe_base_action:
            return observation
        obs = np.asarray(observation, dtype=np.float32)
        return np.concatenate([obs, np.asarray(base, dtype=np.float32)], axis=-1)


class ResidualActionWrapper(gym.Wrapper):
    """Learn a correction of a base policy: the applied action is ``clip(base(obs) + scale * residual)``.

    The wrapped env's action is the residual, in the same box as the env's action. At every
    reset (including a vector env's autoreset, which calls :meth:`reset`) the base policy is
    told that a new episode starts (``episode_start = True``), so a stateful controller drops
    its state. The base policy sees the env's own observation and is called deterministically.

    ``info`` gains ``base_action`` (the base's action, clipped to the action box, for the
    observation that this step acted on), ``residual_action`` (as given, float64) and
    ``applied_action`` (what the env received), each ``(n,)``; after ``reset`` only ``base_action``.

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
        if not callable(getattr(base_policy, "predict", None)):
            raise ConfigurationError(
                f"base_policy must have a predict(observation, state, episode_start, deterministic) method, "
                f"got {type(base_policy).__name__}"
            )
        self.config = ResidualConfig(scale, observe_base_action)
        self.residual_action = ResidualAction(self.config, env.action_space)
        self.base_policy = base_policy
        self.observation_space = self.residual_action.observation_space(env.observation_space)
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
        return self.residual_action.observe(obs, self._base_action), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply ``clip(base + scale * action)``; ``action`` is the residual."""
        if self._base_action is None:
            raise gym.error.ResetNeeded("step() called before reset(); call reset() first")
        residual = np.asarray(action, dtype=np.float64)
        base = self._base_action
        applied = self.residual_action.applied(base, residual)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        info["base_action"] = base.copy()
        info["residual_action"] = residual.copy()
        info["applied_action"] = applied.copy()
        self._query_base(obs, episode_start=False)
        return self.residual_action.observe(obs, self._base_action), reward, terminated, truncated, info

    def _query_base(self, obs: np.ndarray, episode_start: bool) -> None:
        start = np.array([episode_start])
        self._base_action, self._base_state = self.residual_action.base(self.base_policy, obs, self._base_state, start)
