"""Exact solutions: the QP optimum from quadprog (eq. 3, 7/9, 8) and the equality solve of eq. (4).

:class:`QPController` solves each state's :class:`~baselines.formulations.VelocityQP` with
quadprog's dual active-set method. When the problem is infeasible (or its equality rows are
rank-deficient, e.g. at a singular pose), it solves the relaxation

    minimise 1/2 ||x||^2 + rho/2 (||s_E||^2 + ||s_I||^2)
    s.t.     A x + s_E = b,   G x - s_I <= h,   lower <= x <= upper

instead, which is always feasible while ``lower <= upper``, and reports it. quadprog is called
once per state: a batch is solved in a Python loop over its states.

:class:`EqualityController` solves eq. (4), ``A x = b`` (tracking and escape rows), exactly: the
minimum-norm solution where the rows are independent, the minimum-norm least-squares solution
where they are not (over-determined or rank-deficient), flagged as ``RELAXED`` with its residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import quadprog

from baselines import compiled_qp
from baselines.formulations import Formulation, VelocityQP, compiled_policy_supported, policy_parameters
from baselines.results import ControlResult, SolveStatus, finish
from pa10_gym.actions import ActionMap, EndEffectorVelocityActions
from pa10_gym.errors import ConfigurationError, check_positive
from pa10_gym.observation import ObservationLayout
from pa10_gym.state import KinematicState

__all__ = ["EqualityController", "QPController", "QPPolicy", "QPSolution", "solve_velocity_qp"]


@dataclass(frozen=True, eq=False)
class QPSolution:
    """Optimum of one (unbatched) :class:`~baselines.formulations.VelocityQP` with its multipliers.

    Multipliers follow the Lagrangian ``1/2 ||x||^2 + lambda^T (A x - b) + mu^T (G x - h)
    + nu_lo^T (lower - x) + nu_up^T (x - upper)``; inactive rows and infinite bounds get zero.

    Attributes:
        x: joint velocities [rad/s], ``(n,)``.
        equality_multiplier: ``lambda``, ``(E,)``.
        inequality_multiplier: ``mu >= 0``, ``(I,)``.
        lower_multiplier: ``nu_lo >= 0``, ``(n,)``.
        upper_multiplier: ``nu_up >= 0``, ``(n,)``.
        status: ``SOLVED``, ``RELAXED`` (slack problem) or ``FAILED``.
        slack: norm of the slacks ``(s_E, max(s_I, 0))`` [m/s], zero unless relaxed.
        iterations: quadprog iterations.
    """

    x: np.ndarray
    equality_multiplier: np.ndarray
    inequality_multiplier: np.ndarray
    lower_multiplier: np.ndarray
    upper_multiplier: np.ndarray
    status: SolveStatus
    slack: float
    iterations: int


def solve_velocity_qp(problem: VelocityQP, slack_weight: float = 1e6) -> QPSolution:
    """Exact optimum of one unbatched problem, with the slack relaxation as fallback.

    Args:
        problem: an unbatched :class:`~baselines.formulations.VelocityQP` (batch shape ``()``).
        slack_weight: ``rho`` > 0, the penalty on the slacks of the relaxation.

    Returns:
        The :class:`QPSolution`.
    """
    if problem.batch_shape != ():
        raise ConfigurationError(f"solve_velocity_qp takes one problem, got batch shape {problem.batch_shape}")
    n = problem.n_variables
    eq_idx = np.flatnonzero(problem.equality_active)
    in_idx = np.flatnonzero(problem.inequality_active)
    lo_idx = np.flatnonzero(np.isfinite(problem.lower))
    up_idx = np.flatnonzero(np.isfinite(problem.upper))
    a_eq, b_eq = problem.equality_matrix[eq_idx], problem.equality_target[eq_idx]
    g_in, h_in = problem.inequality_matrix[in_idx], problem.inequality_bound[in_idx]
    eye = np.eye(n)
    # quadprog: minimise 1/2 x^T H x - a^T x  s.t.  C^T x >= c, the first meq with equality.
    c_mat = np.concatenate([a_eq, -g_in, eye[lo_idx], -eye[up_idx]]).T
    c_vec = np.concatenate([b_eq, -h_in, problem.lower[lo_idx], -problem.upper[up_idx]])
    m_eq, m_in, m_lo = len(eq_idx), len(in_idx), len(lo_idx)
    status, slack = SolveStatus.SOLVED, 0.0
    try:
        x, _, _, iters, lagrangian, _ = quadprog.solve_qp(eye, np.zeros(n), np.ascontiguousarray(c_mat), c_vec, m_eq)
        lagrangian = np.asarray(lagrangian)
    except ValueError:
        status = SolveStatus.RELAXED
        k = m_eq + m_in
        hessian = np.diag(np.concatenate([np.ones(n), np.full(k, slack_weight)]))
        top = np.concatenate([a_eq, np.eye(m_eq), np.zeros((m_eq, m_in))], axis=1)
        mid = np.concatenate([-g_in, np.zeros((m_in, m_eq)), np.eye(m_in)], axis=1)
        box = np.concatenate([eye[lo_idx], -eye[up_idx]])
        box = np.concatenate([box, np.zeros((box.shape[0], k))], axis=1)
        c_mat = np.concatenate([top, mid, box]).T
        try:
            z, _, _, iters, lagrangian, _ = quadprog.solve_qp(
                hessian, np.zeros(n + k), np.ascontiguousarray(c_mat), c_vec, m_eq
            )
        except ValueError:
            zero = np.zeros
            return QPSolution(
                zero(n), zero(problem.equality_active.shape), zero(problem.inequality_active.shape),
                zero(n), zero(n), SolveStatus.FAILED, float("nan"), 0,
            )  # fmt: skip
        x = z[:n]
        s_eq, s_in = z[n : n + m_eq], z[n + m_eq :]
        slack = float(np.sqrt(np.sum(s_eq**2) + np.sum(np.maximum(s_in, 0.0) ** 2)))
        lagrangian = np.asarray(lagrangian)
    lam = np.zeros(problem.equality_active.shape)
    mu = np.zeros(problem.inequality_active.shape)
    nu_lo, nu_up = np.zeros(n), np.zeros(n)
    lam[eq_idx] = -lagrangian[:m_eq]
    mu[in_idx] = lagrangian[m_eq : m_eq + m_in]
    nu_lo[lo_idx] = lagrangian[m_eq + m_in : m_eq + m_in + m_lo]
    nu_up[up_idx] = lagrangian[m_eq + m_in + m_lo :]
    return QPSolution(np.asarray(x), lam, mu, nu_lo, nu_up, status, slack, int(iters[0]))


class QPController:
    """The exact optimum of a scheme's QP (eq. 9 by default) from quadprog, relaxed when infeasible.

    Args:
        formulation: the problem builder; scheme ``halfspace`` (the default) is eq. 9, ``octant``
            eq. 8, ``tracking`` eq. 3 with bounds.
        slack_weight: penalty ``rho`` > 0 on the slacks of the relaxation.
    """

    def __init__(self, formulation: Formulation | None = None, slack_weight: float = 1e6) -> None:
        formulation = Formulation("halfspace") if formulation is None else formulation
        if formulation.scheme == "escape":
            raise ConfigurationError("QPController needs an inequality scheme, got 'escape'; use EqualityController")
        self.formulation = formulation
        self.slack_weight = check_positive("slack_weight", slack_weight)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Nothing to reset: the controller has no internal state."""

    def solve(self, problem: VelocityQP) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Solve every problem of a batch (a loop over states).

        Returns:
            ``(x, status, slack, iterations)``: ``B + (n,)``, ``B``, ``B``, ``B``.
        """
        batch = problem.batch_shape
        x = np.zeros(batch + (problem.n_variables,))
        status = np.zeros(batch, dtype=int)
        slack = np.zeros(batch)
        iterations = np.zeros(batch, dtype=int)
        for index in np.ndindex(*batch):
            sol = solve_velocity_qp(problem[index] if batch else problem, self.slack_weight)
            x[index], status[index], slack[index], iterations[index] = sol.x, sol.status, sol.slack, sol.iterations
        return x, status, slack, iterations

    def __call__(self, state: KinematicState) -> ControlResult:
        """Exact optimum for ``state`` (batch ``B``)."""
        problem = self.formulation(state)
        x, status, slack, iterations = self.solve(problem)
        return finish(problem, x, status, iterations=iterations, slack=slack)


class EqualityController:
    """Eq. (4): the tracking and escape equalities solved exactly, by least squares where they conflict.

    Velocity bounds are not part of eq. (4) and are not enforced (the residuals report them).

    Args:
        formulation: a builder with scheme ``escape`` (default ``Formulation("escape")``).
        rank_tolerance: singular values below ``rank_tolerance`` times the largest count as zero.
        residual_tolerance: equality residual [m/s] above which the solve is reported as ``RELAXED``.
    """

    def __init__(
        self,
        formulation: Formulation | None = None,
        rank_tolerance: float = 1e-10,
        residual_tolerance: float = 1e-9,
    ) -> None:
        formulation = Formulation("escape") if formulation is None else formulation
        if formulation.scheme != "escape":
            raise ConfigurationError(f"EqualityController needs scheme 'escape', got {formulation.scheme!r}")
        self.formulation = formulation
        self.rank_tolerance = check_positive("rank_tolerance", rank_tolerance)
        self.residual_tolerance = check_positive("residual_tolerance", residual_tolerance)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Nothing to reset: the controller has no internal state."""

    def __call__(self, state: KinematicState) -> ControlResult:
        """Minimum-norm (least-squares) solution of the active equality rows for ``state``."""
        problem = self.formulation(state)
        a = problem.equality_matrix * problem.equality_active[..., None]
        b = problem.equality_target * problem.equality_active
        a, b = np.where(np.isfinite(a), a, 0.0), np.where(np.isfinite(b), b, 0.0)  # such states end FAILED
        u, sv, vt = np.linalg.svd(a, full_matrices=False)
        keep = sv > self.rank_tolerance * np.max(sv, axis=-1, keepdims=True)
        inv = np.where(keep, 1.0 / np.where(keep, sv, 1.0), 0.0)
        coeff = np.einsum("...ri,...r->...i", u, b) * inv
        x = np.einsum("...ij,...i->...j", vt, coeff)
        residual = np.linalg.norm(np.einsum("...rj,...j->...r", a, x) - b, axis=-1)
        rank = np.sum(keep, axis=-1)
        rows = np.sum(problem.equality_active, axis=-1)
        relaxed = residual > self.residual_tolerance
        status = np.where(relaxed, SolveStatus.RELAXED, SolveStatus.SOLVED)
        deficient = rank < np.minimum(rows, problem.n_variables)
        return finish(problem, x, status, slack=np.where(relaxed, residual, 0.0), degenerate=deficient)


