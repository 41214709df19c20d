"""PA10AvoidEnv: API conformance, determinism, the MDP's mechanics, validation and rendering."""

from __future__ import annotations

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import pa10_gym
from pa10_gym.env import DEFAULT_REWARD, PA10AvoidEnv
from pa10_gym.errors import ConfigurationError, NonFiniteError, ShapeError
from pa10_gym.obstacles import ObstacleSet
from pa10_gym.reward import REWARD_TERMS, Reward
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION
from pa10_gym.simulation import INFO_KEYS
from pa10_gym.trajectories import line

# The checker also opens render_mode="human", which warns (once per process) where no display exists.
NO_WINDOW = "render_mode='human' cannot open a window"


def _checked(fn, *args, **kwargs):
    """Run a checker with every warning turned into an error (none is expected but ``NO_WINDOW``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=re.escape(NO_WINDOW))
        fn(*args, **kwargs)
    return []


@pytest.mark.parametrize("env_id", pa10_gym.ENV_IDS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_gymnasium_check_env_passes(env_id, render_mode):
    env = gym.make(env_id, render_mode=render_mode)
    assert _checked(gym_check_env, env.unwrapped, skip_render_check=render_mode is None) == []
    env.close()


@pytest.mark.parametrize("env_id", pa10_gym.ENV_IDS)
def test_sb3_check_env_passes(env_id):
    env = gym.make(env_id)
    assert _checked(sb3_check_env, env, warn=True) == []
    env.close()


def test_ids_are_registered_under_the_module_prefix_too():
    env = gym.make("pa10_gym:PA10Avoid-v1")
    assert isinstance(env.unwrapped, PA10AvoidEnv)
    assert env.spec.max_episode_steps == 1000


@pytest.mark.parametrize("env_id", pa10_gym.ENV_IDS)
def test_two_envs_seeded_alike_give_identical_rollouts(env_id):
    envs = [gym.make(env_id) for _ in range(2)]
    actions = np.random.default_rng(0).uniform(-1, 1, size=(150, 7)).astype(np.float32)
    results = []
    for env in envs:
        obs, _ = env.reset(seed=42)
        trace = [obs]
        for a in actions:
            obs, reward, term, trunc, info = env.step(a)
            trace += [obs, np.array([reward, term, trunc, info["tracking_error"], info["min_clearance"]])]
            if term:
                obs, _ = env.reset()
                trace.append(obs)
        results.append(trace)
    for a, b in zip(*results, strict=True):
        np.testing.assert_array_equal(a, b)


def test_different_seeds_give_different_random_scenarios():
    env = gym.make("PA10AvoidRandom-v1")
    a, _ = env.reset(seed=1)
    b, _ = env.reset(seed=2)
    assert not np.array_equal(a, b)


def test_zero_action_leaves_the_arm_still():
    env = gym.make("PA10AvoidRandom-v1")
    obs0, info0 = env.reset(seed=5)
    for _ in range(50):
        obs, *_, info = env.step(np.zeros(7, np.float32))
    np.testing.assert_array_equal(info["q"], info0["q"])
    fields = env.unwrapped.layout.decode(obs)
    np.testing.assert_array_equal(fields.joint_velocity, 0.0)
    np.testing.assert_array_equal(fields.ee_position, env.unwrapped.layout.decode(obs0).ee_position)


def test_action_scales_to_joint_velocity_and_integrates_exactly():
    env = gym.make("PA10Avoid-v1")
    _, info0 = env.reset(seed=0)
    a = np.array([0.5, -0.25, 0.1, 0.3, -0.4, 0.2, -0.1], np.float32)
    _, _, _, _, info = env.step(a)
    expected = info0["q"] + 0.01 * a.astype(float) * PA10_7C.velocity_limits
    np.testing.assert_allclose(info["q"], expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(info["ee_position"], PA10_7C.end_effector_position(expected), atol=1e-15)


def test_actions_outside_the_box_are_clipped_and_counted():
    env = gym.make("PA10Avoid-v1")
    _, info0 = env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([2.0, -3.0, 0, 0, 0, 0, 1.0], np.float32))
    assert info["action_clipped"] == 2
    expected = info0["q"] + 0.01 * np.array([1, -1, 0, 0, 0, 0, 1.0]) * PA10_7C.velocity_limits
    np.testing.assert_allclose(info["q"], expected, atol=1e-15)


@pytest.mark.parametrize(
    ("action", "error", "message"),
    [
        (np.full(7, np.nan, np.float32), NonFiniteError, "action must be finite"),
        (np.array([np.inf, 0, 0, 0, 0, 0, 0]), NonFiniteError, "action must be finite"),
        (np.zeros(6, np.float32), ShapeError, r"action must have shape \(7,\), got \(6,\)"),
        (np.zeros((1, 7), np.float32), ShapeError, r"action must have shape \(7,\), got \(1, 7\)"),
        (np.zeros(7, int), ShapeError, "action must be a floating-point array"),
    ],
)
def test_bad_actions_raise_value_errors_naming_the_problem(action, error, message):
    env = gym.make("PA10Avoid-v1")
    env.reset(seed=0)
    with pytest.raises(error, match=message) as caught:
        env.step(action)
    assert isinstance(caught.value, ValueError)
    env.step(np.zeros(7, np.float32))  # still usable


def test_joint_position_limits_are_enforced_and_reported():
    env = gym.make("PA10Avoid-v1")
    q0 = PAPER_INITIAL_CONFIGURATION.copy()
    q0[1] = PA10_7C.position_limits[1] - 0.005
    env.reset(seed=0, options={"initial_configuration": q0})
    a = np.zeros(7, np.float32)
    a[1] = 1.0
    obs, _, _, _, info = env.step(a)
    assert info["joint_limit_hit"]
    assert info["q"][1] == PA10_7C.position_limits[1]
    np.testing.assert_allclose(env.unwrapped.layout.decode(obs).joint_velocity[1], 0.5, rtol=1e-4)
    _, _, _, _, info = env.step(a)
    assert info["joint_limit_hit"] and info["q"][1] == PA10_7C.position_limits[1]
    _, _, _, _, info = env.step(-a)
    assert not info["joint_limit_hit"]


def test_obstacle_on_a_link_reports_a_collision_and_terminates():
    env = gym.make("PA10Avoid-v1")
    kin = PA10_7C.forward(PAPER_INITIAL_CONFIGURATION)
    on_link_2 = 0.5 * (kin.origins[2] + kin.origins[3])
    _obs, info = env.reset(seed=0, options={"obstacles": on_link_2[None]})
    assert info["collision"] and info["min_clearance"] == pytest.approx(0.0, abs=1e-15)
    assert info["cost"] == 1.0
    _, reward, terminated, truncated, info = env.step(np.zeros(7, np.float32))
    assert info["collision"] and terminated and not truncated
    # The first step of the 1000-step horizon forfeits all 1000 steps at the worst step reward.
    r = DEFAULT_REWARD
    assert info["reward_collision"] == pytest.approx(1000 * r.min_step_reward - r.collision_penalty, abs=1e-9)
    assert reward == info["reward_collision"]
    assert all(info[f"reward_{name}"] == 0.0 for name in REWARD_TERMS if name != "collision")


def test_collision_does_not_terminate_when_configured_so():
    env = gym.make("PA10Avoid-v1", terminate_on_collision=False)
    kin = PA10_7C.forward(PAPER_INITIAL_CONFIGURATION)
    env.reset(seed=0, options={"obstacles": np.append(kin.origins[5], 0.02)[None]})
    _, reward, terminated, _, info = env.step(np.zeros(7, np.float32))
    assert info["collision"] and not terminated
    # Without termination a colliding step costs the penalty on top of the ordinary terms.
    assert info["reward_collision"] == -DEFAULT_REWARD.collision_penalty
    assert info["reward_clearance"] == -DEFAULT_REWARD.clearance_weight  # the barrier saturates at contact
    assert reward == pytest.approx(sum(info[f"reward_{name}"] for name in REWARD_TERMS), abs=1e-12)


def test_reward_terms_sum_to_the_reward_and_follow_their_definitions():
    env = gym.make("PA10AvoidRandom-v1")
    env.reset(seed=3)
    env.step(np.full(7, -0.3, np.float32))
    a = np.array([0.2, -0.1, 0.4, 0.0, 0.3, -0.5, 1.5], np.float32)  # last entry clipped to 1
    _, reward, _, _, info = env.step(a)
    r = DEFAULT_REWARD
    terms = {name: info[f"reward_{name}"] for name in REWARD_TERMS}
    assert all(isinstance(v, float) for v in terms.values())
    assert reward == pytest.approx(sum(terms.values()), abs=1e-12)
    assert terms["tracking"] == pytest.approx(1.0 - np.tanh(info["tracking_error"] / r.tracking_scale))
    clipped = np.clip(a.astype(float), -1, 1)
    assert terms["action"] == pytest.approx(-r.action_weight * np.mean(clipped**2))
    previous = np.full(7, -0.3)  # the previous step's applied velocity over the limits
    assert terms["smoothness"] == pytest.approx(-r.smoothness_weight * np.mean((clipped - previous) ** 2) / 4)
    d = info["min_clearance"]
    assert terms["clearance"] == pytest.approx(-r.clearance_weight * max(0.0, 1 - d / r.danger_distance) ** 2)
    assert terms["joint_limit"] == 0.0 and terms["collision"] == 0.0


def test_every_step_reward_lies_between_the_stated_bounds():
    rng = np.random.default_rng(0)
    for env_id in pa10_gym.ENV_IDS:
        env = gym.make(env_id, terminate_on_collision=False, max_episode_steps=200)
        r = env.unwrapped.reward
        env.reset(seed=1)
        for _ in range(200):
            _, reward, _, truncated, info = env.step(rng.uniform(-1.5, 1.5, 7).astype(np.float32))
            ordinary = reward - info["reward_collision"]
            assert r.min_step_reward - 1e-12 <= ordinary <= r.max_step_reward + 1e-12
            if truncated:
                break


def test_reward_weights_can_be_given_as_a_reward_or_as_keywords():
    custom = Reward(clearance_weight=0.0, collision_penalty=3.0)
    a = PA10AvoidEnv("paper", reward=custom)
    b = PA10AvoidEnv("paper", clearance_weight=0.0, collision_penalty=3.0)
    assert a.reward == b.reward == custom
    assert PA10AvoidEnv("paper", reward=custom, collision_penalty=4.0).reward.collision_penalty == 4.0
    assert PA10AvoidEnv().reward == DEFAULT_REWARD
    with pytest.raises(TypeError, match="unexpected keyword argument 'speed'"):
        PA10AvoidEnv(speed=1.0)
    with pytest.raises(ConfigurationError, match="reward must be a Reward or a RewardV2, got dict"):
        PA10AvoidEnv(reward={"tracking_weight": 1.0})


def test_clearance_weight_zero_keeps_reward_and_cost_apart():
    env = gym.make("PA10Avoid-v1", clearance_weight=0.0)
    kin = PA10_7C.forward(PAPER_INITIAL_CONFIGURATION)
    mid = 0.5 * (kin.origins[2] + kin.origins[3])
    env.reset(seed=0, options={"obstacles": (mid + [0, 0.02, 0])[None]})
    _, _, _, _, info = env.step(np.zeros(7, np.float32))
    assert info["cost"] == 1.0 and info["reward_clearance"] == 0.0


def test_clearance_term_grows_as_a_link_enters_the_danger_zone():
    env = gym.make("PA10Avoid-v1")
    kin = PA10_7C.forward(PAPER_INITIAL_CONFIGURATION)
    mid = 0.5 * (kin.origins[2] + kin.origins[3])
    values = []
    for gap in (0.08, 0.04, 0.02, 0.01):
        env.reset(seed=0, options={"obstacles": (mid + [0, gap, 0])[None]})
        values.append(env.step(np.zeros(7, np.float32))[4]["reward_clearance"])
    assert values[0] == 0.0
    assert values[0] > values[1] > values[2] > values[3]


def test_info_has_the_stable_keys_with_the_documented_shapes():
    env = gym.make("PA10AvoidRandom-v1")
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(7, np.float32))
    assert tuple(info) == INFO_KEYS
    assert all(np.isscalar(v) or isinstance(v, np.ndarray) for v in info.values())  # flat: no nested dicts
    assert info["clearance"].shape == (4, 4)
    n = env.unwrapped.scenario.obstacles.count
    assert np.all(np.isfinite(info["clearance"][:, :n])) and np.all(np.isinf(info["clearance"][:, n:]))
    assert info["min_clearance"] == np.min(info["clearance"])
    assert info["time"] == pytest.approx(0.01)


def test_observation_decodes_to_the_state_of_the_env():
    env = gym.make("PA10AvoidMoving-v1")
    env.reset(seed=4)
    for _ in range(30):
        obs, *_, info = env.step(env.action_space.sample())
    fields = env.unwrapped.layout.decode(obs)
    sc = env.unwrapped.scenario
    np.testing.assert_allclose(fields.q, info["q"], atol=1e-6)
    np.testing.assert_allclose(fields.ee_position, info["ee_position"], atol=1e-6)
    np.testing.assert_allclose(fields.target_position, info["target_position"], atol=1e-6)
    np.testing.assert_allclose(fields.tracking_error, info["target_position"] - info["ee_position"], atol=1e-6)
    pos, vel = sc.obstacles.state(info["time"])
    k = sc.obstacles.count
    np.testing.assert_allclose(fields.obstacle_position[:k], pos, atol=1e-6)
    np.testing.assert_allclose(fields.obstacle_velocity[:k], vel, atol=1e-6)
    np.testing.assert_array_equal(fields.obstacle_mask, np.arange(4) < k)
    np.testing.assert_array_equal(fields.obstacle_position[k:], 0.0)
    norms = np.linalg.norm(fields.clearance_vectors[:, :k], axis=-1)
    np.testing.assert_allclose(norms, np.abs(info["clearance"][:, :k]), atol=1e-6)
    assert fields.phase == pytest.approx(info["time"] / 10.0)
    batch = env.unwrapped.layout.decode(np.stack([obs, obs]))
    assert batch.q.shape == (2, 7) and batch.clearance_vectors.shape == (2, 4, 4, 3)
    state = fields.kinematic_state()
    assert state.q.dtype == np.float64 and state.obstacle_mask.dtype == bool


def test_reset_options_set_configuration_trajectory_and_obstacles():
    env = gym.make("PA10Avoid-v1")
    q0 = PAPER_INITIAL_CONFIGURATION + 0.1
    _obs, info = env.reset(seed=0, options={"initial_configuration": q0})
    np.testing.assert_array_equal(info["q"], q0)
    np.testing.assert_allclose(info["target_position"], info["ee_position"], atol=1e-12)  # moved trajectory
    start = PA10_7C.end_effector_position(q0)
    tr = line(start, start + [0.1, 0, 0])
    obstacles = ObstacleSet([[0.3, 0.3, 0.3]], radii=[0.05])
    env.reset(options={"initial_configuration": q0, "trajectory": tr, "obstacles": obstacles})
    assert env.unwrapped.scenario.trajectory is tr
    assert env.unwrapped.scenario.obstacles is obstacles


@pytest.mark.parametrize(
    ("options", "error", "message"),
    [
        ({"speed": 1}, ConfigurationError, "options keys must be among"),
        ({"initial_configuration": np.zeros(3)}, ShapeError, "initial_configuration'\\] must have shape"),
        ({"initial_configuration": np.full(7, 4.0)}, ConfigurationError, "within the joint limits"),
        ({"obstacles": np.zeros((2, 5))}, ShapeError, "must be an ObstacleSet or an array of shape"),
        ({"obstacles": np.zeros((5, 3))}, ConfigurationError, "at most max_obstacles=4, got 5"),
        ({"trajectory": "circle"}, ConfigurationError, "trajectory must be a single Trajectory"),
    ],
)
def test_invalid_reset_options_are_rejected_clearly(options, error, message):
    env = gym.make("PA10Avoid-v1")
    with pytest.raises(error, match=message):
        env.reset(seed=0, options=options)
    env.reset(seed=0)  # still usable


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 0.0}, r"dt must lie in \[1e-05, 0.5\] s, got 0.0"),
        ({"dt": 1e300}, r"dt must lie in \[1e-05, 0.5\] s, got 1e\+300"),
        ({"danger_distance": -0.05}, "danger_distance must be > 0"),
        ({"danger_distance": 1e300}, "danger_distance must be <= 10.0 m"),
        ({"tracking_weight": -1.0}, "tracking_weight must be >= 0"),
        ({"tracking_weight": 1e300}, "tracking_weight must be <= 1e"),
        ({"collision_penalty": float("nan")}, "collision_penalty must be finite"),
        ({"max_obstacles": -1}, r"max_obstacles must be an integer in \[0, 256\]"),
        ({"max_obstacles": 10**9}, r"max_obstacles must be an integer in \[0, 256\]"),
        ({"render_width": 10**5}, r"render_width must be an integer in \[16, 4096\]"),
        ({"task": "maze"}, "task must be one of"),
        ({"render_mode": "ansi"}, "render_mode must be None or one of"),
    ],
)
def test_invalid_constructor_arguments_are_rejected_clearly(kwargs, message):
    with pytest.raises(ConfigurationError, match=message):
        PA10AvoidEnv(**kwargs)


def test_step_before_reset_raises():
    with pytest.raises(gym.error.ResetNeeded):
        PA10AvoidEnv().step(np.zeros(7, np.float32))


def test_rendered_frame_has_the_right_shape_and_is_not_blank():
    env = gym.make("PA10AvoidRandom-v1", render_mode="rgb_array", render_width=320, render_height=240)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # arm, obstacles, axes: many colours
    blue = (frame[..., 2] > 150) & (frame[..., 0] < 100)
    assert blue.sum() > 50  # the arm's links are drawn
    env.close()


def test_human_render_mode_is_headless_safe_and_leaves_the_dynamics_alone():
    human, plain = gym.make("PA10Avoid-v1", render_mode="human"), gym.make("PA10Avoid-v1")
    np.testing.assert_array_equal(human.reset(seed=0)[0], plain.reset(seed=0)[0])
    action = np.full(7, 0.3, np.float32)
    obs_h, reward_h, *_ = human.step(action)
    obs_p, reward_p, *_ = plain.step(action)
    np.testing.assert_array_equal(obs_h, obs_p)
    assert reward_h == reward_p
    assert human.render() is None  # human mode draws; it returns no frame
    human.close()
    plain.close()
