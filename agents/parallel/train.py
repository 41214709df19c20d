"""Massively parallel training with stable-baselines3 on the batched envs of :mod:`agents.parallel.vec`.

:func:`train_parallel` writes into its run folder ``out``:

- ``parallel.json``: the run's :class:`~agents.parallel.config.ParallelConfig` (read back by ``resume``);
- ``config.json``: the :class:`~agents.config.TrainConfig` that loads the models
  (:meth:`ParallelConfig.train_config`), so ``pa10-gym evaluate --policy out/model.zip`` and
  :func:`agents.models.load_policy` load them as any trained agent;
- ``model.zip`` and ``model.obs_norm.npz``: the final stable-baselines3 model and its running
  observation statistics (applied with the floor, ``normalization="floor"``);
- ``checkpoints/step_NNNNNNNNN.zip`` (+ ``.obs_norm.npz``), and for the newest one ``.state.npz``
  (the envs' episode counters and the actions of their current episodes, normalisation, every
  random generator) and for SAC/TD3 ``.replay.npz`` (the replay buffer): plain arrays, for an
  exact resume;
- ``evaluations.csv``: the learning curve, mean scores on the validation seeds of the training
  distribution (``env_id`` with the run's task) after every ``eval_every`` steps, the columns of
  :data:`agents.training.curves.EVALUATION_FIELDS`;
- ``training.json``: steps, updates, wall time and where it went (start-up, collection and
  updates, evaluations, checkpoints, env resets), env steps/s end to end and in collection and updates;
- ``manifest.json``: ``"running"`` from the start, ``"complete"`` with every file's size and
  SHA-256 once the run is done (written last).

Every file is written under a temporary name and renamed into place (:mod:`pa10_gym.files`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.models.algorithms import policy_kwargs
from agents.models.archive import load_model
from agents.models.normalizer import ObservationNormalizer
from agents.models.policy import AgentPolicy, applied_normalizer
from agents.parallel.config import ParallelConfig
from agents.parallel.vec import ParallelEnv, ParallelVecEnv
from agents.training import checkpoints
from agents.training.checkpoints import checkpoint_steps, latest_checkpoint, learner_state, restore_learner_state
from agents.training.curves import EVALUATION_FIELDS, evaluation_scores, read_rows, write_rows
from agents.training.runs import Schedule, finished_steps, prepare_fresh_folder, run_record
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import MANIFEST, write_json, write_manifest
from pa10_gym.scoring import episode_metrics, run_vector_episodes, summarize

__all__ = [
    "EVALUATION_FIELDS",
    "RUN_FILES",
    "ParallelResult",
    "Validation",
    "build_model",
    "latest_checkpoint",
    "make_training_env",
    "train_parallel",
]

#: Files and folders a run writes (a fresh run with ``overwrite`` removes only these).
RUN_FILES = ("parallel.json", "config.json", "model.zip", "model.obs_norm.npz", "evaluations.csv", "training.json",
             MANIFEST, "checkpoints")  # fmt: skip


@dataclass(frozen=True)
class ParallelResult:
    """What a parallel training run produced.

    Attributes:
        model_path: the final model (``out/model.zip``).
        timesteps: env steps trained in total (including those before a resume).
        wall_time_s: wall time of this invocation, start-up and evaluations included [s].
        timing: where this invocation's time went [s]: ``startup``, ``learn`` (collection and
            updates), ``evaluation``, ``checkpoint``, ``resets`` (inside ``learn``).
        policy: the trained agent as a policy on the plain env (what :func:`agents.models.load_policy`
            rebuilds from the saved files).
    """

    model_path: Path
    timesteps: int
    wall_time_s: float
    timing: dict[str, float]
    policy: AgentPolicy | None = field(default=None, repr=False, compare=False)


def make_training_env(config: ParallelConfig, env: ParallelEnv | None = None):
    """The run's training envs: :class:`ParallelVecEnv` in the project's floored ``VecNormalize``.

    Args:
        config: the run's configuration.
        env: the batched envs, if already built (default: ``ParallelEnv`` of ``config``).
    """
    from agents.envs.normalization import FlooredVecNormalize

    if env is None:
        env = ParallelEnv(
            config.env_id,
            config.n_envs,
            config.seed,
            env_kwargs=config.env_kwargs(),
            base_policy=config.base_policy if config.residual else None,
            residual_scale=config.residual_scale,
            observe_base_action=config.observe_base_action,
        )
    return FlooredVecNormalize(
        ParallelVecEnv(env),
        std_floor=config.std_floor,
        kind="floor",
        norm_obs=True,
        norm_reward=config.normalize_reward,
        clip_obs=10.0,
        gamma=config.hyperparameters["gamma"],
    )


def _algorithm(config: ParallelConfig):
    from stable_baselines3 import PPO, SAC, TD3

    if config.agent == "sac-residual":
        from agents.methods.residual_sac import ResidualSAC

        return ResidualSAC
    return {"ppo": PPO, "sac": SAC, "td3": TD3}[config.algo]


def _shrink_last_layer(model, config: ParallelConfig, factor: float) -> None:
    """Scale the actor's last layer by ``factor`` (bias zeroed), so that the initial residual is near zero."""
    import torch

    with torch.no_grad():
        if config.algo == "ppo":
            layer = model.policy.action_net
        elif config.algo == "sac":
            layer = model.policy.actor.mu
        else:
            layer = [m for m in model.policy.actor.mu if isinstance(m, torch.nn.Linear)][-1]
        layer.weight.mul_(factor)
        layer.bias.zero_()
        if config.algo == "td3":
            model.policy.actor_target.load_state_dict(model.policy.actor.state_dict())


