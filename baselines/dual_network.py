"""The dual neural network of the paper's reference [4] (Zhang & Wang, 2004) for eq. (8).

For ``minimise 1/2 ||x||^2  s.t.  E x in Omega`` with ``E = [A; G; I]`` (tracking equalities,
obstacle rows, identity for the bounds) and the box ``Omega = [b; -inf; eta-] .. [b; h; eta+]``, the
network with ``m + p + n`` neurons ``y`` is

    Lambda dy/dt = P_Omega(E E^T y - y) - E E^T y,      x = E^T y.

Its equilibria are exactly the KKT points of the QP: ``P_Omega(E x - y) = E x`` says ``E x in Omega``
and ``-y`` lies in the normal cone of ``Omega`` at ``E x``, i.e. ``y = -lambda`` for multipliers
``lambda`` of the constraint ``E x in Omega``; together with ``x = E^T y`` this is stationarity
``x + E^T lambda = 0``. So ``E^T y`` at an equilibrium is the (unique) optimum.

Where eq. (8) is infeasible the network has no equilibrium: ``y`` grows while the problem stays
infeasible. On the paper's task eq. (8) is infeasible over part of the circle (quadprog takes its
slack relaxation there); at a 1 ms period the arm, moving at the network's growing command, leaves
that set within a few periods, but at the env's 10 ms the command held over a period overshoots, the
joints saturate and the tracking error grows to centimetres (``docs/paper-reproduction.md``). So the
controller penalises slacks by default, the relaxation quadprog's fallback solves
(:func:`baselines.exact.solve_velocity_qp`): ``minimise 1/2 ||x||^2 + rho/2 ||s||^2`` with
``A x + s_E = b`` and ``G x - s_I <= h``. Its dual network is the one above with
``E E^T + diag(1/rho)`` on the rows with a slack (``x = E^T y`` as before): it has an equilibrium
always, the relaxed optimum, which misses eq. (8)'s rows by its slacks ``|s| = |lambda| / rho`` to
first order (``lambda`` the multipliers; on random states in the zone the tracking rows hold to
within 1 cm/s at ``rho = 1e4``, ``tests/test_dual_network_slacks.py``). ``rho`` must not exceed
the period in time constants (``1e4`` at 10 ms and ``1 us``), or the slack mode, of rate
``1/rho``, does not settle within a period. ``slack_weight=None`` is ref. [4]'s network as printed.

As the annealing network, it is advanced over one control period per call in the scaled time
``tau = t / Lambda`` by implicit (BDF2, implicit-Euler start) substeps solved with semismooth Newton,
using the generalized Jacobian ``-((I - D) E E^T + D)``, ``D`` the rows where ``E E^T y - y`` lies
strictly inside ``Omega`` (the same substep scheme as the annealing network, compiled in
:func:`baselines.compiled_qp.advance_dual`). Rows inactive in the whole batch are left out of the solve (their
neurons decay as ``dy/dtau = -y``, exactly integrated).
"""

from __future__ import annotations

import numpy as np

from baselines import compiled_qp
from baselines.formulations import Formulation, VelocityQP
from baselines.recurrent import NeuronState, StepMethod, SubstepSettings
from baselines.results import ControlResult, SolveStatus, finish
from pa10_gym.compiled_step import as_float
from pa10_gym.errors import ConfigurationError, check_positive
from pa10_gym.state import KinematicState

__all__ = ["DEFAULT_SLACK_WEIGHT", "DualNetworkController", "dual_network_system"]

#: Default penalty ``rho`` on the slacks (module docstring): the period of the env (10 ms) in the
#: default time constant (1 us), so that the slack mode settles within a period.
DEFAULT_SLACK_WEIGHT = 1e4


