"""The dual network with penalised slacks: an equilibrium where eq. (8) is infeasible, and the env's 10 ms."""

from __future__ import annotations

import numpy as np
import pytest
import quadprog

from baselines.dual_network import DEFAULT_SLACK_WEIGHT, DualNetworkController
from baselines.exact import QPController
from baselines.formulations import DISCRETE_FEEDBACK_GAIN, Formulation, FormulationOptions, VelocityQP
from baselines.policy import EnvSettings, make_controller
from baselines.reproduction.scenario_runs import run_controller
from baselines.results import SolveStatus
from baselines.scenario_states import sample_states
from pa10_gym.errors import ConfigurationError
from pa10_gym.tasks import PaperTask


def relaxed_optimum(problem: VelocityQP, rho: float) -> np.ndarray:
    """``argmin 1/2 ||x||^2 + rho/2 (||s_E||^2 + ||s_I||^2)`` s.t. ``A x + s_E = b``, ``G x - s_I <= h``,
    ``lower <= x <= upper`` of one problem, by quadprog (the variables ``(x, s_E, s_I)``)."""
    n = problem.n_variables
    a = problem.equality_matrix[problem.equality_active]
    b = problem.equality_target[problem.equality_active]
    g = problem.inequality_matrix[problem.inequality_active]
    h = problem.inequality_bound[problem.inequality_active]
    m_eq, m_in = len(b), len(h)
    k = m_eq + m_in
    hessian = np.diag(np.concatenate([np.ones(n), np.full(k, rho)]))
    rows = [
        np.concatenate([a, np.eye(m_eq), np.zeros((m_eq, m_in))], axis=1),
        np.concatenate([-g, np.zeros((m_in, m_eq)), np.eye(m_in)], axis=1),
        np.concatenate([np.eye(n), np.zeros((n, k))], axis=1),
        np.concatenate([-np.eye(n), np.zeros((n, k))], axis=1),
    ]
    bounds = np.concatenate([b, -h, problem.lower, -problem.upper])
    z = quadprog.solve_qp(hessian, np.zeros(n + k), np.concatenate(rows).T, bounds, m_eq)[0]
    return z[:n]


def test_the_network_settles_on_the_relaxed_optimum_feasible_or_not():
    states = sample_states(np.random.default_rng(5), 45)
    formulation = Formulation("octant", FormulationOptions(danger_distance=0.1))
    problem = formulation(states)
    _, status, _, _ = QPController(formulation).solve(problem)
    assert (status == SolveStatus.RELAXED).sum() >= 3 and (status == SolveStatus.SOLVED).sum() >= 15
    controller = DualNetworkController(formulation)
    for _ in range(40):  # 0.4 s, the state held: the slack mode (rate 1/rho) settles
        result = controller(states)
    expected = np.stack([relaxed_optimum(problem[i], DEFAULT_SLACK_WEIGHT) for i in range(len(status))])
    assert np.all(result.status == SolveStatus.SOLVED)
    np.testing.assert_allclose(result.joint_velocity, expected, rtol=0, atol=1e-7)
    assert np.all(result.network_residual < 1e-6)  # an equilibrium, also where eq. (8) is infeasible
    # Without slacks there is none where eq. (8) is infeasible.
    exact = DualNetworkController(formulation, slack_weight=None)
    infeasible = status == SolveStatus.RELAXED
    for _ in range(10):
        bare = exact(states[np.flatnonzero(infeasible)])
    assert np.all(bare.network_residual > 1e-6)


def test_where_eq_8_is_feasible_the_slacks_shrink_as_their_weight_grows():
    """The relaxed optimum misses eq. (8)'s rows by its slacks, ``|s| = |lambda| / rho`` to first order
    (``lambda`` the multipliers): ten times the weight, about a tenth of the tracking residual (less
    where the set of active rows changes with the weight)."""
    states = sample_states(np.random.default_rng(5), 45)
    formulation = Formulation("octant", FormulationOptions(danger_distance=0.1))
    _, status, _, _ = QPController(formulation).solve(formulation(states))
    feasible = status == SolveStatus.SOLVED
    residual = {}
    for rho, periods in ((1e4, 40), (1e5, 250)):  # the slack mode settles at the rate 1 / rho
        controller = DualNetworkController(formulation, slack_weight=rho)
        for _ in range(periods):
            result = controller(states)
        residual[rho] = result.residuals.equality[feasible]
    assert np.max(residual[1e4]) < 1e-2  # [m/s]
    big = residual[1e4] > 1e-5
    assert big.sum() >= 10
    ratio = residual[1e5][big] / residual[1e4][big]
    assert np.all(ratio < 1.0) and 0.08 < np.median(ratio) < 0.15


def test_at_the_envs_10_ms_the_dual_network_tracks_within_twice_jn():
    scenario = PaperTask().sample(np.random.default_rng(0))
    settings = EnvSettings(dt=0.01)
    errors = {}
    for name, options in (("jn", {}), ("dual-net", {}), ("dual-net-exact", {"slack_weight": None})):
        controller = make_controller(
            name.removesuffix("-exact"), settings, formulation={"feedback_gain": DISCRETE_FEEDBACK_GAIN}, **options
        )
        run = run_controller(controller, scenario, 0.01)
        errors[name] = float(np.max(np.linalg.norm(run.end_effector - run.desired, axis=-1)))
    assert errors["dual-net"] <= 2.0 * errors["jn"]
    assert errors["dual-net-exact"] > 10.0 * errors["jn"]  # ref. [4] as printed fails there (eq. 8 infeasible)


def test_the_slack_weight_is_validated():
    with pytest.raises(ConfigurationError, match="slack_weight"):
        DualNetworkController(slack_weight=0.0)
