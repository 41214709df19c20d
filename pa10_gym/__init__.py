"""pa10-gym: obstacle avoidance for the kinematically redundant PA10-7C arm.

Importing the package registers the environments listed in :data:`ENV_IDS` (version 1 of the
MDP; see :class:`~pa10_gym.env.PA10AvoidEnv` for its definition and version history):

- ``PA10Avoid-v1``: the scenario of Liu & Wang (ISNN 2005);
- ``PA10AvoidRandom-v1``: random starts, trajectories and static obstacles;
- ``PA10AvoidMoving-v1``: the same with moving obstacles.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from pa10_gym.env import PA10AvoidEnv
from pa10_gym.observation import ObservationLayout
from pa10_gym.reward import Reward
from pa10_gym.robot import PA10_7C, RobotModel
from pa10_gym.scene import SceneBox
from pa10_gym.state import DANGER_DISTANCE, KinematicState
from pa10_gym.tasks import PaperTask, RandomTask, Scenario

__all__ = [
    "DANGER_DISTANCE",
    "ENV_IDS",
    "PA10_7C",
    "KinematicState",
    "ObservationLayout",
    "PA10AvoidEnv",
    "PaperTask",
    "RandomTask",
    "Reward",
    "RobotModel",
    "Scenario",
    "SceneBox",
]
__version__ = "0.1.0"

#: Episode length of every registered id: the paper's 10 s task at dt = 0.01 s.
MAX_EPISODE_STEPS = 1000

_VARIANTS = {"PA10Avoid-v1": "paper", "PA10AvoidRandom-v1": "random", "PA10AvoidMoving-v1": "moving"}

#: The registered environment ids.
ENV_IDS: tuple[str, ...] = tuple(_VARIANTS)

for _env_id, _task in _VARIANTS.items():
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point="pa10_gym.env:PA10AvoidEnv",
            vector_entry_point="pa10_gym.vector_env:PA10AvoidVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"task": _task},
        )
