"""What every floor shares about one instant of the task: the kinematic state a controller acts on,
and the danger-zone depth that decides when a link is in danger.

The env, the controllers and the learned agents all import these from here, so that the
controllers depend on neither the env's observation nor its reward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa10_gym.arrays import map_arrays

__all__ = ["DANGER_DISTANCE", "KinematicState"]

#: The paper's danger-zone depth ``d_T`` [m]: a link closer than this to an obstacle surface is in danger.
DANGER_DISTANCE = 0.05


@dataclass(frozen=True, eq=False)
class KinematicState:
    """What a controller sees: the arm, the target and the obstacles at one instant.

    All fields share a batch shape ``B`` (``()`` for one state).

    Attributes:
        q: joint positions [rad], ``B + (n,)``.
        target_position: desired end-effector position [m], ``B + (3,)``.
        target_velocity: desired end-effector velocity [m/s], ``B + (3,)``.
        obstacle_positions: obstacle centres [m], ``B + (K, 3)``.
        obstacle_velocities: obstacle velocities [m/s], ``B + (K, 3)``.
        obstacle_radii: obstacle radii [m], ``B + (K,)``.
        obstacle_mask: which of the ``K`` entries are obstacles, ``B + (K,)`` bool.
    """

    q: np.ndarray
    target_position: np.ndarray
    target_velocity: np.ndarray
    obstacle_positions: np.ndarray
    obstacle_velocities: np.ndarray
    obstacle_radii: np.ndarray
    obstacle_mask: np.ndarray

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch shape ``B``."""
        return self.q.shape[:-1]

    def __getitem__(self, index) -> KinematicState:
        """The state (or sub-batch) at ``index`` of the batch."""
        return map_arrays(lambda a: a[index], self)
