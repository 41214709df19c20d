"""Link-obstacle proximity: critical points, clearances, escape directions, Jacobians.

Links are capsules (a segment with a radius), obstacles are spheres. For every link-obstacle
pair the *critical point* ``C`` is the point of the link's segment closest to the obstacle's
centre ``O`` (Liu & Wang 2005, Sec. 2.2). Everything is batched: a batch shape ``B`` in front
of ``L`` links and ``K`` obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa10_gym import compiled_step
from pa10_gym.compiled_step import DEGENERATE_DISTANCE
from pa10_gym.robot import FrameKinematics, RobotModel

__all__ = ["DEGENERATE_DISTANCE", "Proximity", "critical_point_jacobians", "proximity"]


@dataclass(frozen=True, eq=False)
class Proximity:
    """Closest points between links and obstacles.

    Attributes:
        critical_points: closest point of each link to each obstacle centre [m], ``B + (L, K, 3)``.
        segment_parameter: position of the critical point along its segment in [0, 1], ``B + (L, K)``.
        distance: distance from obstacle centre to critical point [m], ``B + (L, K)``.
        clearance: ``distance - link radius - obstacle radius`` [m]; negative means the
            capsule and sphere overlap. Shape ``B + (L, K)``.
        direction: unit vector from obstacle centre to critical point, ``B + (L, K, 3)``. Where
            the distance is zero it is a fixed unit vector perpendicular to the link.
    """

    critical_points: np.ndarray
    segment_parameter: np.ndarray
    distance: np.ndarray
    clearance: np.ndarray
    direction: np.ndarray


def _flat_pairs(
    starts: np.ndarray, ends: np.ndarray, link_radii: np.ndarray, centers: np.ndarray, radii: np.ndarray
) -> tuple[tuple[int, ...], tuple[np.ndarray, ...]]:
    """The batch shape ``B`` and the kernel's flat, contiguous float64 inputs."""
    starts, ends, centers = np.asarray(starts), np.asarray(ends), np.asarray(centers)
    n_links, n_obs = starts.shape[-2], centers.shape[-2]
    batch = starts.shape[:-2]
    if ends.shape[:-2] != batch or centers.shape[:-2] != batch:
        batch = np.broadcast_shapes(starts.shape[:-2], ends.shape[:-2], centers.shape[:-2])

    flat = compiled_step.as_batch
    return batch, (
        flat(starts, batch, (n_links, 3)),
        flat(ends, batch, (n_links, 3)),
        flat(link_radii, batch, (n_links,)),
        flat(centers, batch, (n_obs, 3)),
        flat(radii, batch, (n_obs,)),
    )


def proximity(
    starts: np.ndarray,
    ends: np.ndarray,
    link_radii: np.ndarray | float,
    centers: np.ndarray,
    radii: np.ndarray | float,
) -> Proximity:
    """Critical points and clearances of every link-obstacle pair (:func:`pa10_gym.compiled_step.segment_proximity`).

    Args:
        starts: link segment starts [m], ``B + (L, 3)``.
        ends: link segment ends [m], ``B + (L, 3)``.
        link_radii: capsule radii [m], ``(L,)`` or ``B + (L,)``.
        centers: obstacle centres [m], ``B + (K, 3)``.
        radii: obstacle radii [m], ``(K,)`` or ``B + (K,)``.

    Returns:
        The :class:`Proximity` of all ``L x K`` pairs.
    """
    batch, args = _flat_pairs(starts, ends, link_radii, centers, radii)
    n_links, n_obs = args[0].shape[1], args[3].shape[1]
    closest, s, distance, clearance, direction = compiled_step.segment_proximity(*args)
    pairs = batch + (n_links, n_obs)
    return Proximity(
        critical_points=closest.reshape(pairs + (3,)),
        segment_parameter=s.reshape(pairs),
        distance=distance.reshape(pairs),
        clearance=clearance.reshape(pairs),
        direction=direction.reshape(pairs + (3,)),
    )


def critical_point_jacobians(model: RobotModel, kin: FrameKinematics, prox: Proximity) -> np.ndarray:
    """Position Jacobians of the critical points, holding each point fixed on its link.

    Args:
        model: the robot model (gives each link's frame).
        kin: forward kinematics, batch shape ``B``.
        prox: proximity of the same configurations, ``B + (L, K)``.

    Returns:
        ``J_C`` [m/rad], shape ``B + (L, K, 3, n)``: the velocity of the material point of the
        link that is the critical point, ``C_dot = J_C q_dot``.
    """
    pts = prox.critical_points
    n_links, n_obs = pts.shape[-3], pts.shape[-2]
    flat = pts.reshape(pts.shape[:-3] + (n_links * n_obs, 3))
    frames = np.repeat(model.link_frames, n_obs)
    jac = model.point_jacobian(kin, flat, frames)
    return jac.reshape(pts.shape[:-3] + (n_links, n_obs, 3, model.n_joints))
