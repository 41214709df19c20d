"""Scoring: metrics of known rollouts, determinism of the suites."""

from __future__ import annotations

import csv
import json
from dataclasses import asdict, fields

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401
from agents.evaluation import SUITES, evaluate_policy, write_suite_result
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import METRICS, EpisodeMetrics, EpisodeRecord, episode_metrics, run_episode, summarize


def test_metrics_of_a_hand_made_record():
    n = 7
    actions = np.zeros((3, n))
    actions[1:, 0] = 1.0
    clearance = np.full((4, 4, 2), np.inf)
    clearance[:, 0, 0] = [0.3, 0.04, 0.02, 0.06]
    record = EpisodeRecord(
        time=np.array([0.0, 0.01, 0.02, 0.03]),
        q=np.zeros((4, n)),
        ee_position=np.zeros((4, 3)),
        target_position=np.zeros((4, 3)),
        tracking_error=np.array([0.0, 0.1, 0.2, 0.2]),
        clearance=clearance,
        actions=actions,
        rewards=np.array([-1.0, -2.0, -3.0]),
        reward_terms={},
        cost=np.array([0.0, 1.0, 1.0, 0.0]),
        collision=np.array([False, False, False, True]),
        joint_limit_hit=np.array([False, True, False, True]),
        action_clipped=np.array([0, 2, 1]),
        compute_time=np.array([1e-3, 2e-3, 3e-3]),
        terminated=True,
        truncated=False,
        dt=0.01,
    )
    m = episode_metrics(record)
    assert m.episode_return == -6.0 and m.length == 3
    assert m.max_tracking_error == pytest.approx(0.2)
    assert m.rms_tracking_error == pytest.approx(np.sqrt(0.03))
    assert m.min_clearance == pytest.approx(0.02)
    assert m.collision is True
    assert m.danger_time == pytest.approx(0.02)
    assert m.joint_limit_hits == 2 and m.actions_clipped == 3
    assert m.action_smoothness == pytest.approx(0.5)
    assert m.compute_time_per_step == pytest.approx(2e-3)
    beyond = episode_metrics(EpisodeRecord(**{**record.__dict__, "actions": 5.0 * actions}))
    assert beyond.action_smoothness == pytest.approx(0.5)  # of the applied action: the env clips 5 to 1
    other = episode_metrics(
        EpisodeRecord(**{**record.__dict__, "rewards": np.array([-10.0, 0.0, 0.0]), "clearance": clearance + 0.01})
    )
    summary = summarize([m, other])
    assert summary["episode_return"] == {"mean": -8.0, "std": 2.0, "worst": -10.0}
    assert summary["min_clearance"]["worst"] == pytest.approx(0.02)
    assert summary["max_tracking_error"]["worst"] == pytest.approx(0.2)


def test_the_metric_table_names_every_metric_and_decides_the_worst_episode():
    """One row per field of EpisodeMetrics, in field order; summarize's worst follows the better direction."""
    assert tuple(METRICS) == tuple(f.name for f in fields(EpisodeMetrics))
    assert all(name == metric.name for name, metric in METRICS.items())
    assert METRICS["rms_tracking_error"].label("mean") == "RMS tracking error [mm] (mean)"
    assert METRICS["episode_return"].label() == "return" and METRICS["danger_time"].label() == "danger time [s]"
    assert METRICS["min_clearance"].shown(0.0123) == pytest.approx(12.3)
    low, high = (EpisodeMetrics(**dict.fromkeys(METRICS, value)) for value in (0, 1))
    summary = summarize([low, high])
    for name, metric in METRICS.items():
        assert summary[name]["worst"] == (0.0 if metric.higher_is_better else 1.0), name


def test_metrics_of_the_arm_standing_still_on_the_paper_scenario():
    env = gym.make("PA10Avoid-v1")
    record, _ = run_episode(env, make_policy("zero", env), seed=0)
    m = episode_metrics(record)
    trajectory = env.unwrapped.scenario.trajectory
    start = env.unwrapped.robot.end_effector_position(env.unwrapped.scenario.initial_configuration)
    expected = np.linalg.norm(trajectory.position(record.time[1:]) - start, axis=-1)
    assert m.length == 1000 and not m.collision
    assert m.max_tracking_error == pytest.approx(np.max(expected), rel=1e-6)
    assert m.rms_tracking_error == pytest.approx(np.sqrt(np.mean(expected**2)), rel=1e-6)
    assert m.max_tracking_error > 0.3  # the circle's diameter is 0.4 m
    assert m.action_smoothness == 0.0 and m.joint_limit_hits == 0
    assert m.min_clearance == pytest.approx(np.min(record.clearance[0]))
    assert m.danger_time == pytest.approx(0.01 * np.sum(np.min(record.clearance[1:], axis=(1, 2)) < 0.05))


def test_evaluate_is_deterministic_for_a_fixed_seed(tmp_path):
    first = evaluate_policy("random", "random", 2, seed=41)
    second = evaluate_policy("random", "random", 2, seed=41)
    shifted = evaluate_policy("random", "random", 2, seed=42)

    def scores(result):
        return [{k: v for k, v in asdict(m).items() if k != "compute_time_per_step"} for m in result.episodes]

    assert scores(first) == scores(second)
    assert first.seeds == (41, 42) and shifted.seeds == (42, 43)
    assert scores(first)[1] != scores(shifted)[1]  # random policy draws depend on its own stream
    assert scores(first) != scores(shifted)
    episodes_path, summary_path = write_suite_result(first, tmp_path)
    with episodes_path.open() as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["seed"]) for r in rows] == [41, 42] and set(METRICS) <= set(rows[0])
    summary = json.loads(summary_path.read_text())
    assert summary["env_id"] == SUITES["random"].env_id and summary["episodes"] == 2
    assert summary["summary"]["collision_rate"]["mean"] in (0.0, 0.5, 1.0)


def test_same_seed_same_scenario_for_every_policy():
    from pa10_gym.scoring import RandomPolicy

    env = SUITES["moving"].make()
    still, _ = run_episode(env, make_policy("zero", env), seed=5, max_steps=50)
    moving, _ = run_episode(env, RandomPolicy(seed=3), seed=5, max_steps=50)
    other, _ = run_episode(env, make_policy("zero", env), seed=6, max_steps=50)
    np.testing.assert_array_equal(still.q[0], moving.q[0])
    np.testing.assert_array_equal(still.target_position, moving.target_position)
    assert not np.array_equal(still.q[1:], moving.q[1:])
    assert not np.array_equal(still.target_position, other.target_position)


def test_bad_suite_is_a_clear_error():
    with pytest.raises(ConfigurationError, match="suite must be one of"):
        evaluate_policy("zero", "lunar", 1)
    with pytest.raises(ConfigurationError, match="episodes must be an integer >= 1"):
        evaluate_policy("zero", "paper", 0)
