"""``agents.agent_names``: the table of named agents."""

from __future__ import annotations

import pytest

from agents.agent_names import AGENT_NAMES, AGENTS, agent_for, method_options
from agents.methods.imitation_config import BCConfig, DAggerConfig
from agents.methods.lagrangian import LagrangianConfig
from agents.methods.residual_sac import ResidualRLConfig
from pa10_gym.errors import ConfigurationError


def test_the_issue_names_are_all_there():
    assert set(AGENT_NAMES) == {
        "ppo",
        "ppo-residual",
        "sac-residual",
        "bc",
        "dagger",
        "ppo-bc",
        "ppo-lagrangian",
        "sac",
        "td3",
    }
    assert AGENTS["sac-residual"].algo == "sac" and AGENTS["sac-residual"].mode == "residual"
    assert all(AGENTS[n].algo == "ppo" for n in ("bc", "dagger", "ppo-bc", "ppo-lagrangian"))


def test_algo_mode_spelling_maps_to_names():
    assert agent_for("ppo", "scratch") == "ppo"
    assert agent_for("ppo", "residual") == "ppo-residual"
    assert agent_for("sac", "residual") == "sac-residual"
    assert agent_for("td3", "scratch") == "td3"
    assert agent_for("td3", "residual") is None


def test_defaults_are_valid_options_of_their_methods():
    for name in AGENT_NAMES:
        assert method_options(name) == AGENTS[name].options
    assert LagrangianConfig(**method_options("ppo-lagrangian")).cost_limit == 206.0
    assert ResidualRLConfig(**method_options("sac-residual")).log_std_init == -3.0
    options = method_options("dagger", {"rounds": 2})
    assert DAggerConfig(rounds=options["rounds"]).rounds == 2
    assert BCConfig(epochs=options["epochs"]).epochs == 20 and "steps" not in options
    assert BCConfig(**method_options("ppo-bc")).steps == 1000
    assert AGENTS["sac-residual"].config["hyperparameters"]["gradient_steps"] == 1


def test_bad_options_are_named():
    with pytest.raises(ConfigurationError, match="agent must be one of"):
        method_options("ppo2")
    with pytest.raises(ConfigurationError, match="unknown \\['cost_limit'\\]"):
        method_options("bc", {"cost_limit": 3.0})
    with pytest.raises(ConfigurationError, match="cost_limit"):
        method_options("ppo-lagrangian", {"cost_limit": -1.0})
    with pytest.raises(ConfigurationError, match="unknown"):
        method_options("ppo", {"epochs": 3})
    with pytest.raises(ConfigurationError, match="unknown \\['seed'\\]"):
        method_options("bc", {"seed": 3})
    with pytest.raises(ConfigurationError, match="unknown \\['steps'\\]"):
        method_options("dagger", {"steps": 3})  # BC and DAgger take their data size from total_steps
