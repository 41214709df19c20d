"""Every policy name of the project, resolved in one place.

A policy name is one of

- a controller of :mod:`baselines` (:data:`CONTROLLER_NAMES`: ``dann``, ``qp``, ..., ``zero``), built
  by :func:`baselines.policy.make_policy` on the env, the one registry of controllers (a residual
  agent's base, ``TrainConfig.base_policy``, is one of them too); ``zero`` is the zero-velocity
  controller everywhere (rollouts, suites, residual bases);
- ``random``: uniform random actions (:class:`~pa10_gym.scoring.RandomPolicy`), seeded;
- the path of a saved agent, ``*.zip``, loaded by :func:`agents.models.load_policy`.

The command line and the library call the same functions; an unknown name raises
:class:`~pa10_gym.errors.ConfigurationError` naming the parameter, the accepted names and the name
given.
"""

from __future__ import annotations

from typing import Any

from baselines.policy import POLICY_NAMES as CONTROLLER_NAMES
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import PredictPolicy, RandomPolicy

__all__ = [
    "CONTROLLER_NAMES",
    "POLICY_NAMES",
    "SAVED_AGENT_SUFFIX",
    "check_policy_name",
    "is_saved_agent",
    "make_named_policy",
]

#: The file suffix of a saved agent.
SAVED_AGENT_SUFFIX = ".zip"

#: Every policy name that is not a saved agent: the controllers, then ``random``.
POLICY_NAMES: tuple[str, ...] = (*CONTROLLER_NAMES, "random")


def is_saved_agent(name: str) -> bool:
    """Whether ``name`` is the path of a saved agent (ends with ``.zip``)."""
    return isinstance(name, str) and name.endswith(SAVED_AGENT_SUFFIX)


def check_policy_name(name: str, parameter: str = "policy") -> str:
    """``name`` if it is a policy name (see the module docstring); a saved agent's file is not opened here.

    Raises:
        ConfigurationError: naming ``parameter``, the accepted names and ``name``.
    """
    if name in POLICY_NAMES or is_saved_agent(name):
        return name
    raise ConfigurationError(f"{parameter} must be one of {POLICY_NAMES} or a saved model (.zip), got {name!r}")


def make_named_policy(name: str, env: Any, seed: int | None = 0, parameter: str = "policy") -> PredictPolicy:
    """The policy ``name`` for ``env``: a controller, ``random`` (seeded with ``seed``) or a saved agent.

    Raises:
        ConfigurationError: for a name that is none of them (see :func:`check_policy_name`).
        agents.models.ModelLoadError: if a saved agent cannot be loaded.
    """
    check_policy_name(name, parameter)
    if name in CONTROLLER_NAMES:
        return make_policy(name, env)
    if name == "random":
        return RandomPolicy(env.action_space.shape[-1], seed=seed)
    from agents.models import load_policy  # stable-baselines3 and torch, only for a saved agent

    return load_policy(name, env)
