"""The QP data of eq. (3), (4), (7/9) and (8): constraint signs, activity, options, derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.formulations import (
    MIN_DISTANCE,
    Formulation,
    FormulationOptions,
    problem_derivatives,
)
from baselines.scenario_states import sample_states
from pa10_gym.errors import ConfigurationError
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION
from pa10_gym.state import KinematicState


def _state_near_link(offset: float, obstacle_velocity=(0.0, 0.0, 0.0)) -> KinematicState:
    """The paper's pose with one point obstacle ``offset`` m from the middle of link 3 (elbow-wrist)."""
    q = PAPER_INITIAL_CONFIGURATION
    kin = PA10_7C.forward(q)
    elbow, wrist = kin.origins[4], kin.origins[6]
    axis = (wrist - elbow) / np.linalg.norm(wrist - elbow)
    normal = np.cross(axis, [0.0, 1.0, 0.0])
    normal /= np.linalg.norm(normal)
    centre = 0.5 * (elbow + wrist) + offset * normal
    return KinematicState(
        q=q.copy(),
        target_position=kin.origins[-1].copy(),
        target_velocity=np.array([0.02, -0.01, 0.03]),
        obstacle_positions=np.array([centre, [5.0, 5.0, 5.0]]),
        obstacle_velocities=np.array([obstacle_velocity, [0.0, 0.0, 0.0]]),
        obstacle_radii=np.zeros(2),
        obstacle_mask=np.array([True, False]),
    )


def _critical_motion(problem, link: int, speed: float) -> np.ndarray:
    """Minimum-norm joint velocities moving the critical point of (link, obstacle 0) along ``speed * n``."""
    jc = problem.critical.jacobians[link, 0]
    n = problem.critical.direction[link, 0]
    return np.linalg.pinv(jc) @ (speed * n)


@pytest.mark.parametrize("scheme", ["halfspace", "octant"])
@pytest.mark.parametrize("obstacle_velocity", [(0.0, 0.0, 0.0), (0.03, -0.02, 0.01)])
def test_moving_away_satisfies_and_toward_violates_the_obstacle_rows(scheme, obstacle_velocity):
    state = _state_near_link(0.03, obstacle_velocity)
    problem = Formulation(scheme)(state)
    link = 2
    rows = problem.inequality_active & np.isin(problem.inequality_pair, [link * 2])
    assert rows.sum() == (1 if scheme == "halfspace" else 3)
    v_obs = np.asarray(obstacle_velocity)
    jc = problem.critical.jacobians[link, 0]
    for sign, satisfied in ((1.0, True), (-1.0, False)):
        # The critical point moves with the obstacle plus 0.05 m/s away from (toward) it.
        x = np.linalg.pinv(jc) @ (v_obs + sign * 0.05 * problem.critical.direction[link, 0])
        slack = problem.inequality_matrix[rows] @ x - problem.inequality_bound[rows]
        if satisfied:
            assert np.all(slack <= 1e-12)
        else:
            assert np.any(slack > 1e-4)


def test_halfspace_row_is_minus_distance_times_clearance_rate():
    """``L_i q_dot - b_i = -||OC|| d(clearance)/dt``: the row bounds the clearance rate from below."""
    state = _state_near_link(0.03)
    formulation = Formulation("halfspace")
    problem = formulation(state)
    i = 2 * 2  # link 3, obstacle 0
    x = np.random.default_rng(0).normal(size=7) * 0.3
    h = 1e-6
    moved = formulation(KinematicState(**{**state.__dict__, "q": state.q + h * x}))
    back = formulation(KinematicState(**{**state.__dict__, "q": state.q - h * x}))
    rate = (moved.critical.clearance[2, 0] - back.critical.clearance[2, 0]) / (2 * h)
    row = problem.inequality_matrix[i] @ x - problem.inequality_bound[i]
    assert row == pytest.approx(-problem.critical.distance[2, 0] * rate, rel=1e-6)


def test_escape_rows_ask_for_escape_speed_along_the_direction():
    state = _state_near_link(0.03)
    problem = Formulation("escape", FormulationOptions(escape_speed=0.04))(state)
    link = 2
    active = problem.equality_active & (problem.equality_pair == link * 2)
    assert active.sum() == 3
    away = _critical_motion(problem, link, 0.04)
    toward = _critical_motion(problem, link, -0.04)
    residual = problem.equality_matrix[active] @ away - problem.equality_target[active]
    assert np.max(np.abs(residual)) < 1e-12
    assert np.max(np.abs(problem.equality_matrix[active] @ toward - problem.equality_target[active])) == pytest.approx(
        0.08 * np.max(np.abs(problem.critical.direction[link, 0])), rel=1e-9
    )


def test_only_pairs_inside_the_danger_zone_enter():
    inside = Formulation("halfspace")(_state_near_link(0.049))
    outside = Formulation("halfspace")(_state_near_link(0.051))
    assert inside.inequality_active.sum() == 1
    assert outside.inequality_active.sum() == 0
    assert np.all(outside.inequality_matrix == 0.0) and np.all(outside.inequality_bound == 0.0)
    assert np.all(inside.inequality_matrix[~inside.inequality_active] == 0.0)


