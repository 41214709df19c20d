"""Controller configurations and the physical options of the controllers (issue 23, cases 11 and 12).

A controller configuration file of any controller is that controller as a policy; the physical
options a configuration can set (gains, distances, speeds) are checked against sane ranges, and
a value outside is a one-line error naming the option, its range and the value.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the env ids)
from agents.cli import main
from agents.registry import CONTROLLER_NAMES, make_named_policy
from pa10_gym.errors import ConfigurationError


def _file(tmp_path: Path, data: dict, name: str = "controller.json") -> str:
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return str(path)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_a_configuration_of_any_controller_is_that_controller(tmp_path, name):
    """``{"policy": NAME}`` acts as the controller NAME on every state of an episode's start."""
    env = gym.make("PA10AvoidRandom-v2")
    configured = make_named_policy(_file(tmp_path, {"policy": name}), env)
    named = make_named_policy(name, env)
    obs, _ = env.reset(seed=4)
    for _ in range(3):
        a, _ = configured.predict(obs)
        b, _ = named.predict(obs)
        np.testing.assert_array_equal(a, b)
        obs, *_ = env.step(a)
    with_empty_tables = _file(tmp_path, {"policy": name, "formulation": {}, "network": {}}, "empty.json")
    fresh = make_named_policy(name, env)  # the controllers keep state: compare fresh ones
    np.testing.assert_array_equal(make_named_policy(with_empty_tables, env).predict(obs)[0], fresh.predict(obs)[0])


def test_network_options_for_a_controller_without_a_network_are_refused(tmp_path):
    path = _file(tmp_path, {"policy": "qp", "network": {"gamma": 3.0}})
    with pytest.raises(ConfigurationError, match=r"network options apply to the annealing network .* got 'qp'"):
        make_named_policy(path, gym.make("PA10Avoid-v1"))


def test_the_command_line_takes_a_qp_configuration_as_a_policy(tmp_path, capsys):
    """README: a controller configuration file is a policy; ``{"policy": "qp"}`` was refused before."""
    path = _file(tmp_path, {"policy": "qp"}, "qp.json")
    for policy, out in ((path, "file"), ("qp", "name")):
        argv = ["rollout", "--policy", policy, "--max-steps", "15", "--out", str(tmp_path / out)]
        assert main(argv) == 0, capsys.readouterr().err
    file_metrics = json.loads((tmp_path / "file" / "metrics.json").read_text())
    name_metrics = json.loads((tmp_path / "name" / "metrics.json").read_text())
    for data in (file_metrics, name_metrics):
        data.pop("policy")
        data["metrics"].pop("compute_time_per_step")
    assert file_metrics == name_metrics and file_metrics["metrics"]["length"] == 15
