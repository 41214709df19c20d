"""Bad input to the single and vector envs and to the training configuration, beyond ``tests/test_env.py``.

Every rejection must name the parameter, the expected and the given value, and leave the env
usable: a valid reset and step afterwards work.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the env ids)
from agents.config import TrainConfig
from agents.models.normalizer import ObservationNormalizer
from pa10_gym.env import PA10AvoidEnv
from pa10_gym.errors import ConfigurationError, NonFiniteError, ShapeError
from pa10_gym.vector_env import PA10AvoidVectorEnv

BAD_ACTIONS = [
    (np.zeros(7, bool), r"action must be a floating-point array of shape \(7,\), got dtype bool"),
    (np.zeros(7, complex), r"action must be a floating-point array of shape \(7,\), got dtype complex128"),
    (np.array(["0"] * 7), r"action must be a floating-point array of shape \(7,\), got dtype <U1"),
    (None, r"action must be a floating-point array of shape \(7,\), got dtype object"),
    (0.0, r"action must have shape \(7,\), got \(\)"),
    (np.full(7, -np.inf, np.float32), r"action must be finite, got \[-inf"),
]


@pytest.mark.parametrize(("action", "message"), BAD_ACTIONS)
def test_single_env_rejects_bad_actions_and_keeps_stepping(action, message):
    env = PA10AvoidEnv()
    env.reset(seed=0)
    before = env._q.copy()
    with pytest.raises(ValueError, match=message):
        env.step(action)
    np.testing.assert_array_equal(env._q, before)  # a rejected action does not move the arm
    _obs, reward, *_ = env.step(np.zeros(7, np.float32))
    assert np.isfinite(reward)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros((2, 7), int), r"action must be a floating-point array of shape \(2, 7\), got dtype int64"),
        (np.zeros((2, 7), bool), r"action must be a floating-point array of shape \(2, 7\), got dtype bool"),
        (np.full((2, 7), np.inf), r"action must be finite, got \[\[inf"),
        (np.zeros((3, 7)), r"action must have shape \(2, 7\), got \(3, 7\)"),
        (np.zeros((2, 6)), r"action must have shape \(2, 7\), got \(2, 6\)"),
    ],
)
def test_vector_env_rejects_bad_actions_and_keeps_stepping(action, message):
    vec = PA10AvoidVectorEnv(2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        vec.step(action)
    obs, rewards, *_ = vec.step(np.zeros((2, 7), np.float32))
    assert obs.shape[0] == 2 and np.isfinite(rewards).all()


def test_plain_float_sequences_and_low_precision_floats_act_as_the_float32_action():
    action = [0.25, -0.5, 0.0, 0.125, 1.0, -1.0, 0.75]  # exact in float16
    results = []
    for given in (action, np.array(action, np.float16), np.array(action, np.float32)):
        env = PA10AvoidEnv()
        env.reset(seed=0)
        results.append(env.step(given)[:2])
    for obs, reward in results[:2]:
        np.testing.assert_array_equal(obs, results[2][0])
        assert reward == results[2][1]
    still = PA10AvoidEnv()
    still.reset(seed=0)
    assert not np.array_equal(still.step(np.zeros(7, np.float32))[0], results[2][0])  # the action was applied
    stepped = []
    for given in ([action] * 2, np.array([action] * 2, np.float32)):
        vec = PA10AvoidVectorEnv(2)
        vec.reset(seed=0)
        stepped.append(vec.step(given)[:2])
    np.testing.assert_array_equal(stepped[0][0], stepped[1][0])
    np.testing.assert_array_equal(stepped[0][1], stepped[1][1])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": float("nan")}, "dt must be finite, got nan"),
        ({"dt": float("inf")}, "dt must be finite, got inf"),
        ({"danger_distance": 0.0}, "danger_distance must be > 0, got 0.0"),
        ({"danger_distance": "0.05"}, "danger_distance must be a real number, got str '0.05'"),
        ({"clearance_weight": -1.0}, "clearance_weight must be >= 0, got -1.0"),
        ({"action_weight": -0.1}, "action_weight must be >= 0, got -0.1"),
        ({"collision_penalty": -5.0}, "collision_penalty must be >= 0, got -5.0"),
        ({"max_obstacles": 2.5}, "max_obstacles must be an integer, got float 2.5"),
        ({"terminate_on_collision": 1}, "terminate_on_collision must be a bool, got 1"),
        ({"task": "Paper"}, r"task must be one of \('paper', 'random', 'moving'\) or a Task, got 'Paper'"),
        ({"task": 3}, "task must be one of .* or a Task, got int"),
        ({"robot": "pa10"}, "robot must be a RobotModel, got str"),
        ({"render_width": 8}, r"render_width must be an integer in \[16, 4096\], got 8"),
    ],
)
@pytest.mark.parametrize("kind", ["single", "vector"])
def test_invalid_constructor_arguments_name_the_parameter_and_value(kind, kwargs, message):
    with pytest.raises(ConfigurationError, match=message):
        PA10AvoidEnv(**kwargs) if kind == "single" else PA10AvoidVectorEnv(2, **kwargs)


INVALID_OPTIONS = [
    ({"initial_configuration": np.full(7, np.nan)}, NonFiniteError, "initial_configuration must be finite"),
    ({"initial_configuration": "zeros"}, ShapeError, r"options\['initial_configuration'\] must be an array of shape"),
    ({"obstacles": [["a", "b", "c"]]}, ShapeError, r"options\['obstacles'\] must be an ObstacleSet .* got \[\['a'"),
    ({"obstacles": np.array([[0.3, 0.3, np.nan]])}, NonFiniteError, "centers must be finite, got 1 non-finite"),
    ({"obstacles": np.array([[0.3, 0.3, np.inf, 0.1]])}, NonFiniteError, "centers must be finite"),
    ({"obstacles": np.array([[0.3, 0.3, 0.3, -0.1]])}, ConfigurationError, r"radii must be >= 0 m, got \[-0.1\]"),
    ({"obstacles": np.array([0.3, 0.3, 0.3])}, ShapeError, r"got shape \(3,\)"),
    ({"trajectory": None}, ConfigurationError, "trajectory must be a single Trajectory, got None"),
    ([("trajectory", 1)], ConfigurationError, "options must be a dict with keys from .* got list"),
]


@pytest.mark.parametrize(("options", "error", "message"), INVALID_OPTIONS)
def test_invalid_reset_options_leave_a_running_single_env_usable(options, error, message):
    env = PA10AvoidEnv("random")
    env.reset(seed=0)
    env.step(np.zeros(7, np.float32))
    with pytest.raises(error, match=message):
        env.reset(seed=1, options=options)
    obs, _ = env.reset(seed=2)
    fresh, _ = PA10AvoidEnv("random").reset(seed=2)
    np.testing.assert_array_equal(obs, fresh)  # the failed reset left nothing behind
    env.step(np.zeros(7, np.float32))


@pytest.mark.parametrize(("options", "error", "message"), INVALID_OPTIONS[:6])
def test_invalid_reset_options_are_rejected_by_the_vector_env(options, error, message):
    vec = PA10AvoidVectorEnv(2)
    with pytest.raises(error, match=message):
        vec.reset(seed=0, options=options)
    vec.reset(seed=0)
    vec.step(np.zeros((2, 7), np.float32))


def test_render_before_reset_and_bad_seeds_are_rejected():
    with pytest.raises(gym.error.ResetNeeded, match="render\\(\\) called before reset\\(\\)"):
        PA10AvoidEnv(render_mode="rgb_array").render()
    with pytest.raises(gym.error.ResetNeeded, match="render\\(\\) called before reset\\(\\)"):
        PA10AvoidVectorEnv(2, render_mode="rgb_array").render()
    with pytest.raises(ConfigurationError, match="seed must be None, an int or a list of 2 seeds, got 3 seeds"):
        PA10AvoidVectorEnv(2).reset(seed=[1, 2, 3])
    env = PA10AvoidEnv()
    with pytest.raises(gym.error.Error, match="Seed must be greater or equal to zero, actual value: -1"):
        env.reset(seed=-1)
    env.reset(seed=0)
    env.step(np.zeros(7, np.float32))


# --- training configuration files ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"net_arch": 64}, "net_arch must be a non-empty sequence of positive integers, got 64"),
        ({"net_arch": "64"}, "net_arch must be a non-empty sequence of positive integers, got '64'"),
        ({"net_arch": [64, 0]}, "net_arch must be a non-empty sequence of positive integers"),
        ({"hyperparameters": {"learning_rate": "fast"}}, r"hyperparameters\['learning_rate'\] must be a finite number"),
        ({"hyperparameters": {"learning_rate": float("nan")}}, r"hyperparameters\['learning_rate'\] .* got nan"),
        ({"hyperparameters": {"n_steps": -4}}, r"hyperparameters\['n_steps'\] must be an integer >= 1, got -4"),
        ({"hyperparameters": {"n_steps": 64.0}}, r"hyperparameters\['n_steps'\] must be an integer >= 1, got 64.0"),
        ({"hyperparameters": {"gamma": 1.5}}, r"hyperparameters\['gamma'\] must be a finite number > 0 and <= 1"),
        ({"hyperparameters": {"ent_coef": -0.1}}, r"hyperparameters\['ent_coef'\] must be a finite number >= 0"),
        ({"hyperparameters": {"batch_size": True}}, r"hyperparameters\['batch_size'\] must be an integer >= 1"),
        ({"total_steps": "100"}, "total_steps must be an integer >= 1, got '100'"),
        ({"residual_scale": "0.2"}, r"residual_scale must be a number in \[1e-06, 1.0\], got '0.2'"),
        ({"seed": None}, "seed must be an integer >= 0, got None"),
        ({"normalize_observation": "yes"}, "normalize_observation must be a bool, got 'yes'"),
    ],
)
def test_configuration_values_of_the_wrong_type_or_range_are_rejected(data, message):
    with pytest.raises(ConfigurationError, match=message):
        TrainConfig.from_dict(data)


def test_valid_hyperparameters_are_accepted():
    config = TrainConfig.from_dict({"hyperparameters": {"n_steps": 64, "learning_rate": 1, "ent_coef": 0.0}})
    assert config.algorithm_kwargs()["n_steps"] == 64
    sac = TrainConfig(algo="sac", hyperparameters={"learning_starts": 0, "tau": 1.0})
    assert sac.algorithm_kwargs()["learning_starts"] == 0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "must hold valid JSON"),
        ("[1, 2]", r"configuration must be a JSON object \(dict\), got list"),
        ("3", r"configuration must be a JSON object \(dict\), got int"),
        ("null", r"configuration must be a JSON object \(dict\), got NoneType"),
        (json.dumps({"algo": "ppo", "colour": "red"}), r"configuration keys .* got unknown \['colour'\]"),
    ],
)
def test_malformed_configuration_files_are_rejected_with_the_reason(tmp_path, text, message):
    path = tmp_path / "config.json"
    path.write_text(text)
    with pytest.raises(ConfigurationError, match=message):
        TrainConfig.load(path)


def test_saved_configuration_round_trips():
    config = TrainConfig(algo="td3", net_arch=(8, 4), hyperparameters={"policy_delay": 3})
    assert TrainConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config


def test_observation_statistics_with_pickled_arrays_are_refused(tmp_path):
    path = tmp_path / "model.obs_norm.npz"
    np.savez(path, mean=np.array([{"x": 1}], dtype=object), var=np.ones(1), count=1.0, clip=10.0, epsilon=1e-8)
    with pytest.raises(ValueError, match="allow_pickle=False"):
        ObservationNormalizer.load(path)
