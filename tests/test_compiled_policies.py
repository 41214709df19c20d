"""The compiled policies (observation to action in one call) against the controllers' own Python path."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the ids)
from baselines.annealing import AnnealingPolicy
from baselines.exact import QPPolicy
from baselines.policy import make_policy
from baselines.results import SolveStatus

CASES = [
    ("PA10Avoid-v1", {}),
    ("PA10AvoidRandom-v2", {}),
    ("PA10AvoidMoving-v2", {"action_mode": "ee_velocity"}),
]


def _pair(name, env, **options):
    compiled, python = make_policy(name, env, **options), make_policy(name, env, **options)
    python.compiled = None  # the controller's own path: KinematicState, VelocityQP, ControlResult
    return compiled, python


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
@pytest.mark.parametrize("num_envs", [None, 3])
def test_the_compiled_dann_acts_as_the_controller_to_its_newton_tolerance(env_id, kwargs, num_envs):
    if num_envs is None:
        env = gym.make(env_id, **kwargs)
    else:
        env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    compiled, python = _pair("dann", env)
    assert isinstance(compiled.compiled, AnnealingPolicy)
    obs, _ = env.reset(seed=2)
    start = np.ones(num_envs or 1, bool)
    iterations = {"compiled": [], "python": []}
    for _ in range(60):
        a_c, _ = compiled.predict(obs, episode_start=start)
        a_p, _ = python.predict(obs, episode_start=start)
        assert a_c.dtype == np.float32 and a_c.shape == a_p.shape
        # Newton stops at 1e-7 rad/s per substep; the neurons carry the difference on.
        np.testing.assert_allclose(a_c, a_p, rtol=0, atol=1e-6)
        np.testing.assert_allclose(compiled.last_excursion, python.last_excursion, rtol=0, atol=1e-6)
        r_c, r_p = compiled.last_result, python.last_result
        np.testing.assert_allclose(r_c.joint_velocity, r_p.joint_velocity, rtol=0, atol=1e-6)
        np.testing.assert_array_equal(r_c.status, r_p.status)
        np.testing.assert_array_equal(r_c.active_constraints, r_p.active_constraints)
        iterations["compiled"].append(r_c.iterations)
        iterations["python"].append(r_p.iterations)
        obs, _, terminated, truncated, _ = env.step(a_c)
        start = np.atleast_1d(terminated | truncated)
        if num_envs is None and start.any():
            obs, _ = env.reset()
    # The warm start: the first substep's Newton iteration starts next to its solution.
    assert np.mean(iterations["compiled"]) <= np.mean(iterations["python"]) - 0.5


def test_without_the_warm_start_the_compiled_dann_is_the_controllers_arithmetic():
    env = gym.make_vec("PA10AvoidRandom-v1", num_envs=4, vectorization_mode="vector_entry_point")
    compiled, python = _pair("dann", env)
    compiled.compiled = AnnealingPolicy(compiled.controller, compiled.layout, compiled.velocity_limits,
                                        compiled.action_map, warm_start=False)  # fmt: skip
    obs, _ = env.reset(seed=0)
    for _ in range(40):
        a_c, _ = compiled.predict(obs)
        a_p, _ = python.predict(obs)
        np.testing.assert_array_equal(compiled.last_result.iterations, python.last_result.iterations)
        np.testing.assert_allclose(compiled.controller.neurons.value, python.controller.neurons.value, atol=1e-12)
        np.testing.assert_array_equal(a_c, a_p)
        obs, *_ = env.step(a_c)


def test_an_episode_start_drops_the_warm_start_memory_of_that_env_only():
    env = gym.make_vec("PA10AvoidRandom-v1", num_envs=3, vectorization_mode="vector_entry_point")
    policy = make_policy("dann", env)
    obs, _ = env.reset(seed=1)
    for _ in range(3):
        action, _ = policy.predict(obs)
        obs, *_ = env.step(action)
    assert policy.compiled._warm.all()
    start = np.array([False, True, False])
    fresh = make_policy("dann", env)
    fresh_action = fresh.predict(obs[1:2])[0][0]  # a new controller on env 1's observation: u = 0, no memory
    action, _ = policy.predict(obs, episode_start=start)
    np.testing.assert_array_equal(policy.controller.neurons.value[1], fresh.controller.neurons.value[0])
    np.testing.assert_array_equal(action[1], fresh_action)
    assert policy.compiled._warm.all()  # written again by this call
    # A new batch shape restarts everything.
    policy.predict(obs[0])
    assert policy.compiled._warm.shape == (1,)


def test_observations_the_compiled_path_does_not_take_go_the_controllers_way():
    env = gym.make("PA10AvoidRandom-v1")
    compiled, python = _pair("dann", env)
    obs, _ = env.reset(seed=3)
    bad = obs.copy()
    bad[0] = np.nan
    compiled.predict(bad)
    assert compiled.last_result.status == SolveStatus.FAILED and compiled._compiled_result is None
    wide = obs.astype(np.float64)  # float64: the Python path reads the values as given
    np.testing.assert_array_equal(compiled.predict(wide)[0], python.predict(wide)[0])


@pytest.mark.parametrize(("env_id", "kwargs"), CASES)
def test_the_compiled_qp_path_gives_the_controllers_optimum_exactly(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    compiled, python = _pair("qp", env)
    assert isinstance(compiled.compiled, QPPolicy)
    obs, _ = env.reset(seed=1)
    statuses = []
    for _ in range(120):
        a_c, _ = compiled.predict(obs)
        a_p, _ = python.predict(obs)
        np.testing.assert_array_equal(a_c, a_p)
        r_c, r_p = compiled.last_result, python.last_result
        np.testing.assert_array_equal(r_c.joint_velocity, r_p.joint_velocity)
        np.testing.assert_array_equal(r_c.status, r_p.status)
        np.testing.assert_array_equal(r_c.iterations, r_p.iterations)
        np.testing.assert_array_equal(r_c.slack, r_p.slack)
        statuses.append(int(r_c.status))
        obs, _, terminated, truncated, _ = env.step(a_c)
        if terminated or truncated:
            obs, _ = env.reset()
    if kwargs:
        assert SolveStatus.RELAXED in statuses  # the relaxation goes through solve_velocity_qp


def test_controllers_without_a_compiled_path_keep_theirs():
    env = gym.make("PA10Avoid-v1")
    for name in ("jn", "dual-net", "pinv", "zero", "eq4"):
        assert make_policy(name, env).compiled is None
