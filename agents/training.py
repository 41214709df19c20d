"""Training of stable-baselines3 agents, from scratch or as residuals on a controller.

:func:`train` writes into ``config.out``:

- ``config.json``: the full configuration (``pa10-gym train --config`` reads it back);
- ``model.zip`` and ``model.obs_norm.npz``: the final model and its observation statistics;
- ``checkpoints/step_NNNNNNNNN.zip`` (+ ``.obs_norm.npz``), and for SAC/TD3 the latest replay
  buffer as plain arrays (``checkpoints/replay_buffer.npz``), for ``--resume``;
- ``evaluations.csv``: the periodic evaluation on validation seeds (the learning curve);
- ``tb/``: tensorboard logs; ``training.json``: steps and wall time.
"""

from __future__ import annotations

import csv
import json
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.config import TrainConfig
from agents.envs import base_policy_of, make_training_env
from agents.models import AgentPolicy, ObservationNormalizer, action_noise, algorithm_class, load_model, stats_path
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import episode_metrics, run_episode, summarize

__all__ = [
    "EVALUATION_FIELDS",
    "TrainResult",
    "build_model",
    "evaluate_agent",
    "latest_checkpoint",
    "live_policy",
    "normalized_training_env",
    "save_checkpoint",
    "train",
]

#: Columns of ``evaluations.csv``.
EVALUATION_FIELDS = (
    "timesteps",
    "wall_time_s",
    "return_mean",
    "return_std",
    "rms_tracking_error_mean",
    "max_tracking_error_mean",
    "min_clearance_worst",
    "collision_rate",
    "danger_time_mean",
)

_CHECKPOINT = re.compile(r"step_(\d{9})\.zip$")


@dataclass(frozen=True)
class TrainResult:
    """What a training run produced.

    Attributes:
        model_path: the final model.
        timesteps: env steps trained in total (including those before a resume).
        wall_time_s: wall time of this invocation [s].
        policy: the trained model as a policy on the plain env (as :func:`~agents.models.load_policy`
            would rebuild it from the saved files).
    """

    model_path: Path
    timesteps: int
    wall_time_s: float
    policy: AgentPolicy | None = field(default=None, repr=False, compare=False)


def latest_checkpoint(out: Path) -> Path | None:
    """The checkpoint with the most steps in ``out/checkpoints``, or ``None``."""
    found = sorted(p for p in (Path(out) / "checkpoints").glob("step_*.zip") if _CHECKPOINT.search(p.name))
    return found[-1] if found else None


def evaluate_agent(policy: AgentPolicy | Any, env_id: str, seeds: list[int]) -> dict[str, float]:
    """Score ``policy`` on ``env_id`` for the scenario ``seeds``; the columns of ``evaluations.csv``."""
    env = gym.make(env_id)
    metrics = [episode_metrics(run_episode(env, policy, seed=s)[0]) for s in seeds]
    env.close()
    summary = summarize(metrics)
    return {
        "return_mean": summary["episode_return"]["mean"],
        "return_std": summary["episode_return"]["std"],
        "rms_tracking_error_mean": summary["rms_tracking_error"]["mean"],
        "max_tracking_error_mean": summary["max_tracking_error"]["mean"],
        "min_clearance_worst": summary["min_clearance"]["worst"],
        "collision_rate": summary["collision"]["mean"],
        "danger_time_mean": summary["danger_time"]["mean"],
    }


def _policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    arch = list(config.net_arch)
    if config.algo == "ppo":
        return {"net_arch": {"pi": arch, "vf": arch}, "log_std_init": config.log_std_init}
    return {"net_arch": arch}


def _shrink_last_layer(model, config: TrainConfig) -> None:
    """Scale the policy's last layer so that the initial residual is near zero."""
    import torch

    factor = config.residual_init_scale
    with torch.no_grad():
        if config.algo == "ppo":
            layers = [model.policy.action_net]
        elif config.algo == "sac":
            layers = [model.policy.actor.mu]
        else:
            layers = [[m for m in model.policy.actor.mu if isinstance(m, torch.nn.Linear)][-1]]
        for layer in layers:
            layer.weight.mul_(factor)
            layer.bias.zero_()
        if config.algo == "td3":
            model.policy.actor_target.load_state_dict(model.policy.actor.state_dict())


