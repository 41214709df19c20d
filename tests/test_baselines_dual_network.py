"""The dual neural network of ref. [4]: its equilibria are the KKT points of eq. (8), and it reaches them."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.dual_network import DualNetworkController, dual_network_system
from baselines.exact import QPController, solve_velocity_qp
from baselines.formulations import Formulation, FormulationOptions
from baselines.results import SolveStatus
from baselines.scenario_states import sample_states
from pa10_gym.state import KinematicState


@pytest.fixture(scope="module")
def states() -> KinematicState:
    return sample_states(np.random.default_rng(5), 45)


def test_equilibrium_condition_holds_exactly_at_the_qp_optimum(states):
    """With ``y* = -lambda`` (the QP's multipliers of ``E x in Omega``), ``E^T y* = x*`` and the field vanishes."""
    formulation = Formulation("octant", FormulationOptions(danger_distance=0.1, joint_limit_gain=3.0))
    problem = formulation(states)
    solved = [(p, sol) for p, sol in ((problem[i], solve_velocity_qp(problem[i])) for i in range(30))
              if sol.status == SolveStatus.SOLVED]  # fmt: skip
    assert len(solved) >= 15
    for p, sol in solved:
        matrix, lower, upper = dual_network_system(p)
        box = sol.upper_multiplier - sol.lower_multiplier  # normal-cone element of the bounds at x*
        y = -np.concatenate([sol.equality_multiplier, sol.inequality_multiplier, box])
        np.testing.assert_allclose(matrix[0].T @ y, sol.x, atol=1e-9)
        gy = matrix[0] @ matrix[0].T @ y
        field = np.clip(gy - y, lower[0], upper[0]) - gy
        assert np.max(np.abs(field)) < 1e-9
        # A non-optimal feasible point is not an equilibrium: perturb y along a free direction.
        moved = y + 1e-3 * np.eye(len(y))[0]
        g_moved = matrix[0] @ matrix[0].T @ moved
        assert np.max(np.abs(np.clip(g_moved - moved, lower[0], upper[0]) - g_moved)) > 1e-6


def test_network_reaches_the_qp_optimum_of_eq_8(states):
    formulation = Formulation("octant")
    problem = formulation(states)
    x_qp, status, _, _ = QPController(formulation).solve(problem)
    controller = DualNetworkController(formulation, slack_weight=None)
    for _ in range(30):  # 0.3 s = 3e5 time constants, the state held
        result = controller(states)
    feasible = status == SolveStatus.SOLVED
    settled = feasible & (result.network_residual <= 1e-9)
    assert problem.inequality_active[feasible].any(axis=-1).sum() >= 15
    assert settled.sum() >= 0.85 * feasible.sum()
    np.testing.assert_allclose(result.joint_velocity[settled], x_qp[settled], atol=1e-7)


def test_batched_network_equals_per_state_network(states):
    formulation = Formulation("octant", FormulationOptions(danger_distance=0.1))
    batch_controller = DualNetworkController(formulation)
    singles = [DualNetworkController(formulation) for _ in range(5)]
    for _ in range(3):
        batch = batch_controller(states[:5])
        for i, single in enumerate(singles):
            out = single(states[i])
            np.testing.assert_allclose(batch.joint_velocity[i], out.joint_velocity, rtol=0, atol=1e-10)


def test_infeasible_problem_gives_bounded_output(states):
    formulation = Formulation("octant", FormulationOptions(danger_distance=0.1))
    problem = formulation(states)
    _, status, _, _ = QPController(formulation).solve(problem)
    infeasible = np.flatnonzero(status == SolveStatus.RELAXED)
    assert infeasible.size > 0
    controller = DualNetworkController(formulation, slack_weight=None)
    for _ in range(10):
        result = controller(states[infeasible])
    assert np.all(np.isfinite(result.joint_velocity))
    assert np.all(result.residuals.bounds <= 1e-12)
    assert np.all(result.network_residual > 1e-6)  # no equilibrium exists
