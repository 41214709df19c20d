"""The policy adapter and the registry of named controllers, on the env and on encoded observations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import pa10_gym  # noqa: F401  (registers the env ids)
from baselines.annealing import AnnealingController
from baselines.formulations import FormulationOptions
from baselines.policy import CONTROLLER_NAMES, ControllerPolicy, EnvSettings, make_controller, make_policy
from baselines.scenario_states import sample_states
from pa10_gym.errors import ConfigurationError, ShapeError
from pa10_gym.geometry import proximity
from pa10_gym.observation import ObservationLayout
from pa10_gym.robot import PA10_7C
from pa10_gym.state import KinematicState
from pa10_gym.wrappers import ResidualActionWrapper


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


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_actions_are_the_scaled_joint_velocities_and_batches_match_single_observations(name, observations):
    settings = EnvSettings()
    batch_policy = ControllerPolicy(make_controller(name, settings), settings.layout, PA10_7C.velocity_limits)
    single_policies = [
        ControllerPolicy(make_controller(name, settings), settings.layout, PA10_7C.velocity_limits) for _ in range(6)
    ]
    for _ in range(2):  # the second call runs on the controllers' kept state
        actions, state = batch_policy.predict(observations)
        assert state is None
        assert actions.shape == (6, 7) and actions.dtype == np.float32
        velocity = batch_policy.last_result.joint_velocity
        np.testing.assert_allclose(actions, velocity / PA10_7C.velocity_limits, rtol=1e-6, atol=1e-7)
        excursion = np.maximum(np.abs(velocity / PA10_7C.velocity_limits).max(axis=-1) - 1.0, 0.0)
        np.testing.assert_allclose(batch_policy.last_excursion, excursion, rtol=0, atol=1e-12)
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


def test_registry_rejects_unknown_names_and_routes_options_by_where_they_are_given():
    with pytest.raises(ConfigurationError, match="name must be one of"):
        make_controller("dann-eq12")
    controller = make_controller(
        "dann", formulation={"feedback_gain": 0.0, "joint_limit_gain": 2.0}, network={"gamma": 5.0}, substeps=4
    )
    assert controller.network.gamma == 5.0 and controller.stepping.substeps == 4
    assert controller.options.feedback_gain == 0.0 and controller.options.joint_limit_gain == 2.0
    assert make_controller("dann-eq10").network.weighting == "eq10"
    assert make_controller("jn").formulation.scheme == "octant"
    with pytest.raises(
        ConfigurationError, match=r"options of 'qp' must be among \('slack_weight',\), got 'no_such_option'$"
    ):
        make_controller("qp", no_such_option=1)
    with pytest.raises(ConfigurationError, match=r"'gamma' is a network option, pass network=\{'gamma': ...\}"):
        make_controller("dann", gamma=5.0)
    with pytest.raises(ConfigurationError, match="network options apply to the annealing network"):
        make_controller("qp", network={"gamma": 5.0})
    with pytest.raises(ConfigurationError, match=r"formulation options must be fields of FormulationOptions"):
        make_controller("qp", formulation={"gamma": 5.0})


def test_a_keyword_both_the_controller_and_the_formulation_know_goes_where_it_is_given():
    """``escape_speed`` is a pseudo-inverse option and a formulation field: each is set only explicitly."""
    own = make_controller("pinv", escape_speed=0.3)
    assert own.escape_speed == 0.3 and own.formulation.options.escape_speed == FormulationOptions().escape_speed
    theirs = make_controller("pinv", formulation={"escape_speed": 0.3})
    assert theirs.escape_speed == 0.1 and theirs.formulation.options.escape_speed == 0.3
    with pytest.raises(ConfigurationError, match=r"'escape_speed' is a formulation option"):
        make_controller("eq4", escape_speed=0.3)
    assert make_controller("eq4", formulation={"escape_speed": 0.3}).formulation.options.escape_speed == 0.3


def test_make_policy_refuses_wrappers_that_change_the_observation():
    env = gym.make("PA10Avoid-v1")
    with pytest.raises(ConfigurationError, match="its wrapper NormalizeObservation changes them"):
        make_policy("dann", gym.wrappers.NormalizeObservation(env))
    with pytest.raises(ConfigurationError, match="its wrapper ResidualActionWrapper changes them"):
        make_policy("dann", ResidualActionWrapper(env, make_policy("zero", env), observe_base_action=True))
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    with pytest.raises(ConfigurationError, match="its wrapper VecNormalize changes them"):
        make_policy("qp", VecNormalize(DummyVecEnv([lambda: gym.make("PA10Avoid-v1")])))
    sync = gym.make_vec("PA10Avoid-v1", 2, vectorization_mode="sync", wrappers=[gym.wrappers.NormalizeObservation])
    with pytest.raises(ConfigurationError, match="NormalizeObservation"):
        make_policy("qp", sync)
    native = gym.make_vec("PA10Avoid-v1", 2, vectorization_mode="vector_entry_point")
    with pytest.raises(ConfigurationError, match="NormalizeObservation"):
        make_policy("qp", gym.wrappers.vector.NormalizeObservation(native))
    make_policy("qp", native)
    make_policy("qp", VecNormalize(DummyVecEnv([lambda: gym.make("PA10Avoid-v1")]), norm_obs=False))
    make_policy("qp", gym.wrappers.RecordEpisodeStatistics(env))  # leaves observations alone


def test_settings_are_read_from_the_env_and_from_a_vec_env():
    env = gym.make("PA10Avoid-v1", dt=0.02, danger_distance=0.07)
    settings = EnvSettings.from_env(env)
    assert settings.dt == 0.02 and settings.danger_distance == 0.07
    assert settings.layout == env.unwrapped.layout
    policy = make_policy("dann", env)
    assert policy.controller.stepping.period == 0.02 and policy.controller.options.danger_distance == 0.07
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
        obs, _, _, _, info = env.step(action)
        assert info["action_clipped"] == np.count_nonzero(np.abs(action) > 1.0)  # the env reports any excursion
    env.close()
    vec = make_vec_env("PA10AvoidRandom-v1", n_envs=3, seed=2)
    policy = make_policy("dann", vec)
    obs = vec.reset()
    for _ in range(20):
        actions, _ = policy.predict(obs)
        assert actions.shape == (3, 7)
        np.testing.assert_allclose(actions, policy.last_result.joint_velocity / PA10_7C.velocity_limits, rtol=1e-6)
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
