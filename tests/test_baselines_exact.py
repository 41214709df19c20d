"""Exact solvers: quadprog's optimum satisfies the KKT conditions; relaxation and eq. (4) least squares."""

from __future__ import annotations

import daqp
import numpy as np
import pytest

from baselines.exact import EqualityController, QPController, solve_velocity_qp
from baselines.formulations import Formulation, FormulationOptions
from baselines.results import SolveStatus
from baselines.scenario_states import sample_states
from pa10_gym.robot import PA10_7C
from pa10_gym.state import KinematicState

KKT_TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def states() -> KinematicState:
    return sample_states(np.random.default_rng(2024), 60)


@pytest.mark.parametrize("scheme", ["halfspace", "octant", "tracking"])
def test_qp_solution_satisfies_kkt_conditions(states, scheme):
    formulation = Formulation(scheme, FormulationOptions(danger_distance=0.1, feedback_gain=2.0, joint_limit_gain=3.0))
    problem = formulation(states)
    solved = 0
    for i in range(60):
        p = problem[i]
        sol = solve_velocity_qp(p)
        if sol.status != SolveStatus.SOLVED:
            assert sol.status == SolveStatus.RELAXED and sol.slack > 0.0
            continue
        solved += 1
        x = sol.x
        a, g = p.equality_matrix, p.inequality_matrix
        stationarity = (
            x + a.T @ sol.equality_multiplier + g.T @ sol.inequality_multiplier
            - sol.lower_multiplier + sol.upper_multiplier
        )  # fmt: skip
        assert np.max(np.abs(stationarity)) < KKT_TOLERANCE
        res = p.residuals(x)
        assert res.equality < KKT_TOLERANCE and res.inequality < KKT_TOLERANCE and res.bounds < KKT_TOLERANCE
        assert np.all(sol.inequality_multiplier >= -KKT_TOLERANCE)
        assert np.all(sol.lower_multiplier >= -KKT_TOLERANCE) and np.all(sol.upper_multiplier >= -KKT_TOLERANCE)
        gap = g @ x - p.inequality_bound
        assert np.max(np.abs(sol.inequality_multiplier * gap), initial=0.0) < KKT_TOLERANCE
        assert np.max(np.abs(sol.lower_multiplier * (x - p.lower))) < KKT_TOLERANCE
        assert np.max(np.abs(sol.upper_multiplier * (p.upper - x))) < KKT_TOLERANCE
        assert np.all(sol.inequality_multiplier[~p.inequality_active] == 0.0)
    assert solved >= 25  # eq. (8) is infeasible more often than eq. (9); enough instances remain


def test_qp_optimum_agrees_with_a_second_solver(states):
    problem = Formulation("halfspace", FormulationOptions(danger_distance=0.1))(states)
    for i in range(20):
        p = problem[i]
        sol = solve_velocity_qp(p)
        if sol.status != SolveStatus.SOLVED:
            continue
        eq, ineq = p.equality_active, p.inequality_active
        rows = np.concatenate([p.equality_matrix[eq], p.inequality_matrix[ineq]])
        upper = np.concatenate([p.upper, p.equality_target[eq], p.inequality_bound[ineq]])
        lower = np.concatenate([p.lower, p.equality_target[eq], np.full(ineq.sum(), -1e30)])
        sense = np.concatenate([np.zeros(7), np.full(eq.sum(), 5), np.zeros(ineq.sum())]).astype(np.int32)
        x, _, flag, _ = daqp.solve(np.eye(7), np.zeros(7), rows, upper, lower, sense)
        assert flag == 1
        np.testing.assert_allclose(sol.x, x, atol=1e-8)