def build_model(config: ParallelConfig, venv):
    """A fresh stable-baselines3 model of ``config`` on ``venv`` (residual agents: last layer scaled by 0.01)."""
    train_config = config.train_config()
    kwargs = dict(config.hyperparameters)
    if config.algo == "td3":
        from agents.models.algorithms import action_noise

        kwargs["action_noise"] = action_noise(train_config, venv.action_space)
    if config.agent == "sac-residual":
        kwargs["burn_in_steps"] = config.agent_options["burn_in_steps"]
        kwargs["warmup_noise"] = config.agent_options["warmup_noise"]
    model = _algorithm(config)(
        "MlpPolicy",
        venv,
        policy_kwargs=policy_kwargs(train_config),
        seed=config.seed,
        device=config.resolved_device(),
        verbose=0,
        **kwargs,
    )
    if config.residual:
        _shrink_last_layer(model, config, train_config.residual_init_scale)
    if config.agent == "sac-residual":
        from agents.methods.residual_sac import set_initial_log_std

        set_initial_log_std(model, config.agent_options["log_std_init"])
    return model


# ----------------------------------------------------------------------------------------------
# Validation


class Validation:
    """The periodic evaluation: ``eval_episodes`` validation scenarios of the training distribution, batched.

    One vector env of ``eval_episodes`` envs (``env_id`` with the run's task) runs every episode
    at once (:func:`pa10_gym.scoring.run_vector_episodes`) with the live agent (a frozen copy of
    its statistics, the residual base batched).

    Args:
        config: the run's configuration.
    """

    def __init__(self, config: ParallelConfig) -> None:
        self.config = config
        self.train_config = config.train_config()
        self.seeds = config.validation_seeds()
        self.vector = gym.make_vec(
            config.env_id,
            num_envs=len(self.seeds),
            vectorization_mode="vector_entry_point",
            **config.env_kwargs(),
        )
        self.base = None
        if config.residual:
            from baselines.policy import make_policy

            self.base = make_policy(config.base_policy, self.vector)

    def policy(self, model) -> AgentPolicy:
        """``model`` as a policy of the plain env, with a frozen copy of its training env's statistics."""
        normalizer = applied_normalizer(
            ObservationNormalizer.from_vec_normalize(model.get_vec_normalize_env()), self.train_config
        )
        space = self.vector.single_action_space
        return AgentPolicy(model, self.train_config, normalizer, self.base, space.low, space.high)

    def __call__(self, model) -> dict[str, float]:
        """The scores of ``model``: the columns of ``evaluations.csv`` but ``timesteps`` and ``wall_time_s``."""
        records = run_vector_episodes(self.vector, self.policy(model), self.seeds)
        with np.errstate(invalid="ignore"):  # without obstacles every clearance is +inf
            summary = summarize([episode_metrics(r) for r in records])
        return evaluation_scores(summary)

    def close(self) -> None:
        """Close the validation envs."""
        self.vector.close()


# ----------------------------------------------------------------------------------------------
# Checkpoints


def _training_state(model) -> dict[str, np.ndarray]:
    """What a checkpoint needs beyond the model zip to continue exactly: envs, normalisation, last step, RNGs."""
    envs = {f"env_{k}": v for k, v in model.get_vec_normalize_env().venv.state().items()}
    return {**envs, **learner_state(model)}


