"""The flat observation vector of :class:`~pa10_gym.env.PA10AvoidEnv` and its decoder.

Layout for ``n`` joints, ``L`` links and at most ``K`` obstacles (``n = 7``, ``L = 4`` for the
PA10-7C); all positions in the base frame:

=====================  =========  ==============================================================
field                  size       meaning
=====================  =========  ==============================================================
``q``                  n          joint positions [rad]
``joint_velocity``     n          joint velocity applied over the previous step [rad/s]
``ee_position``        3          end-effector (flange) position [m]
``target_position``    3          desired end-effector position [m]
``target_velocity``    3          desired end-effector velocity [m/s]
``tracking_error``     3          ``target_position - ee_position`` [m]
per obstacle ``j``     8 + 3L     ``position`` (3) [m], ``velocity`` (3) [m/s], ``radius`` (1) [m],
                                  ``mask`` (1, 1.0 = present), ``clearance_vectors`` (L x 3) [m]:
                                  for each link, clearance times the unit vector from obstacle
                                  centre to critical point (zero for padding)
``phase``              1          ``min(t, T) / T``, task time over task duration, in [0, 1]
=====================  =========  ==============================================================

:class:`ObservationLayout` encodes and decodes; :meth:`ObservationFields.kinematic_state` gives
what a controller needs to act from the observation alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa10_gym import compiled_step
from pa10_gym.errors import ShapeError
from pa10_gym.scene import SceneBox
from pa10_gym.state import KinematicState

__all__ = ["ObservationFields", "ObservationLayout"]


@dataclass(frozen=True, eq=False)
class ObservationFields:
    """Named views of an observation (or a batch ``B`` of them); shapes as in the module table."""

    q: np.ndarray
    joint_velocity: np.ndarray
    ee_position: np.ndarray
    target_position: np.ndarray
    target_velocity: np.ndarray
    tracking_error: np.ndarray
    obstacle_position: np.ndarray
    obstacle_velocity: np.ndarray
    obstacle_radius: np.ndarray
    obstacle_mask: np.ndarray
    clearance_vectors: np.ndarray
    phase: np.ndarray

    def kinematic_state(self) -> KinematicState:
        """The controller's view, in float64."""
        f64 = np.float64
        return KinematicState(
            q=self.q.astype(f64),
            target_position=self.target_position.astype(f64),
            target_velocity=self.target_velocity.astype(f64),
            obstacle_positions=self.obstacle_position.astype(f64),
            obstacle_velocities=self.obstacle_velocity.astype(f64),
            obstacle_radii=self.obstacle_radius.astype(f64),
            obstacle_mask=self.obstacle_mask > 0.5,
        )


