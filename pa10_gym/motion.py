"""Resolved-rate motion: minimum-norm joint velocities and the nominal (obstacle-free) motion.

The nominal motion is what the arm does when it only tracks its path; tasks use it to place
obstacles where they matter, and the pseudo-inverse baseline builds on the same solve.
"""

from __future__ import annotations

import numpy as np

from pa10_gym.robot import RobotModel

__all__ = ["damped_least_squares", "nominal_motion"]


def damped_least_squares(jacobian: np.ndarray, task_velocity: np.ndarray, damping: float = 0.0) -> np.ndarray:
    """Minimum-norm solution of ``J q_dot = v``: ``q_dot = J^T (J J^T + damping^2 I)^-1 v``.

    Args:
        jacobian: ``J``, shape ``(..., m, n)`` with ``m <= n`` and full row rank (for ``damping = 0``).
        task_velocity: ``v``, shape ``(..., m)``.
        damping: damping factor ``lambda`` >= 0 (same units as ``J``).

    Returns:
        Joint velocities, shape ``(..., n)``.
    """
    jjt = jacobian @ np.swapaxes(jacobian, -1, -2)
    if damping > 0.0:
        jjt = jjt + (damping**2) * np.eye(jjt.shape[-1])
    y = np.linalg.solve(jjt, task_velocity[..., None])
    return (np.swapaxes(jacobian, -1, -2) @ y)[..., 0]


def nominal_motion(
    model: RobotModel,
    q0: np.ndarray,
    times: np.ndarray,
    target: np.ndarray,
    target_velocity: np.ndarray,
    gain: float = 5.0,
    damping: float = 1e-3,
) -> np.ndarray:
    """Joint path that tracks a sampled end-effector path from ``q0`` with damped least squares and feedback.

    Integrates ``q_dot = J^+ (v_d + gain (r_d - r))`` with explicit Euler between the sample
    times. Accurate to millimetres for the paths of this package at 50 or more samples over 10 s;
    meant for placing obstacles, not for control. The path comes as samples, not as a trajectory
    object, so this module depends on the robot model only (a trajectory's
    :meth:`~pa10_gym.trajectories.Trajectory.samples` gives them).

    Args:
        model: robot model.
        q0: initial joint positions [rad], shape ``B + (n,)``.
        times: sample times [s], ``(S,) + B``, increasing, ``times[0]`` the time of ``q0``.
        target: desired end-effector positions at ``times`` [m], ``(S,) + B + (3,)``.
        target_velocity: desired end-effector velocities at ``times`` [m/s], ``(S,) + B + (3,)``.
        gain: task-space feedback gain [1/s].
        damping: damping factor of the least-squares solve [m].

    Returns:
        Joint positions at ``times`` [rad], ``(S,) + B + (n,)``.
    """
    q = np.array(q0, dtype=float)
    times = np.asarray(times, dtype=float)
    qs = np.empty(times.shape[:1] + q.shape)
    qs[0] = q
    for i in range(times.shape[0] - 1):
        kin = model.forward(q)
        error = target[i] - kin.origins[..., -1, :]
        v = target_velocity[i] + gain * error
        dt = times[i + 1] - times[i]
        q = q + np.asarray(dt)[..., None] * damped_least_squares(model.end_effector_jacobian(kin), v, damping)
        qs[i + 1] = q
    return qs