def build_model(config: TrainConfig, venv):
    """A fresh stable-baselines3 model of ``config`` on ``venv`` (residual: last layer shrunk)."""
    cls = algorithm_class(config.algo)
    kwargs = config.algorithm_kwargs()
    if config.algo == "td3":
        kwargs["action_noise"] = action_noise(config, venv.action_space)
    model = cls(
        "MlpPolicy",
        venv,
        policy_kwargs=_policy_kwargs(config),
        tensorboard_log=str(Path(config.out) / "tb"),
        seed=config.seed,
        device="cpu",
        verbose=0,
        **kwargs,
    )
    if config.residual:
        _shrink_last_layer(model, config)
    return model


def _save_replay_buffer(model, path: Path) -> None:
    buffer = model.replay_buffer
    end = buffer.buffer_size if buffer.full else buffer.pos
    np.savez(
        path,
        observations=buffer.observations[:end],
        next_observations=buffer.next_observations[:end],
        actions=buffer.actions[:end],
        rewards=buffer.rewards[:end],
        dones=buffer.dones[:end],
        timeouts=buffer.timeouts[:end],
        pos=buffer.pos,
        full=buffer.full,
    )


def _load_replay_buffer(model, path: Path) -> None:
    buffer = model.replay_buffer
    with np.load(path, allow_pickle=False) as data:
        end = data["observations"].shape[0]
        for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            getattr(buffer, name)[:end] = data[name]
        buffer.pos = int(data["pos"])
        buffer.full = bool(data["full"])


