"""``TrainConfig.env_options``: checked at construction, used by the training and the validation envs."""

from __future__ import annotations

import csv

import gymnasium as gym
import pytest

from agents.config import TrainConfig
from agents.envs.tasks import MixedTask
from agents.envs.training_env import training_env_kwargs
from agents.models.policy import load_policy
from agents.training.curves import evaluate_agent
from agents.training.loop import train
from pa10_gym.errors import ConfigurationError


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ([("clearance_weight", 0.0)], "env_options must be a dict"),
        ({"clearance_weight": [0.0]}, "JSON scalars"),
        ({"task": "paper"}, "JSON scalars"),
        ({"no_such_option": 1}, "keyword arguments of PA10AvoidRandom-v2"),
        ({"max_obstacles": 2}, "keep PA10AvoidRandom-v2's observation and action spaces"),
    ],
)
def test_bad_env_options_are_refused(options, match):
    with pytest.raises(ConfigurationError, match=match):
        TrainConfig(env_id="PA10AvoidRandom-v2", env_options=options, out="unused")


def test_the_training_envs_take_the_env_options_and_the_task():
    config = TrainConfig(env_id="PA10AvoidRandom-v2", env_options={"clearance_weight": 0.0}, training_task="mixed")
    kwargs = training_env_kwargs(config)
    assert kwargs["clearance_weight"] == 0.0 and isinstance(kwargs["task"], MixedTask)
    vec = gym.make_vec("PA10AvoidRandom-v2", num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    assert vec.unwrapped.simulation.reward.clearance_weight == 0.0
    vec.close()


def test_ppo_lagrangian_trains_without_the_clearance_shaping_by_default():
    config = TrainConfig.for_agent("ppo-lagrangian", env_id="PA10AvoidRandom-v2", out="unused")
    assert config.env_options == {"clearance_weight": 0.0}
    assert TrainConfig.for_agent("ppo-lagrangian", env_options={"action_latency": 2}, out="unused").env_options == {
        "clearance_weight": 0.0,
        "action_latency": 2,
    }


def test_the_validation_runs_on_the_training_distribution(tmp_path):
    seeds_per_eval = 2
    config = TrainConfig.for_agent(
        "ppo",
        env_id="PA10AvoidRandom-v2",
        env_options={"clearance_weight": 0.0},
        total_steps=64,
        n_envs=2,
        net_arch=(16,),
        hyperparameters={"n_steps": 32, "batch_size": 32},
        eval_every=0,
        eval_episodes=seeds_per_eval,
        progress_bar=False,
        out=str(tmp_path / "run"),
    )
    train(config)
    with open(tmp_path / "run" / "evaluations.csv") as handle:
        (row,) = list(csv.DictReader(handle))
    env = gym.make("PA10AvoidRandom-v2")
    policy = load_policy(tmp_path / "run" / "model.zip", env)
    env.close()
    seeds = config.validation_seeds()
    shaped_off = evaluate_agent(policy, config.env_id, seeds, clearance_weight=0.0)["return_mean"]
    plain = evaluate_agent(policy, config.env_id, seeds)["return_mean"]
    assert float(row["return_mean"]) == pytest.approx(shaped_off, rel=1e-9)
    assert shaped_off != pytest.approx(plain, rel=1e-6)