@dataclass(frozen=True)
class ObservationLayout:
    """Positions of the fields in the flat observation vector.

    Args:
        n_joints: number of joints ``n``.
        n_links: number of links ``L``.
        max_obstacles: obstacle slots ``K``.
    """

    n_joints: int = 7
    n_links: int = 4
    max_obstacles: int = 4

    @property
    def obstacle_size(self) -> int:
        """Entries per obstacle slot: ``8 + 3 L``."""
        return 8 + 3 * self.n_links

    @property
    def _head(self) -> int:
        return 2 * self.n_joints + 12

    @property
    def size(self) -> int:
        """Length of the observation vector."""
        return self._head + self.max_obstacles * self.obstacle_size + 1

    def bounds(
        self, position_limits: np.ndarray, velocity_limits: np.ndarray, scene: SceneBox, max_link_radius: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Finite lower and upper bounds of every entry (float32), for the observation ``Box``.

        Positions lie in the scene box, speeds are at most its ``max_speed``, the tracking error
        is at most the box's extent per axis, and a clearance vector's entries are at most
        ``diagonal + max_link_radius + max_radius`` in magnitude (clearance is a distance
        inside the box less the two radii).

        Args:
            position_limits, velocity_limits: the joints' limits, ``(n,)`` [rad], [rad/s].
            scene: the scene box.
            max_link_radius: largest link radius [m].
        """
        low = np.empty(self.size)
        high = np.empty(self.size)
        box_low, box_high = np.array(scene.low), np.array(scene.high)
        fields = {
            "q": (-position_limits, position_limits),
            "joint_velocity": (-velocity_limits, velocity_limits),
            "ee_position": (box_low, box_high),
            "target_position": (box_low, box_high),
            "target_velocity": (-scene.max_speed, scene.max_speed),
            "tracking_error": (box_low - box_high, box_high - box_low),
        }
        start = 0
        for lo, hi in fields.values():
            size = np.size(lo) if np.ndim(lo) else 3
            low[start : start + size], high[start : start + size] = lo, hi
            start += size
        reach = scene.diagonal + max_link_radius + scene.max_radius
        per_low, per_high = self._obstacle_block(low), self._obstacle_block(high)
        per_low[..., 0:3], per_high[..., 0:3] = box_low, box_high
        per_low[..., 3:6], per_high[..., 3:6] = -scene.max_speed, scene.max_speed
        per_low[..., 6], per_high[..., 6] = 0.0, scene.max_radius
        per_low[..., 7], per_high[..., 7] = 0.0, 1.0
        per_low[..., 8:], per_high[..., 8:] = -reach, reach
        low[-1], high[-1] = 0.0, 1.0
        return low.astype(np.float32), high.astype(np.float32)

    def _obstacle_block(self, flat: np.ndarray) -> np.ndarray:
        """The obstacle part of ``flat`` as ``(..., K, 8 + 3L)``."""
        block = flat[..., self._head : self._head + self.max_obstacles * self.obstacle_size]
        return block.reshape(flat.shape[:-1] + (self.max_obstacles, self.obstacle_size))

    def encode(
        self,
        q: np.ndarray,
        joint_velocity: np.ndarray,
        ee_position: np.ndarray,
        target_position: np.ndarray,
        target_velocity: np.ndarray,
        obstacle_position: np.ndarray,
        obstacle_velocity: np.ndarray,
        obstacle_radius: np.ndarray,
        obstacle_mask: np.ndarray,
        clearance_vectors: np.ndarray,
        phase: np.ndarray,
    ) -> np.ndarray:
        """Assemble observations from fields with a common batch shape ``B``.

        ``clearance_vectors`` has shape ``B + (L, K, 3)`` (links first, as geometry returns it);
        padded obstacle entries must already be zero; the mask enters as 1.0 / 0.0. Returns float32
        ``B + (size,)`` (:func:`pa10_gym.compiled_step.encode_observations`).
        """
        q = np.asarray(q, dtype=float)
        batch, n = q.shape[:-1], self.n_joints
        n_links, n_obs = self.n_links, self.max_obstacles
        flat = compiled_step.as_batch
        out = compiled_step.encode_observations(
            flat(q, batch, (n,)),
            flat(joint_velocity, batch, (n,)),
            flat(ee_position, batch, (3,)),
            flat(target_position, batch, (3,)),
            flat(target_velocity, batch, (3,)),
            flat(obstacle_position, batch, (n_obs, 3)),
            flat(obstacle_velocity, batch, (n_obs, 3)),
            flat(obstacle_radius, batch, (n_obs,)),
            flat(obstacle_mask, batch, (n_obs,), np.bool_),
            flat(clearance_vectors, batch, (n_links, n_obs, 3)),
            flat(phase, batch, ()),
        )
        return out.reshape(batch + (self.size,))

    def decode(self, observation: np.ndarray) -> ObservationFields:
        """Named fields of an observation of shape ``(size,)`` or a batch ``B + (size,)``.

        Raises:
            ShapeError: if the last axis is not ``size`` long.
        """
        obs = np.asarray(observation)
        if obs.ndim < 1 or obs.shape[-1] != self.size:
            raise ShapeError(f"observation must have shape (..., {self.size}), got {obs.shape}")
        n = self.n_joints
        h = 2 * n
        block = self._obstacle_block(obs)
        batch = obs.shape[:-1]
        cv = block[..., 8:].reshape(batch + (self.max_obstacles, self.n_links, 3))
        return ObservationFields(
            q=obs[..., :n],
            joint_velocity=obs[..., n:h],
            ee_position=obs[..., h : h + 3],
            target_position=obs[..., h + 3 : h + 6],
            target_velocity=obs[..., h + 6 : h + 9],
            tracking_error=obs[..., h + 9 : h + 12],
            obstacle_position=block[..., 0:3],
            obstacle_velocity=block[..., 3:6],
            obstacle_radius=block[..., 6],
            obstacle_mask=block[..., 7],
            clearance_vectors=np.swapaxes(cv, -3, -2),
            phase=obs[..., -1],
        )
