"""Link-obstacle proximity: critical points, clearances, escape directions, Jacobians.

Links are capsules (a segment with a radius), obstacles are spheres. For every link-obstacle
pair the *critical point* ``C`` is the point of the link's segment closest to the obstacle's
centre ``O`` (Liu & Wang 2005, Sec. 2.2). Everything is batched: a batch shape ``B`` in front
of ``L`` links and ``K`` obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa10_gym.robot import FrameKinematics, RobotModel, cross

__all__ = ["Proximity", "closest_point_on_segments", "critical_point_jacobians", "proximity"]

#: Below this centre distance [m] the direction O->C is taken perpendicular to the link.
DEGENERATE_DISTANCE = 1e-12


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


def closest_point_on_segments(
    starts: np.ndarray, ends: np.ndarray, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of each segment to each point.

    Args:
        starts: segment start points [m], ``B + (L, 3)``.
        ends: segment end points [m], ``B + (L, 3)``.
        points: query points [m], ``B + (K, 3)``.

    Returns:
        ``(closest, s)``: closest points ``B + (L, K, 3)`` and their parameters
        ``s in [0, 1]`` along the segments, ``B + (L, K)``.
    """
    axis = ends - starts  # B + (L, 3)
    length_sq = np.einsum("...i,...i->...", axis, axis)  # B + (L,)
    rel = points[..., None, :, :] - starts[..., :, None, :]  # B + (L, K, 3)
    proj = np.einsum("...lki,...li->...lk", rel, axis)
    safe_length_sq = np.where(length_sq > 0.0, length_sq, 1.0)
    s = np.clip(proj / safe_length_sq[..., None], 0.0, 1.0)
    closest = starts[..., :, None, :] + s[..., None] * axis[..., :, None, :]
    return closest, s


def _perpendicular(axis: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each ``axis`` (``+z`` for a zero axis), same shape."""
    ex = np.array([1.0, 0.0, 0.0])
    ey = np.array([0.0, 1.0, 0.0])
    use_y = np.abs(axis[..., 0:1]) > np.abs(axis[..., 1:2])
    perp = cross(axis, np.where(use_y, ey, ex))
    norm = np.linalg.norm(perp, axis=-1, keepdims=True)
    return np.where(norm > 0.0, perp / np.where(norm > 0.0, norm, 1.0), np.array([0.0, 0.0, 1.0]))


def proximity(
    starts: np.ndarray,
    ends: np.ndarray,
    link_radii: np.ndarray,
    centers: np.ndarray,
    radii: np.ndarray,
) -> Proximity:
    """Critical points and clearances of every link-obstacle pair.

    Args:
        starts: link segment starts [m], ``B + (L, 3)``.
        ends: link segment ends [m], ``B + (L, 3)``.
        link_radii: capsule radii [m], ``(L,)`` or ``B + (L,)``.
        centers: obstacle centres [m], ``B + (K, 3)``.
        radii: obstacle radii [m], ``(K,)`` or ``B + (K,)``.

    Returns:
        The :class:`Proximity` of all ``L x K`` pairs.
    """
    closest, s = closest_point_on_segments(starts, ends, centers)
    offset = closest - centers[..., None, :, :]
    distance = np.sqrt(np.einsum("...i,...i->...", offset, offset))
    degenerate = distance <= DEGENERATE_DISTANCE
    safe = np.where(degenerate, 1.0, distance)
    direction = offset / safe[..., None]
    if np.any(degenerate):
        fallback = _perpendicular(ends - starts)[..., :, None, :]
        direction = np.where(degenerate[..., None], fallback, direction)
    clearance = distance - np.asarray(link_radii)[..., :, None] - np.asarray(radii)[..., None, :]
    return Proximity(
        critical_points=closest,
        segment_parameter=s,
        distance=distance,
        clearance=clearance,
        direction=direction,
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
