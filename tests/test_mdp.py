"""The v1 MDP: no gain from ending early, safe starts, the scene box, flat info and full-horizon scores."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from crash_policy import CrashPolicy

import pa10_gym
from baselines.policy import make_policy
from pa10_gym.env import DEFAULT_REWARD, PA10AvoidEnv
from pa10_gym.errors import ConfigurationError
from pa10_gym.geometry import proximity
from pa10_gym.obstacles import ObstacleSet
from pa10_gym.reward import REWARD_TERMS, Reward
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION
from pa10_gym.scene import DEFAULT_SCENE
from pa10_gym.scoring import (
    SUCCESS_RMS_ERROR,
    EpisodeRecord,
    episode_metrics,
    run_episode,
    run_vector_episodes,
)
from pa10_gym.simulation import INFO_KEYS
from pa10_gym.state import DANGER_DISTANCE
from pa10_gym.tasks import RandomTask, make_task
from pa10_gym.trajectories import line
from pa10_gym.vector_env import PA10AvoidVectorEnv


def _first_episodes(env_id: str, policy_of, seeds: list[int]) -> list[EpisodeRecord]:
    vec = gym.make_vec(env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point")
    records = run_vector_episodes(vec, policy_of(vec), seeds)
    vec.close()
    return records


@pytest.fixture(scope="module")
def random_suite_runs() -> dict[str, list[EpisodeRecord]]:
    seeds = list(range(20))
    return {
        "crash": _first_episodes("PA10AvoidRandom-v1", CrashPolicy, seeds),
        "zero": _first_episodes("PA10AvoidRandom-v1", lambda env: make_policy("zero", env), seeds),
        "dann": _first_episodes("PA10AvoidRandom-v1", lambda env: make_policy("dann", env), seeds),
    }


def test_driving_a_link_into_its_obstacle_scores_below_standing_still_and_the_dann(random_suite_runs):
    crash, zero, dann = (random_suite_runs[k] for k in ("crash", "zero", "dann"))
    for c, z, d in zip(crash, zero, dann, strict=True):
        assert np.any(c.collision) and c.terminated  # the adversary does crash, early
        assert len(c.rewards) < 1000
        assert np.sum(c.rewards) < np.sum(z.rewards)
        assert np.sum(c.rewards) < np.sum(d.rewards)


def test_the_crash_scores_below_standing_still_on_every_metric_an_early_end_could_flatter(random_suite_runs):
    for c, z in zip(random_suite_runs["crash"], random_suite_runs["zero"], strict=True):
        mc, mz = episode_metrics(c), episode_metrics(z)
        assert mc.rms_tracking_error > mz.rms_tracking_error
        assert mc.danger_time > mz.danger_time
        assert mc.collision_time < mz.collision_time == 10.0
        assert not mc.success


def test_colliding_is_worth_less_than_any_collision_free_continuation():
    """The bound behind the design, on the reward's own terms: every step without collision is
    in [r_min, r_max], and a terminal collision with F steps forfeited is F r_min - penalty."""
    rng = np.random.default_rng(0)
    reward = Reward(clearance_weight=3.0, joint_limit_weight=0.5, collision_penalty=2.0)
    n = 5000
    args = (
        rng.uniform(0, 2, n),  # tracking error [m]
        rng.uniform(-0.05, 0.2, n),  # smallest clearance [m]
        rng.uniform(-1, 1, (n, 7)),
        rng.uniform(-1, 1, (n, 7)),
        rng.random(n) < 0.3,
    )
    ordinary = sum(reward.terms(*args, np.zeros(n, bool), np.zeros(n)).values())
    assert np.all(ordinary >= reward.min_step_reward - 1e-12) and np.all(ordinary <= reward.max_step_reward + 1e-12)
    assert ordinary.min() < 0.8 * reward.min_step_reward  # the bound is nearly reached
    forfeited = rng.integers(1, 1000, n).astype(float)
    terms = reward.terms(*args, np.ones(n, bool), forfeited)
    crash = sum(terms.values())
    np.testing.assert_allclose(crash, forfeited * reward.min_step_reward - reward.collision_penalty, rtol=1e-12)
    # Any collision-free continuation over the same F steps earns at least F r_min > crash.
    assert np.all(forfeited * reward.min_step_reward > crash)
    assert all(np.all(terms[k] == 0.0) for k in REWARD_TERMS if k != "collision")


@pytest.mark.parametrize(("steps", "forfeited"), [(1, 1000), (600, 401), (1000, 1), (1200, 1)])
def test_a_collision_forfeits_the_rest_of_the_horizon_and_never_less_than_its_own_step(steps, forfeited):
    env = PA10AvoidEnv("paper")
    kin = PA10_7C.forward(PAPER_INITIAL_CONFIGURATION)
    env.reset(seed=0, options={"obstacles": (0.5 * (kin.origins[2] + kin.origins[3]))[None]})
    q = PAPER_INITIAL_CONFIGURATION.copy()
    tr = env.simulation.step(q, np.zeros(7), np.zeros(7), np.float64(steps), env._trajectory, env._obstacles)
    r = DEFAULT_REWARD
    assert tr.terminated and tr.measurement.collision
    assert tr.reward == pytest.approx(forfeited * r.min_step_reward - r.collision_penalty, abs=1e-9)


@pytest.mark.parametrize("name", ["random", "moving"])
def test_every_scenario_starts_with_every_link_outside_the_danger_zone(name):
    vec = PA10AvoidVectorEnv(1000, name)
    _, info = vec.reset(seed=0)
    assert np.min(info["clearance"]) >= DANGER_DISTANCE  # every link, every obstacle surface, 1000 seeds
    assert not np.any(info["cost"])


def test_moving_obstacles_come_into_the_arms_way():
    """Each moving obstacle starts clear of the arm, comes within the placement band of a link of
    the nominal motion, and it is its own motion that brings it there: held at its starting
    centre, nearly every obstacle would stay farther from the arm."""
    from pa10_gym.motion import nominal_motion

    task = make_task("moving")
    closer, total = 0, 0
    for seed in range(15):
        sc = task.sample(np.random.default_rng(seed))
        times, path, path_velocity = sc.trajectory.samples(50)
        q = nominal_motion(PA10_7C, sc.initial_configuration, times, path, path_velocity)
        segments = PA10_7C.link_segments(PA10_7C.forward(q))
        centers, _ = sc.obstacles.state(times)
        moving = proximity(*segments, PA10_7C.link_radii, centers, sc.obstacles.radii).clearance
        held = proximity(*segments, PA10_7C.link_radii, np.broadcast_to(sc.obstacles.centers, centers.shape),
                         sc.obstacles.radii).clearance  # fmt: skip
        assert np.all(moving[0] >= task.initial_clearance - 1e-12)
        assert np.all(moving.min(axis=(0, 1)) <= task.placement_band[1] + 1e-9)
        closer += int(np.sum(held.min(axis=(0, 1)) > moving.min(axis=(0, 1))))
        total += sc.obstacles.count
    assert closer >= 0.9 * total


def test_batched_sampling_gives_each_generator_its_own_scenario():
    for task in (RandomTask(), RandomTask(moving=True)):
        batch = task.sample_batch([np.random.default_rng(s) for s in range(30)])
        for s in (0, 7, 29):
            single = task.sample(np.random.default_rng(s))
            other = batch[s]
            np.testing.assert_array_equal(single.initial_configuration, other.initial_configuration)
            for name in ("start", "linear", "cos_coeffs", "sin_coeffs"):
                np.testing.assert_array_equal(getattr(single.trajectory, name), getattr(other.trajectory, name))
            for f in dataclasses.fields(ObstacleSet):
                np.testing.assert_array_equal(getattr(single.obstacles, f.name), getattr(other.obstacles, f.name))
        assert len({float(b.initial_configuration[0]) for b in batch}) == 30


def test_a_task_that_cannot_place_its_obstacles_says_so():
    task = RandomTask(initial_clearance=5.0, max_tries=3)
    with pytest.raises(ConfigurationError, match="found no scenario in max_tries=3"):
        task.sample(np.random.default_rng(0))


# ---- scene box --------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", pa10_gym.ENV_IDS)
def test_observation_bounds_are_finite_and_hold_past_the_task_end(env_id):
    env = gym.make(env_id, max_episode_steps=1300, terminate_on_collision=False)
    space = env.observation_space
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(0)
    for i in range(1300):
        obs, *_ = env.step(rng.uniform(-1, 1, 7).astype(np.float32))
        assert space.contains(obs), f"step {i}"
    fields = env.unwrapped.layout.decode(obs)
    assert fields.phase == 1.0
    np.testing.assert_array_equal(fields.obstacle_velocity, 0.0)  # obstacles rest after T
    sc = env.unwrapped.scenario
    k = sc.obstacles.count
    np.testing.assert_allclose(fields.obstacle_position[:k], sc.obstacles.state(10.0)[0], atol=1e-6)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (
            {"obstacles": np.array([[1e200, 0.0, 0.5]])},
            r"options\['obstacles'\] \(entry 0\) must stay inside the scene box over the task, x in \[-2.0, 2.0\] m, "
            r"got x = 1e\+200 m",
        ),
        (
            {"obstacles": ObstacleSet([[0.5, 0.0, 0.5]], velocities=[[0.0, 0.0, 0.3]])},
            r"options\['obstacles'\] \(entry 0\) must stay inside the scene box over the task, z in \[-2.0, 2.0\] m, "
            r"got z = 3.5 m",
        ),
        (
            {"obstacles": ObstacleSet([[0.5, 0.0, 0.5]], velocities=[[0.0, 0.0, 3.0]])},
            r"z = 30.5 m",
        ),
        (
            {"obstacles": np.array([[0.5, 0.0, 0.5, 0.7]])},
            r"options\['obstacles'\] radius must be at most the scene box's 0.5 m, got 0.7 m",
        ),
        (
            {"trajectory": line(np.array([0.5, 0.0, 0.5]), np.array([2.5, 0.0, 0.5]))},
            r"options\['trajectory'\] must stay inside the scene box over the task, x in \[-2.0, 2.0\] m, "
            r"got x = 2.5 m",
        ),
        (
            {"trajectory": line(np.array([0.5, 0.0, 0.5]), np.array([1.5, 0.0, 0.5]), duration=0.5)},
            r"options\['trajectory'\] speed must be at most the scene box's 2.0 m/s, got 3.14159 m/s",
        ),
    ],
)
def test_reset_options_outside_the_scene_box_are_refused_naming_option_bound_and_value(options, message):
    env = gym.make("PA10Avoid-v1")
    with pytest.raises(ConfigurationError, match=message):
        env.reset(seed=0, options=options)
    vec = PA10AvoidVectorEnv(2)
    with pytest.raises(ConfigurationError, match=message):
        vec.reset(seed=0, options=options)


def test_scene_box_must_hold_the_arm_and_is_validated():
    from pa10_gym.scene import SceneBox

    with pytest.raises(ConfigurationError, match=r"scene must contain the arm's reach, a ball of 1\.317 m"):
        PA10AvoidEnv(scene=SceneBox(low=(-1.0, -1.0, -1.0), high=(1.0, 1.0, 1.0)))
    with pytest.raises(ConfigurationError, match="low < 0 < high"):
        SceneBox(low=(0.1, -1.0, -1.0))
    assert DEFAULT_SCENE.diagonal == pytest.approx(4.0 * np.sqrt(3.0))


# ---- flat info --------------------------------------------------------------------------------
def test_single_and_vector_infos_are_flat_with_one_float_per_reward_term():
    env = gym.make("PA10AvoidMoving-v1")
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.full(7, 0.1, np.float32))
    assert tuple(info) == INFO_KEYS
    assert [k for k in INFO_KEYS if k.startswith("reward_")] == [f"reward_{n}" for n in REWARD_TERMS]
    assert reward == pytest.approx(sum(info[f"reward_{n}"] for n in REWARD_TERMS), abs=1e-12)
    vec = PA10AvoidVectorEnv(3, "moving")
    vec.reset(seed=0)
    _, rewards, _, _, infos = vec.step(np.full((3, 7), 0.1, np.float32))
    assert all(isinstance(v, np.ndarray) and v.shape[0] == 3 for v in infos.values())
    np.testing.assert_allclose(rewards, sum(infos[f"reward_{n}"] for n in REWARD_TERMS), atol=1e-12)


# ---- scoring ----------------------------------------------------------------------------------
def _record(steps: int, horizon: int, collide_at: int | None, error: float = 0.001, cost_steps: int = 0):
    n = 7
    t = 0.01 * np.arange(steps + 1)
    collision = np.zeros(steps + 1, bool)
    if collide_at is not None:
        collision[collide_at] = True
    cost = np.zeros(steps + 1)
    cost[1 : 1 + cost_steps] = 1.0
    return EpisodeRecord(
        time=t,
        q=np.zeros((steps + 1, n)),
        ee_position=np.zeros((steps + 1, 3)),
        target_position=np.zeros((steps + 1, 3)),
        tracking_error=np.full(steps + 1, error),
        clearance=np.full((steps + 1, 4, 1), 0.1),
        actions=np.zeros((steps, n)),
        rewards=np.ones(steps),
        reward_terms={},
        cost=cost,
        collision=collision,
        joint_limit_hit=np.zeros(steps + 1, bool),
        action_clipped=np.zeros(steps, int),
        compute_time=np.zeros(steps),
        terminated=collide_at is not None,
        truncated=collide_at is None,
        dt=0.01,
        horizon=horizon,
        worst_tracking_error=5.0,
    )


def test_metrics_count_the_steps_a_collision_forfeits_as_in_danger_at_the_worst_error():
    m = episode_metrics(_record(steps=30, horizon=100, collide_at=30, error=0.002, cost_steps=10))
    assert m.length == 30
    assert m.rms_tracking_error == pytest.approx(np.sqrt((30 * 0.002**2 + 70 * 5.0**2) / 100))
    assert m.max_tracking_error == 5.0
    assert m.danger_time == pytest.approx(0.01 * (10 + 70))
    assert m.collision and m.collision_time == pytest.approx(0.30) and not m.success
    full = episode_metrics(_record(steps=100, horizon=100, collide_at=None, error=0.002, cost_steps=10))
    assert full.rms_tracking_error == pytest.approx(0.002) and full.danger_time == pytest.approx(0.1)
    assert full.collision_time == pytest.approx(1.0) and full.success


def test_an_earlier_collision_never_scores_better():
    previous = None
    for k in (90, 60, 30, 5):
        m = episode_metrics(_record(steps=k, horizon=100, collide_at=k, error=0.05, cost_steps=k // 2))
        if previous is not None:
            assert m.rms_tracking_error >= previous.rms_tracking_error
            assert m.danger_time >= previous.danger_time
            assert m.collision_time < previous.collision_time
        previous = m


def test_success_needs_no_collision_and_tracking_within_the_tolerance_whatever_the_danger_time():
    ok = _record(1000, 1000, None, error=0.999 * SUCCESS_RMS_ERROR, cost_steps=1000)
    assert episode_metrics(ok).success and episode_metrics(ok).danger_time == pytest.approx(10.0)
    assert not episode_metrics(_record(1000, 1000, None, error=1.01 * SUCCESS_RMS_ERROR)).success
    assert not episode_metrics(_record(1000, 1000, 1000, error=0.5 * SUCCESS_RMS_ERROR)).success


@pytest.mark.parametrize("env_id", ["PA10AvoidRandom-v1", "PA10AvoidMoving-v1"])
def test_vector_episodes_equal_single_env_episodes(env_id):
    seeds = [3, 4, 5]
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", max_episode_steps=120)
    batched = run_vector_episodes(vec, CrashPolicy(vec), seeds)
    for seed, rec in zip(seeds, batched, strict=True):
        env = gym.make(env_id, max_episode_steps=120)
        single, _ = run_episode(env, CrashPolicy(env), seed=seed)
        assert single.horizon == rec.horizon == 1000 and single.terminated == rec.terminated
        for name in ("time", "q", "tracking_error", "clearance", "actions", "rewards", "cost", "collision"):
            np.testing.assert_allclose(getattr(rec, name), getattr(single, name), rtol=0, atol=1e-12, err_msg=name)
        for name in REWARD_TERMS:
            np.testing.assert_allclose(rec.reward_terms[name], single.reward_terms[name], rtol=0, atol=1e-12)
        assert episode_metrics(rec).episode_return == pytest.approx(episode_metrics(single).episode_return, abs=1e-9)
