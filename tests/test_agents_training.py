"""``agents.training`` and ``agents.models``: smoke training, save/load/predict, resume, safe loading."""

from __future__ import annotations

import csv
import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401
from agents.config import TrainConfig
from agents.models.archive import ModelLoadError, load_model
from agents.models.policy import load_policy
from agents.training.build import build_model, live_policy, normalized_training_env
from agents.training.checkpoints import latest_checkpoint
from agents.training.loop import train
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError

SMALL = {
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2},
    "sac": {"learning_starts": 100, "buffer_size": 2_000, "batch_size": 64},
    "td3": {"learning_starts": 100, "buffer_size": 2_000, "batch_size": 64},
}


def small_config(tmp_path, algo: str, mode: str, **changes) -> TrainConfig:
    values = {
        "algo": algo,
        "mode": mode,
        "env_id": "PA10AvoidRandom-v1",
        "total_steps": 300,
        "n_envs": 2,
        "out": str(tmp_path / f"{algo}-{mode}"),
        "base_policy": "zero",
        "net_arch": (16,),
        "eval_every": 200,
        "eval_episodes": 1,
        "checkpoint_every": 150,
        "progress_bar": False,
        "hyperparameters": SMALL[algo],
    }
    return TrainConfig(**{**values, **changes})


def observations(env_id: str, count: int) -> np.ndarray:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=123)
    out = [obs]
    rng = np.random.default_rng(1)
    for _ in range(count - 1):
        obs, *_ = env.step(rng.uniform(-0.5, 0.5, 7).astype(np.float32))
        out.append(obs)
    return np.array(out)


@pytest.mark.parametrize("mode", ["scratch", "residual"])
@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_smoke_training_saves_loads_and_predicts_identically(tmp_path, algo, mode):
    config = small_config(tmp_path, algo, mode)
    result = train(config)
    out = tmp_path / f"{algo}-{mode}"
    assert result.timesteps >= 300 and result.model_path == out / "model.zip"
    for name in ("model.zip", "model.obs_norm.npz", "config.json", "training.json", "evaluations.csv"):
        assert (out / name).is_file(), name
    assert latest_checkpoint(out) is not None and any((out / "tb").iterdir())
    assert TrainConfig.load(out / "config.json") == config
    with (out / "evaluations.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["timesteps"]) for r in rows] == sorted({int(r["timesteps"]) for r in rows}) and len(rows) >= 2

    env = gym.make(config.env_id)
    loaded = load_policy(result.model_path, env)
    obs = observations(config.env_id, 5)
    for o in obs:
        np.testing.assert_array_equal(loaded.predict(o)[0], result.policy.predict(o)[0])
    batch, _ = loaded.predict(obs)
    assert batch.shape == (5, 7) and np.all(np.abs(batch) <= 1.0)
    np.testing.assert_allclose(batch, np.array([result.policy.predict(o)[0] for o in obs]), atol=1e-6)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_residual_agents_start_near_the_base_policy(tmp_path, algo):
    config = small_config(tmp_path, algo, "residual", net_arch=(64, 64))
    model = build_model(config, normalized_training_env(config))
    policy = live_policy(model, config)
    obs = observations(config.env_id, 20)
    applied, _ = policy.predict(obs)
    base, _ = make_policy("zero", gym.make(config.env_id)).predict(obs)  # the base of small_config
    assert np.max(np.abs(applied - base)) < 0.01 * config.residual_scale
    scratch = small_config(tmp_path, algo, "scratch", net_arch=(64, 64))
    scratch_actions, _ = live_policy(build_model(scratch, normalized_training_env(scratch)), scratch).predict(obs)
    assert np.max(np.abs(scratch_actions)) > 0.01 * config.residual_scale


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    config = small_config(tmp_path, "sac", "scratch", total_steps=200, checkpoint_every=100, eval_every=0)
    train(config)
    out = tmp_path / "sac-scratch"
    assert (
        latest_checkpoint(out).name == "step_000000200.zip"
        and (out / "checkpoints" / "step_000000200.replay.npz").exists()
    )
    result = train(config.with_overrides(total_steps=400), resume=True)
    assert result.timesteps == 400
    record = json.loads((out / "training.json").read_text())
    assert record["timesteps"] == 400 and len(record["invocations"]) == 2
    with pytest.raises(ConfigurationError, match=r"these differ: \['seed'\]"):
        train(config.with_overrides(seed=1), resume=True)
    with pytest.raises(ConfigurationError, match="is not empty"):
        train(config)
    with pytest.raises(ConfigurationError, match="--resume needs a run"):
        train(small_config(tmp_path, "ppo", "scratch"), resume=True)


def test_loading_refuses_pickled_entries_it_cannot_rebuild(tmp_path):
    config = small_config(tmp_path, "ppo", "scratch", total_steps=64, eval_every=0, checkpoint_every=0)
    result = train(config)
    tampered = tmp_path / "ppo-scratch" / "tampered.zip"
    with zipfile.ZipFile(result.model_path) as source, zipfile.ZipFile(tampered, "w") as target:
        for item in source.namelist():
            payload = source.read(item)
            if item == "data":
                data = json.loads(payload)
                data["surprise"] = {":type:": "<class 'object'>", ":serialized:": "gAROLg=="}
                payload = json.dumps(data).encode()
            target.writestr(item, payload)
    with pytest.raises(ModelLoadError, match="surprise"):
        load_model(tampered, config)
    with pytest.raises(ModelLoadError, match="does not exist"):
        load_policy(tmp_path / "missing.zip", gym.make(config.env_id))


def test_configuration_errors_name_the_parameter():
    with pytest.raises(ConfigurationError, match="algo must be one of"):
        TrainConfig(algo="dqn")
    with pytest.raises(ConfigurationError, match="total_steps must be an integer >= 1, got 0"):
        TrainConfig(total_steps=0)
    with pytest.raises(ConfigurationError, match=r"hyperparameters keys .* unknown \['n_steps'\]"):
        TrainConfig(algo="sac", hyperparameters={"n_steps": 5})
    with pytest.raises(ConfigurationError, match=r"configuration keys .* unknown \['colour'\]"):
        TrainConfig.from_dict({"colour": "red"})
    config = TrainConfig(algo="sac", mode="residual")
    assert config.n_envs == 4 and config.log_std_init == -1.0 and config.normalize_reward is False
    assert TrainConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
