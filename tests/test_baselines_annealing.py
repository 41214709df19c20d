"""The annealing network: its Jacobians, the stepped mode, the ODE mode and the paper's run."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.annealing import (
    AnnealingController,
    AnnealingNetwork,
    network_field,
    network_jacobian,
    penalty_rows,
    row_weight_rates,
)
from baselines.exact import QPController
from baselines.formulations import Formulation, FormulationOptions, problem_derivatives
from baselines.reproduction.scenario_runs import run_controller, run_network_ode
from baselines.results import SolveStatus
from baselines.scenario_states import sample_states, scenario_state
from pa10_gym.errors import ConfigurationError, ShapeError
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION
from pa10_gym.state import KinematicState
from pa10_gym.tasks import PaperTask, RandomTask

PAPER = PaperTask().sample(np.random.default_rng(0))


@pytest.fixture(scope="module")
def states() -> KinematicState:
    return sample_states(np.random.default_rng(2025), 60)


@pytest.fixture(scope="module")
def paper_ode():
    return run_network_ode(PAPER, samples=10001)


@pytest.mark.parametrize("weighting", ["eq10", "eq11"])
@pytest.mark.parametrize("scheme", ["halfspace", "octant", "tracking"])
def test_network_jacobians_match_finite_differences(weighting, scheme):
    rng = np.random.default_rng(3)
    network = AnnealingNetwork(weighting=weighting)
    formulation = Formulation(scheme, FormulationOptions(danger_distance=0.4, feedback_gain=2.0, joint_limit_gain=1.5))
    scenario = RandomTask(moving=True).sample(rng)
    q = scenario.initial_configuration + rng.normal(0.0, 0.2, 7)
    u = rng.normal(0.0, 1.5, (1, 7))  # large enough to violate rows and bounds

    def field(q: np.ndarray, u: np.ndarray, rows=None) -> np.ndarray:
        problem = formulation(scenario_state(scenario, q, 2.0, 4))
        rows = penalty_rows(problem, network) if rows is None else rows
        return network_field(rows, u, network.alpha).field[0]

    problem = formulation(scenario_state(scenario, q, 2.0, 4))
    rows = penalty_rows(problem, network)
    ev = network_field(rows, u, network.alpha)
    assert ev.bound_active.any()
    derivatives = problem_derivatives(problem, formulation)
    d_u, d_q = network_jacobian(
        rows, ev, u, network.alpha, derivatives, row_weight_rates(problem, derivatives, network, rows)
    )
    h = 1e-7
    fd_u = np.stack([(field(q, u + h * e, rows) - field(q, u - h * e, rows)) / (2 * h) for e in np.eye(7)], axis=-1)
    fd_q = np.stack([(field(q + h * e, u) - field(q - h * e, u)) / (2 * h) for e in np.eye(7)], axis=-1)
    np.testing.assert_allclose(d_u[0], fd_u, atol=1e-6 * np.abs(fd_u).max())
    np.testing.assert_allclose(d_q[0], fd_q, atol=1e-6 * np.abs(fd_q).max())


def test_eq10_settles_slowly_where_its_obstacle_rows_are_weak():
    """The slow mode of eq. (10) (docs/paper-reproduction.md, "slow mode"): on these states some
    obstacle rows are still violated at more than 1 cm/s after 1e7 time constants, and all of them are
    satisfied to 1e-6 after 1e8. The network converges; it is slow, because the obstacle rows are small
    outside the span of the tracking rows."""
    states = sample_states(np.random.default_rng(2024), 60)
    formulation = Formulation("halfspace")
    problem = formulation(states)
    _, qp_status, _, _ = QPController(formulation).solve(problem)
    feasible = qp_status == SolveStatus.SOLVED

    def worst_rate(period: float, substeps: int) -> np.ndarray:
        network = AnnealingNetwork(weighting="eq10")
        velocity = AnnealingController(formulation, network, period=period, substeps=substeps)(states).joint_velocity
        excess = np.einsum("nij,nj->ni", problem.inequality_matrix, velocity) - problem.inequality_bound
        rate = np.maximum(excess, 0.0) / np.maximum(problem.critical.distance.reshape(60, -1), 1e-6)
        return np.max(rate[feasible], axis=-1)

    assert np.max(worst_rate(10.0, 40)) > 1e-2
    assert np.max(worst_rate(100.0, 46)) < 1e-6


@pytest.mark.parametrize("weighting", ["eq10", "eq11"])
def test_settled_network_output_is_feasible(states, weighting):
    """After 1e7 time constants the network's output satisfies eq. (9) up to the stated tolerances.

    Rows of critical points just inside the danger zone settle slowly (their curvature is
    ``w_i ||L_i||^2``, with ``||L_i|| = ||OC|| ||J_C^T n||`` and, for eq. 11, ``w_i -> 0`` at the zone's
    edge), so the obstacle tolerance is on the clearance rate: at most 1 cm/s below zero.
    """
    formulation = Formulation("halfspace")
    problem = formulation(states)
    _, qp_status, _, _ = QPController(formulation).solve(problem)
    feasible = qp_status == SolveStatus.SOLVED
    controller = AnnealingController(formulation, AnnealingNetwork(weighting=weighting), period=10.0, substeps=40)
    result = controller(states)
    assert np.all(result.status == SolveStatus.SOLVED)
    res = result.residuals
    assert np.max(res.equality[feasible]) < 1e-5
    assert np.max(res.bounds[feasible]) < 1e-6
    excess = np.einsum("nij,nj->ni", problem.inequality_matrix, result.joint_velocity) - problem.inequality_bound
    rate = np.maximum(excess, 0.0) / np.maximum(problem.critical.distance.reshape(60, -1), 1e-6)
    assert np.max(rate[feasible]) < 1e-2
    assert np.median(np.max(rate[feasible], axis=-1)) < 1e-6


def test_network_is_the_minimum_norm_solution_without_obstacle_rows_and_not_with_them(states):
    formulation = Formulation("halfspace", FormulationOptions(danger_distance=0.05))
    problem = formulation(states)
    x_qp, status, _, _ = QPController(formulation).solve(problem)
    result = AnnealingController(formulation, period=10.0, substeps=40)(states)
    distance = np.linalg.norm(result.joint_velocity - x_qp, axis=-1)
    rows = problem.inequality_active.any(axis=-1)
    free = ~rows & (status == SolveStatus.SOLVED)
    assert free.sum() >= 5 and rows.sum() >= 20
    # From u = 0 the tracking-only flow is the projection of 0 onto J u = r_dot: the QP optimum.
    assert np.max(distance[free]) < 1e-9
    # With obstacle rows the network stops at some feasible point, not at the minimum-norm one.
    assert np.median(distance[rows]) > 1e-3


def test_batched_step_equals_per_state_step(states):
    formulation = Formulation("halfspace", FormulationOptions(danger_distance=0.1, feedback_gain=20.0))
    batch_controller = AnnealingController(formulation)
    singles = [AnnealingController(formulation) for _ in range(6)]
    sub = states[:6]
    for call in range(3):
        moved = KinematicState(**{**sub.__dict__, "q": sub.q + 0.002 * call})
        batch = batch_controller(moved)
        for i, single in enumerate(singles):
            out = single(moved[i])
            np.testing.assert_allclose(batch.joint_velocity[i], out.joint_velocity, rtol=0, atol=1e-10)


def test_reset_restarts_only_the_masked_states(states):
    controller = AnnealingController()
    controller(states[:4])
    before = controller.neurons.snapshot()
    assert np.all(np.any(before != 0.0, axis=-1))
    controller.reset(np.array([True, False, True, False]))
    after = controller.neurons.snapshot()
    assert np.all(after[[0, 2]] == 0.0)
    np.testing.assert_array_equal(after[[1, 3]], before[[1, 3]])
    with pytest.raises(ShapeError, match="mask"):
        controller.reset(np.ones(3, dtype=bool))


def test_degenerate_states_give_bounded_flagged_velocities():
    q = PAPER_INITIAL_CONFIGURATION
    kin = PA10_7C.forward(q)
    on_link = 0.5 * (kin.origins[4] + kin.origins[6])  # obstacle centre exactly on link 3
    state = KinematicState(
        q=np.stack([q, np.zeros(7)]),  # second: the singular upright pose
        target_position=np.stack([kin.origins[-1], PA10_7C.end_effector_position(np.zeros(7))]),
        target_velocity=np.array([[0.0, 0.05, 0.0], [0.0, 0.0, -0.1]]),
        obstacle_positions=np.stack([[on_link], [[2.0, 2.0, 2.0]]]),
        obstacle_velocities=np.zeros((2, 1, 3)),
        obstacle_radii=np.zeros((2, 1)),
        obstacle_mask=np.array([[True], [False]]),
    )
    controller = AnnealingController()
    for _ in range(5):
        result = controller(state)
    assert np.all(np.isfinite(result.joint_velocity))
    assert np.all(np.abs(result.joint_velocity) <= 2 * PA10_7C.velocity_limits)
    assert result.degenerate[0]
    # At the singular pose the z rate cannot be tracked: the penalty stays, the network stays bounded.
    assert result.residuals.equality[1] > 0.05


def test_paper_run_tracks_within_0_6_mm_and_obstacle_terms_increase_the_closest_clearance(paper_ode):
    assert paper_ode.success
    assert np.max(paper_ode.tracking_error) < 6e-4
    without = run_network_ode(PAPER, formulation=Formulation("tracking"), samples=2001)
    assert without.success
    # Link 2 enters obstacle 2's danger zone in the paper's run ...
    assert paper_ode.min_clearance[1, 1] < 0.05
    # ... and comes closer to it without the obstacle terms (Fig. 7).
    assert paper_ode.min_clearance[1, 1] > without.min_clearance[1, 1] + 0.01
    # Once inside the zone the clearance does not keep falling far below the entry value.
    inside = paper_ode.clearance[:, 1, 1] < 0.05
    assert inside.any() and np.min(paper_ode.clearance[inside, 1, 1]) > 0.04


def test_step_at_1_ms_matches_the_ode_on_the_paper_run(paper_ode):
    """Stated tolerance: joints within 0.01 rad, clearances within 1 mm, end effector within 0.5 mm.

    The gap is the O(dt) error of holding the joints over each 1 ms period and integrating them
    explicitly (with ``K = 0`` the stepped run drifts by ~0.27 mm over the 10 s task).
    """
    stepped = run_controller(AnnealingController(period=0.001), PAPER, 0.001)
    ode_q = paper_ode.q  # sampled every 1 ms
    assert stepped.t.shape == paper_ode.t.shape
    np.testing.assert_allclose(stepped.t, paper_ode.t, atol=1e-12)
    assert np.max(np.abs(stepped.q - ode_q)) < 0.01
    assert np.max(np.abs(stepped.clearance - paper_ode.clearance)) < 1e-3
    assert np.max(np.linalg.norm(stepped.end_effector - paper_ode.end_effector, axis=-1)) < 5e-4
    assert abs(stepped.min_clearance[1, 1] - paper_ode.min_clearance[1, 1]) < 2e-4


def test_parameters_are_validated():
    with pytest.raises(ConfigurationError, match="epsilon"):
        AnnealingNetwork(epsilon=0.0)
    with pytest.raises(ConfigurationError, match="weighting"):
        AnnealingNetwork(weighting="eq12")
    with pytest.raises(ConfigurationError, match="substep_ratio"):
        AnnealingController(substep_ratio=3.0)
    with pytest.raises(ConfigurationError, match="substeps"):
        AnnealingController(substeps=0)
    with pytest.raises(ConfigurationError, match="period"):
        AnnealingController(period=-0.01)
    with pytest.raises(ConfigurationError, match="escape"):
        run_network_ode(PAPER, formulation=Formulation("escape"))


def test_obstacle_row_weights_follow_eq_11(states):
    problem = Formulation("halfspace", FormulationOptions(danger_distance=0.1))(states)
    network = AnnealingNetwork(gamma=10.0)
    rows = penalty_rows(problem, network)
    n_eq = problem.equality_matrix.shape[-2]
    obstacle = rows.columns >= n_eq  # the kept inequality rows; a row inactive in every state is dropped
    weights = np.zeros(problem.inequality_active.shape)
    weights[:, rows.columns[obstacle] - n_eq] = rows.weight[:, obstacle]
    clearance = problem.critical.clearance.reshape(60, -1)[:, problem.inequality_pair]
    active = problem.inequality_active
    capped = np.maximum(clearance[active], network.min_clearance)  # overlapping pairs get the capped weight
    assert np.any(clearance[active] <= 0.0)
    np.testing.assert_allclose(weights[active], 10.0 * np.log(0.1 / capped))
    assert np.all(np.isfinite(weights)) and np.all(weights[~active] == 0.0)
