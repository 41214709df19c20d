"""``agents.registry``: every policy name resolved in one place, below the command line."""

from __future__ import annotations

import json
import re

import gymnasium as gym
import numpy as np
import pytest

import baselines.policy
import pa10_gym  # noqa: F401
from agents.agent_names import AGENT_NAMES
from agents.config import TrainConfig
from agents.envs.training_env import base_policy_of
from agents.registry import (
    CONTROLLER_NAMES,
    POLICY_NAMES,
    check_policy_name,
    load_controller_config,
    make_named_policy,
)
from baselines.annealing import AnnealingController
from baselines.classical import PseudoinverseController, ZeroController
from baselines.dual_network import DualNetworkController
from baselines.exact import EqualityController, QPController
from baselines.policy import DANN_FLOOR, ControllerPolicy
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import RandomPolicy

#: What each controller name builds: the class, the formulation's scheme and the network parameters it sets
#: (the table of :mod:`baselines.policy`).
EXPECTED_CONTROLLERS = {
    "dann": (AnnealingController, "halfspace", {"weighting": "eq11", "floor": 0.0}),
    "dann-eq10": (AnnealingController, "halfspace", {"weighting": "eq10", "floor": 0.0}),
    "dann-floor": (AnnealingController, "halfspace", {"weighting": "eq11", **DANN_FLOOR}),
    "qp": (QPController, "halfspace", {}),
    "eq4": (EqualityController, "escape", {}),
    "jn": (QPController, "octant", {}),
    "dual-net": (DualNetworkController, "octant", {}),
    "pinv": (PseudoinverseController, "tracking", {}),
    "zero": (ZeroController, "tracking", {}),
}


def test_names_are_the_controllers_of_baselines_and_random():
    """One meaning of each list: the controllers are the table of baselines.policy, the policy names add random."""
    documented = re.findall(r"^``([a-z0-9-]+)``\s{2,}\S", baselines.policy.__doc__, flags=re.MULTILINE)
    assert list(CONTROLLER_NAMES) == documented == list(EXPECTED_CONTROLLERS)
    assert CONTROLLER_NAMES is baselines.policy.CONTROLLER_NAMES  # agents uses the registry's list itself
    assert POLICY_NAMES == (*documented, "random")
    assert not set(POLICY_NAMES) & set(AGENT_NAMES)  # an agent is a saved model, never a policy name


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_controller_name_gives_that_controller_as_a_policy(name):
    cls, scheme, network = EXPECTED_CONTROLLERS[name]
    env = gym.make("PA10Avoid-v1")
    policy = make_named_policy(name, env)
    assert isinstance(policy, ControllerPolicy)
    assert type(policy.controller) is cls
    assert policy.controller.formulation.scheme == scheme
    for field, value in network.items():
        assert getattr(policy.controller.network, field) == value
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
    with pytest.raises(ConfigurationError, match=r"^suite policy must be one of \('dann', .*'random'\), a saved"):
        make_named_policy("telepathy", env, parameter="suite policy")
    with pytest.raises(ConfigurationError, match=r"got 'model\.pt'$"):
        check_policy_name("model.pt")


def _controller_file(tmp_path, data) -> str:
    path = tmp_path / "dann-tuned.json"
    path.write_text(json.dumps(data))
    return str(path)


def test_a_controller_configuration_file_is_the_controller_with_its_options(tmp_path):
    from baselines.policy import make_policy

    options = {"formulation": {"feedback_gain": 40.0}, "network": {"gamma": 3.0}}
    path = _controller_file(tmp_path, {"policy": "dann", **options})
    assert check_policy_name(path) == path
    env = gym.make("PA10Avoid-v1")
    obs, _ = env.reset(seed=0)
    configured, _ = make_named_policy(path, env).predict(obs)
    direct, _ = make_policy("dann", env, **options).predict(obs)
    default, _ = make_named_policy("dann", env).predict(obs)
    np.testing.assert_array_equal(configured, direct)
    assert not np.allclose(configured, default)  # the options took effect


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"policy": "telepathy"}, "policy must be one of"),
        ({"policy": "dann", "gains": {}}, "unknown"),
        ({"policy": "dann", "network": 3}, "network must be an object"),
        ([1, 2], "JSON object"),
    ],
)
def test_bad_controller_configurations_name_the_key(tmp_path, data, match):
    with pytest.raises(ConfigurationError, match=match):
        load_controller_config(_controller_file(tmp_path, data))


def test_missing_or_broken_controller_configuration_files(tmp_path):
    with pytest.raises(ConfigurationError, match="does not exist"):
        load_controller_config(tmp_path / "none.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(ConfigurationError, match="valid JSON"):
        make_named_policy(str(broken), gym.make("PA10Avoid-v1"))
