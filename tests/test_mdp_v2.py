"""The v2 MDP: a reward a learner can climb, actions scaled to the task, frame skip, and the handicaps."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from crash_policy import CrashPolicy
from gymnasium.utils.env_checker import check_env

import pa10_gym
from baselines.policy import make_policy
from pa10_gym.actions import (
    DEFAULT_FINE_SPEED,
    EndEffectorVelocityActions,
    JointVelocityActions,
    inverse_velocity_curve,
    velocity_curve,
)
from pa10_gym.env import PA10AvoidEnv
from pa10_gym.errors import ConfigurationError
from pa10_gym.reward import REWARD_TERMS, RewardV2
from pa10_gym.robot import PA10_7C, PA10_VELOCITY_LIMITS, PAPER_INITIAL_CONFIGURATION
from pa10_gym.scene import DEFAULT_SCENE
from pa10_gym.scoring import episode_metrics, run_episode, run_vector_episodes

REWARD = RewardV2()


# ----------------------------------------------------------------------------------------------
# Reward
# ----------------------------------------------------------------------------------------------
def _tracking(reward: RewardV2, error: np.ndarray) -> np.ndarray:
    n = error.shape[0]
    zeros7 = np.zeros((n, 7))
    terms = reward.terms(error, np.full(n, np.inf), zeros7, zeros7, np.zeros(n, bool), np.zeros(n, bool), np.zeros(n))
    return terms["tracking"]


def test_the_tracking_term_has_a_slope_bounded_away_from_zero_up_to_the_scenes_size():
    error = np.linspace(0.0, DEFAULT_SCENE.diagonal, 200_001)
    tracking = _tracking(REWARD, error)
    slope = np.diff(tracking) / np.diff(error)
    assert np.all(slope < 0.0)
    assert -slope.max() >= 0.999 * REWARD.min_tracking_slope > 0.012  # the stated bound, 0.012 per m
    # Far from the path it still pays: at the 12 cm a policy that never moves drifts to, the slope
    # is about that of v1's kernel there (0.63 per m), and it never vanishes beyond.
    at = np.searchsorted(error, 0.12)
    assert -slope[at] == pytest.approx(0.61, abs=0.01)
    assert tracking[0] == pytest.approx(REWARD.tracking_weight + REWARD.coarse_weight)
    assert tracking[-1] == pytest.approx(0.0, abs=1e-12)


def test_v1s_tracking_term_was_flat_far_from_the_path():
    """The measurement behind v2: at 12 cm, v1's slope is 3 % of its slope at zero."""
    v1 = pa10_gym.Reward()
    error = np.array([0.0, 1e-6, 0.12, 0.12 + 1e-6])
    n = 4
    zeros7 = np.zeros((n, 7))
    t = v1.terms(error, np.full(n, np.inf), zeros7, zeros7, np.zeros(n, bool), np.zeros(n, bool), np.zeros(n))
    slope_zero = (t["tracking"][0] - t["tracking"][1]) / 1e-6
    slope_far = (t["tracking"][2] - t["tracking"][3]) / 1e-6
    assert slope_far / slope_zero == pytest.approx(0.0316, abs=0.001)


def test_every_step_without_collision_earns_between_zero_and_r_max_and_a_collision_exactly_its_penalty():
    rng = np.random.default_rng(0)
    n = 20_000
    args = (
        rng.uniform(0, DEFAULT_SCENE.diagonal, n),
        rng.uniform(-0.05, 0.2, n),
        rng.uniform(-1, 1, (n, 7)),
        rng.uniform(-1, 1, (n, 7)),
        rng.random(n) < 0.3,
    )
    ordinary = sum(REWARD.terms(*args, np.zeros(n, bool), np.zeros(n)).values())
    assert np.all(ordinary >= 0.0) and np.all(ordinary <= REWARD.max_step_reward + 1e-12)
    assert ordinary.min() < 0.05 * REWARD.max_step_reward  # both bounds are nearly reached
    assert ordinary.max() > 0.75 * REWARD.max_step_reward
    terms = REWARD.terms(*args, np.ones(n, bool), rng.integers(1, 1000, n).astype(float))
    assert np.all(sum(terms.values()) == -REWARD.collision_penalty)
    assert all(np.all(terms[k] == 0.0) for k in REWARD_TERMS if k != "collision")


