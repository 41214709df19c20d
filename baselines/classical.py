"""Classical baselines: pseudo-inverse tracking with null-space escape, and the zero command.

:class:`PseudoinverseController` is the resolved-rate scheme with gradient projection
(Liegeois 1977; Maciejewski & Klein 1985):

    q_dot = J^+ r_dot + (I - J^+ J) z,     z = v_esc a(c) g / ||g||^2,   g = J_C^T n,

with ``J^+`` the damped least-squares inverse of :func:`pa10_gym.motion.damped_least_squares`,
``n`` the unit vector from the nearest obstacle (inside the danger zone) to its critical point,
``g`` the gradient of that clearance in joint space and ``a(c) = (d_T - c) / d_T`` a ramp that is
zero at the zone's edge and one on contact. Before projection ``z`` moves the critical point away
at ``v_esc a(c)``; the projection keeps the tracking task first. Outside the danger zone ``z = 0``.
"""

from __future__ import annotations

import numpy as np

from baselines.formulations import Formulation
from baselines.results import ControlResult, SolveStatus, finish
from pa10_gym.errors import ConfigurationError, check_non_negative, check_positive
from pa10_gym.motion import damped_least_squares
from pa10_gym.state import KinematicState

__all__ = ["PseudoinverseController", "ZeroController"]


class PseudoinverseController:
    """Damped pseudo-inverse tracking with null-space motion away from the nearest obstacle.

    Args:
        formulation: problem builder (its tracking rows, danger distance and critical points are
            used; default scheme ``tracking``).
        damping: damping ``lambda`` [m] >= 0 of the least-squares inverse.
        escape_speed: ``v_esc`` [m/s] >= 0 of the null-space term.
        min_gradient: ``||g||`` [m/rad] > 0 below which the escape direction counts as degenerate
            (the term is then scaled by ``1 / min_gradient^2`` instead and the state flagged).
    """

    def __init__(
        self,
        formulation: Formulation | None = None,
        damping: float = 1e-3,
        escape_speed: float = 0.1,
        min_gradient: float = 1e-3,
    ) -> None:
        self.formulation = Formulation("tracking") if formulation is None else formulation
        if not isinstance(self.formulation, Formulation):
            raise ConfigurationError(f"formulation must be a Formulation, got {type(self.formulation).__name__}")
        self.damping = check_non_negative("damping", damping)
        self.escape_speed = check_non_negative("escape_speed", escape_speed)
        self.min_gradient = check_positive("min_gradient", min_gradient)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Nothing to reset: the controller has no internal state."""

    def __call__(self, state: KinematicState) -> ControlResult:
        """Joint velocities for ``state`` (batch ``B``)."""
        problem = self.formulation(state)
        jac, r_dot = problem.tracking_matrix, problem.tracking_target
        tracking = damped_least_squares(jac, r_dot, self.damping)
        crit = problem.critical
        batch = problem.batch_shape
        zone = crit.in_danger_zone.reshape(batch + (-1,))
        clearance = np.where(zone, crit.clearance.reshape(batch + (-1,)), np.inf)
        nearest = np.argmin(clearance, axis=-1)[..., None]
        any_zone = np.any(zone, axis=-1)
        c = np.take_along_axis(clearance, nearest, axis=-1)[..., 0]
        direction = np.take_along_axis(crit.direction.reshape(batch + (-1, 3)), nearest[..., None], axis=-2)[..., 0, :]
        n = problem.n_variables
        jc = np.take_along_axis(crit.jacobians.reshape(batch + (-1, 3, n)), nearest[..., None, None], axis=-3)[
            ..., 0, :, :
        ]
        gradient = np.einsum("...i,...ij->...j", direction, jc)
        norm_sq = np.einsum("...j,...j->...", gradient, gradient)
        weak = any_zone & (norm_sq < self.min_gradient**2)
        d_t = problem.options.danger_distance
        ramp = np.where(any_zone, np.clip((d_t - np.where(any_zone, c, d_t)) / d_t, 0.0, 1.0), 0.0)
        z = (self.escape_speed * ramp / np.maximum(norm_sq, self.min_gradient**2))[..., None] * gradient
        projected = z - damped_least_squares(jac, np.einsum("...ij,...j->...i", jac, z), self.damping)
        status = np.full(batch, SolveStatus.SOLVED)
        return finish(problem, tracking + projected, status, degenerate=weak)


class ZeroController:
    """Commands zero joint velocity (the arm stands still); a reference for scores.

    Args:
        formulation: problem builder used only for the reported residuals.
    """

    def __init__(self, formulation: Formulation | None = None) -> None:
        self.formulation = Formulation("tracking") if formulation is None else formulation

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Nothing to reset: the controller has no internal state."""

    def __call__(self, state: KinematicState) -> ControlResult:
        """Zero joint velocities, ``B + (n,)``."""
        problem = self.formulation(state)
        batch = problem.batch_shape
        return finish(problem, np.zeros(batch + (problem.n_variables,)), np.full(batch, SolveStatus.SOLVED))
