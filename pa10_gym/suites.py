"""Scoring suites: named env settings on which every policy is scored on the same scenarios.

A suite is an env id with keyword arguments. Episode ``k`` of a suite scored with seed ``S``
resets with scenario seed ``S + k``, so the same seeds give the same scenarios for every policy,
and the handicap suites of a base suite share its scenarios (the handicaps change what the
policy sees or how its actions act, not the scenario).

The v2 suites (:data:`V2_SUITES`): ``paper``, ``random``, ``moving``, and one suite per handicap at
the size chosen for the study (each where the annealing network falls short of its unhandicapped
score, measured by ``python scripts/measure_mdp.py``; :data:`HANDICAP_SWEEPS` holds the sizes each
handicap is swept over). The v1 suites (:data:`V1_SUITES`) are the three v1 ids.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import gymnasium as gym

from pa10_gym.errors import ConfigurationError

__all__ = [
    "HANDICAP_SWEEPS",
    "SUITES",
    "V1_SUITES",
    "V2_SUITES",
    "HandicapSweep",
    "Suite",
    "get_suite",
]


@dataclass(frozen=True)
class Suite:
    """An env id and its keyword arguments.

    Args:
        name: the suite's name.
        env_id: a registered id.
        settings: keyword arguments of ``gym.make`` / ``gym.make_vec`` (the handicaps).
        description: what the suite tests, in a few words.
    """

    name: str
    env_id: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))

    def make(self, **kwargs: Any) -> gym.Env:
        """``gym.make(env_id, **settings, **kwargs)``."""
        return gym.make(self.env_id, **{**self.settings, **kwargs})

    def make_vec(self, num_envs: int, **kwargs: Any) -> gym.vector.VectorEnv:
        """The native vector env of the suite with ``num_envs`` envs."""
        return gym.make_vec(
            self.env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **{**self.settings, **kwargs}
        )


@dataclass(frozen=True)
class HandicapSweep:
    """The sizes a handicap is swept over, on a base suite.

    Args:
        argument: the env keyword of the handicap.
        base: the base suite's name.
        sizes: the values swept (the first is the handicap's off value).
        unit: the unit of the sizes.
        study_size: the size of the handicap suite of the study.
    """

    argument: str
    base: str
    sizes: tuple[Any, ...]
    unit: str
    study_size: Any


#: Each handicap: its argument, base suite, the sizes swept, and the size the study scores at.
HANDICAP_SWEEPS: dict[str, HandicapSweep] = {
    "model-error": HandicapSweep("model_error", "random", (0.0, 0.001, 0.002, 0.005, 0.01), "m and rad", 0.002),
    "sensor-noise": HandicapSweep("sensor_noise", "random", (0.0, 0.002, 0.005, 0.01, 0.02), "m and rad", 0.01),
    "latency": HandicapSweep("action_latency", "random", (0, 2, 5, 8, 10), "control periods", 8),
    "hidden-velocity": HandicapSweep("observe_obstacle_velocity", "moving", (True, False), "", False),
    "fast-obstacles": HandicapSweep("obstacle_speed_scale", "moving", (1.0, 1.5, 2.0, 3.0, 5.0), "x 0.2 m/s", 3.0),
}

_V2_BASES = {
    "paper": Suite("paper", "PA10Avoid-v2", description="the paper's scenario"),
    "random": Suite("random", "PA10AvoidRandom-v2", description="random paths and static obstacles"),
    "moving": Suite("moving", "PA10AvoidMoving-v2", description="random paths and moving obstacles"),
}
_DESCRIPTIONS = {
    "model-error": "a calibration gap: the simulated arm's lengths and joint zeros off by this standard deviation",
    "sensor-noise": "noise on the observed joint positions and obstacle centres",
    "latency": "actions take effect this many control periods late",
    "hidden-velocity": "obstacle velocities not observed",
    "fast-obstacles": "moving obstacles up to this multiple of 0.2 m/s",
}

#: The v2 suites: the three tasks and one suite per handicap at its study size.
V2_SUITES: dict[str, Suite] = {
    **_V2_BASES,
    **{
        name: Suite(
            name,
            _V2_BASES[sweep.base].env_id,
            {sweep.argument: sweep.study_size},
            f"{_DESCRIPTIONS[name]} ({sweep.argument}={sweep.study_size!r}, on {sweep.base})",
        )
        for name, sweep in HANDICAP_SWEEPS.items()
    },
}

#: The v1 suites, the three v1 ids.
V1_SUITES: dict[str, Suite] = {
    "paper": Suite("paper", "PA10Avoid-v1", description="the paper's scenario (v1)"),
    "random": Suite("random", "PA10AvoidRandom-v1", description="random paths and static obstacles (v1)"),
    "moving": Suite("moving", "PA10AvoidMoving-v1", description="random paths and moving obstacles (v1)"),
}

#: Every suite by version.
SUITES: dict[int, dict[str, Suite]] = {1: V1_SUITES, 2: V2_SUITES}


def get_suite(name: str, version: int = 2) -> Suite:
    """The suite ``name`` of MDP ``version``.

    Raises:
        ConfigurationError: naming the suites of that version.
    """
    if version not in SUITES:
        raise ConfigurationError(f"version must be one of {tuple(SUITES)}, got {version!r}")
    suites = SUITES[version]
    if name not in suites:
        raise ConfigurationError(f"suite must be one of {tuple(suites)} (v{version}), got {name!r}")
    return suites[name]