def test_one_collision_is_worth_a_small_fraction_of_the_best_episode():
    best = 1000 * REWARD.max_step_reward
    assert REWARD.collision_penalty <= 0.25 * best
    v1 = pa10_gym.Reward()
    assert 1000 * v1.min_step_reward - v1.collision_penalty < -2 * 1000 * v1.max_step_reward  # v1: over two episodes


def test_reward_arguments_are_validated_with_their_names():
    with pytest.raises(ConfigurationError, match="coarse_weight must be > 0"):
        RewardV2(coarse_weight=0.0)
    with pytest.raises(ConfigurationError, match="collision_penalty must be >= 0"):
        RewardV2(collision_penalty=-1.0)
    with pytest.raises(ConfigurationError, match="reward must be one of"):
        PA10AvoidEnv("paper", reward="v3")


@pytest.fixture(scope="module")
def random_v2_runs():
    seeds = list(range(20))

    def run(policy_of):
        vec = gym.make_vec("PA10AvoidRandom-v2", num_envs=len(seeds), vectorization_mode="vector_entry_point")
        records = run_vector_episodes(vec, policy_of(vec), seeds)
        vec.close()
        return records

    return {
        "crash": run(CrashPolicy),
        "zero": run(lambda env: make_policy("zero", env)),
        "dann": run(lambda env: make_policy("dann", env)),
    }


def test_crashing_scores_below_standing_still_and_the_dann(random_v2_runs):
    crash, zero, dann = (random_v2_runs[k] for k in ("crash", "zero", "dann"))
    for c, z, d in zip(crash, zero, dann, strict=True):
        assert np.any(c.collision) and c.terminated and len(c.rewards) < 1000
        assert np.sum(c.rewards) < np.sum(z.rewards) < np.sum(d.rewards)
        assert not episode_metrics(c).success


def test_after_any_history_crashing_now_is_worth_less_than_standing_still_from_there():
    """The probe of property 2 on the env itself: deep copies of a DANN episode at several
    steps, continued once by crashing and once by the zero action (a collision-free
    continuation where the scenario has static obstacles)."""
    env = gym.make("PA10AvoidRandom-v2")
    dann = make_policy("dann", env)
    obs, _ = env.reset(seed=3)
    import copy

    for step in range(1, 601):
        obs, *_ = env.step(dann.predict(obs)[0])
        if step % 150:
            continue
        crash_env, still_env = copy.deepcopy(env), copy.deepcopy(env)
        crash, still = CrashPolicy(crash_env), make_policy("zero", still_env)
        returns = []
        for probe, policy in ((crash_env, crash), (still_env, still)):
            o, total, done = obs, 0.0, False
            while not done:
                o, r, terminated, truncated, _ = probe.step(policy.predict(o)[0])
                total += r
                done = terminated or truncated
            returns.append(total)
        assert returns[0] < returns[1] - REWARD.collision_penalty + 1e-9


# ----------------------------------------------------------------------------------------------
# Actions
# ----------------------------------------------------------------------------------------------
def test_the_velocity_curve_reaches_the_limits_and_inverts_exactly():
    slope = np.minimum(1.0, DEFAULT_FINE_SPEED / PA10_VELOCITY_LIMITS)
    a = np.linspace(-1.2, 1.2, 1201)[:, None] * np.ones(7)
    y = velocity_curve(a, slope)
    np.testing.assert_allclose(velocity_curve(np.ones(7), slope), 1.0, rtol=0, atol=1e-15)
    assert np.all(np.diff(y, axis=0) > 0)
    np.testing.assert_allclose(inverse_velocity_curve(y, slope), a, rtol=0, atol=1e-12)
    # Near zero one unit of action is the fine speed on every joint.
    h = 1e-7
    np.testing.assert_allclose(velocity_curve(np.full(7, h), slope) / h * PA10_VELOCITY_LIMITS, DEFAULT_FINE_SPEED)


