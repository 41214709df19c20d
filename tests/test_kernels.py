"""The compiled kernels against the independent numpy oracle (to 1e-12), single and batched."""

from __future__ import annotations

import numpy as np
import numpy_oracle as oracle
import pytest
from conftest import random_configurations

from pa10_gym.geometry import critical_point_jacobians, proximity
from pa10_gym.robot import PA10_7C
from pa10_gym.simulation import integrate_joints

TOL = 1e-12


@pytest.mark.parametrize("batch", [(), (5,), (3, 4)])
def test_forward_kinematics_equals_the_numpy_oracle(rng, batch):
    q = random_configurations(rng, int(np.prod(batch, dtype=int))).reshape(batch + (7,))
    kin = PA10_7C.forward(q)
    origins, axes, rotations = oracle.forward(PA10_7C, q)
    np.testing.assert_allclose(kin.origins, origins, rtol=0, atol=TOL)
    np.testing.assert_allclose(kin.axes, axes, rtol=0, atol=TOL)
    np.testing.assert_allclose(kin.rotations, rotations, rtol=0, atol=TOL)
    assert kin.origins.shape == batch + (8, 3) and kin.rotations.shape == batch + (8, 3, 3)


@pytest.mark.parametrize("batch", [(), (6,)])
def test_point_and_end_effector_jacobians_equal_the_oracle(rng, batch):
    count = int(np.prod(batch, dtype=int))
    q = random_configurations(rng, count).reshape(batch + (7,))
    kin = PA10_7C.forward(q)
    points = rng.uniform(-1, 1, size=batch + (5, 3))
    frames = np.array([0, 2, 4, 6, 7])
    origins, axes, _ = oracle.forward(PA10_7C, q)
    expected = oracle.point_jacobian(origins, axes, points, frames)
    np.testing.assert_allclose(PA10_7C.point_jacobian(kin, points, frames), expected, rtol=0, atol=TOL)
    flange = oracle.point_jacobian(origins, axes, origins[..., -1:, :], np.array([7]))[..., 0, :, :]
    np.testing.assert_allclose(PA10_7C.end_effector_jacobian(kin), flange, rtol=0, atol=TOL)


@pytest.mark.parametrize("batch", [(), (8,)])
def test_proximity_and_critical_point_jacobians_equal_the_oracle(rng, batch):
    count = int(np.prod(batch, dtype=int))
    q = random_configurations(rng, count).reshape(batch + (7,))
    kin = PA10_7C.forward(q)
    starts, ends = PA10_7C.link_segments(kin)
    centers = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.4], size=batch + (5, 3))
    centers[..., 0, :] = 0.5 * (starts[..., 2, :] + ends[..., 2, :])  # one centre on a link: the fallback direction
    radii = rng.uniform(0.0, 0.1, size=batch + (5,))
    prox = proximity(starts, ends, PA10_7C.link_radii, centers, radii)
    closest, s, distance, clearance, direction = oracle.proximity(starts, ends, PA10_7C.link_radii, centers, radii)
    for got, want in (
        (prox.critical_points, closest),
        (prox.segment_parameter, s),
        (prox.distance, distance),
        (prox.clearance, clearance),
    ):
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
    far = distance > 1e-9  # the direction is only defined off the link (the on-link centre lies within rounding)
    np.testing.assert_allclose(prox.direction[far], direction[far], rtol=0, atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(prox.direction, axis=-1), 1.0, atol=TOL)
    origins, axes, _ = oracle.forward(PA10_7C, q)
    flat = closest.reshape(batch + (-1, 3))
    expected = oracle.point_jacobian(origins, axes, flat, np.repeat(PA10_7C.link_frames, 5)).reshape(
        batch + (4, 5, 3, 7)
    )
    np.testing.assert_allclose(critical_point_jacobians(PA10_7C, kin, prox), expected, rtol=0, atol=TOL)


