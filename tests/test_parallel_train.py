"""The parallel trainer: configuration, seeded determinism, exact resume, learning, saved models that load."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from agents.models.policy import load_policy  # noqa: E402
from agents.parallel import ParallelConfig, train_parallel  # noqa: E402
from agents.parallel.config import PARALLEL_AGENTS, PARALLEL_DEFAULTS, PARALLEL_V2_DEFAULTS, agent_defaults  # noqa: E402
from agents.parallel.train import latest_checkpoint  # noqa: E402
from agents.parallel.vec import env_task  # noqa: E402
from agents.registry import make_named_policy  # noqa: E402
from pa10_gym.errors import ConfigurationError  # noqa: E402
from pa10_gym.files import OutputError, read_manifest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"max_episode_steps": 40}


def tiny(agent: str = "ppo", **changes) -> ParallelConfig:
    """A run of a few hundred steps on short obstacle-free episodes (seconds on a small CPU)."""
    if PARALLEL_AGENTS[agent][0] == "ppo":
        values = {"n_envs": 8, "total_steps": 192, "hyperparameters": {"n_steps": 8, "n_epochs": 2}}
    else:
        off = {"buffer_size": 2_000, "learning_starts": 32, "batch_size": 32, "gradient_steps": 1}
        values = {"n_envs": 4, "total_steps": 96, "hyperparameters": off, "net_arch": (32, 32)}
    if agent == "sac-residual":
        values["agent_options"] = {"burn_in_steps": 48}
    values.update(
        agent=agent, obstacle_count=(0, 0), env_options=SHORT, eval_episodes=2, eval_every=64, checkpoint_every=64
    )
    values.update(changes)
    return ParallelConfig(**values)


def parameters(path: Path, config: ParallelConfig) -> list[np.ndarray]:
    """Every weight of the saved model ``path`` (through the project's safe loader)."""
    from agents.models.archive import load_model

    model = load_model(path, config.train_config())
    return [p.detach().numpy().copy() for p in model.policy.parameters()]


def curve(out: Path) -> list[dict[str, str]]:
    with (out / "evaluations.csv").open() as handle:
        return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(handle)]


# ----------------------------------------------------------------------------------------------
# configuration


def test_defaults_follow_the_large_batch_recipe():
    ppo = ParallelConfig(agent="ppo")
    assert ppo.n_envs == 1024 and ppo.hyperparameters["n_steps"] == 32
    assert ppo.hyperparameters["batch_size"] == 1024 * 32 // 4 and ppo.hyperparameters["n_epochs"] == 5
    sac = ParallelConfig(agent="sac")
    assert (
        sac.n_envs == 256 and sac.hyperparameters["gradient_steps"] == 1 and sac.hyperparameters["batch_size"] == 1024
    )
    assert ParallelConfig(agent="sac-residual").agent_options["burn_in_steps"] == 50_000
    assert ParallelConfig(agent="ppo-residual").residual_scale == 0.05


def test_v2_ids_get_the_v2_ppo_defaults_and_v1_ids_keep_theirs():
    v1 = ParallelConfig(agent="ppo", env_id="PA10AvoidRandom-v1")
    assert v1.log_std_init == -3.0 and v1.hyperparameters["gamma"] == 0.99 and v1.hyperparameters["n_steps"] == 32
    v2 = ParallelConfig(agent="ppo", env_id="PA10AvoidRandom-v2")
    assert v2.log_std_init == PARALLEL_V2_DEFAULTS["ppo"]["log_std_init"] == -0.5
    assert v2.hyperparameters["gamma"] == 0.8 and v2.hyperparameters["n_steps"] == 16
    assert v2.hyperparameters["batch_size"] == 1024 * 16 // 4 and v2.hyperparameters["learning_rate"] == 1e-3
    explicit = ParallelConfig(
        agent="ppo", env_id="PA10AvoidMoving-v2", log_std_init=-1.0, hyperparameters={"gamma": 0.9}
    )
    assert explicit.log_std_init == -1.0 and explicit.hyperparameters["gamma"] == 0.9
    assert explicit.hyperparameters["n_steps"] == 16
    # the other agents keep their defaults on v2 ids
    residual = ParallelConfig(agent="ppo-residual", env_id="PA10AvoidRandom-v2")
    assert residual.log_std_init == -1.0 and residual.hyperparameters["gamma"] == 0.99
    assert agent_defaults("sac", "PA10AvoidRandom-v2") == PARALLEL_DEFAULTS["sac"]
    assert PARALLEL_DEFAULTS["ppo"]["hyperparameters"]["gamma"] == 0.99  # the table itself is left as it was
    assert ParallelConfig.from_dict(v2.to_dict()) == v2


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"agent": "a2c"}, "agent must be one of"),
        ({"n_envs": 0}, "n_envs"),
        ({"env_id": "CartPole-v9"}, "env_id"),
        ({"hyperparameters": {"n_steps": 30, "batch_size": 8192}}, "batch_size"),
        ({"hyperparameters": {"buffer_size": 10}}, "hyperparameters keys"),
        ({"obstacle_count": (2, 1)}, "obstacle_count"),
        ({"obstacle_count": (0, 0), "training_task": "mixed"}, "obstacle_count needs"),
        ({"net_arch": (0,)}, "net_arch"),
        ({"env_options": {"max_obstacles": 2}}, "observation and action spaces"),
        ({"env_options": {"no_such_option": 1}}, "env_options"),
        ({"agent_options": {"burn_in_steps": 1}}, "sac-residual only"),
        ({"device": "tpu"}, "device"),
        ({"torch_threads": 0}, "torch_threads"),
    ],
)
def test_bad_configuration_names_the_parameter(changes, match):
    with pytest.raises(ConfigurationError, match=match):
        ParallelConfig(**changes)