def save_checkpoint(model, config: ParallelConfig, path: Path, with_state: bool = True) -> None:
    """Save ``model`` at ``path`` with its observation statistics, and (``with_state``) the training state.

    :func:`agents.training.checkpoints.save_checkpoint` with this trainer's state: the state goes to
    ``<stem>.state.npz`` and, for SAC/TD3, the replay buffer to ``<stem>.replay.npz``; the model
    zip is written last, so a killed save never leaves a model without the rest. Once it is in
    place, the state and replay files of older checkpoints are removed.
    """
    state = _training_state(model) if with_state else None
    checkpoints.save_checkpoint(model, config.train_config(), Path(path), state)


def _restore(checkpoint: Path, config: ParallelConfig, venv):
    """The model of ``checkpoint`` on ``venv``, with envs, statistics, buffers and generators as they were."""
    with np.load(checkpoint.with_name(f"{checkpoint.stem}.state.npz"), allow_pickle=False) as data:
        state = {k: data[k] for k in data.files}
    envs = {k.removeprefix("env_"): v for k, v in state.items() if k.startswith("env_")}
    venv.venv.restore(envs)
    train_config = config.train_config()
    model = load_model(checkpoint, train_config, env=venv)
    restore_learner_state(model, checkpoint, train_config, venv, state)
    return model


# ----------------------------------------------------------------------------------------------
# The run


def _prepare_fresh_folder(out: Path, overwrite: bool) -> None:
    """Refuse a non-empty run folder unless ``overwrite``; with it, remove an earlier run's files."""
    remedy = "pass resume=True to continue the run in it, overwrite=True to replace it, or choose another folder"
    prepare_fresh_folder(out, overwrite, RUN_FILES, remedy, "overwrite")


class _Clock:
    """Wall time per part of a run [s]."""

    def __init__(self) -> None:
        self.parts = {"startup": 0.0, "evaluation": 0.0, "checkpoint": 0.0}

    def add(self, part: str, seconds: float) -> None:
        self.parts[part] = self.parts.get(part, 0.0) + seconds


