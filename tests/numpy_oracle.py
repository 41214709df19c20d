"""Independent numpy implementations of the per-step numerics, the oracle of the compiled kernels.

These are the package's numpy implementations before the kernels replaced them, kept here (not in
the package) so that the kernels are tested against a second, independently written computation.
"""

from __future__ import annotations

import numpy as np

from pa10_gym.robot import RobotModel


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def forward(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(origins, axes, rotations)`` of ``q`` ``(..., n)`` by a cumulative matrix product."""
    q = np.asarray(q, dtype=float)
    n = model.n_joints
    c, s = np.cos(q), np.sin(q)
    ca, sa = np.cos(model.dh_alpha), np.sin(model.dh_alpha)
    local = np.empty(q.shape + (3, 3))
    local[..., 0, 0] = c
    local[..., 0, 1] = -s * ca
    local[..., 0, 2] = s * sa
    local[..., 1, 0] = s
    local[..., 1, 1] = c * ca
    local[..., 1, 2] = -c * sa
    local[..., 2, 0] = 0.0
    local[..., 2, 1] = sa
    local[..., 2, 2] = ca
    batch = q.shape[:-1]
    rotations = np.empty(batch + (n + 1, 3, 3))
    rotations[..., 0, :, :] = np.eye(3)
    for i in range(n):
        np.matmul(rotations[..., i, :, :], local[..., i, :, :], out=rotations[..., i + 1, :, :])
    axes = rotations[..., :, 2]
    origins = np.zeros(batch + (n + 1, 3))
    np.cumsum(model.dh_d[:, None] * axes[..., :n, :], axis=-2, out=origins[..., 1:, :])
    return origins, axes, rotations


def point_jacobian(origins: np.ndarray, axes: np.ndarray, points: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Jacobians ``B + (P, 3, n)`` of points ``B + (P, 3)`` on ``frames`` ``(P,)``."""
    n = origins.shape[-2] - 1
    lever = points[..., :, None, :] - origins[..., None, :n, :]
    cols = cross(axes[..., None, :n, :], lever)
    active = np.arange(n) < np.asarray(frames)[..., None]
    return np.swapaxes(cols * active[..., None], -1, -2)


def proximity(starts, ends, link_radii, centers, radii):
    """``(closest, s, distance, clearance, direction)`` of every link-obstacle pair, ``B + (L, K)``."""
    axis = ends - starts
    length_sq = np.einsum("...i,...i->...", axis, axis)
    rel = centers[..., None, :, :] - starts[..., :, None, :]
    proj = np.einsum("...lki,...li->...lk", rel, axis)
    s = np.clip(proj / np.where(length_sq > 0.0, length_sq, 1.0)[..., None], 0.0, 1.0)
    closest = starts[..., :, None, :] + s[..., None] * axis[..., :, None, :]
    offset = closest - centers[..., None, :, :]
    distance = np.sqrt(np.einsum("...i,...i->...", offset, offset))
    degenerate = distance <= 1e-12
    direction = offset / np.where(degenerate, 1.0, distance)[..., None]
    if np.any(degenerate):
        use_y = np.abs(axis[..., 0:1]) > np.abs(axis[..., 1:2])
        perp = cross(axis, np.where(use_y, [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]))
        norm = np.linalg.norm(perp, axis=-1, keepdims=True)
        fallback = np.where(norm > 0.0, perp / np.where(norm > 0.0, norm, 1.0), [0.0, 0.0, 1.0])
        direction = np.where(degenerate[..., None], fallback[..., :, None, :], direction)
    clearance = distance - np.asarray(link_radii)[..., :, None] - np.asarray(radii)[..., None, :]
    return closest, s, distance, clearance, direction


def integrate(model: RobotModel, q: np.ndarray, action: np.ndarray, dt: float):
    """``(q_next, joint_velocity, clipped, n_clipped, limit_hit)`` of a zero-order hold with limits."""
    clipped = np.minimum(np.maximum(action, -1.0), 1.0)
    n_clipped = np.count_nonzero(clipped != action, axis=-1)
    commanded = clipped * model.velocity_limits
    q_free = q + dt * commanded
    q_next = np.minimum(np.maximum(q_free, -model.position_limits), model.position_limits)
    stopped = q_next != q_free
    return q_next, np.where(stopped, (q_next - q) / dt, commanded), clipped, n_clipped, np.any(stopped, axis=-1)
