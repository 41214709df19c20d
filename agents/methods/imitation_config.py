"""The settings of behaviour cloning and DAgger (:mod:`agents.methods.imitation`), as plain validated data."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pa10_gym.errors import ConfigurationError

__all__ = ["BCConfig", "DAggerConfig"]


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigurationError(f"{name} must be an integer >= {low}, got {value!r}")


def _check_positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ConfigurationError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class BCConfig:
    """Behaviour cloning.

    Args:
        steps: vector-env steps of expert data per round (``steps * n_envs`` samples at most), >= 1.
        n_envs: envs of the native vector env, >= 1.
        epochs: passes over the data per fit, >= 1.
        batch_size: samples per gradient step, >= 1.
        learning_rate: Adam's step size, > 0.
        ent_weight: weight of the entropy bonus in the loss, >= 0.
        std_floor: floor of the observation scale (observation units), > 0.
        expert_noise: standard deviation of Gaussian noise added to the expert's applied actions
            while collecting (the labels stay clean: DART, Laskey et al. 2017), so the data cover
            the states next to the expert's path that the learner's errors lead to, >= 0.
        seed: seed of the scenario draws, the network initialisation and the minibatch order.
    """

    steps: int = 1000
    n_envs: int = 8
    epochs: int = 20
    batch_size: int = 256
    learning_rate: float = 1e-3
    ent_weight: float = 1e-3
    std_floor: float = 0.01
    expert_noise: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("steps", "n_envs", "epochs", "batch_size"):
            _check_int(name, getattr(self, name), 1)
        _check_int("seed", self.seed, 0)
        _check_positive("learning_rate", self.learning_rate)
        _check_positive("std_floor", self.std_floor)
        for name in ("ent_weight", "expert_noise"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value >= 0)
            ):
                raise ConfigurationError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class DAggerConfig:
    """DAgger on top of :class:`BCConfig` (each round collects ``bc.steps`` vector-env steps).

    Args:
        rounds: rounds including round 0 (expert only), >= 1.
        rampdown_rounds: rounds over which ``beta`` falls linearly from 1 to 0, >= 1.
    """

    rounds: int = 4
    rampdown_rounds: int = 2

    def __post_init__(self) -> None:
        _check_int("rounds", self.rounds, 1)
        _check_int("rampdown_rounds", self.rampdown_rounds, 1)