def test_the_default_fine_speed_spreads_the_dann_over_the_action_range():
    """What the default is chosen for (``scripts/measure_mdp.py`` prints the same table): the
    DANN's median action on joints 1-4 is at least 0.1, and at least twice its v1 action (the
    same speed over the limit)."""
    env = gym.make("PA10AvoidRandom-v2")
    dann = make_policy("dann", env)
    actions = []
    for seed in range(3):
        record, _ = run_episode(env, dann, seed=seed)
        actions.append(record.actions)
    a = np.abs(np.concatenate(actions))
    v1 = velocity_curve(np.clip(a, 0, 1), env.unwrapped.action_map.slope)  # the same speeds over the limits
    assert np.all(np.median(a, axis=0)[:4] >= 0.1)
    assert np.all(np.median(a, axis=0)[:4] >= 2.0 * np.median(v1, axis=0)[:4])


def test_every_controller_acts_through_the_v2_actions_exactly_as_through_v1():
    """The action map changes what an action means, not what a controller does: the DANN
    drives the arm along the same joint path on v1 and v2 (joint and end-effector modes)."""
    paths = {}
    for env_id, kwargs in (
        ("PA10AvoidRandom-v1", {}),
        ("PA10AvoidRandom-v2", {}),
        ("PA10AvoidRandom-v2", {"action_mode": "ee_velocity"}),
    ):
        env = gym.make(env_id, max_episode_steps=300, **kwargs)
        record, _ = run_episode(env, make_policy("dann", env), seed=5)
        paths[(env_id, bool(kwargs))] = record.q
    reference = paths[("PA10AvoidRandom-v1", False)]
    # Actions are float32: the curve changes how their rounding (relative 6e-8) reaches the joints.
    np.testing.assert_allclose(paths[("PA10AvoidRandom-v2", False)], reference, rtol=0, atol=1e-7)
    np.testing.assert_allclose(paths[("PA10AvoidRandom-v2", True)], reference, rtol=0, atol=1e-6)


def test_the_end_effector_mode_moves_the_flange_at_the_commanded_velocity():
    model = PA10_7C
    actions = EndEffectorVelocityActions(model)
    rng = np.random.default_rng(1)
    q = PAPER_INITIAL_CONFIGURATION + rng.uniform(-0.3, 0.3, (50, 7))
    a = np.concatenate([rng.uniform(-0.6, 0.6, (50, 3)), np.zeros((50, 7))], axis=1)
    y, clipped = actions.joint_velocity(a, q)
    q_dot = y * model.velocity_limits
    jacobian = model.end_effector_jacobian(model.forward(q))
    flange = (jacobian @ q_dot[..., None])[..., 0]
    commanded = actions.max_speed * velocity_curve(a[:, :3], actions.fine_speed / actions.max_speed)
    # Damped least squares gives J J^+ = U diag(s^2 / (s^2 + lambda^2)) U^T: the flange velocity
    # falls short by at most lambda^2 / (s_min^2 + lambda^2) of the command, and not by more.
    s_min = np.linalg.svd(jacobian, compute_uv=False)[:, -1]
    shortfall = np.linalg.norm(flange - commanded, axis=-1) / np.linalg.norm(commanded, axis=-1)
    lam2 = actions.damping**2
    assert np.all(shortfall <= lam2 / (s_min**2 + lam2) + 1e-12)
    assert np.max(shortfall) < 0.01
    assert not clipped.any()
    # Null-space entries move the joints without moving the flange (to first order).
    a_null = np.concatenate([np.zeros((50, 3)), rng.uniform(-0.5, 0.5, (50, 7))], axis=1)
    y_null, _ = actions.joint_velocity(a_null, q)
    moved = (model.end_effector_jacobian(model.forward(q)) @ (y_null * model.velocity_limits)[..., None])[..., 0]
    assert np.max(np.abs(moved)) < 1e-3 * np.max(np.abs(y_null * model.velocity_limits))
    assert np.max(np.abs(y_null)) > 0.01


def test_actions_and_spaces_of_each_mode():
    joint = gym.make("PA10AvoidRandom-v2")
    ee = gym.make("PA10AvoidRandom-v2", action_mode="ee_velocity")
    assert joint.action_space.shape == (7,) and ee.action_space.shape == (10,)
    assert isinstance(joint.unwrapped.action_map, JointVelocityActions)
    assert isinstance(ee.unwrapped.action_map, EndEffectorVelocityActions)
    for env in (joint, ee):
        check_env(env.unwrapped, skip_render_check=True)
    with pytest.raises(ConfigurationError, match="action_mode must be one of"):
        gym.make("PA10AvoidRandom-v2", action_mode="torque")
    with pytest.raises(ConfigurationError, match="action_fine_speed must lie in"):
        gym.make("PA10AvoidRandom-v2", action_fine_speed=0.0)