def test_degenerate_direction_equals_the_oracle_on_an_exact_hit():
    starts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    ends = np.array([[0.0, 0.0, 1.0], [1.0, 0.2, 0.0], [0.0, 0.0, 0.0]])
    centers = np.array([[0.0, 0.0, 0.5], [0.5, 0.1, 0.0], [0.0, 0.0, 0.0]])
    prox = proximity(starts, ends, np.zeros(3), centers, np.zeros(3))
    *_, direction = oracle.proximity(starts, ends, np.zeros(3), centers, np.zeros(3))
    np.testing.assert_array_equal(prox.direction, direction)


@pytest.mark.parametrize("batch", [(), (50,)])
def test_joint_integration_equals_the_oracle(rng, batch):
    count = int(np.prod(batch, dtype=int))
    q = rng.uniform(-1.05, 1.05, size=batch + (7,)) * PA10_7C.position_limits  # some beyond the limits
    action = rng.uniform(-1.5, 1.5, size=batch + (7,))
    js = integrate_joints(PA10_7C, q, action, 0.25)
    expected = oracle.integrate(PA10_7C, q, action, 0.25)
    np.testing.assert_array_equal(js.q, expected[0])
    np.testing.assert_allclose(js.joint_velocity, expected[1], rtol=0, atol=TOL)
    np.testing.assert_array_equal(js.action, expected[2])
    np.testing.assert_array_equal(js.action_clipped, expected[3])
    np.testing.assert_array_equal(js.joint_limit_hit, expected[4])
    assert js.joint_limit_hit.shape == batch and count == max(1, js.q.size // 7)


def test_kernels_accept_read_only_and_strided_inputs(rng):
    q = random_configurations(rng, 6)[::2]
    q.setflags(write=False)
    np.testing.assert_allclose(PA10_7C.forward(q).origins, oracle.forward(PA10_7C, q)[0], rtol=0, atol=TOL)


# ----------------------------------------------------------------------------------------------
# Controllers: QP data, the annealing network, the dual network
# ----------------------------------------------------------------------------------------------
from baselines.annealing import AnnealingController, AnnealingNetwork, _stacked_rows  # noqa: E402
from baselines.formulations import SCHEMES, Formulation, FormulationOptions  # noqa: E402
from baselines.recurrent import coefficient_array  # noqa: E402
from baselines.scenario_states import sample_states  # noqa: E402


@pytest.fixture(scope="module")
def controller_states():
    return sample_states(np.random.default_rng(7), 40)


OPTIONS = [
    FormulationOptions(),
    FormulationOptions(feedback_gain=20.0, joint_limit_gain=5.0, obstacle_velocity=False),
    FormulationOptions(velocity_bounds=False, escape_speed=0.2),
]


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("options", OPTIONS)
def test_qp_data_of_every_scheme_equals_the_numpy_oracle(controller_states, scheme, options):
    states = controller_states
    problem = Formulation(scheme, options)(states)
    expected = oracle.qp_data(scheme, states, options, PA10_7C)
    for name in ("equality_matrix", "equality_target", "inequality_matrix", "inequality_bound", "lower", "upper"):
        np.testing.assert_allclose(getattr(problem, name), expected[name], rtol=0, atol=TOL, err_msg=name)
    np.testing.assert_array_equal(problem.equality_active, expected["equality_active"])
    np.testing.assert_array_equal(problem.inequality_active, expected["inequality_active"])
    crit = problem.critical
    np.testing.assert_allclose(crit.clearance, expected["clearance"], rtol=0, atol=TOL)
    np.testing.assert_allclose(crit.jacobians.reshape(expected["jacobians"].shape), expected["jacobians"], atol=TOL)
    np.testing.assert_array_equal(crit.in_danger_zone.reshape(40, -1), expected["in_danger_zone"])
    assert problem.critical.in_danger_zone.any()  # the states exercise the obstacle rows
    single = Formulation(scheme, options)(states[3])
    np.testing.assert_array_equal(single.equality_matrix, problem.equality_matrix[3])
    np.testing.assert_array_equal(single.inequality_bound, problem.inequality_bound[3])


@pytest.mark.parametrize("weighting", ["eq10", "eq11"])
def test_annealing_advance_equals_the_numpy_oracle_to_the_newton_tolerance(controller_states, weighting):
    problem = Formulation("halfspace", FormulationOptions(feedback_gain=20.0))(controller_states)
    controller = AnnealingController(Formulation("halfspace"), AnnealingNetwork(weighting=weighting))
    schedule = controller._schedule
    u0 = np.random.default_rng(1).normal(scale=0.3, size=(40, 7))
    u, iterations, converged, _ = controller.advance(problem, u0, schedule)
    matrix, target, weight, always = _stacked_rows(problem, controller.network)
    n = 7
    u_ref, it_ref = oracle.annealing_advance(
        matrix, target, weight, always, problem.lower.reshape(-1, n), problem.upper.reshape(-1, n), u0,
        coefficient_array(schedule, "bdf2"), 1.0, controller.stepping.newton_tolerance,
        controller.stepping.max_newton_iterations,
    )  # fmt: skip
    assert converged.all()
    np.testing.assert_allclose(u, u_ref, rtol=0, atol=10 * controller.stepping.newton_tolerance)
    assert np.abs(iterations - it_ref).max() <= 1  # a rounding-level difference may cost one iteration
    one, *_ = controller.advance(problem[5], u0[5:6], schedule)  # one state, same kernel
    np.testing.assert_array_equal(one[0], u[5])


@pytest.mark.parametrize("scheme", ["escape", "halfspace", "octant"])
def test_qp_residuals_equal_the_numpy_formula(controller_states, scheme):
    problem = Formulation(scheme, FormulationOptions(joint_limit_gain=5.0))(controller_states)
    x = np.random.default_rng(3).normal(scale=1.5, size=(40, 7))
    res = problem.residuals(x)
    eq = np.abs(np.einsum("nij,nj->ni", problem.equality_matrix, x) - problem.equality_target)
    ineq = np.maximum(np.einsum("nij,nj->ni", problem.inequality_matrix, x) - problem.inequality_bound, 0.0)
    np.testing.assert_allclose(res.equality, np.max(eq * problem.equality_active, axis=-1), rtol=0, atol=TOL)
    expected_in = np.max(ineq * problem.inequality_active, axis=-1, initial=0.0)
    np.testing.assert_allclose(res.inequality, expected_in, rtol=0, atol=TOL)
    bounds = np.max(np.maximum(np.maximum(problem.lower - x, x - problem.upper), 0.0), axis=-1)
    np.testing.assert_allclose(res.bounds, bounds, rtol=0, atol=TOL)
    x[2, 4] = np.nan
    assert np.isnan(problem.residuals(x).bounds[2]) and np.isnan(problem.residuals(x).equality[2])


# ----------------------------------------------------------------------------------------------
# The fused simulation step
# ----------------------------------------------------------------------------------------------
import gymnasium as gym  # noqa: E402

import pa10_gym  # noqa: E402, F401
from pa10_gym.reward import REWARD_TERMS  # noqa: E402

ENV_IDS = ("PA10Avoid-v1", "PA10AvoidRandom-v1", "PA10AvoidMoving-v1")


def _check_step(sim, q, jv, action, steps, trajectory, obstacles, tr):
    q_ref, obs_ref, reward_ref, terms_ref, min_ref = oracle.simulation_step(
        sim, q, jv, action, steps, trajectory, obstacles
    )
    np.testing.assert_array_equal(tr.q, q_ref)
    np.testing.assert_allclose(tr.observation, obs_ref, rtol=1e-6, atol=1e-6)  # float32 entries
    np.testing.assert_allclose(tr.measurement.min_clearance, min_ref, rtol=0, atol=TOL)
    np.testing.assert_allclose(tr.reward, reward_ref, rtol=0, atol=TOL)
    for name in REWARD_TERMS:
        np.testing.assert_allclose(tr.info[f"reward_{name}"], terms_ref[name], rtol=0, atol=TOL)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_fused_single_env_step_equals_the_numpy_composition(env_id):
    env = gym.make(env_id).unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(4)
    for _ in range(15):
        q, jv, steps = env._q.copy(), env._joint_velocity.copy(), np.float64(env._steps + 1)
        action = rng.uniform(-1.3, 1.3, size=7)
        tr = env.simulation.step(q, jv, action, steps, env._trajectory, env._obstacles)
        _check_step(env.simulation, q, jv, action, steps, env._trajectory, env._obstacles, tr)
        env.step(action)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_fused_vector_env_step_equals_the_numpy_composition(env_id):
    vec = gym.make_vec(env_id, num_envs=6, vectorization_mode="vector_entry_point").unwrapped
    vec.reset(seed=5)
    rng = np.random.default_rng(6)
    for _ in range(5):
        q, jv, steps = vec._q.copy(), vec._joint_velocity.copy(), (vec._steps + 1).astype(float)
        action = rng.uniform(-1.3, 1.3, size=(6, 7))
        tr = vec.simulation.step(q, jv, action, steps, vec._trajectory, vec._obstacles)
        _check_step(vec.simulation, q, jv, action, steps, vec._trajectory, vec._obstacles, tr)
        vec.step(action.astype(np.float32))


def test_singular_newton_systems_get_the_minimum_norm_least_squares_solution():
    from baselines.compiled_qp import min_norm_solve, solve_linear

    rng = np.random.default_rng(8)
    for rank in (2, 5, 7):
        left, right = rng.normal(size=(7, rank)), rng.normal(size=(rank, 7))
        matrix = left @ right
        rhs = rng.normal(size=7)
        np.testing.assert_allclose(min_norm_solve(matrix, rhs), np.linalg.pinv(matrix) @ rhs, rtol=0, atol=1e-9)
    matrix = np.diag([1.0, 2.0, 0.0])  # an exactly zero pivot takes the least-squares branch
    np.testing.assert_allclose(solve_linear(matrix, np.array([1.0, 1.0, 1.0])), [1.0, 0.5, 0.0], atol=1e-15)
    full = rng.normal(size=(7, 7)) + 7 * np.eye(7)
    np.testing.assert_allclose(solve_linear(full, np.ones(7)), np.linalg.solve(full, np.ones(7)), rtol=0, atol=1e-12)


def test_dual_network_advance_equals_the_numpy_oracle_to_the_newton_tolerance(controller_states):
    from baselines.dual_network import DualNetworkController, dual_network_system

    controller = DualNetworkController(Formulation("octant"))
    problem = controller.formulation(controller_states)
    matrix, lower, upper = dual_network_system(problem)
    keep = np.flatnonzero(np.any(np.isfinite(lower) | np.isfinite(upper), axis=0))
    matrix, lower, upper = matrix[:, keep], lower[:, keep], upper[:, keep]
    y0 = np.random.default_rng(9).normal(scale=0.1, size=(40, len(keep)))
    total = controller.stepping.period / controller.time_constant
    y, iterations, converged, _ = controller._advance(matrix, lower, upper, y0, total)
    from baselines.recurrent import substep_schedule

    schedule = substep_schedule(total, controller.stepping.substeps, controller.stepping.substep_ratio)
    y_ref, it_ref = oracle.dual_advance(
        matrix, lower, upper, y0, coefficient_array(schedule, "bdf2"), controller.stepping.newton_tolerance,
        controller.stepping.max_newton_iterations,
    )  # fmt: skip
    done = converged & (iterations == it_ref)  # a rounding-level difference may cost one iteration elsewhere
    assert done.sum() >= 35 and np.abs(iterations - it_ref).max() <= 1
    np.testing.assert_allclose(y[done], y_ref[done], rtol=0, atol=10 * controller.stepping.newton_tolerance)


# ----------------------------------------------------------------------------------------------
# The pieces of the env's compiled step (pa10_gym.compiled_step.step_envs)
# ----------------------------------------------------------------------------------------------
def test_flat_forward_kinematics_equals_the_oracle(rng):
    from pa10_gym import compiled_step as cs
    from pa10_gym.simulation import _kernel_config

    q = random_configurations(rng, 20)
    env = gym.make("PA10Avoid-v1").unwrapped
    config, _ = _kernel_config(env.simulation)
    lay = env._buffers.lay
    w = np.zeros(100)
    origins, axes, _ = oracle.forward(PA10_7C, q)
    for i in range(len(q)):
        w[:7] = q[i]
        cs.fk_flat(config, int(lay[cs.LAY_TRUE]), 7, w, 0, 7, 31)
        np.testing.assert_allclose(w[7:31].reshape(8, 3), origins[i], rtol=0, atol=TOL)
        np.testing.assert_allclose(w[31:55].reshape(8, 3), axes[i], rtol=0, atol=TOL)


@pytest.mark.parametrize("env_id", ["PA10AvoidRandom-v1", "PA10AvoidMoving-v1"])
def test_the_compiled_scene_motion_equals_the_trajectory_and_the_obstacles(env_id):
    """Target and obstacle motion as in the step, against :meth:`Trajectory.evaluate` and
    :meth:`PaddedObstacles.state` (at rest after the task's duration), with padded harmonics."""
    from pa10_gym import compiled_step as cs
    from pa10_gym.tasks import sample_scenarios

    vec = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point").unwrapped
    vec.reset(seed=2)
    buffers = vec._buffers
    buffers._set_harmonics(buffers.n_harmonics + 2)  # zero-padded harmonics add nothing
    scenarios = sample_scenarios(vec.task, [np.random.default_rng(s) for s in range(4)])
    from pa10_gym.obstacles import PaddedObstacles
    from pa10_gym.trajectories import Trajectory

    trajectory = Trajectory.stack([sc.trajectory for sc in scenarios])
    obstacles = PaddedObstacles.stack([sc.obstacles.padded(4) for sc in scenarios])
    buffers.load(buffers.all_envs, trajectory, obstacles)
    h = buffers.n_harmonics
    first = cs.SC_HARMONICS + 6 * h
    w = np.zeros(24)
    for t in (0.0, 0.37, 5.0, 9.99, 10.0, 12.5):
        target, velocity = trajectory.evaluate(np.full(4, t))
        duration = trajectory.duration
        positions, velocities = obstacles.state(np.minimum(t, duration))
        velocities = np.where((t > duration)[:, None, None], 0.0, velocities)
        for b in range(4):
            got = cs.trajectory_scalars(buffers.scene, b, h, t)
            np.testing.assert_allclose(got[:3], target[b], rtol=0, atol=TOL)
            np.testing.assert_allclose(got[3:], velocity[b], rtol=0, atol=TOL)
            cs.obstacles_flat(buffers.scene, b, first, 4, t, w, 0, 12)
            np.testing.assert_allclose(w[:12].reshape(4, 3), positions[b], rtol=0, atol=TOL)
            np.testing.assert_allclose(w[12:].reshape(4, 3), velocities[b], rtol=0, atol=TOL)


def test_the_compiled_step_refuses_a_non_finite_action_before_it_changes_anything():
    from pa10_gym.errors import NonFiniteError

    vec = gym.make_vec("PA10AvoidRandom-v2", num_envs=3, vectorization_mode="vector_entry_point").unwrapped
    vec.reset(seed=0)
    before = vec._buffers.state.copy(), vec._buffers.observation.copy()
    action = np.zeros((3, 7))
    action[2, 4] = np.inf
    with pytest.raises(NonFiniteError, match="action must be finite"):
        vec._buffers.step(action)
    np.testing.assert_array_equal(vec._buffers.state, before[0])
    np.testing.assert_array_equal(vec._buffers.observation, before[1])


def test_the_env_buffers_survive_a_deep_copy_and_a_pickle():
    import copy
    import pickle

    env = gym.make("PA10AvoidRandom-v2").unwrapped
    env.reset(seed=0)
    for clone in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        a = np.full(7, 0.3, np.float32)
        out_env, out_clone = env.step(a), clone.step(a)
        np.testing.assert_array_equal(out_env[0], out_clone[0])
        assert out_env[1] == out_clone[1]
        np.testing.assert_array_equal(clone._q, out_clone[4]["q"])  # views of the clone's own buffers
        env.reset(seed=0)
