"""Training of stable-baselines3 agents, from scratch or as residuals on a controller.

:func:`train` writes into ``config.out``:

- ``config.json``: the full configuration (``pa10-gym train --config`` reads it back);
- ``model.zip`` and ``model.obs_norm.npz``: the final model and its observation statistics;
- ``checkpoints/step_NNNNNNNNN.zip`` (+ ``.obs_norm.npz``), and for the newest one the training
  state (``.state.npz``: env actions to replay, normalisation, random generators), for SAC/TD3
  the replay buffer (``.replay.npz``) and for PPO-Lagrangian the Lagrangian's state
  (``.lagrangian.npz``: multiplier, cost value network and its optimiser, running costs), all plain
  arrays, for ``--resume``; BC and DAgger instead keep ``checkpoints/imitation.npz`` (the learner,
  its fit, the generators) and one ``imitation_round_NNN.npz`` per collected round;
- ``evaluations.csv``: the periodic evaluation on validation seeds (the learning curve);
- ``tb/``: tensorboard logs; ``training.json``: steps, updates and wall time;
- ``manifest.json``: ``"running"`` from the start, ``"complete"`` with every file's size and
  SHA-256 once the run is done (written last).

Every file is written under a temporary name and renamed into place (:mod:`pa10_gym.files`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym

from agents.config import TrainConfig
from agents.envs.training_env import training_env_kwargs
from agents.models.policy import AgentPolicy, load_policy
from agents.training.build import build_model, imitate, live_policy, normalized_training_env, start_from_imitation
from agents.training.checkpoints import (
    checkpoint_steps,
    latest_checkpoint,
    read_method_state,
    restore,
    save_checkpoint,
    save_method_state,
    training_state,
)
from agents.training.curves import evaluate_agent, previous_wall_time, read_rows, write_rows
from agents.training.runs import Schedule, prepare_fresh_folder
from agents.training.runs import finished_steps as _finished_steps
from agents.training.runs import run_record as _run_record
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import LOCK, MANIFEST, output_lock, write_json, write_manifest

__all__ = ["RUN_FILES", "TrainResult", "resumable", "train"]


@dataclass(frozen=True)
class TrainResult:
    """What a training run produced.

    Attributes:
        model_path: the final model.
        timesteps: env steps trained in total (including those before a resume).
        wall_time_s: wall time of this invocation [s].
        policy: the trained model as a policy on the plain env (as :func:`~agents.models.policy.load_policy`
            would rebuild it from the saved files).
    """

    model_path: Path
    timesteps: int
    wall_time_s: float
    policy: AgentPolicy | None = field(default=None, repr=False, compare=False)


def _bookkeeping_callback(
    config: TrainConfig,
    start_time: float,
    start_steps: int,
    log,
    last_evaluation: int | None,
    extra=None,
    on_evaluation: Callable[[dict[str, float]], None] | None = None,
    method_state=None,
):
    """An SB3 callback for the periodic evaluation (``evaluations.csv``, tensorboard) and the checkpoints.

    Checkpoints are saved at the start of a rollout, that is after the update of the previous
    one (PPO) or after the gradient steps of the previous env step (SAC, TD3), so a resumed run
    continues with exactly the state an uninterrupted one has there.

    Args:
        config: the run's configuration.
        start_time: ``time.time()`` when this invocation started.
        start_steps: env steps already trained (after a resume).
        log: the training env's action log (:func:`action_log`).
        last_evaluation: env steps of the last evaluation row already written, if any.
        extra: returns more columns of each evaluation row (e.g. the Lagrange multiplier), or ``None``.
        on_evaluation: called with every evaluation row once it is written (may raise to stop the run).
        method_state: returns the training method's own state to checkpoint (plain arrays, written
            before the model: :func:`~agents.training.checkpoints.save_method_state`), or ``None``.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    out = Path(config.out)
    curve = out / "evaluations.csv"

    class Bookkeeping(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.schedule = Schedule(config.eval_every, config.checkpoint_every, start_steps)
            self.wall_before = previous_wall_time(curve)
            self.last_evaluation = last_evaluation

        def _on_step(self) -> bool:
            if self.schedule.evaluation_due(self.num_timesteps):
                self.evaluate()
            return True

        def _on_rollout_start(self) -> None:
            if self.schedule.checkpoint_due(self.num_timesteps):
                self.checkpoint()

        def checkpoint(self) -> Path:
            path = out / "checkpoints" / f"step_{self.num_timesteps:09d}.zip"
            if method_state is not None:
                save_method_state(path, config.method, method_state())
            save_checkpoint(self.model, config, path, training_state(self.model, log))
            return path

        def evaluate(self) -> dict[str, float]:
            self.last_evaluation = self.num_timesteps
            policy = live_policy(self.model, config)
            row = {"timesteps": self.num_timesteps, "wall_time_s": self.wall_before + time.time() - start_time}
            row.update(evaluate_agent(policy, config.env_id, config.validation_seeds(), **training_env_kwargs(config)))
            row.update(extra() if extra is not None else {})
            for key, value in row.items():
                self.logger.record(f"eval/{key}", value)
            write_rows(curve, [*read_rows(curve), row])
            if on_evaluation is not None:
                on_evaluation(row)
            return row

    return Bookkeeping()


#: Files and folders :func:`train` writes into its run folder (``--overwrite`` removes only these).
RUN_FILES = ("config.json", "model.zip", "model.obs_norm.npz", "evaluations.csv", "training.json", MANIFEST,
             "checkpoints", "tb")  # fmt: skip


def _prepare_fresh_folder(out: Path, overwrite: bool) -> None:
    """Refuse a non-empty run folder unless ``overwrite``; with it, remove an earlier run's files."""
    remedy = "pass --resume to continue the run in it, --overwrite to replace it, or choose another --out"
    prepare_fresh_folder(out, overwrite, RUN_FILES, remedy, "--overwrite", ignored=(LOCK,))


def train(
    config: TrainConfig,
    resume: bool = False,
    overwrite: bool = False,
    on_evaluation: Callable[[dict[str, float]], None] | None = None,
) -> TrainResult:
    """Train an agent as ``config`` says; with ``resume``, continue from the last checkpoint.

    ``on_evaluation`` is called with each row of ``evaluations.csv`` once written (the
    hyper-parameter search reports them to its pruner); an exception it raises ends the run there.

    A resumed run continues exactly as if it had never been interrupted: the checkpoint holds the
    weights, optimisers, counters, normalisation statistics, the replay buffer (SAC, TD3), the
    Lagrangian's state (PPO-Lagrangian), every random generator, and the training envs' actions,
    which are replayed into fresh envs; for BC and DAgger, the rounds' data and applied actions
    (replayed likewise), the learner and its fit (:func:`_train_imitation`). Resuming a finished
    run (``total_steps`` reached; for BC and DAgger, which must keep ``total_steps``, done) changes
    nothing.

    The run folder is locked (:func:`pa10_gym.files.output_lock`) from the first check to the last
    file: a second ``train`` (or any writer) of the same folder is refused while this one runs.

    Raises:
        ConfigurationError: on ``resume`` without a checkpoint, or with a configuration that
            differs from the saved one in anything but ``total_steps`` and ``progress_bar`` (BC and
            DAgger: but ``progress_bar``).
        OutputError: on a fresh run into a non-empty folder without ``overwrite``, or while another
            writer holds the run folder's lock.
    """
    with output_lock(config.out, "out"):
        return _train(config, resume, overwrite, on_evaluation)


def _train(
    config: TrainConfig, resume: bool, overwrite: bool, on_evaluation: Callable[[dict[str, float]], None] | None
) -> TrainResult:
    """:func:`train` while its run folder is locked."""
    import torch

    torch.set_num_threads(config.torch_threads)
    out = Path(config.out)
    checkpoint = None
    if resume:
        saved_path = out / "config.json"
        if not saved_path.is_file():
            raise ConfigurationError(f"--resume needs a run in {out}, found no config.json there")
        saved = TrainConfig.load(saved_path)
        ignored = {"total_steps", "progress_bar"}
        differ = {k for k, v in saved.to_dict().items() if k not in ignored and config.to_dict()[k] != v}
        if differ:
            raise ConfigurationError(f"--resume must keep the saved configuration; these differ: {sorted(differ)}")
        imitation = config.method in IMITATION_METHODS
        if imitation and saved.total_steps != config.total_steps:
            raise ConfigurationError(
                f"--resume of agent {config.agent!r} must keep total_steps (it sets the data of every round); "
                f"saved {saved.total_steps}, got {config.total_steps}"
            )
        finished = _finished_steps(out)
        if finished is not None and (imitation or finished >= config.total_steps):
            env = gym.make(config.env_id)
            return TrainResult(out / "model.zip", finished, 0.0, load_policy(out / "model.zip", env, config))
        checkpoint = _imitation_checkpoint(out) if imitation else latest_checkpoint(out)
        if checkpoint is None:
            raise ConfigurationError(f"--resume needs a checkpoint in {out / 'checkpoints'}, found none")
    else:
        _prepare_fresh_folder(out, overwrite)
        out.mkdir(parents=True, exist_ok=True)
    config.save(out / "config.json")
    write_manifest(out, status="running", files=["config.json"])

    start = time.time()
    if config.method in IMITATION_METHODS:
        return _train_imitation(config, start, checkpoint, on_evaluation)
    venv = normalized_training_env(config)
    log = venv.venv
    done_steps = 0
    last_evaluation = None
    if checkpoint is None:
        model = build_model(config, venv)
        if config.method == "ppo-bc":
            start_from_imitation(model, venv, config, imitate(config))
    else:
        done_steps = checkpoint_steps(checkpoint)
        rows = [r for r in read_rows(out / "evaluations.csv") if int(r["timesteps"]) <= done_steps]
        write_rows(out / "evaluations.csv", rows)  # rows of steps after the checkpoint are written again
        last_evaluation = int(rows[-1]["timesteps"]) if rows else None
        model = restore(checkpoint, config, venv, log)
    callbacks = []
    extra = method_state = None
    if config.method == "lagrangian":
        from agents.methods.lagrangian import LagrangianCallback, LagrangianConfig

        lagrangian = LagrangianCallback(LagrangianConfig(**config.agent_options))
        callbacks.append(lagrangian)
        method_state = lagrangian.state_arrays
        if checkpoint is not None:
            obs_dim = int(math.prod(venv.observation_space.shape))
            what = f"lagrangian state of {checkpoint}"
            lagrangian.load_state_arrays(read_method_state(checkpoint, config.method), obs_dim, config.n_envs, what)

        def extra() -> dict[str, float]:
            return {"lagrange_multiplier": lagrangian.multiplier}

    callback = _bookkeeping_callback(
        config, start, done_steps, log, last_evaluation, extra, on_evaluation, method_state
    )
    remaining = max(0, config.total_steps - model.num_timesteps)
    model.learn(
        total_timesteps=remaining,
        callback=[*callbacks, callback],
        reset_num_timesteps=checkpoint is None,
        progress_bar=config.progress_bar,
        tb_log_name="run",
    )
    if callback.last_evaluation != model.num_timesteps:
        callback.evaluate()
    if latest_checkpoint(out) is None or latest_checkpoint(out).name != f"step_{model.num_timesteps:09d}.zip":
        callback.checkpoint()  # the final state, so that a longer run can continue from it
    model_path = out / "model.zip"
    save_checkpoint(model, config, model_path)
    wall = time.time() - start
    previous = _run_record(out) if resume and (out / "training.json").exists() else {}
    record = {
        "config": config.to_dict(),
        "timesteps": int(model.num_timesteps),
        "updates": int(model._n_updates),
        "wall_time_s": float(previous.get("wall_time_s", 0.0)) + wall,
        "invocations": [*previous.get("invocations", []), {"resumed_from": str(checkpoint), "wall_time_s": wall}],
    }
    write_json(out / "training.json", record)
    write_manifest(out, status="complete", extra={"timesteps": int(model.num_timesteps)})
    policy = live_policy(model, config)
    venv.close()
    return TrainResult(model_path, int(model.num_timesteps), wall, policy)


#: The methods :func:`_train_imitation` trains.
IMITATION_METHODS = ("bc", "dagger")


def _imitation_checkpoint(out: Path) -> Path | None:
    """The progress file of the imitation run in ``out`` (:data:`~agents.methods.imitation.IMITATION_STATE`), if any."""
    from agents.methods.imitation import IMITATION_STATE, has_progress

    return out / "checkpoints" / IMITATION_STATE if has_progress(out / "checkpoints") else None


def resumable(out: str | Path) -> bool:
    """Whether the run folder ``out`` holds a checkpoint that ``train(config, resume=True)`` continues from."""
    out = Path(out)
    return (out / "config.json").is_file() and (
        latest_checkpoint(out) is not None or _imitation_checkpoint(out) is not None
    )


def _train_imitation(
    config: TrainConfig,
    start: float,
    checkpoint: Path | None = None,
    on_evaluation: Callable[[dict[str, float]], None] | None = None,
) -> TrainResult:
    """Train a BC or DAgger agent on about ``total_steps`` env steps of data, saved as a PPO model with its statistics.

    Each round collects whole episodes in every env (a round of part of an episode would never
    show the learner the rest of the task): ``ceil(total_steps / (n_envs * rounds * T))`` episodes
    of ``T`` steps, at least one.

    With ``checkpoint_every`` > 0 the progress is checkpointed in ``checkpoints/`` after each
    round's collection and each epoch of each fit (the rounds' data once, the learner, its fit and
    the generators each time: :func:`~agents.methods.imitation.train_dagger`); with
    ``checkpoint`` (the progress file) the run continues from there exactly.

    ``evaluations.csv`` gets one row (validation seeds) at the number of samples, passed to
    ``on_evaluation`` once written (before the run's last files, so that an exception it raises
    ends the run unfinished, as :func:`train`'s other runs); ``training.json`` also holds the loss of
    each epoch of each round and the rounds' ``beta``.
    """
    out = Path(config.out)
    rounds = config.agent_options.get("rounds", 1) if config.method == "dagger" else 1
    episode = gym.spec(config.env_id).max_episode_steps
    per_round = episode * max(1, math.ceil(config.total_steps / (config.n_envs * rounds * episode)))
    folder = out / "checkpoints" if config.checkpoint_every or checkpoint is not None else None
    result = imitate(config, per_round, folder, resume=checkpoint is not None)
    venv = normalized_training_env(config)
    model = build_model(config, venv)
    start_from_imitation(model, venv, config, result)
    model.num_timesteps = len(result.data)
    model.start_time = time.time_ns()  # as learn() would set it (the model is saved without learning)
    model_path = out / "model.zip"
    save_checkpoint(model, config, model_path)
    policy = live_policy(model, config)
    earlier = result.earlier_wall_time_s
    row = {"timesteps": model.num_timesteps, "wall_time_s": earlier + time.time() - start}
    row.update(evaluate_agent(policy, config.env_id, config.validation_seeds(), **training_env_kwargs(config)))
    write_rows(out / "evaluations.csv", [row])
    if on_evaluation is not None:
        on_evaluation(row)
    wall = time.time() - start
    record = {
        "config": config.to_dict(),
        "timesteps": int(model.num_timesteps),
        "wall_time_s": earlier + wall,
        "losses": result.losses,
        "betas": result.betas,
        "invocations": [{"resumed_from": str(checkpoint), "wall_time_s": wall}],
    }
    write_json(out / "training.json", record)
    write_manifest(out, status="complete", extra={"timesteps": int(model.num_timesteps)})
    venv.close()
    return TrainResult(model_path, int(model.num_timesteps), wall, policy)
