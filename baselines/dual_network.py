"""The dual neural network of the paper's reference [4] (Zhang & Wang, 2004) for eq. (8).

For ``minimise 1/2 ||x||^2  s.t.  E x in Omega`` with ``E = [A; G; I]`` (tracking equalities,
obstacle rows, identity for the bounds) and the box ``Omega = [b; -inf; eta-] .. [b; h; eta+]``, the
network with ``m + p + n`` neurons ``y`` is

    Lambda dy/dt = P_Omega(E E^T y - y) - E E^T y,      x = E^T y.

Its equilibria are exactly the KKT points of the QP: ``P_Omega(E x - y) = E x`` says ``E x in Omega``
and ``-y`` lies in the normal cone of ``Omega`` at ``E x``, i.e. ``y = -lambda`` for multipliers
``lambda`` of the constraint ``E x in Omega``; together with ``x = E^T y`` this is stationarity
``x + E^T lambda = 0``. So ``E^T y`` at an equilibrium is the (unique) optimum.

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

__all__ = ["DualNetworkController", "dual_network_system"]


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

    Where eq. (8) is infeasible (its octant rows remove feasible solutions, and on the paper's task
    they do so from about t = 6.4 s) the network has no equilibrium: ``y`` grows while the problem
    stays infeasible, the output (clipped to the velocity bounds) degrades, and ``network_residual``
    stays large. Unlike :class:`~baselines.exact.QPController` there is no relaxation.

    Args:
        formulation: problem builder; default scheme ``octant`` (eq. 8). Any scheme's QP works.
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
        y_kept, iterations, converged, residual = self._advance(
            matrix[:, keep], lower[:, keep], upper[:, keep], y[:, keep], total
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
        self, matrix: np.ndarray, lower: np.ndarray, upper: np.ndarray, y: np.ndarray, total: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Integrate ``dy/dtau = P(G y - y) - G y`` over ``total`` scaled time, ``G = E E^T``
        (:func:`baselines.compiled_qp.advance_dual`)."""
        stepping = self.stepping
        return compiled_qp.advance_dual(
            as_float(matrix),
            as_float(lower),
            as_float(upper),
            as_float(y),
            stepping.coefficients(stepping.schedule(total)),
            float(stepping.newton_tolerance),
            stepping.max_newton_iterations,
        )