# ----------------------------------------------------------------------------------------------
# Frame skip and latency
# ----------------------------------------------------------------------------------------------
def _rollout(env, actions, seed=2):
    env.reset(seed=seed)
    out = []
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        out.append((obs, r, info))
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize("mode", ["joint_velocity", "ee_velocity"])
def test_frame_skip_holds_the_action_and_adds_the_rewards_of_its_periods(mode):
    rng = np.random.default_rng(0)
    size = 7 if mode == "joint_velocity" else 10
    actions = rng.uniform(-0.3, 0.3, (40, size)).astype(np.float32)
    skipped = _rollout(PA10AvoidEnv("random", reward="v2", action_mode=mode, frame_skip=3), actions)
    every = _rollout(PA10AvoidEnv("random", reward="v2", action_mode=mode), np.repeat(actions, 3, axis=0))
    for k, (obs, reward, info) in enumerate(skipped):
        periods = every[3 * k : 3 * k + 3]
        np.testing.assert_allclose(obs, periods[-1][0], rtol=0, atol=1e-6)
        np.testing.assert_allclose(info["q"], periods[-1][2]["q"], rtol=0, atol=1e-12)
        assert reward == pytest.approx(sum(p[1] for p in periods), abs=1e-9)
        assert info["cost"] == pytest.approx(np.mean([p[2]["cost"] for p in periods]))
        assert info["time"] == pytest.approx(periods[-1][2]["time"])


def test_frame_skip_shortens_the_episode_to_the_tasks_horizon():
    env = gym.make("PA10AvoidRandom-v2", frame_skip=4)
    assert env.unwrapped.dt == pytest.approx(0.04)
    record, _ = run_episode(env, make_policy("zero", env), seed=0)
    assert len(record.rewards) == 250 and record.truncated and record.horizon == 250
    assert record.time[-1] == pytest.approx(10.0)


@pytest.mark.parametrize("latency", [1, 3])
def test_latency_applies_each_action_that_many_periods_late(latency):
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.5, 0.5, (30, 7)).astype(np.float32)
    late = _rollout(PA10AvoidEnv("random", reward="v2", action_latency=latency), actions)
    delayed = np.concatenate([np.zeros((latency, 7), np.float32), actions[:-latency]])
    prompt = _rollout(PA10AvoidEnv("random", reward="v2"), delayed)
    for (obs_a, r_a, info_a), (obs_b, r_b, info_b) in zip(late, prompt, strict=True):
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(info_a["q"], info_b["q"])
        assert r_a == r_b
    # A reset empties the queue: the first steps after it apply zeros.
    env = PA10AvoidEnv("random", reward="v2", action_latency=latency)
    env.reset(seed=0)
    env.step(np.ones(7, np.float32))
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones(7, np.float32))
    np.testing.assert_array_equal(info["q"], env.scenario.initial_configuration)


# ----------------------------------------------------------------------------------------------
# Handicaps
# ----------------------------------------------------------------------------------------------
def test_model_error_simulates_another_arm_and_observes_with_the_nominal_one():
    env = PA10AvoidEnv("random", reward="v2", model_error=0.01, model_error_seed=4)
    true_arm = env.core.simulated_robot
    assert true_arm is not env.robot and env.robot is PA10_7C
    assert np.all(true_arm.dh_d[PA10_7C.dh_d == 0] == 0) and np.any(true_arm.dh_d != PA10_7C.dh_d)
    obs, info = env.reset(seed=0)
    for _ in range(20):
        obs, _, _, _, info = env.step(np.full(7, 0.3, np.float32))
        fields = env.layout.decode(obs)
        np.testing.assert_allclose(fields.q, info["q"], atol=1e-6)  # encoders: the true joint readings
        np.testing.assert_allclose(fields.ee_position, PA10_7C.end_effector_position(info["q"]), atol=1e-6)
        np.testing.assert_allclose(info["ee_position"], true_arm.end_effector_position(info["q"]), atol=1e-12)
        assert np.linalg.norm(fields.ee_position - info["ee_position"]) > 1e-3
    # The same robot at every reset and for the same seed; another seed, another robot.
    again = PA10AvoidEnv("random", reward="v2", model_error=0.01, model_error_seed=4).core.simulated_robot
    other = PA10AvoidEnv("random", reward="v2", model_error=0.01, model_error_seed=5).core.simulated_robot
    np.testing.assert_array_equal(again.dh_d, true_arm.dh_d)
    np.testing.assert_array_equal(again.joint_offsets, true_arm.joint_offsets)
    assert not np.array_equal(other.joint_offsets, true_arm.joint_offsets)


