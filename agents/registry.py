"""Every policy name of the project, resolved in one place.

A policy name is one of

- a controller of :mod:`baselines` (:data:`CONTROLLER_NAMES`: ``dann``, ``qp``, ..., ``zero``), built
  by :func:`baselines.policy.make_policy` on the env, the one registry of controllers (a residual
  agent's base, ``TrainConfig.base_policy``, is one of them too); ``zero`` is the zero-velocity
  controller everywhere (rollouts, suites, residual bases);
- ``random``: uniform random actions (:class:`~pa10_gym.scoring.RandomPolicy`), seeded;
- the path of a saved agent, ``*.zip``, loaded by :func:`agents.models.policy.load_policy`;
- the path of an offline agent, ``*.npz`` (``pa10-gym offline``), loaded by
  :func:`agents.offline.policy.load_offline_policy`;
- the path of a controller configuration, ``*.json``: any controller with options, as
  ``pa10-gym tune --agent dann`` writes it (``{"policy": "dann", "formulation": {...},
  "network": {...}}``; ``{"policy": "qp"}`` is the ``qp`` controller; ``network`` applies to the
  annealing network's variants only), read by :func:`load_controller_config`.

The command line and the library call the same functions; an unknown name raises
:class:`~pa10_gym.errors.ConfigurationError` naming the parameter, the accepted names and the name
given.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from baselines.policy import CONTROLLER_NAMES, make_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import read_config_file
from pa10_gym.scoring import PredictPolicy, RandomPolicy

__all__ = [
    "CONTROLLER_CONFIG_SUFFIX",
    "CONTROLLER_NAMES",
    "OFFLINE_AGENT_SUFFIX",
    "POLICY_NAMES",
    "SAVED_AGENT_SUFFIX",
    "check_controller_config",
    "check_policy_name",
    "is_controller_config",
    "is_offline_agent",
    "is_saved_agent",
    "load_controller_config",
    "make_configured_controller",
    "make_named_policy",
]

#: The file suffix of a saved agent.
SAVED_AGENT_SUFFIX = ".zip"
#: The file suffix of an offline agent (:mod:`agents.offline.policy`).
OFFLINE_AGENT_SUFFIX = ".npz"
#: The file suffix of a controller configuration.
CONTROLLER_CONFIG_SUFFIX = ".json"
#: Keys of a controller configuration: the controller's name and its option tables.
_CONTROLLER_CONFIG_KEYS = ("policy", "formulation", "network")

#: Every policy name that is not a saved agent: the controllers, then ``random``.
POLICY_NAMES: tuple[str, ...] = (*CONTROLLER_NAMES, "random")


def is_saved_agent(name: str) -> bool:
    """Whether ``name`` is the path of a saved agent (ends with ``.zip``)."""
    return isinstance(name, str) and name.endswith(SAVED_AGENT_SUFFIX)


def is_offline_agent(name: str) -> bool:
    """Whether ``name`` is the path of an offline agent (ends with ``.npz``)."""
    return isinstance(name, str) and name.endswith(OFFLINE_AGENT_SUFFIX)


def is_controller_config(name: str) -> bool:
    """Whether ``name`` is the path of a controller configuration (ends with ``.json``)."""
    return isinstance(name, str) and name.endswith(CONTROLLER_CONFIG_SUFFIX)


def check_controller_config(data: Any, source: str = "controller configuration") -> dict[str, Any]:
    """``data`` as a controller configuration ``{"policy": NAME, "formulation": {...}, "network": {...}}``.

    Raises:
        ConfigurationError: naming ``source`` and the offending key or value.
    """
    if not isinstance(data, Mapping):
        raise ConfigurationError(f"{source} must be a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_CONTROLLER_CONFIG_KEYS))
    if unknown:
        raise ConfigurationError(f"{source} keys must be among {list(_CONTROLLER_CONFIG_KEYS)}, got unknown {unknown}")
    if data.get("policy") not in CONTROLLER_NAMES:
        raise ConfigurationError(f"{source} policy must be one of {CONTROLLER_NAMES}, got {data.get('policy')!r}")
    for key in ("formulation", "network"):
        if not isinstance(data.get(key, {}), Mapping):
            raise ConfigurationError(f"{source} {key} must be an object of options, got {data[key]!r}")
    return {
        "policy": data["policy"],
        "formulation": dict(data.get("formulation", {})),
        "network": dict(data.get("network", {})),
    }


def load_controller_config(path: str | Path) -> dict[str, Any]:
    """The controller configuration in the file ``path`` (see :func:`check_controller_config`).

    Raises:
        ConfigurationError: for a missing, unreadable or malformed file, naming it.
    """
    data = read_config_file(path, "controller configuration")
    return check_controller_config(data, f"controller configuration {path}")


def make_configured_controller(config: Mapping[str, Any], env: Any) -> PredictPolicy:
    """The controller of a configuration (:func:`check_controller_config`) as a policy of ``env``.

    Raises:
        ConfigurationError: for an invalid configuration or option.
    """
    config = check_controller_config(config)
    # An empty network table is no network option: every controller, not only the annealing network's
    # variants, takes a configuration such as ``{"policy": "qp"}``.
    network = config["network"] or None
    return make_policy(config["policy"], env, formulation=config["formulation"], network=network)


def check_policy_name(name: str, parameter: str = "policy") -> str:
    """``name`` if it is a policy name (see the module docstring); a file named is not opened here.

    Raises:
        ConfigurationError: naming ``parameter``, the accepted names and ``name``.
    """
    if name in POLICY_NAMES or is_saved_agent(name) or is_offline_agent(name) or is_controller_config(name):
        return name
    raise ConfigurationError(
        f"{parameter} must be one of {POLICY_NAMES}, a saved model (.zip), an offline agent (.npz) or a controller "
        f"configuration (.json), got {name!r}"
    )


def make_named_policy(name: str, env: Any, seed: int | None = 0, parameter: str = "policy") -> PredictPolicy:
    """The policy ``name`` for ``env``: a controller, ``random`` (seeded with ``seed``), a saved agent, an
    offline agent or a controller configuration file.

    Raises:
        ConfigurationError: for a name that is none of them (see :func:`check_policy_name`), or an
            invalid controller configuration.
        agents.models.archive.ModelLoadError: if a saved agent cannot be loaded.
    """
    check_policy_name(name, parameter)
    if name in CONTROLLER_NAMES:
        return make_policy(name, env)
    if name == "random":
        return RandomPolicy(env.action_space.shape[-1], seed=seed)
    if is_controller_config(name):
        return make_configured_controller(load_controller_config(name), env)
    if is_offline_agent(name):
        from agents.offline.policy import load_offline_policy  # numpy only

        return load_offline_policy(name, env)
    from agents.models.policy import load_policy  # stable-baselines3 and torch, only for a saved agent

    return load_policy(name, env)