def test_configuration_round_trips_through_json(tmp_path):
    config = tiny("sac-residual")
    config.save(tmp_path / "parallel.json")
    assert ParallelConfig.load(tmp_path / "parallel.json") == config
    view = config.train_config()
    assert (view.algo, view.mode, view.method, view.normalization) == ("sac", "residual", "sac-residual", "floor")


# ----------------------------------------------------------------------------------------------
# runs


def test_run_folder_and_seeded_determinism(tmp_path):
    config = tiny()
    first = train_parallel(config, tmp_path / "a")
    train_parallel(config, tmp_path / "b")
    out = tmp_path / "a"
    for name in ("parallel.json", "config.json", "model.zip", "model.obs_norm.npz", "evaluations.csv", "training.json"):
        assert (out / name).is_file(), name
    assert read_manifest(out)["status"] == "complete"
    assert first.timesteps == 192 and [r["timesteps"] for r in curve(out)] == ["64", "128", "192"]
    record = json.loads((out / "training.json").read_text())
    seconds = record["invocations"][0]["seconds"]
    assert set(seconds) >= {"startup", "learn", "evaluation", "checkpoint", "resets"}
    for a, b in zip(
        parameters(out / "model.zip", config), parameters(tmp_path / "b" / "model.zip", config), strict=True
    ):
        np.testing.assert_array_equal(a, b)
    assert curve(out) == curve(tmp_path / "b")
    with pytest.raises(OutputError, match="not empty"):
        train_parallel(config, out)


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_resume_continues_exactly(tmp_path, agent):
    full = tiny(agent)
    train_parallel(full, tmp_path / "full")
    half = full.with_overrides(total_steps=full.total_steps * 2 // 3)
    train_parallel(half, tmp_path / "split")
    assert latest_checkpoint(tmp_path / "split").name == f"step_{half.total_steps:09d}.zip"
    result = train_parallel(full, tmp_path / "split", resume=True)
    assert result.timesteps == full.total_steps
    for a, b in zip(
        parameters(tmp_path / "full" / "model.zip", full),
        parameters(tmp_path / "split" / "model.zip", full),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b)
    assert curve(tmp_path / "full") == curve(tmp_path / "split")
    again = train_parallel(full, tmp_path / "split", resume=True)  # a finished run is left as it is
    assert again.timesteps == full.total_steps and again.wall_time_s == 0.0


def test_resume_refuses_another_configuration(tmp_path):
    train_parallel(tiny(), tmp_path / "run")
    with pytest.raises(ConfigurationError, match="differ"):
        train_parallel(tiny(seed=1, total_steps=256), tmp_path / "run", resume=True)
    with pytest.raises(ConfigurationError, match=r"no parallel\.json"):
        train_parallel(tiny(), tmp_path / "empty", resume=True)


def test_a_short_run_learns_a_trivially_learnable_reward(tmp_path):
    """Reward ``-mean(a^2)`` only: PPO must shrink its exploration noise and the episodes' cost."""
    options = {
        **SHORT,
        "tracking_weight": 0.0,
        "action_weight": 1.0,
        "smoothness_weight": 0.0,
        "joint_limit_weight": 0.0,
    }
    config = tiny(
        env_options=options,
        log_std_init=0.0,
        n_envs=16,
        total_steps=16 * 16 * 24,
        hyperparameters={"n_steps": 16, "n_epochs": 5, "learning_rate": 3e-3},
        eval_every=0,
        checkpoint_every=0,
    )
    result = train_parallel(config, tmp_path / "run")
    log_std = result.policy.model.policy.log_std.detach().numpy()
    # std exp(0) = 1 at the start; without learning log std would drift by noise only, in either direction
    assert np.all(log_std < -0.1) and log_std.mean() < -0.2, log_std


# ----------------------------------------------------------------------------------------------
# saved models


@pytest.mark.parametrize("agent", list(PARALLEL_AGENTS))
def test_saved_model_loads_and_predicts_like_the_live_one(tmp_path, agent):
    config = tiny(agent, eval_every=0, checkpoint_every=0)
    result = train_parallel(config, tmp_path / "run")
    vec = gym.make_vec(
        "PA10AvoidRandom-v1",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        task=env_task("PA10AvoidRandom-v1", (0, 0)),
    )
    obs, _ = vec.reset(seed=[5, 6, 7])
    start = np.ones(3, dtype=bool)
    live, _ = result.policy.predict(obs, episode_start=start)
    loaded = load_policy(tmp_path / "run" / "model.zip", vec)
    saved, _ = loaded.predict(obs, episode_start=start)
    np.testing.assert_array_equal(saved, live)
    named = make_named_policy(str(tmp_path / "run" / "model.zip"), vec)  # the path `pa10-gym evaluate` takes
    np.testing.assert_array_equal(named.predict(obs, episode_start=start)[0], live)
    # SB3-style predict on a single observation of the plain env
    single = gym.make("PA10AvoidRandom-v1")
    one, _ = single.reset(seed=5)
    action, _ = load_policy(tmp_path / "run" / "model.zip", single).predict(one, episode_start=np.ones(1, bool))
    assert action.shape == (7,) and np.all(np.abs(action) <= 1.0)


def test_pa10_gym_evaluate_scores_a_saved_parallel_model(tmp_path):
    train_parallel(tiny(eval_every=0, checkpoint_every=0), tmp_path / "run")
    command = [sys.executable, "-m", "agents.cli", "evaluate", "--policy", str(tmp_path / "run" / "model.zip"),
               "--suite", "random", "--episodes", "1", "--out", str(tmp_path / "scores")]  # fmt: skip
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "scores" / "summary.json").read_text())
    assert np.isfinite(summary["summary"]["episode_return"]["mean"])