def test_sensor_noise_blurs_the_observation_not_the_arm():
    sigma = 0.01
    noisy = PA10AvoidEnv("random", reward="v2", sensor_noise=sigma)
    clean = PA10AvoidEnv("random", reward="v2")
    rng = np.random.default_rng(3)
    actions = rng.uniform(-0.3, 0.3, (200, 7)).astype(np.float32)
    a, b = _rollout(noisy, actions), _rollout(clean, actions)
    q_error, obstacle_error = [], []
    for (obs_a, r_a, info_a), (obs_b, r_b, info_b) in zip(a, b, strict=True):
        np.testing.assert_array_equal(info_a["q"], info_b["q"])  # the dynamics are untouched
        assert r_a == r_b
        fa, fb = noisy.layout.decode(obs_a), clean.layout.decode(obs_b)
        q_error.append(fa.q - fb.q)
        mask = fb.obstacle_mask > 0.5
        obstacle_error.append((fa.obstacle_position - fb.obstacle_position)[mask])
        assert np.all(fa.obstacle_position[~mask] == 0.0)
    assert np.std(np.concatenate(q_error)) == pytest.approx(sigma, rel=0.1)
    assert np.std(np.concatenate(obstacle_error)) == pytest.approx(sigma, rel=0.1)


def test_hidden_obstacle_velocity_zeroes_it_in_the_observation_only():
    hidden = PA10AvoidEnv("moving", reward="v2", observe_obstacle_velocity=False)
    shown = PA10AvoidEnv("moving", reward="v2")
    actions = np.zeros((50, 7), np.float32)
    for (obs_a, _, info_a), (obs_b, _, info_b) in zip(_rollout(hidden, actions), _rollout(shown, actions), strict=True):
        fa, fb = hidden.layout.decode(obs_a), shown.layout.decode(obs_b)
        assert np.all(fa.obstacle_velocity == 0.0) and np.any(fb.obstacle_velocity != 0.0)
        np.testing.assert_array_equal(fa.obstacle_position, fb.obstacle_position)
        np.testing.assert_array_equal(info_a["clearance"], info_b["clearance"])


def test_obstacle_speed_scale_speeds_up_the_moving_obstacles():
    base = PA10AvoidEnv("moving", reward="v2")
    fast = PA10AvoidEnv("moving", reward="v2", obstacle_speed_scale=3.0)
    speeds = []
    for env in (base, fast):
        top = []
        for seed in range(10):
            env.reset(seed=seed)
            top.append(float(np.max(env.scenario.obstacles.speed_bound())))
        speeds.append(max(top))
    assert fast.task.max_speed == pytest.approx(0.6)
    assert speeds[0] <= 0.2 + 1e-9 < speeds[1] <= 0.6 + 1e-9
    with pytest.raises(ConfigurationError, match="obstacle_speed_scale scales moving obstacles"):
        PA10AvoidEnv("random", reward="v2", obstacle_speed_scale=2.0)
    with pytest.raises(ConfigurationError, match=r"obstacle_speed_scale must lie in \[0.001, 10\]"):
        PA10AvoidEnv("moving", reward="v2", obstacle_speed_scale=20.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"model_error": -0.1}, r"model_error must lie in \[0, 0.1\]"),
        ({"model_error": float("nan")}, "model_error must be finite"),
        ({"model_error_seed": -1}, "model_error_seed must be an integer >= 0"),
        ({"sensor_noise": 1.0}, r"sensor_noise must lie in \[0, 0.1\]"),
        ({"action_latency": 1.5}, "action_latency must be an integer"),
        ({"action_latency": 1000}, r"action_latency must be an integer in \[0, 100\]"),
        ({"frame_skip": 0}, r"frame_skip must be an integer in \[1, 100\]"),
        ({"observe_obstacle_velocity": "no"}, "observe_obstacle_velocity must be a bool"),
        ({"obstacle_speed_scale": "fast"}, "obstacle_speed_scale must be a real number"),
        ({"truncate_at_horizon": 1}, "truncate_at_horizon must be a bool"),
    ],
)
def test_each_new_argument_is_validated_with_one_clear_error(kwargs, message):
    with pytest.raises(ConfigurationError, match=message):
        gym.make("PA10AvoidMoving-v2", **kwargs)