def _bookkeeping(config: ParallelConfig, out: Path, validation: Validation, clock: _Clock, start: float,
                 start_steps: int, wall_before: float, on_evaluation):  # fmt: skip
    """An SB3 callback that evaluates and checkpoints at the start of a rollout (after the previous update)."""
    from stable_baselines3.common.callbacks import BaseCallback

    curve = out / "evaluations.csv"

    class Bookkeeping(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.schedule = Schedule(config.eval_every, config.checkpoint_every, start_steps)
            self.last_evaluation: int | None = None

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            import torch

            torch.set_num_threads(config.torch_threads)  # the update: large batches

        def _on_rollout_start(self) -> None:
            import torch

            torch.set_num_threads(1)  # collection and evaluation: small batches, where more threads only wait
            if self.schedule.evaluation_due(self.num_timesteps):
                self.evaluate()
            if self.schedule.checkpoint_due(self.num_timesteps):
                self.checkpoint()

        def checkpoint(self) -> None:
            t0 = time.perf_counter()
            save_checkpoint(self.model, config, out / "checkpoints" / f"step_{self.num_timesteps:09d}.zip")
            clock.add("checkpoint", time.perf_counter() - t0)

        def evaluate(self) -> dict[str, float]:
            t0 = time.perf_counter()
            self.last_evaluation = self.num_timesteps
            row: dict[str, Any] = {"timesteps": self.num_timesteps}
            row.update(validation(self.model))
            row["wall_time_s"] = wall_before + time.perf_counter() - start
            write_rows(curve, [*read_rows(curve), row])
            clock.add("evaluation", time.perf_counter() - t0)
            if on_evaluation is not None:
                on_evaluation(row)
            return row

    return Bookkeeping()


def train_parallel(
    config: ParallelConfig,
    out: str | Path,
    resume: bool = False,
    overwrite: bool = False,
    on_evaluation: Callable[[dict[str, float]], None] | None = None,
) -> ParallelResult:
    """Train ``config``'s agent on ``n_envs`` batched envs; with ``resume``, continue from the last checkpoint.

    A resumed run continues exactly as if it had never been interrupted (CPU): the checkpoint
    holds the weights, optimisers, counters, normalisation statistics, the replay buffer (SAC,
    TD3), every random generator, and each env's scenario seed and actions since its episode
    started, which are replayed into fresh envs (:meth:`agents.parallel.vec.ParallelEnv.restore`).
    Resuming a finished run (``total_steps`` reached) changes nothing.

    Args:
        config: the run's configuration.
        out: the run folder.
        resume: continue the run in ``out``.
        overwrite: replace an earlier run in ``out`` (a fresh run refuses a non-empty folder otherwise).
        on_evaluation: called with each row of ``evaluations.csv`` once written; an exception it
            raises ends the run there.

    Raises:
        ConfigurationError: on ``resume`` without a run or a checkpoint in ``out``, or with a
            configuration that differs from the saved one in anything but ``total_steps``.
        OutputError: on a fresh run into a non-empty folder without ``overwrite``.
    """
    import torch

    start = time.perf_counter()
    clock = _Clock()
    torch.set_num_threads(config.torch_threads)
    out = Path(out)
    checkpoint = None
    previous: dict[str, Any] = {}
    if resume:
        saved_path = out / "parallel.json"
        if not saved_path.is_file():
            raise ConfigurationError(f"resume needs a run in {out}, found no parallel.json there")
        saved = ParallelConfig.load(saved_path)
        differ = sorted(
            k for k, v in saved.to_dict().items() if k not in ("total_steps", "eval_every", "checkpoint_every")
            and config.to_dict()[k] != v
        )  # fmt: skip
        if differ:
            raise ConfigurationError(f"resume must keep the saved configuration; these differ: {differ}")
        config = config.with_overrides(eval_every=saved.eval_every, checkpoint_every=saved.checkpoint_every)
        finished = finished_steps(out)
        if finished is not None and finished >= config.total_steps:
            from agents.models.policy import load_policy

            policy = load_policy(out / "model.zip", gym.make(config.env_id), config.train_config(out))
            return ParallelResult(out / "model.zip", finished, 0.0, {}, policy)
        checkpoint = latest_checkpoint(out)
        if checkpoint is None:
            raise ConfigurationError(f"resume needs a checkpoint in {out / 'checkpoints'}, found none")
        if (out / "training.json").is_file():
            previous = run_record(out)
    else:
        _prepare_fresh_folder(out, overwrite)
        out.mkdir(parents=True, exist_ok=True)
    config.save(out / "parallel.json")
    config.train_config(out).save(out / "config.json")
    write_manifest(out, status="running", files=["parallel.json", "config.json"])

    venv = make_training_env(config)
    validation = Validation(config)
    done_steps = 0
    wall_before = 0.0
    if checkpoint is None:
        model = build_model(config, venv)
    else:
        done_steps = checkpoint_steps(checkpoint)
        rows = [r for r in read_rows(out / "evaluations.csv") if int(r["timesteps"]) <= done_steps]
        write_rows(out / "evaluations.csv", rows)  # rows after the checkpoint are written again
        wall_before = float(rows[-1]["wall_time_s"]) if rows else 0.0
        model = _restore(checkpoint, config, venv)
    clock.add("startup", time.perf_counter() - start)
    callback = _bookkeeping(config, out, validation, clock, start, done_steps, wall_before, on_evaluation)
    env = venv.venv.env
    resets_before = env.reset_seconds
    t0 = time.perf_counter()
    model.learn(
        total_timesteps=max(0, config.total_steps - model.num_timesteps),
        callback=callback,
        reset_num_timesteps=checkpoint is None,
    )
    learn = time.perf_counter() - t0 - clock.parts["evaluation"] - clock.parts["checkpoint"]
    clock.add("learn", learn)
    clock.add("resets", env.reset_seconds - resets_before)
    if callback.last_evaluation != model.num_timesteps:
        callback.evaluate()
    final = f"step_{model.num_timesteps:09d}.zip"
    if latest_checkpoint(out) is None or latest_checkpoint(out).name != final:
        callback.checkpoint()  # the final state, so that a longer run can continue from it
    t0 = time.perf_counter()
    save_checkpoint(model, config, out / "model.zip", with_state=False)
    clock.add("checkpoint", time.perf_counter() - t0)
    wall = time.perf_counter() - start
    trained = int(model.num_timesteps) - done_steps
    record = {
        "config": config.to_dict(),
        "timesteps": int(model.num_timesteps),
        "updates": int(model._n_updates),
        "device": config.resolved_device(),
        "wall_time_s": float(previous.get("wall_time_s", 0.0)) + wall,
        "invocations": [
            *previous.get("invocations", []),
            {
                "resumed_from": None if checkpoint is None else checkpoint.name,
                "env_steps": trained,
                "wall_time_s": wall,
                "seconds": dict(clock.parts),
                "env_steps_per_s": trained / wall if wall > 0 else 0.0,
                "collect_update_steps_per_s": trained / clock.parts["learn"] if clock.parts["learn"] > 0 else 0.0,
            },
        ],
    }
    write_json(out / "training.json", record)
    write_manifest(out, status="complete", extra={"timesteps": int(model.num_timesteps)})
    policy = validation.policy(model)
    venv.close()
    return ParallelResult(out / "model.zip", int(model.num_timesteps), wall, dict(clock.parts), policy)