def _bookkeeping_callback(config: TrainConfig, start_time: float, start_steps: int):
    """An SB3 callback for the periodic evaluation (``evaluations.csv``, tensorboard) and the checkpoints.

    Args:
        config: the run's configuration.
        start_time: ``time.time()`` when this invocation started.
        start_steps: env steps already trained (after a resume).
    """
    from stable_baselines3.common.callbacks import BaseCallback

    out = Path(config.out)
    curve = out / "evaluations.csv"

    class Bookkeeping(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_eval = _next_multiple(start_steps, config.eval_every)
            self.next_checkpoint = _next_multiple(start_steps, config.checkpoint_every)
            self.wall_before = _previous_wall_time(curve)
            self.last_evaluation: int | None = None

        def _on_step(self) -> bool:
            steps = self.num_timesteps
            if config.eval_every and steps >= self.next_eval:
                self.evaluate()
                self.next_eval = _next_multiple(steps, config.eval_every)
            if config.checkpoint_every and steps >= self.next_checkpoint:
                save_checkpoint(self.model, config, out / "checkpoints" / f"step_{steps:09d}.zip")
                self.next_checkpoint = _next_multiple(steps, config.checkpoint_every)
            return True

        def evaluate(self) -> dict[str, float]:
            self.last_evaluation = self.num_timesteps
            policy = live_policy(self.model, config)
            row = {"timesteps": self.num_timesteps, "wall_time_s": self.wall_before + time.time() - start_time}
            row.update(evaluate_agent(policy, config.env_id, config.validation_seeds()))
            for key, value in row.items():
                self.logger.record(f"eval/{key}", value)
            new = not curve.exists()
            with curve.open("a", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=EVALUATION_FIELDS)
                if new:
                    writer.writeheader()
                writer.writerow(row)
            return row

    return Bookkeeping()


def _next_multiple(steps: int, every: int) -> int:
    return (steps // every + 1) * every if every else 0


def _previous_wall_time(curve: Path) -> float:
    if not curve.exists():
        return 0.0
    with curve.open() as handle:
        rows = list(csv.DictReader(handle))
    return float(rows[-1]["wall_time_s"]) if rows else 0.0


def normalized_training_env(config: TrainConfig, first_episode: int = 0):
    """The run's training VecEnv (:func:`~agents.envs.make_training_env`) in SB3's ``VecNormalize``."""
    from stable_baselines3.common.vec_env import VecNormalize

    return VecNormalize(
        make_training_env(config, first_episode),
        norm_obs=config.normalize_observation,
        norm_reward=config.normalize_reward,
        clip_obs=10.0,
        gamma=config.algorithm_kwargs()["gamma"],
    )


def live_policy(model, config: TrainConfig) -> AgentPolicy:
    """The model being trained as an :class:`AgentPolicy`, with a frozen copy of its statistics."""
    venv = model.get_vec_normalize_env()
    normalizer = ObservationNormalizer.from_vec_normalize(venv) if config.normalize_observation else None
    env = gym.make(config.env_id)
    return AgentPolicy(
        model, config, normalizer, base_policy_of(config, env), env.action_space.low, env.action_space.high
    )


def save_checkpoint(model, config: TrainConfig, path: Path) -> None:
    """Save ``model`` at ``path`` with its observation statistics (and, off-policy, the replay buffer).

    Each file is written under a temporary name and renamed into place, the model last, so a
    process killed during the save never leaves a model file without its statistics, nor a
    partial model file that :func:`latest_checkpoint` would pick.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    venv = model.get_vec_normalize_env()
    if config.normalize_observation:
        stats = stats_path(path)
        _write_then_rename(stats, ObservationNormalizer.from_vec_normalize(venv).save)
    if config.algo != "ppo" and path.parent.name == "checkpoints":
        _write_then_rename(path.parent / "replay_buffer.npz", lambda tmp: _save_replay_buffer(model, tmp))
    _write_then_rename(path, model.save)


def _write_then_rename(path: Path, write) -> None:
    """Call ``write`` on a temporary name next to ``path`` (same suffix), then rename it to ``path``."""
    temporary = path.with_name(f".partial-{path.name}")
    write(temporary)
    os.replace(temporary, path)


def train(config: TrainConfig, resume: bool = False) -> TrainResult:
    """Train an agent as ``config`` says; with ``resume``, continue from the last checkpoint.

    Raises:
        ConfigurationError: on ``resume`` without a checkpoint, or with a configuration that
            differs from the saved one in anything but ``total_steps`` and ``progress_bar``; on a
            fresh run into a folder that holds checkpoints.
    """
    import torch

    torch.set_num_threads(config.torch_threads)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = latest_checkpoint(out) if resume else None
    if resume:
        if checkpoint is None:
            raise ConfigurationError(f"--resume needs a checkpoint in {out / 'checkpoints'}, found none")
        saved = TrainConfig.load(out / "config.json")
        ignored = {"total_steps", "progress_bar"}
        differ = {k for k, v in saved.to_dict().items() if k not in ignored and config.to_dict()[k] != v}
        if differ:
            raise ConfigurationError(f"--resume must keep the saved configuration; these differ: {sorted(differ)}")
    elif latest_checkpoint(out) is not None:
        raise ConfigurationError(
            f"out {out} already holds checkpoints of a run; pass --resume to continue it or choose another --out"
        )
    elif (out / "evaluations.csv").exists():
        (out / "evaluations.csv").unlink()
    config.save(out / "config.json")

    start = time.time()
    done_steps = int(_CHECKPOINT.search(checkpoint.name).group(1)) if checkpoint else 0
    first_episode = done_steps // (config.n_envs * 1000)
    venv = normalized_training_env(config, first_episode)
    if checkpoint is None:
        model = build_model(config, venv)
    else:
        model = load_model(checkpoint, config, env=venv)
        model.tensorboard_log = str(out / "tb")
        if config.normalize_observation:
            ObservationNormalizer.load(stats_path(checkpoint)).copy_into(venv)
        buffer = checkpoint.parent / "replay_buffer.npz"
        if config.algo != "ppo" and buffer.exists():
            _load_replay_buffer(model, buffer)
    callback = _bookkeeping_callback(config, start, done_steps)
    remaining = max(0, config.total_steps - model.num_timesteps)
    model.learn(
        total_timesteps=remaining,
        callback=callback,
        reset_num_timesteps=checkpoint is None,
        progress_bar=config.progress_bar,
        tb_log_name="run",
    )
    if callback.last_evaluation != model.num_timesteps:
        callback.evaluate()
    model_path = out / "model.zip"
    save_checkpoint(model, config, model_path)
    wall = time.time() - start
    previous = json.loads((out / "training.json").read_text()) if resume and (out / "training.json").exists() else {}
    record = {
        "config": config.to_dict(),
        "timesteps": int(model.num_timesteps),
        "wall_time_s": float(previous.get("wall_time_s", 0.0)) + wall,
        "invocations": [*previous.get("invocations", []), {"resumed_from": str(checkpoint), "wall_time_s": wall}],
    }
    (out / "training.json").write_text(json.dumps(record, indent=2) + "\n")
    policy = live_policy(model, config)
    venv.close()
    return TrainResult(model_path, int(model.num_timesteps), wall, policy)
