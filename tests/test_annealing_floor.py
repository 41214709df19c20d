"""The floor on the annealing term: its field and Jacobian, its equilibrium, and ``dann-floor``."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.annealing import AnnealingController, AnnealingNetwork, network_field, network_jacobian, penalty_rows
from baselines.exact import solve_velocity_qp
from baselines.formulations import Formulation, FormulationOptions
from baselines.policy import DANN_FLOOR, make_controller
from baselines.scenario_states import sample_states, scenario_state
from pa10_gym.errors import ConfigurationError
from pa10_gym.tasks import PaperTask

PAPER = PaperTask().sample(np.random.default_rng(0))


def test_floor_is_validated():
    with pytest.raises(ConfigurationError, match="floor"):
        AnnealingNetwork(floor=-1e-6)
    assert AnnealingNetwork().floor == 0.0


def test_floor_field_and_jacobian_match_their_definition_and_finite_differences():
    network = AnnealingNetwork(floor=0.3)
    formulation = Formulation("halfspace", FormulationOptions(danger_distance=0.4, feedback_gain=2.0))
    problem = formulation(scenario_state(PAPER, PAPER.initial_configuration, 6.0))
    rows = penalty_rows(problem, network)
    u = np.random.default_rng(5).normal(0.0, 0.8, (1, 7))
    ev = network_field(rows, u, network.alpha, network.floor)
    plain = network_field(rows, u, network.alpha)
    np.testing.assert_allclose(ev.field, plain.field - network.alpha * network.floor * u, rtol=0, atol=1e-14)
    d_u, _ = network_jacobian(rows, ev, u, network.alpha)  # the floor enters through ev
    h = 1e-7
    numeric = np.empty((7, 7))
    for j in range(7):
        step = np.zeros((1, 7))
        step[0, j] = h
        up = network_field(rows, u + step, network.alpha, network.floor).field[0]
        down = network_field(rows, u - step, network.alpha, network.floor).field[0]
        numeric[:, j] = (up - down) / (2 * h)
    np.testing.assert_allclose(d_u[0], numeric, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("batch", [1, 3])
def test_step_mode_settles_on_the_penalty_minimiser(batch):
    """Tracking rows only, bounds inactive: the equilibrium of -alpha (p + f) u - grad p solves
    (J^T J + alpha (p + f) I) u = J^T r_dot, a fixed point checked against its own definition."""
    floor = 1e-2
    formulation = Formulation("tracking", FormulationOptions(feedback_gain=0.0))
    states = sample_states(np.random.default_rng(7), batch)
    controller = AnnealingController(formulation, AnnealingNetwork(floor=floor), period=0.05, substeps=40)
    u = controller(states).joint_velocity.reshape(batch, 7)
    problem = formulation(states)
    jac = problem.tracking_matrix.reshape(batch, 3, 7)
    r_dot = problem.tracking_target.reshape(batch, 3)
    for i in range(batch):
        residual = jac[i] @ u[i] - r_dot[i]
        energy = 0.5 * residual @ residual
        solved = np.linalg.solve(jac[i].T @ jac[i] + (energy + floor) * np.eye(7), jac[i].T @ r_dot[i])
        np.testing.assert_allclose(u[i], solved, rtol=0, atol=1e-7)
        # The null-space part of u is gone: u lies in the row space of J.
        null = np.eye(7) - np.linalg.pinv(jac[i]) @ jac[i]
        assert np.linalg.norm(null @ u[i]) < 1e-7


def test_smaller_floor_lands_closer_to_the_minimum_norm_optimum():
    formulation = Formulation("halfspace", FormulationOptions(feedback_gain=0.0))
    state = scenario_state(PAPER, PAPER.initial_configuration, 2.0)
    optimum = solve_velocity_qp(formulation(state)).x
    gaps = []
    for floor in (1e-2, 1e-3, 1e-4):
        controller = AnnealingController(formulation, AnnealingNetwork(floor=floor), period=1.0, substeps=60)
        gaps.append(np.linalg.norm(controller(state).joint_velocity - optimum))
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 1e-3


def test_paper_network_keeps_a_feasible_null_space_velocity_and_the_floor_removes_it():
    formulation = Formulation("tracking", FormulationOptions(feedback_gain=0.0))
    state = scenario_state(PAPER, PAPER.initial_configuration, 2.0)
    problem = formulation(state)
    jac, r_dot = problem.tracking_matrix, problem.tracking_target
    null = np.eye(7) - np.linalg.pinv(jac) @ jac
    start = np.linalg.pinv(jac) @ r_dot + 0.3 * null[:, 0]  # feasible, with self-motion
    results = {}
    for floor in (0.0, 1e-2):
        controller = AnnealingController(formulation, AnnealingNetwork(floor=floor), period=0.01)
        controller(state)
        controller.neurons.value = start.copy()
        results[floor] = controller(state).joint_velocity
    np.testing.assert_allclose(results[0.0], start, atol=1e-9)  # every feasible u is an equilibrium
    assert np.linalg.norm(null @ results[1e-2]) < 1e-3 * np.linalg.norm(null @ start)


def test_dann_floor_is_registered_with_its_parameters():
    controller = make_controller("dann-floor")
    assert controller.network.floor == DANN_FLOOR["floor"] and controller.network.gamma == DANN_FLOOR["gamma"]
    assert controller.network.weighting == "eq11"
    assert make_controller("dann-floor", network={"floor": 1e-4}).network.floor == 1e-4
    assert make_controller("dann").network.floor == 0.0