def dual_network_system(problem: VelocityQP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``E`` and the box ``Omega`` of a (batched) problem, flattened to ``N`` states.

    Inactive rows get ``Omega = R`` (they never bind). Returns ``(E, lower, upper)`` of shapes
    ``(N, M, n)``, ``(N, M)``, ``(N, M)`` with ``M = E_rows + I_rows + n``.
    """
    n = problem.n_variables
    eq_act, in_act = problem.equality_active, problem.inequality_active
    matrix = np.concatenate(
        [
            problem.equality_matrix * eq_act[..., None],
            problem.inequality_matrix * in_act[..., None],
            np.broadcast_to(np.eye(n), problem.batch_shape + (n, n)),
        ],
        axis=-2,
    )
    inf = np.inf
    lower = np.concatenate(
        [np.where(eq_act, problem.equality_target, -inf), np.full(in_act.shape, -inf), problem.lower], axis=-1
    )
    upper = np.concatenate(
        [
            np.where(eq_act, problem.equality_target, inf),
            np.where(in_act, problem.inequality_bound, inf),
            problem.upper,
        ],
        axis=-1,
    )
    rows = matrix.shape[-2]
    return matrix.reshape(-1, rows, n), lower.reshape(-1, rows), upper.reshape(-1, rows)


class DualNetworkController:
    """Eq. (8) (the octant rows of ref. [4]) solved by the dual neural network, one period per call.

    With ``slack_weight=None`` (ref. [4] as printed), where eq. (8) is infeasible (its octant rows
    remove feasible solutions, and on the paper's task they do so from about t = 6.3 s) the network
    has no equilibrium: ``y`` grows while the problem stays infeasible, the output (clipped to the
    velocity bounds) degrades, and ``network_residual`` stays large. By default the slacks of the
    tracking and obstacle rows are penalised by ``slack_weight`` (module docstring): the network then
    settles on the relaxed optimum, feasible or not.

    Args:
        formulation: problem builder; default scheme ``octant`` (eq. 8). Any scheme's QP works.
        slack_weight: ``rho`` > 0, the penalty on the slacks of the tracking and obstacle rows, or
            ``None`` for none (ref. [4]'s network of the exact eq. 8).
        time_constant: ``Lambda`` [s], > 0.
        period: control period [s], > 0.
        substeps: implicit substeps per period, >= 1.
        substep_ratio: growth factor of consecutive substeps, in ``[1, 1 + sqrt 2)``.
        method: ``"bdf2"`` or ``"euler"`` (see :class:`~baselines.annealing.AnnealingController`).
        newton_tolerance: Newton stops at this residual [rad/s-equivalent units of ``y``].
        max_newton_iterations: Newton iterations per substep, >= 1; beyond them the state is
            flagged ``NOT_CONVERGED``. How close the network is to its equilibrium (the QP optimum)
            is ``network_residual``, ``max |dy/dtau|``, of the result.

    Attributes:
        stepping: the period and substep settings above, validated (:class:`~baselines.recurrent.SubstepSettings`).
        neurons: the neurons ``y`` kept between calls (:class:`~baselines.recurrent.NeuronState`).
    """

    def __init__(
        self,
        formulation: Formulation | None = None,
        slack_weight: float | None = DEFAULT_SLACK_WEIGHT,
        time_constant: float = 1e-6,
        period: float = 0.01,
        substeps: int = 8,
        substep_ratio: float = 2.0,
        method: StepMethod = "bdf2",
        newton_tolerance: float = 1e-10,
        max_newton_iterations: int = 30,
    ) -> None:
        self.formulation = Formulation("octant") if formulation is None else formulation
        if not isinstance(self.formulation, Formulation):
            raise ConfigurationError(f"formulation must be a Formulation, got {type(self.formulation).__name__}")
        self.slack_weight = None if slack_weight is None else check_positive("slack_weight", slack_weight)
        self.time_constant = check_positive("time_constant", time_constant)
        self.stepping = SubstepSettings(
            period, substeps, substep_ratio, method, newton_tolerance, max_newton_iterations
        )
        self.neurons = NeuronState()

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Set ``y = 0`` everywhere (``None``) or where ``mask`` is true."""
        self.neurons.reset(mask)

    def __call__(self, state: KinematicState) -> ControlResult:
        """Advance the network over one period for ``state`` (batch ``B``) and return ``E^T y``."""
        problem = self.formulation(state)
        batch = problem.batch_shape
        matrix, lower, upper = dual_network_system(problem)
        n_states, n_rows, _ = matrix.shape
        y = self.neurons.for_shape(batch + (n_rows,)).reshape(n_states, n_rows).copy()
        finite_box = np.isfinite(lower) | np.isfinite(upper)
        keep = np.flatnonzero(np.any(finite_box, axis=0))
        total = self.stepping.period / self.time_constant
        y_free = y * np.exp(-total)
        n = problem.n_variables
        slack = np.zeros(n_rows)
        if self.slack_weight is not None:  # the tracking and obstacle rows (the last n rows are the bounds)
            slack[: n_rows - n] = 1.0 / self.slack_weight
        y_kept, iterations, converged, residual = self._advance(
            matrix[:, keep], lower[:, keep], upper[:, keep], y[:, keep], total, slack[keep]
        )
        y = y_free
        y[:, keep] = y_kept
        y[~np.all(np.isfinite(y), axis=-1)] = 0.0
        self.neurons.value = y.reshape(batch + (n_rows,))
        x = np.einsum("nmi,nm->ni", matrix, y)
        x = np.clip(x, problem.lower.reshape(n_states, -1), problem.upper.reshape(n_states, -1))
        status = np.where(converged, SolveStatus.SOLVED, SolveStatus.NOT_CONVERGED).reshape(batch)
        return finish(
            problem,
            x.reshape(batch + (-1,)),
            status,
            iterations=iterations.reshape(batch),
            network_residual=residual.reshape(batch),
        )

    def _advance(
        self,
        matrix: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        y: np.ndarray,
        total: float,
        slack: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Integrate ``dy/dtau = P(G y - y) - G y`` over ``total`` scaled time, ``G = E E^T + diag(slack)``
        (:func:`baselines.compiled_qp.advance_dual`; ``slack`` ``(M,)``: ``1 / rho`` of the rows with a
        penalised slack, default none)."""
        stepping = self.stepping
        regularization = np.zeros(matrix.shape[:2]) if slack is None else np.broadcast_to(slack, matrix.shape[:2])
        return compiled_qp.advance_dual(
            as_float(matrix),
            as_float(lower),
            as_float(upper),
            as_float(y),
            stepping.coefficients(stepping.schedule(total)),
            float(stepping.newton_tolerance),
            stepping.max_newton_iterations,
            as_float(regularization),
        )
