"""Resolved-rate motion: minimum-norm joint velocities and the nominal (obstacle-free) motion.

The nominal motion is what the arm does when it only tracks its path; tasks use it to place
obstacles where they matter, and the pseudo-inverse baseline builds on the same solve.
"""

from __future__ import annotations

import numpy as np

from pa10_gym.robot import RobotModel
from pa10_gym.trajectories import Trajectory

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
    trajectory: Trajectory,
    n_steps: int = 100,
    gain: float = 5.0,
    damping: float = 1e-3,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint path that tracks ``trajectory`` from ``q0`` with damped least squares and feedback.

    Integrates ``q_dot = J^+ (v_d + gain (r_d - r))`` with explicit Euler over ``n_steps`` equal
    steps of the trajectory's duration. Accurate to millimetres for the paths of this package;
    meant for placing obstacles, not for control.

    Args:
        model: robot model.
        q0: initial joint positions [rad], shape ``B + (n,)``.
        trajectory: trajectories of batch shape ``B`` (``()`` for one).
        n_steps: number of integration steps.
        gain: task-space feedback gain [1/s].
        damping: damping factor of the least-squares solve [m].

    Returns:
        ``(times, q)``: times [s] ``(n_steps + 1,) + B`` and joint positions ``(n_steps + 1,) + B + (n,)``.
    """
    q = np.array(q0, dtype=float)
    times = np.linspace(0.0, trajectory.duration, n_steps + 1)
    dt = times[1] - times[0]
    target, target_velocity = trajectory.evaluate(times)
    qs = np.empty((n_steps + 1,) + q.shape)
    qs[0] = q
    for i in range(n_steps):
        kin = model.forward(q)
        error = target[i] - kin.origins[..., -1, :]
        v = target_velocity[i] + gain * error
        q = q + dt[..., None] * damped_least_squares(model.end_effector_jacobian(kin), v, damping)
        qs[i + 1] = q
    return times, qs