def _blocked_state() -> KinematicState:
    """Obstacles pressing on links 2 and 3 at speed, with a fast target: the halfspace QP is infeasible."""
    q = np.array([0.0, -np.pi / 4, 0.0, np.pi / 2, 0.0, -np.pi / 4, 0.0])
    kin = PA10_7C.forward(q)
    mid2 = 0.5 * (kin.origins[2] + kin.origins[4])
    mid3 = 0.5 * (kin.origins[4] + kin.origins[6])
    return KinematicState(
        q=q,
        target_position=kin.origins[-1],
        target_velocity=np.array([0.0, 0.0, -0.8]),
        obstacle_positions=np.array([mid2 + [0.0, 0.02, 0.0], mid3 + [0.0, -0.02, 0.0]]),
        obstacle_velocities=np.array([[0.0, -2.0, 0.0], [0.0, 2.0, 0.0]]),
        obstacle_radii=np.zeros(2),
        obstacle_mask=np.ones(2, dtype=bool),
    )


def test_infeasible_qp_falls_back_to_penalised_slacks():
    result = QPController()(_blocked_state())
    assert result.status == SolveStatus.RELAXED
    assert result.slack > 0.0
    assert np.all(np.isfinite(result.joint_velocity))
    assert result.residuals.bounds <= 1e-12
    assert np.all(np.abs(result.joint_velocity) <= PA10_7C.velocity_limits + 1e-12)


def test_singular_pose_gives_bounded_velocities_and_a_status():
    q = np.zeros(7)  # arm straight up: the flange cannot move along z
    kin = PA10_7C.forward(q)
    state = KinematicState(
        q=q,
        target_position=kin.origins[-1],
        target_velocity=np.array([0.0, 0.0, -0.1]),
        obstacle_positions=np.zeros((1, 3)),
        obstacle_velocities=np.zeros((1, 3)),
        obstacle_radii=np.zeros(1),
        obstacle_mask=np.zeros(1, dtype=bool),
    )
    qp = QPController(Formulation("tracking"))(state)
    assert qp.status == SolveStatus.RELAXED and np.all(np.isfinite(qp.joint_velocity))
    assert qp.slack == pytest.approx(0.1, rel=1e-3)
    eq4 = EqualityController()(state)
    assert eq4.status == SolveStatus.RELAXED and eq4.degenerate
    assert eq4.slack == pytest.approx(0.1, rel=1e-9)
    assert np.all(np.isfinite(eq4.joint_velocity))


def test_eq4_is_exact_when_rows_are_independent_and_least_squares_otherwise(states):
    controller = EqualityController(Formulation("escape", FormulationOptions(danger_distance=0.1, escape_speed=0.03)))
    result = controller(states)
    problem = controller.formulation(states)
    rows = problem.equality_active.sum(axis=-1)
    exact = result.status == SolveStatus.SOLVED
    assert np.all(result.residuals.equality[exact] < 1e-9)
    assert np.all(result.slack[~exact] > 1e-9)
    assert np.any(rows > 7) and np.all(~exact[rows > 7])  # more rows than joints: least squares
    for i in np.flatnonzero(exact)[:5]:
        a = problem.equality_matrix[i][problem.equality_active[i]]
        # Minimum norm: the solution lies in the row space of the active rows.
        x = result.joint_velocity[i]
        np.testing.assert_allclose(x, np.linalg.pinv(a) @ (a @ x), rtol=1e-9, atol=1e-12)
    for i in np.flatnonzero(~exact)[:5]:
        a = problem.equality_matrix[i][problem.equality_active[i]]
        b = problem.equality_target[i][problem.equality_active[i]]
        np.testing.assert_allclose(result.joint_velocity[i], np.linalg.lstsq(a, b, rcond=None)[0], atol=1e-9)


def test_batched_exact_controllers_equal_per_state(states):
    for controller in (QPController(), EqualityController()):
        batch = controller(states[:6])
        for i in range(6):
            single = controller(states[i])
            np.testing.assert_allclose(batch.joint_velocity[i], single.joint_velocity, rtol=0, atol=1e-12)
            assert batch.status[i] == single.status
