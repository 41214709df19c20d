"""What every controller returns, and the protocol every controller follows."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol, runtime_checkable

import numpy as np

from baselines.formulations import QPResiduals, VelocityQP
from pa10_gym.state import KinematicState

__all__ = ["ControlResult", "Controller", "SolveStatus", "finish", "non_finite_input"]


class SolveStatus(IntEnum):
    """Outcome of one solve, per state.

    Attributes:
        SOLVED: the controller's method ran as intended (exact optimum, exact equality solution,
            or a network step whose implicit equations converged).
        RELAXED: the problem was infeasible; a relaxation was solved instead (penalised slacks for
            the QP, least squares for eq. 4).
        NOT_CONVERGED: an iterative solve stopped at its iteration limit; the output is the last iterate.
        FAILED: no usable answer (the input held NaN or inf, or the output was not finite); the
            output is zero velocity.
    """

    SOLVED = 0
    RELAXED = 1
    NOT_CONVERGED = 2
    FAILED = 3


@dataclass(frozen=True, eq=False)
class ControlResult:
    """Joint velocities and diagnostics of one call, batch shape ``B``.

    Attributes:
        joint_velocity: commanded joint velocities [rad/s], ``B + (n,)``; always finite.
        status: :class:`SolveStatus` codes, ``B`` (int).
        residuals: constraint residuals of ``joint_velocity`` in the controller's own problem.
        degenerate: an obstacle centre lies on a link, a critical point cannot be moved, or the
            pose is singular for the method, ``B`` bool.
        active_constraints: number of active obstacle rows, ``B`` (int).
        iterations: solver or Newton iterations, ``B`` (int; zero for closed-form solves).
        slack: norm of the relaxation (QP slacks [m/s], eq. 4 least-squares residual [m/s]),
            zero where the problem was solved exactly, ``B``.
        network_residual: largest ``|du/dt|`` component of a network at its output, in units of the
            network's scaled time [rad/s per time constant], ``B``; zero for non-network controllers.
    """

    joint_velocity: np.ndarray
    status: np.ndarray
    residuals: QPResiduals
    degenerate: np.ndarray
    active_constraints: np.ndarray
    iterations: np.ndarray
    slack: np.ndarray
    network_residual: np.ndarray

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch shape ``B``."""
        return self.status.shape


@runtime_checkable
class Controller(Protocol):
    """Maps a :class:`~pa10_gym.observation.KinematicState` (batch ``B``) to joint velocities.

    A controller with internal state (a network's neurons) keeps one per state of the batch; a call
    with a new batch shape starts it afresh.
    """

    def __call__(self, state: KinematicState) -> ControlResult:
        """Joint velocities for ``state``."""
        ...

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Restart the internal state, everywhere (``None``) or where ``mask`` (``B`` bool) is true."""
        ...


def non_finite_input(problem: VelocityQP) -> np.ndarray:
    """Where the state behind ``problem`` held NaN or inf (arm, target or obstacle slots), ``B`` bool.

    Every quantity a controller reads is derived from the state: the tracking and obstacle rows,
    their targets, the bounds and the obstacle centres and velocities; a non-finite entry in any
    of them marks the state.
    """
    parts = (
        (problem.equality_matrix, 2),
        (problem.equality_target, 1),
        (problem.inequality_matrix, 2),
        (problem.inequality_bound, 1),
        (problem.end_effector, 1),
        (problem.critical.obstacle_positions, 2),
        (problem.critical.obstacle_velocities, 2),
    )
    bad = np.zeros(problem.batch_shape, dtype=bool)
    for values, trailing in parts:
        bad |= ~np.all(np.isfinite(values), axis=tuple(range(-trailing, 0)))
    return bad | np.any(np.isnan(problem.lower) | np.isnan(problem.upper), axis=-1)


def finish(
    problem: VelocityQP,
    joint_velocity: np.ndarray,
    status: np.ndarray,
    *,
    iterations: np.ndarray | None = None,
    slack: np.ndarray | None = None,
    network_residual: np.ndarray | None = None,
    degenerate: np.ndarray | None = None,
) -> ControlResult:
    """Assemble a :class:`ControlResult`; zero velocity with status ``FAILED`` where input or output is not finite.

    A state with a non-finite entry (:func:`non_finite_input`) is ``FAILED`` whatever the method
    reported (a solver may return a finite answer, even "solved", from NaN data).

    Args:
        problem: the problem the controller solved, batch ``B``.
        joint_velocity: its output [rad/s], ``B + (n,)``.
        status: :class:`SolveStatus` codes, ``B``.
        iterations: iteration counts, ``B`` (default zero).
        slack: relaxation norms, ``B`` (default zero).
        network_residual: network residuals, ``B`` (default zero).
        degenerate: extra degeneracy flags of the method, ``B``, or-ed with the geometric ones.
    """
    batch = problem.batch_shape
    x = np.asarray(joint_velocity, dtype=float)
    bad = ~np.all(np.isfinite(x), axis=-1) | non_finite_input(problem)
    status = np.asarray(status, dtype=int).copy()
    if np.any(bad):
        x = np.where(bad[..., None], 0.0, x)
        status[bad] = SolveStatus.FAILED
    crit = problem.critical
    geometric = np.any(crit.degenerate | crit.immovable, axis=(-1, -2))
    flags = geometric if degenerate is None else geometric | degenerate
    zeros = np.zeros(batch)
    return ControlResult(
        joint_velocity=x,
        status=status,
        residuals=problem.residuals(x),
        degenerate=flags,
        active_constraints=np.sum(problem.inequality_active, axis=-1)
        + np.sum(problem.equality_active[..., problem.n_tracking :], axis=-1),
        iterations=np.zeros(batch, dtype=int) if iterations is None else np.asarray(iterations, dtype=int),
        slack=zeros if slack is None else np.asarray(slack, dtype=float),
        network_residual=zeros if network_residual is None else np.asarray(network_residual, dtype=float),
    )
