"""The trainers a study trains its learned agents with, behind one interface.

A trainer turns a learned agent, its training distribution (:class:`~agents.study.config.TrainingDistribution`)
and a seed into a run configuration (a JSON dict, part of the trial's key), and trains (or resumes) that
run in a run folder. The study reads nothing from a trainer but the files every trainer of the project
writes into its run folder:

- ``model.zip`` (with its ``config.json``): the trained agent, loaded by :func:`agents.registry.make_named_policy`;
- ``training.json``: ``timesteps`` trained and the trainer's ``wall_time_s``;
- ``evaluations.csv``: the learning curve (``timesteps``, ``wall_time_s``, ``return_mean`` on the
  validation scenarios :attr:`Trainer.validation` names);
- ``manifest.json``: ``"complete"`` once the run is done (:mod:`pa10_gym.files`).

The trainers (:data:`TRAINERS`):

- ``"sb3"``: :func:`agents.training.loop.train` (``pa10-gym train``) with a
  :class:`~agents.config.TrainConfig`; every named agent, the distribution's settings as
  ``env_options`` (on top of the agent's own, such as PPO-Lagrangian's ``clearance_weight = 0``),
  validation on the training distribution itself (env, settings and task).
- ``"parallel"``: the massively parallel trainer ``agents.parallel`` (``train_parallel`` with a
  ``ParallelConfig``), where the checkout has it: thousands of batched envs, the distribution's settings
  as ``env_options``, validation on the training distribution itself (env, settings and task). Its
  device is the CPU unless the agent's ``config`` says otherwise, so a study's numbers do not depend
  on whether the machine has a GPU.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pa10_gym.errors import ConfigurationError
from pa10_gym.files import read_manifest

__all__ = ["TRAINERS", "Trainer", "finished_steps"]


@dataclass(frozen=True)
class Trainer:
    """One way of training a learned agent.

    Attributes:
        name: the trainer's name (``[agents.X] trainer``).
        resolve: ``(agent, distribution, seed, total_steps, eval_every, eval_episodes, config) -> run
            configuration``: the full, validated configuration (JSON-ready, no output folder), from
            the study's values and the agent's ``config`` table; raises ``ConfigurationError``.
        validation: run configuration -> ``(env_id, settings, task, seeds)`` of its learning curve's
            validation episodes (``task``: ``"env"`` or ``"mixed"``).
        train: ``(run configuration, run folder)``: train the run there, or resume it where it was left.
        total_steps: run configuration -> its training budget [env steps].
    """

    name: str
    resolve: Callable[..., dict[str, Any]]
    validation: Callable[[dict[str, Any]], tuple[str, dict[str, Any], str, list[int]]]
    train: Callable[[dict[str, Any], Path], None]
    total_steps: Callable[[dict[str, Any]], int]


def finished_steps(folder: Path) -> int | None:
    """Env steps of the finished run in ``folder`` (its manifest says complete, its model exists), else ``None``."""
    folder = Path(folder)
    manifest = read_manifest(folder) if folder.is_dir() else None
    if manifest is None or manifest.get("status") != "complete" or not (folder / "model.zip").is_file():
        return None
    try:
        return int(json.loads((folder / "training.json").read_text())["timesteps"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _fixed(trainer: str, agent: str, config: dict[str, Any], keys: tuple[str, ...]) -> None:
    fixed = sorted(set(config) & set(keys))
    if fixed:
        raise ConfigurationError(
            f"agents.{agent}.config must not set {fixed} (the study sets them for trainer {trainer!r})"
        )


# ---------------------------------------------------------------------------------------------- sb3
_SB3_SET = ("algo", "mode", "agent", "seed", "total_steps", "out", "progress_bar", "env_id", "training_task")


def _sb3_resolve(agent, distribution, seed, total_steps, eval_every, eval_episodes, config) -> dict[str, Any]:
    from agents.config import TrainConfig

    _fixed("sb3", agent, config, _SB3_SET)
    own = config.get("env_options", {})
    if isinstance(own, dict):
        clash = sorted(set(own) & set(distribution.settings))
        if clash:
            raise ConfigurationError(
                f"agents.{agent}.config.env_options must not set {clash} (training.{distribution.name} sets them)"
            )
        own = {**own, **distribution.settings}
    values = {
        "env_id": distribution.env_id,
        "training_task": distribution.task,
        "total_steps": total_steps,
        "seed": seed,
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        "progress_bar": False,
        "out": "unused",
        **config,
        "env_options": own,  # TrainConfig refuses one that is not a dict, with its message
    }
    data = TrainConfig.for_agent(agent, **values).to_dict()
    data.pop("out")
    return data


def _sb3_validation(data: dict[str, Any]) -> tuple[str, dict[str, Any], str, list[int]]:
    from agents.config import TrainConfig

    config = TrainConfig.from_dict({**data, "out": "unused"})
    return config.env_id, dict(config.env_options), config.training_task, config.validation_seeds()


def _sb3_train(data: dict[str, Any], out: Path) -> None:
    from agents.config import TrainConfig
    from agents.training.loop import resumable, train

    config = TrainConfig.from_dict({**data, "out": str(out)})
    if resumable(out):
        train(config, resume=True)
    else:
        train(config, overwrite=True)


# ---------------------------------------------------------------------------------------------- parallel
_PARALLEL_SET = ("agent", "env_id", "total_steps", "seed", "training_task", "env_options", "obstacle_count")


def _parallel_modules():
    try:
        from agents.parallel.config import ParallelConfig
        from agents.parallel.train import latest_checkpoint, train_parallel
    except ImportError as error:
        raise ConfigurationError(
            f"trainer 'parallel' needs agents.parallel (the massively parallel trainer), which cannot be imported "
            f"here: {error}"
        ) from error
    return ParallelConfig, train_parallel, latest_checkpoint


def _parallel_resolve(agent, distribution, seed, total_steps, eval_every, eval_episodes, config) -> dict[str, Any]:
    ParallelConfig, _, _ = _parallel_modules()
    _fixed("parallel", agent, config, _PARALLEL_SET)
    values = {
        "device": "cpu",
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        **config,
        "agent": agent,
        "env_id": distribution.env_id,
        "total_steps": total_steps,
        "seed": seed,
        "training_task": distribution.task,
        "env_options": dict(distribution.settings),
    }
    return ParallelConfig(**values).to_dict()


def _parallel_validation(data: dict[str, Any]) -> tuple[str, dict[str, Any], str, list[int]]:
    ParallelConfig, _, _ = _parallel_modules()
    config = ParallelConfig.from_dict(data)
    return config.env_id, dict(config.env_options), config.training_task, config.validation_seeds()


def _parallel_train(data: dict[str, Any], out: Path) -> None:
    ParallelConfig, train_parallel, latest_checkpoint = _parallel_modules()
    config = ParallelConfig.from_dict(data)
    resume = (out / "parallel.json").is_file() and latest_checkpoint(out) is not None
    train_parallel(config, out, resume=resume, overwrite=not resume)


#: The trainers by name.
TRAINERS: dict[str, Trainer] = {
    "sb3": Trainer("sb3", _sb3_resolve, _sb3_validation, _sb3_train, lambda data: int(data["total_steps"])),
    "parallel": Trainer(
        "parallel", _parallel_resolve, _parallel_validation, _parallel_train, lambda data: int(data["total_steps"])
    ),
}