def test_tracking_rows_are_the_end_effector_jacobian_with_feedback():
    state = _state_near_link(0.2)
    kin = PA10_7C.forward(state.q)
    target = state.target_position + np.array([0.01, 0.0, -0.02])
    shifted = KinematicState(**{**state.__dict__, "target_position": target})
    problem = Formulation("tracking", FormulationOptions(feedback_gain=5.0))(shifted)
    np.testing.assert_allclose(problem.tracking_matrix, PA10_7C.end_effector_jacobian(kin))
    np.testing.assert_allclose(problem.tracking_target, state.target_velocity + 5.0 * np.array([0.01, 0.0, -0.02]))


def test_velocity_bounds_fold_position_limits():
    formulation = Formulation("tracking", FormulationOptions(joint_limit_gain=2.0))
    q = PA10_7C.position_limits * np.array([0.0, 0.99, -0.99, 0.5, 1.02, 0.0, 0.0])
    lower, upper = formulation.velocity_bounds(q)
    vlim, plim = PA10_7C.velocity_limits, PA10_7C.position_limits
    np.testing.assert_allclose(upper[1], 2.0 * 0.01 * plim[1])
    np.testing.assert_allclose(lower[2], -2.0 * 0.01 * plim[2])
    assert lower[0] == -vlim[0] and upper[0] == vlim[0]
    assert upper[4] < 0.0 and lower[4] <= upper[4]  # beyond the limit: only motion back is allowed
    assert np.all(lower <= upper)
    unbounded = Formulation("tracking", FormulationOptions(velocity_bounds=False)).velocity_bounds(q)
    assert np.all(np.isinf(unbounded[0])) and np.all(np.isinf(unbounded[1]))


def test_obstacle_on_the_link_keeps_a_bounded_row_and_is_flagged():
    problem = Formulation("halfspace")(_state_near_link(0.0))
    assert problem.critical.degenerate[2, 0]
    row = problem.inequality_matrix[4]
    assert np.all(np.isfinite(row)) and 0.0 < np.linalg.norm(row) <= MIN_DISTANCE


def test_batched_problem_equals_per_state_problems():
    states = sample_states(np.random.default_rng(3), 5)
    for scheme in ("escape", "halfspace", "octant"):
        formulation = Formulation(scheme, FormulationOptions(danger_distance=0.1))
        batch = formulation(states)
        for i in range(5):
            single = formulation(states[i])
            np.testing.assert_array_equal(batch.inequality_active[i], single.inequality_active)
            np.testing.assert_allclose(batch.inequality_matrix[i], single.inequality_matrix, rtol=0, atol=1e-15)
            np.testing.assert_allclose(batch.equality_target[i], single.equality_target, rtol=0, atol=1e-15)


@pytest.mark.parametrize("scheme", ["tracking", "halfspace", "octant"])
def test_problem_derivatives_match_finite_differences(scheme):
    states = sample_states(np.random.default_rng(7), 3)
    options = FormulationOptions(danger_distance=0.3, feedback_gain=3.0, joint_limit_gain=2.0)
    formulation = Formulation(scheme, options)
    h = 1e-6
    for i in range(3):
        state = states[i]
        state = KinematicState(**{**state.__dict__, "obstacle_velocities": np.full((4, 3), 0.02)})
        problem = formulation(state)
        d = problem_derivatives(problem, formulation)
        for k in range(7):
            step = np.eye(7)[k] * h
            up = formulation(KinematicState(**{**state.__dict__, "q": state.q + step}))
            down = formulation(KinematicState(**{**state.__dict__, "q": state.q - step}))
            assert np.array_equal(up.inequality_active, problem.inequality_active)
            np.testing.assert_allclose(
                (up.equality_matrix - down.equality_matrix) / (2 * h), d.equality_matrix[..., k], atol=1e-8
            )
            np.testing.assert_allclose(
                (up.equality_target - down.equality_target) / (2 * h), d.equality_target[..., k], atol=1e-8
            )
            np.testing.assert_allclose(
                (up.inequality_matrix - down.inequality_matrix) / (2 * h), d.inequality_matrix[..., k], atol=1e-8
            )
            np.testing.assert_allclose(
                (up.inequality_bound - down.inequality_bound) / (2 * h), d.inequality_bound[..., k], atol=1e-8
            )
            present = np.broadcast_to(state.obstacle_mask, (4, 4)).reshape(-1)
            clearance_rate = (up.critical.clearance - down.critical.clearance).reshape(-1) / (2 * h)
            np.testing.assert_allclose(clearance_rate[present], d.clearance[present, k], atol=1e-8)


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: FormulationOptions(danger_distance=0.0), "danger_distance"),
        (lambda: FormulationOptions(feedback_gain=-1.0), "feedback_gain"),
        (lambda: FormulationOptions(joint_limit_gain=0.0), "joint_limit_gain"),
        (lambda: Formulation("diamond"), "scheme"),
    ],
)
def test_options_are_validated(build, match):
    with pytest.raises(ConfigurationError, match=match):
        build()


def test_the_escape_scheme_has_no_derivatives():
    with pytest.raises(ConfigurationError, match="escape"):
        problem_derivatives(Formulation("escape")(_state_near_link(0.03)), Formulation("escape"))
