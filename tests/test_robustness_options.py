"""Controller configurations and the physical options of the controllers (issue 23, cases 11 and 12).

A controller configuration file of any controller is that controller as a policy; the physical
options a configuration can set (gains, distances, speeds) are checked against sane ranges, and
a value outside is a one-line error naming the option, its range and the value.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the env ids)
from agents.cli import main
from agents.registry import CONTROLLER_NAMES, make_named_policy
from baselines.policy import make_policy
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


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"formulation": {"feedback_gain": 1e300}}, r"feedback_gain must lie in \[0, 200000\] 1/s, got 1e\+300"),
        ({"formulation": {"feedback_gain": 10**400}}, r"feedback_gain must be finite, got an integer of 401 digits"),
        ({"formulation": {"feedback_gain": 250.0}}, r"feedback_gain must be below 2 / dt = 200 1/s .* got 250.0"),
        ({"formulation": {"danger_distance": 1e300}}, r"danger_distance must lie in \[0, 10\] m, got 1e\+300"),
        ({"formulation": {"escape_speed": 1e300}}, r"escape_speed must lie in \[0, 10\] m/s, got 1e\+300"),
        ({"formulation": {"joint_limit_gain": 1e300}}, r"joint_limit_gain must lie in \[0, 200000\] 1/s"),
        ({"network": {"gamma": 1e300}}, r"network gamma must lie in \[1e-12, 1e\+08\], got 1e\+300"),
        ({"network": {"epsilon": 5.0}}, r"network epsilon must lie in \[1e-12, 1\] s, got 5.0"),
        ({"network": {"floor": float("inf")}}, r"network floor must be finite, got inf"),
    ],
)
def test_physical_options_outside_their_ranges_are_one_line_errors(tmp_path, capsys, data, message):
    """Case 11: ``feedback_gain=1e300`` (and the other physical options) was accepted silently.

    Given in code, each value is refused by the controller's own checks; given in a file, by those checks
    or already by the configuration reader (a 401-digit integer, ``inf``), always in one line.
    """
    with pytest.raises(ConfigurationError, match=message):
        make_policy("dann", gym.make("PA10Avoid-v1"), **data)
    path = _file(tmp_path, {"policy": "dann", **data})
    refused_by_reader = "401 digits" in message or "got inf" in message  # the reader names the file and key
    with pytest.raises(ConfigurationError, match=re.escape(path) if refused_by_reader else message):
        make_named_policy(path, gym.make("PA10Avoid-v1"))
    assert main(["rollout", "--policy", path, "--max-steps", "2", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pa10-gym: error: ") and "Traceback" not in err


def test_the_stability_limit_follows_the_control_period(tmp_path):
    """``K dt < 2``: 150 1/s is fine at dt = 0.01 s and refused at a control period of 0.02 s (frame_skip 2)."""
    path = _file(tmp_path, {"policy": "dann", "formulation": {"feedback_gain": 150.0}})
    make_named_policy(path, gym.make("PA10Avoid-v2"))
    with pytest.raises(ConfigurationError, match=r"below 2 / dt = 100 1/s .* dt = 0.02 s"):
        make_named_policy(path, gym.make("PA10Avoid-v2", frame_skip=2))
