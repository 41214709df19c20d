"""The policy adapter and the registry of named controllers, on the env and on encoded observations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import pa10_gym  # noqa: F401  (registers the env ids)
from baselines.annealing import AnnealingController
from baselines.policy import POLICY_NAMES, ControllerPolicy, EnvSettings, make_controller, make_policy
from baselines.simulation import sample_states
from pa10_gym.errors import ConfigurationError, ShapeError
from pa10_gym.geometry import proximity
from pa10_gym.observation import KinematicState, ObservationLayout
from pa10_gym.robot import PA10_7C


def _encode(layout: ObservationLayout, state: KinematicState) -> np.ndarray:
    """Observations of a batch of states, as the env would show them."""
    kin = PA10_7C.forward(state.q)
    starts, ends = PA10_7C.link_segments(kin)
    prox = proximity(starts, ends, PA10_7C.link_radii, state.obstacle_positions, state.obstacle_radii)
    vectors = prox.clearance[..., None] * prox.direction * state.obstacle_mask[..., None, :, None]
    return layout.encode(
        q=state.q,
        joint_velocity=np.zeros_like(state.q),
        ee_position=kin.origins[..., -1, :],
        target_position=state.target_position,
        target_velocity=state.target_velocity,
        obstacle_position=state.obstacle_positions * state.obstacle_mask[..., None],
        obstacle_velocity=state.obstacle_velocities * state.obstacle_mask[..., None],
        obstacle_radius=state.obstacle_radii * state.obstacle_mask,
        obstacle_mask=state.obstacle_mask.astype(float),
        clearance_vectors=vectors,
        phase=np.zeros(state.q.shape[:-1]),
    )


@pytest.fixture(scope="module")
def observations() -> np.ndarray:
    states = sample_states(np.random.default_rng(8), 6)
    return _encode(ObservationLayout(), states)


@pytest.mark.parametrize("name", POLICY_NAMES)
def test_actions_lie_in_the_action_space_and_batches_match_single_observations(name, observations):
    settings = EnvSettings()
    batch_policy = ControllerPolicy(make_controller(name, settings), settings.layout, PA10_7C.velocity_limits)
    single_policies = [
        ControllerPolicy(make_controller(name, settings), settings.layout, PA10_7C.velocity_limits) for _ in range(6)
    ]
    for _ in range(2):  # the second call runs on the controllers' kept state
        actions, state = batch_policy.predict(observations)
        assert state is None
        assert actions.shape == (6, 7) and actions.dtype == np.float32
        assert np.all(np.abs(actions) <= 1.0)
        for i, policy in enumerate(single_policies):
            single, _ = policy.predict(observations[i])
            assert single.shape == (7,)
            np.testing.assert_allclose(actions[i], single, rtol=0, atol=1e-6)


def test_episode_start_resets_the_controller_state_where_true(observations):
    def policy() -> ControllerPolicy:
        return ControllerPolicy(AnnealingController(), ObservationLayout(), PA10_7C.velocity_limits)

    restarted, continued, fresh = policy(), policy(), policy()
    for p in (restarted, continued):
        p.predict(observations[:3])
        p.predict(observations[:3])
    a, _ = restarted.predict(observations[:3], episode_start=np.array([True, False, False]))
    b, _ = continued.predict(observations[:3], episode_start=np.zeros(3, dtype=bool))
    first, _ = fresh.predict(observations[:1])
    np.testing.assert_array_equal(a[1:], b[1:])
    np.testing.assert_allclose(a[0], first[0], rtol=0, atol=1e-6)
    assert np.max(np.abs(a[0] - b[0])) > 1e-6
    with pytest.raises(ShapeError, match="episode_start"):
        restarted.predict(observations[:3], episode_start=np.array([True, False]))


def test_registry_rejects_unknown_names_and_passes_options():
    with pytest.raises(ConfigurationError, match="name must be one of"):
        make_controller("dann-eq12")
    controller = make_controller("dann", gamma=5.0, substeps=4, feedback_gain=0.0, joint_limit_gain=2.0)
    assert controller.network.gamma == 5.0 and controller.substeps == 4
    assert controller.options.feedback_gain == 0.0 and controller.options.joint_limit_gain == 2.0
    assert make_controller("dann-eq10").network.weighting == "eq10"
    assert make_controller("jn").formulation.scheme == "octant"
    with pytest.raises(TypeError):
        make_controller("qp", no_such_option=1)


def test_settings_are_read_from_the_env_and_from_a_vec_env():
    env = gym.make("PA10Avoid-v1", dt=0.02, danger_distance=0.07)
    settings = EnvSettings.from_env(env)
    assert settings.dt == 0.02 and settings.danger_distance == 0.07
    assert settings.layout == env.unwrapped.layout
    policy = make_policy("dann", env)
    assert policy.controller.period == 0.02 and policy.controller.options.danger_distance == 0.07
    vec = make_vec_env("PA10Avoid-v1", n_envs=2)
    assert EnvSettings.from_env(vec).layout == env.unwrapped.layout
    env.close()
    vec.close()


def test_policy_acts_on_env_observations_single_and_batched():
    env = gym.make("PA10AvoidRandom-v1")
    policy = make_policy("qp", env)
    obs, _ = env.reset(seed=1)
    for _ in range(20):
        action, _ = policy.predict(obs)
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)
    env.close()
    vec = make_vec_env("PA10AvoidRandom-v1", n_envs=3, seed=2)
    policy = make_policy("dann", vec)
    obs = vec.reset()
    for _ in range(20):
        actions, _ = policy.predict(obs)
        assert actions.shape == (3, 7) and np.all(np.abs(actions) <= 1.0)
        obs, *_ = vec.step(actions)
    vec.close()


def test_evaluate_policy_runs_the_dann_policy_on_the_paper_env():
    vec = make_vec_env("PA10Avoid-v1", n_envs=2)
    policy = make_policy("dann", vec)
    rewards, lengths = evaluate_policy(policy, vec, n_eval_episodes=2, return_episode_rewards=True, warn=False)
    assert lengths == [1000, 1000]
    # The paper's task is tracked to well below a millimetre: the tracking term stays tiny.
    assert all(r > -5.0 for r in rewards)
    zero = make_policy("zero", vec)
    zero_rewards, _ = evaluate_policy(zero, vec, n_eval_episodes=2, return_episode_rewards=True, warn=False)
    assert max(zero_rewards) < min(rewards)
    vec.close()