HANDICAPS = [
    {"model_error": 0.01},
    {"sensor_noise": 0.005},
    {"action_latency": 2},
    {"observe_obstacle_velocity": False},
    {"obstacle_speed_scale": 2.0},
    {"frame_skip": 2},
    {"action_mode": "ee_velocity"},
]


@pytest.mark.parametrize("kwargs", HANDICAPS, ids=lambda k: next(iter(k)))
def test_every_handicap_passes_the_env_checker_and_the_vector_env_equals_single_envs(kwargs):
    env = gym.make("PA10AvoidMoving-v2", **kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    vec = gym.make_vec("PA10AvoidMoving-v2", num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec("PA10AvoidMoving-v2", num_envs=3, vectorization_mode="sync", **kwargs)
    obs_v, _ = vec.reset(seed=11)
    obs_s, _ = sync.reset(seed=11)
    np.testing.assert_allclose(obs_v, obs_s, rtol=0, atol=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(60):
        action = rng.uniform(-0.5, 0.5, vec.action_space.shape).astype(np.float32)
        out_v, out_s = vec.step(action), sync.step(action)
        for a, b in zip(out_v[:4], out_s[:4], strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
        np.testing.assert_allclose(out_v[4]["q"], out_s[4]["q"], rtol=0, atol=1e-12)


def test_v2_ids_keep_the_seeds_to_scenarios_map_of_v1():
    for name in ("PA10AvoidRandom", "PA10AvoidMoving"):
        a, b = gym.make(f"{name}-v1"), gym.make(f"{name}-v2")
        for seed in (0, 9):
            a.reset(seed=seed)
            b.reset(seed=seed)
            sa, sb = a.unwrapped.scenario, b.unwrapped.scenario
            np.testing.assert_array_equal(sa.initial_configuration, sb.initial_configuration)
            for f in dataclasses.fields(sa.obstacles):
                np.testing.assert_array_equal(getattr(sa.obstacles, f.name), getattr(sb.obstacles, f.name))


def test_scenarios_sampled_ahead_are_the_scenarios_of_their_seeds():
    kwargs = {"sensor_noise": 0.01}
    ahead = gym.make_vec("PA10AvoidMoving-v2", num_envs=4, vectorization_mode="vector_entry_point", **kwargs)
    plain = gym.make_vec("PA10AvoidMoving-v2", num_envs=4, vectorization_mode="vector_entry_point", **kwargs)
    seeds = [[10, 11, 12, 13], [20, 21, 22, 23]]
    ahead.unwrapped.sample_ahead(seeds[0] + seeds[1])
    rng = np.random.default_rng(0)
    for round_seeds in seeds:
        obs_a, _ = ahead.reset(seed=round_seeds)
        obs_p, _ = plain.reset(seed=round_seeds)
        np.testing.assert_array_equal(obs_a, obs_p)
        for _ in range(20):
            action = rng.uniform(-0.5, 0.5, (4, 7)).astype(np.float32)
            np.testing.assert_array_equal(ahead.step(action)[0], plain.step(action)[0])
        # an unseeded reset continues each env's generator as a plain reset does
        mask = np.array([True, False, True, False])
        np.testing.assert_array_equal(
            ahead.reset(options={"reset_mask": mask})[0], plain.reset(options={"reset_mask": mask})[0]
        )
    assert ahead.unwrapped._ahead == {}
    with pytest.raises(ConfigurationError, match="seeds must be an integer"):
        ahead.unwrapped.sample_ahead([1.5])
