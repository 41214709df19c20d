"""pa10-gym: obstacle avoidance for the kinematically redundant PA10-7C arm.

Importing the package registers the environments listed in :data:`ENV_IDS`, in two versions of
the MDP (see :class:`~pa10_gym.env.PA10AvoidEnv` for its definition and version history):

- ``PA10Avoid-v2`` / ``-v1``: the scenario of Liu & Wang (ISNN 2005);
- ``PA10AvoidRandom-v2`` / ``-v1``: random starts, trajectories and static obstacles;
- ``PA10AvoidMoving-v2`` / ``-v1``: the same with moving obstacles.

Version 2 (:data:`V2_SETTINGS`) is the one to learn on: a reward with slope at every tracking
error and a bounded collision, actions scaled to the task, truncation at the task's horizon, and
the handicaps (``model_error``, ``sensor_noise``, ``action_latency``, ``observe_obstacle_velocity``,
``obstacle_speed_scale``) as keyword arguments. Version 1 stays as it was.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from pa10_gym.actions import DEFAULT_FINE_SPEED
from pa10_gym.env import PA10AvoidEnv
from pa10_gym.observation import ObservationLayout
from pa10_gym.reward import Reward, RewardV2
from pa10_gym.robot import PA10_7C, RobotModel
from pa10_gym.scene import SceneBox
from pa10_gym.state import DANGER_DISTANCE, KinematicState
from pa10_gym.tasks import PaperTask, RandomTask, Scenario

__all__ = [
    "DANGER_DISTANCE",
    "ENV_IDS",
    "PA10_7C",
    "V1_ENV_IDS",
    "V2_ENV_IDS",
    "V2_SETTINGS",
    "KinematicState",
    "ObservationLayout",
    "PA10AvoidEnv",
    "PaperTask",
    "RandomTask",
    "Reward",
    "RewardV2",
    "RobotModel",
    "Scenario",
    "SceneBox",
]
__version__ = "0.1.0"

#: Episode length of every registered id: the paper's 10 s task at dt = 0.01 s.
MAX_EPISODE_STEPS = 1000

_TASKS = {"PA10Avoid": "paper", "PA10AvoidRandom": "random", "PA10AvoidMoving": "moving"}

#: The keyword arguments of the v2 ids beyond the task (v1 ids take the defaults).
V2_SETTINGS: dict[str, object] = {
    "reward": "v2",
    "action_fine_speed": DEFAULT_FINE_SPEED,
    "truncate_at_horizon": True,
}
_VERSION_SETTINGS: dict[int, dict[str, object]] = {1: {}, 2: V2_SETTINGS}

#: The v1 ids, then the v2 ids.
V1_ENV_IDS: tuple[str, ...] = tuple(f"{name}-v1" for name in _TASKS)
V2_ENV_IDS: tuple[str, ...] = tuple(f"{name}-v2" for name in _TASKS)
#: Every registered id.
ENV_IDS: tuple[str, ...] = V1_ENV_IDS + V2_ENV_IDS

for _version, _settings in _VERSION_SETTINGS.items():
    for _name, _task in _TASKS.items():
        _env_id = f"{_name}-v{_version}"
        if _env_id not in registry:
            register(
                id=_env_id,
                entry_point="pa10_gym.env:PA10AvoidEnv",
                vector_entry_point="pa10_gym.vector_env:PA10AvoidVectorEnv",
                max_episode_steps=MAX_EPISODE_STEPS,
                kwargs={"task": _task, **_settings},
            )
