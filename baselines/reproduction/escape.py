"""A fairer eq. (4) for the reproduction: escape velocities weighted by depth, joint velocities bounded.

Eq. (4) as the project runs it (:class:`~baselines.exact.EqualityController`) prescribes the
escape velocity ``v_esc n_i`` of every critical point in the danger zone as an equality, with the
same weight as the tracking rows, a fixed ``v_esc`` and no velocity bounds. The paper gives
neither the escape speed nor any weighting, so those are project choices. This variant keeps the
paper's idea (assign each critical point an escape velocity) and makes the two choices
reasonable:

    minimise  ||J_E x - r_dot||^2 + sum_i w_i ||J_Ci x - v_esc n_i||^2 + mu ||x||^2
    s.t.      eta- <= x <= eta+,          w_i = weight * (d_T - c_i) / d_T,

so an escape row enters at zero weight at the zone's edge and grows with depth, tracking keeps
priority, ``mu`` picks the small-norm solution among the equals, and the bounds of eq. (9) hold.
It is solved per state by bounded least squares (:func:`scipy.optimize.lsq_linear`).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import lsq_linear

from baselines.formulations import Formulation
from baselines.results import ControlResult, SolveStatus, finish
from pa10_gym.errors import ConfigurationError, check_non_negative, check_positive
from pa10_gym.state import KinematicState

__all__ = ["WeightedEscapeController"]


class WeightedEscapeController:
    """Eq. (4) with depth-weighted escape rows and velocity bounds (bounded least squares).

    Args:
        formulation: builder with scheme ``escape`` (its ``escape_speed`` is ``v_esc``).
        weight: weight of an escape row at contact (``w_i`` grows linearly from 0 at ``d_T``), > 0.
        regularization: ``mu`` [m^2/rad^2] >= 0, the weight of ``||x||^2``.
    """

    def __init__(self, formulation: Formulation | None = None, weight: float = 1.0, regularization: float = 1e-6):
        formulation = Formulation("escape") if formulation is None else formulation
        if not isinstance(formulation, Formulation) or formulation.scheme != "escape":
            raise ConfigurationError(f"formulation must be a Formulation with scheme 'escape', got {formulation!r}")
        self.formulation = formulation
        self.weight = check_positive("weight", weight)
        self.regularization = check_non_negative("regularization", regularization)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Nothing to reset: the controller has no internal state."""

    def row_weights(self, problem) -> np.ndarray:
        """Least-squares weight of every equality row, ``B + (E,)``: 1 for tracking, ``w_i`` for escape rows."""
        batch = problem.batch_shape
        pair = problem.equality_pair
        clearance = problem.critical.clearance.reshape(batch + (-1,))[..., np.maximum(pair, 0)]
        depth = np.clip(1.0 - clearance / problem.options.danger_distance, 0.0, 1.0)
        escape = np.where(problem.equality_active, self.weight * depth, 0.0)
        return np.where(pair < 0, 1.0, escape)

    def __call__(self, state: KinematicState) -> ControlResult:
        """Bounded least-squares joint velocities for ``state`` (batch ``B``)."""
        problem = self.formulation(state)
        batch, n = problem.batch_shape, problem.n_variables
        root = np.sqrt(self.row_weights(problem))
        a = problem.equality_matrix * root[..., None]
        b = problem.equality_target * root
        x = np.zeros(batch + (n,))
        status = np.zeros(batch, dtype=int)
        iterations = np.zeros(batch, dtype=int)
        ridge = np.sqrt(self.regularization) * np.eye(n)
        for index in np.ndindex(*batch):
            lower, upper = problem.lower[index], problem.upper[index]
            sol = lsq_linear(
                np.vstack([a[index], ridge]),
                np.concatenate([b[index], np.zeros(n)]),
                bounds=(lower, upper),
                method="bvls",
                tol=1e-12,
            )
            x[index] = sol.x
            status[index] = SolveStatus.SOLVED if sol.success else SolveStatus.NOT_CONVERGED
            iterations[index] = sol.nit
        return finish(problem, x, status, iterations=iterations)