class QPPolicy:
    """A :class:`QPController` (scheme ``halfspace``) from the env's observations to its actions: the
    QP data of every observation in one compiled call (:func:`baselines.compiled_qp.qp_policy_data`,
    the rows of the annealing network's compiled path), quadprog per state as
    :func:`solve_velocity_qp` calls it (the same arrays; a state whose QP is infeasible goes through
    :func:`solve_velocity_qp` and its relaxation), and the env's actions in one compiled call.

    Args:
        controller: the controller (see :meth:`supports`).
        layout: the env's observation layout.
        velocity_limits: the policy's joint velocity limits [rad/s].
        action_map: the env's action map, or ``None`` (the joint velocity over ``velocity_limits``).

    Attributes:
        joint_velocity, status, iterations, slack, excursion: per-state results of the last call.
    """

    def __init__(
        self,
        controller: QPController,
        layout: ObservationLayout,
        velocity_limits: np.ndarray,
        action_map: ActionMap | None = None,
    ) -> None:
        if not self.supports(controller, layout, action_map):
            raise ConfigurationError(
                "QPPolicy needs a QPController on the halfspace scheme whose model matches the layout, got "
                f"{type(controller).__name__} on {getattr(controller.formulation, 'scheme', None)!r}"
            )
        self.controller = controller
        self.layout = layout
        self.lay, self.parameters = policy_parameters(controller.formulation, layout, velocity_limits, action_map)
        n = layout.n_joints
        rows = 3 + layout.n_links * layout.max_obstacles
        self._width = rows + 2 * n
        floats, bools = compiled_qp.policy_scratch_size(n, layout.n_links, layout.max_obstacles)
        self._scratch = np.zeros(floats)
        self._scratch_bool = np.zeros(bools, dtype=bool)
        self._actions = (
            compiled_qp.policy_actions_full
            if isinstance(action_map, EndEffectorVelocityActions)
            else compiled_qp.policy_actions
        )
        self._eye = np.eye(n)
        self._zeros = np.zeros(n)
        self.action_size = int(self.lay[compiled_qp.PL_ACTION])
        self.joint_velocity = np.zeros((0, n))
        self.status = np.zeros(0, dtype=int)
        self.iterations = np.zeros(0, dtype=int)
        self.slack = np.zeros(0)
        self.excursion = np.zeros(0)

    @staticmethod
    def supports(controller: object, layout: ObservationLayout, action_map: ActionMap | None) -> bool:
        """Whether ``controller`` is a :class:`QPController` itself (not a subclass) whose formulation the
        compiled policies take (:func:`~baselines.formulations.compiled_policy_supported`)."""
        return type(controller) is QPController and compiled_policy_supported(
            controller.formulation, layout, action_map
        )

    def restart(self, mask: np.ndarray | None = None) -> None:
        """Nothing to restart: the controller keeps no state between calls."""

    def snapshot(self) -> tuple[np.ndarray, ...]:
        """What :meth:`control_result` needs of the last call (its arrays are the call's own)."""
        return self.joint_velocity, self.status, self.iterations, self.slack

    @staticmethod
    def control_result(problem: VelocityQP, snapshot: tuple[np.ndarray, ...]) -> ControlResult:
        """The controller's :class:`~baselines.results.ControlResult` of a call from its problem and snapshot."""
        batch = problem.batch_shape
        x, status, iterations, slack = (a.reshape(batch + a.shape[1:]) for a in snapshot)
        return finish(problem, x, status, iterations=iterations, slack=slack)

    def __call__(self, observation: np.ndarray, batch: tuple[int, ...]) -> np.ndarray | None:
        """Actions ``(N, m)`` (float32) for observations ``(N, D)`` (float32) of batch shape ``batch``.

        Returns ``None`` when an observation holds a value that is not finite (the controller's own
        path then reports the failure)."""
        cq = compiled_qp
        obs = observation if observation.flags.c_contiguous else np.ascontiguousarray(observation)
        count, n = obs.shape[0], self.layout.n_joints
        constraints = np.empty((count, n, self._width))
        bounds = np.empty((count, self._width))
        sizes = np.empty((count, 2), dtype=np.int64)
        if not cq.qp_policy_data(
            obs, self.lay, self.parameters, constraints, bounds, sizes, self._scratch, self._scratch_bool
        ):
            return None
        x = np.empty((count, n))
        status = np.full(count, SolveStatus.SOLVED, dtype=int)
        iterations = np.zeros(count, dtype=int)
        slack = np.zeros(count)
        weight = self.controller.slack_weight
        for b in range(count):
            m, m_eq = int(sizes[b, 0]), int(sizes[b, 1])
            try:
                out = quadprog.solve_qp(
                    self._eye, self._zeros, np.ascontiguousarray(constraints[b, :, :m]), bounds[b, :m], m_eq
                )
                x[b], iterations[b] = out[0], out[3][0]
            except ValueError:  # infeasible: the relaxation, on the state's own problem
                state = self.layout.decode(obs[b]).kinematic_state()
                sol = solve_velocity_qp(self.controller.formulation(state), weight)
                x[b], status[b], slack[b], iterations[b] = sol.x, sol.status, sol.slack, sol.iterations
        actions = np.empty((count, self.action_size), dtype=np.float32)
        excursion = np.empty(count)
        self._actions(obs, self.lay, self.parameters, x, actions, excursion, self._scratch)
        self.joint_velocity, self.status, self.iterations, self.slack, self.excursion = (
            x, status, iterations, slack, excursion
        )  # fmt: skip
        return actions
