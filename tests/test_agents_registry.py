"""``agents.registry``: every policy name resolved in one place, below the command line."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401
from agents.config import TrainConfig
from agents.envs import base_policy_of
from agents.registry import CONTROLLER_NAMES, POLICY_NAMES, check_policy_name, make_named_policy
from baselines.classical import ZeroController
from baselines.policy import POLICY_NAMES as BASELINE_NAMES
from baselines.policy import ControllerPolicy
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import RandomPolicy


def test_names_are_the_controllers_of_baselines_and_random():
    assert CONTROLLER_NAMES == BASELINE_NAMES
    assert POLICY_NAMES == (*BASELINE_NAMES, "random")


@pytest.mark.parametrize("name", BASELINE_NAMES)
def test_every_controller_name_gives_that_controller_as_a_policy(name):
    env = gym.make("PA10Avoid-v1")
    policy = make_named_policy(name, env)
    assert isinstance(policy, ControllerPolicy)
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    expected = policy.last_result.joint_velocity / env.unwrapped.robot.velocity_limits
    np.testing.assert_allclose(action, expected, rtol=1e-6, atol=1e-9)


def test_zero_is_the_zero_controller_on_every_path():
    env = gym.make("PA10Avoid-v1")
    suite = make_named_policy("zero", env)
    base = base_policy_of(TrainConfig(mode="residual", base_policy="zero"), env)
    assert isinstance(suite.controller, ZeroController) and isinstance(base.controller, ZeroController)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(suite.predict(obs)[0], np.zeros(7))
    assert base_policy_of(TrainConfig(mode="scratch"), env) is None


def test_random_is_seeded_and_unknown_names_name_the_parameter():
    env = gym.make("PA10Avoid-v1")
    obs, _ = env.reset(seed=0)
    first, second = (make_named_policy("random", env, seed=3) for _ in range(2))
    assert isinstance(first, RandomPolicy)
    np.testing.assert_array_equal(first.predict(obs)[0], second.predict(obs)[0])
    assert check_policy_name("runs/a/model.zip") == "runs/a/model.zip"
    with pytest.raises(ConfigurationError, match=r"^suite policy must be one of \('dann', .*'random'\) or a saved"):
        make_named_policy("telepathy", env, parameter="suite policy")
    with pytest.raises(ConfigurationError, match=r"got 'model\.pt'$"):
        check_policy_name("model.pt")
