"""Every named agent trains a few thousand steps through ``pa10-gym train`` and its saved model evaluates."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from agents.agent_names import AGENT_NAMES
from agents.cli import main
from agents.config import TrainConfig
from agents.models.policy import load_policy
from pa10_gym.errors import ConfigurationError

#: Small settings per agent: a few thousand env steps, tiny networks.
SMALL = {
    "ppo": {"hyperparameters": {"n_steps": 256, "batch_size": 128, "n_epochs": 2}},
    "sac": {"total_steps": 600, "hyperparameters": {"learning_starts": 200, "batch_size": 64, "buffer_size": 2_000}},
    "td3": {"total_steps": 600, "hyperparameters": {"learning_starts": 200, "batch_size": 64, "buffer_size": 2_000}},
    "bc": {"agent_options": {"epochs": 2}},
    "dagger": {"agent_options": {"epochs": 2, "rounds": 2, "rampdown_rounds": 1}},
}
SMALL["ppo-residual"] = SMALL["ppo-lagrangian"] = SMALL["ppo"]
SMALL["ppo-bc"] = {**SMALL["ppo"], "agent_options": {"steps": 200, "epochs": 2}}
SMALL["sac-residual"] = {
    "total_steps": 600,
    "hyperparameters": {"learning_starts": 200, "batch_size": 64, "buffer_size": 2_000},
    "agent_options": {"burn_in_steps": 300},
}


def small_config(tmp_path, name: str) -> TrainConfig:
    values = {
        "env_id": "PA10Avoid-v1",
        "total_steps": 1_024,
        "n_envs": 2,
        "net_arch": (16,),
        "out": str(tmp_path / name),
        "eval_every": 0,
        "eval_episodes": 1,
        "checkpoint_every": 0,
        "progress_bar": False,
        **SMALL[name],
    }
    return TrainConfig.for_agent(name, **values)


@pytest.mark.parametrize("name", AGENT_NAMES)
def test_each_agent_trains_and_its_model_evaluates(tmp_path, name, capsys):
    config = small_config(tmp_path, name)
    config.save(tmp_path / f"{name}.json")
    assert main(["train", "--config", str(tmp_path / f"{name}.json")]) == 0
    assert f"as agent {name}" in capsys.readouterr().out
    run = tmp_path / name
    saved = TrainConfig.load(run / "config.json")
    assert saved == config and saved.agent == name
    training = json.loads((run / "training.json").read_text())
    assert training["timesteps"] >= (config.total_steps if config.method not in ("bc", "dagger") else 1_000)
    rows = list(csv.DictReader((run / "evaluations.csv").open()))
    assert rows and np.isfinite(float(rows[-1]["rms_tracking_error_mean"]))
    if name == "ppo-lagrangian":
        assert float(rows[-1]["lagrange_multiplier"]) >= 0.0
    out = tmp_path / f"{name}-eval"
    assert (
        main(["evaluate", "--policy", str(run / "model.zip"), "--suite", "paper", "--episodes", "1", "--out", str(out)])
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert np.isfinite(summary["summary"]["rms_tracking_error"]["mean"])


def test_bc_model_acts_like_its_training_evaluation(tmp_path):
    """The saved BC model, loaded, scores on the validation seed what training scored there."""
    import gymnasium as gym

    from agents.training.curves import evaluate_agent

    config = small_config(tmp_path, "bc")
    assert main(["train", "--config", str(_saved(config, tmp_path))]) == 0
    row = next(csv.DictReader((tmp_path / "bc" / "evaluations.csv").open()))
    policy = load_policy(tmp_path / "bc" / "model.zip", gym.make(config.env_id))
    again = evaluate_agent(policy, config.env_id, config.validation_seeds())
    assert again["return_mean"] == pytest.approx(float(row["return_mean"]), rel=1e-9)


def _saved(config: TrainConfig, folder) -> str:
    path = folder / "config-file.json"
    config.save(path)
    return str(path)


def test_agent_on_the_command_line_and_the_algo_mode_spelling(tmp_path, capsys):
    args = ["train", "--env", "PA10Avoid-v1", "--total-steps", "64", "--n-envs", "1", "--eval-every", "0"]
    args += ["--eval-episodes", "1", "--no-progress-bar", "--checkpoint-every", "0"]
    assert main([*args, "--agent", "bc", "--out", str(tmp_path / "bc")]) == 0
    assert TrainConfig.load(tmp_path / "bc" / "config.json").method == "bc"
    assert main([*args, "--algo", "ppo", "--mode", "residual", "--out", str(tmp_path / "pr")]) == 0
    spelled = TrainConfig.load(tmp_path / "pr" / "config.json")
    assert spelled.agent == "ppo-residual" and spelled.residual_scale == 0.05
    assert main([*args, "--agent", "ppo", "--training-task", "mixed", "--out", str(tmp_path / "mix")]) == 0
    assert TrainConfig.load(tmp_path / "mix" / "config.json").training_task == "mixed"
    capsys.readouterr()
    assert main([*args, "--agent", "sac-residual", "--algo", "ppo", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pa10-gym: error: agent 'sac-residual' is algo 'sac' in mode 'residual', got algo 'ppo'")


def test_configuration_of_agents_is_validated():
    with pytest.raises(ConfigurationError, match="agent must be one of"):
        TrainConfig(agent="ppo2")
    with pytest.raises(ConfigurationError, match="is algo 'sac'"):
        TrainConfig(agent="sac-residual")
    with pytest.raises(ConfigurationError, match="agent_options need an agent"):
        TrainConfig(agent_options={"epochs": 2})
    with pytest.raises(ConfigurationError, match="normalization"):
        TrainConfig(normalization="minmax")
    with pytest.raises(ConfigurationError, match="std_floor"):
        TrainConfig(std_floor=0.0)
    with pytest.raises(ConfigurationError, match="training_task"):
        TrainConfig(training_task="moving")
    with pytest.raises(ConfigurationError, match="cost_limit"):
        TrainConfig.for_agent("ppo-lagrangian", agent_options={"cost_limit": -1.0})
    with pytest.raises(ConfigurationError, match="resume"):
        from agents.training.loop import train

        train(TrainConfig.for_agent("bc", out="/nonexistent-run"), resume=True)


@pytest.mark.parametrize("name", ["ppo", "sac-residual"])
def test_named_agent_continued_from_its_final_checkpoint_equals_one_longer_run(tmp_path, name):
    """Floored normalisation (and, for SAC, a resume inside the burn-in) keep resumed runs exact."""
    import torch

    from agents.training.loop import train

    def config(folder: str, steps: int) -> TrainConfig:
        small = {**SMALL[name], "total_steps": steps, "checkpoint_every": 128}
        if name == "sac-residual":
            small["agent_options"] = {"burn_in_steps": 300}
        return small_config(tmp_path, name).with_overrides(out=str(tmp_path / folder), **small)

    train(config("whole", 512))
    train(config("parts", 256))
    train(config("parts", 512), resume=True)
    for file in ("model.zip",):
        import zipfile

        with zipfile.ZipFile(tmp_path / "whole" / file) as a, zipfile.ZipFile(tmp_path / "parts" / file) as b:
            weights = [torch.load(io.BytesIO(z.read("policy.pth")), weights_only=True) for z in (a, b)]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    stats = [np.load(tmp_path / f / "model.obs_norm.npz") for f in ("whole", "parts")]
    assert np.array_equal(stats[0]["var"], stats[1]["var"])
