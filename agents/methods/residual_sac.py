"""Residual RL as Silver et al. (2018, Residual Policy Learning) and Johannink et al. (2019, Residual
Reinforcement Learning for Robot Control) do it, on stable-baselines3's SAC.

The agent's action is a residual on a base controller (the DANN), applied through
:func:`agents.envs.training_env.VecResidualAction`. What this module adds to plain SAC:

- **Critic burn-in with the residual held at zero**: for the first ``burn_in_steps`` env steps the
  residual is zero (plus optional small Gaussian noise, ``warmup_noise``), so the data are the base
  policy's; gradient updates (from SAC's ``learning_starts`` on) change the critics only, the
  actor and the entropy coefficient stay as initialised (their learning rate is held at 0; Adam's
  moments of their gradients still accumulate, so the first actor steps after burn-in are smoothed).
- **Warm-up drawn from the base**: SAC's uniform random actions before ``learning_starts`` are
  replaced by the same zero-plus-noise residuals, so the warm-up never leaves the base's behaviour.
- **A small initial residual std**: the actor's ``log_std`` head starts with zero weights and bias
  ``log_std_init`` (default -3: std 0.05 of the residual range, before the tanh squashing), so the
  initial exploration is small next to the DANN's typical |action| of 0.03-0.15.
- **One gradient step per transition**: ``train_freq = 1``, ``gradient_steps = 1`` with one env
  (the ``sac-residual`` agent's defaults).

The model saves and loads as a plain ``SAC``; the residual settings are not in the zip
(``agents.models.archive.load_model`` sets them from the run's configuration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC

from pa10_gym.errors import ConfigurationError

__all__ = ["ResidualRLConfig", "ResidualSAC", "set_initial_log_std"]


@dataclass(frozen=True)
class ResidualRLConfig:
    """The residual-RL settings of SAC.

    Args:
        burn_in_steps: env steps (summed over envs) with the residual held at zero and only the
            critics learning, >= 0.
        warmup_noise: standard deviation of the Gaussian residual during burn-in and warm-up
            (residual units, before ``residual_scale``), >= 0; 0 applies the base action exactly.
        log_std_init: initial log standard deviation of the residual policy, in [-20, 2].
    """

    burn_in_steps: int = 5_000
    warmup_noise: float = 0.1
    log_std_init: float = -3.0

    def __post_init__(self) -> None:
        b = self.burn_in_steps
        if isinstance(b, bool) or not isinstance(b, int) or b < 0:
            raise ConfigurationError(f"burn_in_steps must be an integer >= 0, got {b!r}")
        for name, low, high in (("warmup_noise", 0.0, math.inf), ("log_std_init", -20.0, 2.0)):
            value = getattr(self, name)
            ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
            if not ok or not low <= value <= high:
                raise ConfigurationError(f"{name} must be a finite number in [{low}, {high}], got {value!r}")


def set_initial_log_std(model, log_std: float) -> None:
    """Start ``model``'s Gaussian at standard deviation ``exp(log_std)`` in every state.

    SAC: the actor's ``log_std`` head gets zero weights and bias ``log_std``; PPO: the state-independent
    ``log_std`` parameter is set to ``log_std``.
    """
    with torch.no_grad():
        if isinstance(model, SAC):
            head = model.actor.log_std
            if not isinstance(head, torch.nn.Linear):
                raise ConfigurationError("set_initial_log_std needs SAC without gSDE (a linear log_std head)")
            head.weight.zero_()
            head.bias.fill_(log_std)
        elif hasattr(model.policy, "log_std"):
            model.policy.log_std.fill_(log_std)
        else:
            raise ConfigurationError(f"model must be SAC or PPO, got {type(model).__name__}")


class ResidualSAC(SAC):
    """SAC with critic burn-in and a base-policy warm-up (see the module docstring).

    Args:
        *args: SAC's arguments.
        burn_in_steps: see :class:`ResidualRLConfig`.
        warmup_noise: see :class:`ResidualRLConfig`.
        **kwargs: SAC's keyword arguments.
    """

    def __init__(self, *args: Any, burn_in_steps: int = 0, warmup_noise: float = 0.0, **kwargs: Any) -> None:
        ResidualRLConfig(burn_in_steps=burn_in_steps, warmup_noise=warmup_noise)  # validates
        self.burn_in_steps = int(burn_in_steps)
        self.warmup_noise = float(warmup_noise)
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        """The residual settings are not saved (a loader sets them from the run's configuration)."""
        return [*super()._excluded_save_params(), "burn_in_steps", "warmup_noise"]

    @property
    def burning_in(self) -> bool:
        """Whether the residual is held at zero and only the critics learn."""
        return self.num_timesteps < self.burn_in_steps

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        """Zero residual plus ``warmup_noise`` during burn-in and warm-up; SAC's own sampling afterwards."""
        if self.num_timesteps < max(self.burn_in_steps, learning_starts):
            shape = (n_envs, *self.action_space.shape)
            # The action space's generator, as SAC's own warm-up (seeded with the model, saved by checkpoints).
            rng = self.action_space.np_random
            noise = self.warmup_noise * rng.standard_normal(shape) if self.warmup_noise else np.zeros(shape)
            scaled = np.clip(noise, -1.0, 1.0).astype(np.float32)
            return self.policy.unscale_action(scaled), scaled
        return super()._sample_action(learning_starts, action_noise, n_envs)

    def _update_learning_rate(self, optimizers) -> None:
        """SAC's schedule, with the actor's and the entropy coefficient's rate held at 0 during burn-in."""
        super()._update_learning_rate(optimizers)
        if self.burning_in:
            for optimizer in [self.actor.optimizer] + ([self.ent_coef_optimizer] if self.ent_coef_optimizer else []):
                for group in optimizer.param_groups:
                    group["lr"] = 0.0
