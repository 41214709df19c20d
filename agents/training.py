"""Training of stable-baselines3 agents, from scratch or as residuals on a controller.

:func:`train` writes into ``config.out``:

- ``config.json``: the full configuration (``pa10-gym train --config`` reads it back);
- ``model.zip`` and ``model.obs_norm.npz``: the final model and its observation statistics;
- ``checkpoints/step_NNNNNNNNN.zip`` (+ ``.obs_norm.npz``), and for the newest one the training
  state (``.state.npz``: env actions to replay, normalisation, random generators) and for SAC/TD3
  the replay buffer (``.replay.npz``), all plain arrays, for ``--resume``;
- ``evaluations.csv``: the periodic evaluation on validation seeds (the learning curve);
- ``tb/``: tensorboard logs; ``training.json``: steps, updates and wall time;
- ``manifest.json``: ``"running"`` from the start, ``"complete"`` with every file's size and
  SHA-256 once the run is done (written last).

Every file is written under a temporary name and renamed into place (:mod:`pa10_gym.files`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.config import TrainConfig
from agents.envs import base_policy_of, make_training_env, training_env_kwargs
from agents.models import (
    AgentPolicy,
    ObservationNormalizer,
    action_noise,
    algorithm_class,
    applied_normalizer,
    load_model,
    load_policy,
    policy_kwargs,
    stats_path,
)
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import (
    MANIFEST,
    OutputError,
    atomic_write,
    read_manifest,
    write_json,
    write_manifest,
    write_npz,
    write_text,
)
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
    if config.method == "sac-residual":
        from agents.residual_rl import ResidualSAC

        cls = ResidualSAC
        kwargs["burn_in_steps"] = config.agent_options["burn_in_steps"]
        kwargs["warmup_noise"] = config.agent_options["warmup_noise"]
    model = cls(
        "MlpPolicy",
        venv,
        policy_kwargs=policy_kwargs(config),
        tensorboard_log=str(Path(config.out) / "tb"),
        seed=config.seed,
        device="cpu",
        verbose=0,
        **kwargs,
    )
    if config.residual:
        _shrink_last_layer(model, config)
    if config.method == "sac-residual":
        from agents.residual_rl import set_initial_log_std

        set_initial_log_std(model, config.agent_options["log_std_init"])
    return model


def _replay_buffer_arrays(model) -> dict[str, np.ndarray]:
    buffer = model.replay_buffer
    end = buffer.buffer_size if buffer.full else buffer.pos
    names = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
    arrays = {name: getattr(buffer, name)[:end] for name in names}
    return {**arrays, "pos": np.array(buffer.pos), "full": np.array(buffer.full)}


def _load_replay_buffer(model, path: Path) -> None:
    buffer = model.replay_buffer
    with np.load(path, allow_pickle=False) as data:
        end = data["observations"].shape[0]
        if end > buffer.buffer_size:
            raise ConfigurationError(
                f"replay buffer {path} holds {end} transitions, over buffer_size {buffer.buffer_size}"
            )
        for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
            getattr(buffer, name)[:end] = data[name]
        buffer.pos = int(data["pos"])
        buffer.full = bool(data["full"])


def _action_log(venv):
    """A ``VecEnvWrapper`` that records every action batch sent to ``venv``, and replays them.

    The training envs are deterministic given their reset seeds and actions, so replaying the
    recorded actions into a fresh copy of the envs puts every env (scenario, arm, episode and
    seed counters, the residual base's internal state) exactly where it was at a checkpoint.
    """
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ActionLog(VecEnvWrapper):
        def __init__(self) -> None:
            super().__init__(venv)
            self.actions: list[np.ndarray] = []

        def reset(self):
            return self.venv.reset()

        def step_async(self, actions: np.ndarray) -> None:
            self.actions.append(np.array(actions, copy=True))
            self.venv.step_async(actions)

        def step_wait(self):
            return self.venv.step_wait()

        def history(self) -> np.ndarray:
            """The recorded actions, ``(T, n_envs, n)``."""
            if not self.actions:
                return np.zeros((0, self.num_envs, self.action_space.shape[0]), dtype=np.float32)
            return np.stack(self.actions)

        def replay(self, seed: int, actions: np.ndarray) -> np.ndarray:
            """Reset with ``seed`` as the model did at the start, step through ``actions``; the last raw observation."""
            self.venv.seed(seed)
            obs = self.venv.reset()
            for batch in actions:
                self.venv.step_async(batch)
                obs = self.venv.step_wait()[0]
            self.actions = list(actions)
            return obs

    return ActionLog()


def _rng_state(model) -> dict[str, np.ndarray]:
    """Every random generator that training draws from, as plain arrays: torch, numpy, Python, the action space."""
    import random

    import torch

    _, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002  (the global generator SB3 draws from)
    _, internal, gauss_next = random.getstate()
    space_state = model.action_space.np_random.bit_generator.state
    return {
        "rng_torch": torch.get_rng_state().numpy(),
        "rng_numpy_keys": np.asarray(keys),
        "rng_numpy_scalars": np.array([pos, has_gauss, cached], dtype=np.float64),
        "rng_python": np.array(internal, dtype=np.uint64),
        "rng_python_gauss": np.array(np.nan if gauss_next is None else gauss_next),
        "rng_action_space": np.array(json.dumps(space_state, default=str)),
    }


def _set_rng_state(model, state) -> None:
    import random

    import torch

    torch.set_rng_state(torch.from_numpy(np.array(state["rng_torch"], dtype=np.uint8)))
    pos, has_gauss, cached = state["rng_numpy_scalars"]
    np.random.set_state(  # noqa: NPY002
        ("MT19937", np.array(state["rng_numpy_keys"], dtype=np.uint32), int(pos), int(has_gauss), cached)
    )
    gauss = float(state["rng_python_gauss"])
    random.setstate((3, tuple(int(v) for v in state["rng_python"]), None if np.isnan(gauss) else gauss))
    space_state = json.loads(str(state["rng_action_space"]))
    inner = space_state["state"]
    space_state["state"] = {k: int(v) for k, v in inner.items()}
    model.action_space.np_random.bit_generator.state = space_state


def _training_state(model, log) -> dict[str, np.ndarray]:
    """What a checkpoint needs beyond the model zip to continue exactly: env replay, normalisation, RNGs."""
    venv = model.get_vec_normalize_env()
    state = {
        "actions": log.history(),
        "returns": np.asarray(venv.returns),
        "old_obs": np.asarray(venv.old_obs),
        "ret_mean": np.asarray(venv.ret_rms.mean),
        "ret_var": np.asarray(venv.ret_rms.var),
        "ret_count": np.array(venv.ret_rms.count),
        "last_obs": np.asarray(model._last_obs),
        "last_episode_starts": np.asarray(model._last_episode_starts),
        **_rng_state(model),
    }
    if getattr(model, "_last_original_obs", None) is not None:
        state["last_original_obs"] = np.asarray(model._last_original_obs)
    return state


def _state_path(checkpoint: Path, kind: str) -> Path:
    return checkpoint.with_name(f"{checkpoint.stem}.{kind}.npz")


def _bookkeeping_callback(
    config: TrainConfig,
    start_time: float,
    start_steps: int,
    log,
    last_evaluation: int | None,
    extra=None,
    on_evaluation: Callable[[dict[str, float]], None] | None = None,
):
    """An SB3 callback for the periodic evaluation (``evaluations.csv``, tensorboard) and the checkpoints.

    Checkpoints are saved at the start of a rollout, that is after the update of the previous
    one (PPO) or after the gradient steps of the previous env step (SAC, TD3), so a resumed run
    continues with exactly the state an uninterrupted one has there.

    Args:
        config: the run's configuration.
        start_time: ``time.time()`` when this invocation started.
        start_steps: env steps already trained (after a resume).
        log: the training env's action log (:func:`_action_log`).
        last_evaluation: env steps of the last evaluation row already written, if any.
        extra: returns more columns of each evaluation row (e.g. the Lagrange multiplier), or ``None``.
        on_evaluation: called with every evaluation row once it is written (may raise to stop the run).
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
            self.last_evaluation = last_evaluation

        def _on_step(self) -> bool:
            steps = self.num_timesteps
            if config.eval_every and steps >= self.next_eval:
                self.evaluate()
                self.next_eval = _next_multiple(steps, config.eval_every)
            return True

        def _on_rollout_start(self) -> None:
            steps = self.num_timesteps
            if config.checkpoint_every and steps >= self.next_checkpoint and steps > start_steps:
                self.checkpoint()
                self.next_checkpoint = _next_multiple(steps, config.checkpoint_every)

        def checkpoint(self) -> Path:
            path = out / "checkpoints" / f"step_{self.num_timesteps:09d}.zip"
            save_checkpoint(self.model, config, path, _training_state(self.model, log))
            return path

        def evaluate(self) -> dict[str, float]:
            self.last_evaluation = self.num_timesteps
            policy = live_policy(self.model, config)
            row = {"timesteps": self.num_timesteps, "wall_time_s": self.wall_before + time.time() - start_time}
            row.update(evaluate_agent(policy, config.env_id, config.validation_seeds()))
            row.update(extra() if extra is not None else {})
            for key, value in row.items():
                self.logger.record(f"eval/{key}", value)
            _write_rows(curve, [*_read_rows(curve), row])
            if on_evaluation is not None:
                on_evaluation(row)
            return row

    return Bookkeeping()


def _read_rows(curve: Path) -> list[dict[str, str]]:
    if not curve.exists():
        return []
    with curve.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _write_rows(curve: Path, rows: list[dict[str, Any]]) -> None:
    """Rewrite ``evaluations.csv`` with ``rows`` (atomically)."""
    text = io.StringIO()
    extra = sorted({key for row in rows for key in row} - set(EVALUATION_FIELDS))  # e.g. lagrange_multiplier
    writer = csv.DictWriter(text, fieldnames=[*EVALUATION_FIELDS, *extra], lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(curve, text.getvalue())


def _next_multiple(steps: int, every: int) -> int:
    return (steps // every + 1) * every if every else 0


def _previous_wall_time(curve: Path) -> float:
    rows = _read_rows(curve)
    return float(rows[-1]["wall_time_s"]) if rows else 0.0


def normalized_training_env(config: TrainConfig, first_episode: int = 0, envs=None):
    """The run's training VecEnv (:func:`~agents.envs.make_training_env`) behind an action log, in ``VecNormalize``.

    ``envs``, if given, replaces :func:`~agents.envs.make_training_env`'s VecEnv (the training
    benchmark puts the per-env ``DummyVecEnv`` path behind the same wrappers).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.normalization import FlooredVecNormalize

    options = {
        "norm_obs": config.normalize_observation,
        "norm_reward": config.normalize_reward,
        "clip_obs": 10.0,
        "gamma": config.algorithm_kwargs()["gamma"],
    }
    venv = _action_log(make_training_env(config, first_episode) if envs is None else envs)
    if config.normalization == "running":
        return VecNormalize(venv, **options)
    return FlooredVecNormalize(venv, std_floor=config.std_floor, kind=config.normalization, **options)


def live_policy(model, config: TrainConfig) -> AgentPolicy:
    """The model being trained as an :class:`AgentPolicy`, with a frozen copy of its statistics."""
    venv = model.get_vec_normalize_env()
    normalizer = ObservationNormalizer.from_vec_normalize(venv) if config.normalize_observation else None
    normalizer = applied_normalizer(normalizer, config)
    env = gym.make(config.env_id)
    return AgentPolicy(
        model, config, normalizer, base_policy_of(config, env), env.action_space.low, env.action_space.high
    )


def save_checkpoint(model, config: TrainConfig, path: Path, state: dict[str, np.ndarray] | None = None) -> None:
    """Save ``model`` at ``path`` with its observation statistics, and the training ``state`` if given.

    ``state`` (see :func:`_training_state`) goes to ``<stem>.state.npz``; for SAC/TD3 the replay
    buffer goes to ``<stem>.replay.npz``. Each file is written under a temporary name and renamed
    into place, the model last, so a process killed during the save never leaves a model file
    without the rest, nor a partial model file that :func:`latest_checkpoint` would pick. Once the
    model is in place, the state and replay files of older checkpoints are removed (only the newest
    is needed to resume; their models and statistics stay).
    """
    path = Path(path)
    venv = model.get_vec_normalize_env()
    if config.normalize_observation:
        stats = ObservationNormalizer.from_vec_normalize(venv)
        stats.save(stats_path(path))
    if state is not None:
        write_npz(_state_path(path, "state"), **state)
        if config.algo != "ppo":
            write_npz(_state_path(path, "replay"), **_replay_buffer_arrays(model))
    atomic_write(path, model.save)
    if state is not None:
        for older in path.parent.glob("step_*.*.npz"):
            if older.name.split(".")[0] < path.stem and older.name.split(".")[1] in ("state", "replay"):
                older.unlink()


def latest_checkpoint(out: Path) -> Path | None:
    """The checkpoint with the most steps in ``out/checkpoints`` that can be resumed from, or ``None``."""
    found = sorted(p for p in (Path(out) / "checkpoints").glob("step_*.zip") if _CHECKPOINT.search(p.name))
    resumable = [p for p in found if _state_path(p, "state").exists()]
    return resumable[-1] if resumable else None


#: Files and folders :func:`train` writes into its run folder (``--overwrite`` removes only these).
RUN_FILES = ("config.json", "model.zip", "model.obs_norm.npz", "evaluations.csv", "training.json", MANIFEST,
             "checkpoints", "tb")  # fmt: skip


def _prepare_fresh_folder(out: Path, overwrite: bool) -> None:
    """Refuse a non-empty run folder unless ``overwrite``; with it, remove an earlier run's files."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"out must be a folder, got the existing file {out}")
    present = sorted(p.name for p in out.iterdir()) if out.exists() else []
    if not present:
        return
    if not overwrite:
        raise OutputError(
            f"out {out} is not empty (holds {present[:5]}); pass --resume to continue the run in it, "
            "--overwrite to replace it, or choose another --out"
        )
    foreign = [name for name in present if name not in RUN_FILES]
    if foreign:
        raise OutputError(f"out {out} holds files that are not a run's ({foreign[:5]}); --overwrite leaves it alone")
    for name in present:
        target = out / name
        shutil.rmtree(target) if target.is_dir() else target.unlink()


def _finished_steps(out: Path) -> int | None:
    """Steps of the finished run in ``out`` (its manifest says complete), else ``None``."""
    manifest = read_manifest(out)
    if manifest is None or manifest.get("status") != "complete" or not (out / "model.zip").is_file():
        return None
    return int(json.loads((out / "training.json").read_text())["timesteps"])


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
    weights, optimisers, counters, normalisation statistics, the replay buffer (SAC, TD3), every
    random generator, and the training envs' actions, which are replayed into fresh envs. Resuming
    a finished run (``total_steps`` reached) changes nothing.

    Raises:
        ConfigurationError: on ``resume`` without a checkpoint, or with a configuration that
            differs from the saved one in anything but ``total_steps`` and ``progress_bar``.
        OutputError: on a fresh run into a non-empty folder without ``overwrite``.
    """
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
        if config.method in ("bc", "dagger", "lagrangian"):
            raise ConfigurationError(
                f"--resume is not available for agent {config.agent!r} (its method {config.method!r} keeps "
                "state outside the checkpoints); start a fresh run"
            )
        finished = _finished_steps(out)
        if finished is not None and finished >= config.total_steps:
            env = gym.make(config.env_id)
            return TrainResult(out / "model.zip", finished, 0.0, load_policy(out / "model.zip", env, config))
        checkpoint = latest_checkpoint(out)
        if checkpoint is None:
            raise ConfigurationError(f"--resume needs a checkpoint in {out / 'checkpoints'}, found none")
    else:
        _prepare_fresh_folder(out, overwrite)
        out.mkdir(parents=True, exist_ok=True)
    config.save(out / "config.json")
    write_manifest(out, status="running", files=["config.json"])

    start = time.time()
    if config.method in ("bc", "dagger"):
        return _train_imitation(config, start)
    venv = normalized_training_env(config)
    log = venv.venv
    done_steps = 0
    last_evaluation = None
    if checkpoint is None:
        model = build_model(config, venv)
        if config.method == "ppo-bc":
            _start_from_imitation(model, venv, config, _imitate(config))
    else:
        done_steps = int(_CHECKPOINT.search(checkpoint.name).group(1))
        rows = [r for r in _read_rows(out / "evaluations.csv") if int(r["timesteps"]) <= done_steps]
        _write_rows(out / "evaluations.csv", rows)  # rows of steps after the checkpoint are written again
        last_evaluation = int(rows[-1]["timesteps"]) if rows else None
        model = _restore(checkpoint, config, venv, log)
    callbacks = []
    extra = None
    if config.method == "lagrangian":
        from agents.lagrangian import LagrangianCallback, LagrangianConfig

        lagrangian = LagrangianCallback(LagrangianConfig(**config.agent_options))
        callbacks.append(lagrangian)

        def extra() -> dict[str, float]:
            return {"lagrange_multiplier": lagrangian.multiplier}

    callback = _bookkeeping_callback(config, start, done_steps, log, last_evaluation, extra, on_evaluation)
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
    previous = json.loads((out / "training.json").read_text()) if resume and (out / "training.json").exists() else {}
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


def _imitate(config: TrainConfig, data_steps: int | None = None):
    """BC or DAgger of ``config``'s agent with ``config.base_policy`` as the expert, on the native vector env.

    The first round's envs reset with the run's training seeds ``config.training_seed(i, 0)``.

    Args:
        config: the run's configuration (seed, envs, network, floor, task, the method's options).
        data_steps: vector-env steps per round (``None``: the ``steps`` option).
    """
    from agents.imitation import train_dagger
    from agents.imitation_config import BCConfig, DAggerConfig
    from baselines.policy import make_policy

    options = dict(config.agent_options)
    rounds = {k: options.pop(k) for k in ("rounds", "rampdown_rounds") if k in options}
    if data_steps is not None:
        options["steps"] = data_steps
    bc = BCConfig(seed=config.seed, n_envs=config.n_envs, std_floor=config.std_floor, **options)
    return train_dagger(
        config.env_id,
        lambda venv: make_policy(config.base_policy, venv),
        bc,
        DAggerConfig(**rounds) if config.method == "dagger" else DAggerConfig(rounds=1),
        net_arch=config.net_arch,
        log_std_init=config.log_std_init,
        seeds=[config.training_seed(i, 0) for i in range(config.n_envs)],
        env_kwargs=training_env_kwargs(config),
    )


def _start_from_imitation(model, venv, config: TrainConfig, result) -> None:
    """Put the imitation ``result`` into the PPO ``model``: weights, normalisation, and the initial log std."""
    import torch

    model.policy.load_state_dict(result.policy.state_dict())
    result.normalizer.copy_into(venv)
    with torch.no_grad():
        model.policy.log_std.fill_(config.log_std_init)


def _train_imitation(config: TrainConfig, start: float) -> TrainResult:
    """Train a BC or DAgger agent on about ``total_steps`` env steps of data, saved as a PPO model with its statistics.

    Each round collects whole episodes in every env (a round of part of an episode would never
    show the learner the rest of the task): ``ceil(total_steps / (n_envs * rounds * T))`` episodes
    of ``T`` steps, at least one.

    ``evaluations.csv`` gets one row (validation seeds) at the number of samples; ``training.json``
    also holds the loss of each epoch of each round and the rounds' ``beta``.
    """
    out = Path(config.out)
    rounds = config.agent_options.get("rounds", 1) if config.method == "dagger" else 1
    episode = gym.spec(config.env_id).max_episode_steps
    per_round = episode * max(1, math.ceil(config.total_steps / (config.n_envs * rounds * episode)))
    result = _imitate(config, per_round)
    venv = normalized_training_env(config)
    model = build_model(config, venv)
    _start_from_imitation(model, venv, config, result)
    model.num_timesteps = len(result.data)
    model.start_time = time.time_ns()  # as learn() would set it (the model is saved without learning)
    model_path = out / "model.zip"
    save_checkpoint(model, config, model_path)
    policy = live_policy(model, config)
    row = {"timesteps": model.num_timesteps, "wall_time_s": time.time() - start}
    row.update(evaluate_agent(policy, config.env_id, config.validation_seeds()))
    _write_rows(out / "evaluations.csv", [row])
    wall = time.time() - start
    record = {
        "config": config.to_dict(),
        "timesteps": int(model.num_timesteps),
        "wall_time_s": wall,
        "losses": result.losses,
        "betas": result.betas,
    }
    write_json(out / "training.json", record)
    write_manifest(out, status="complete", extra={"timesteps": int(model.num_timesteps)})
    venv.close()
    return TrainResult(model_path, int(model.num_timesteps), wall, policy)


def _restore(checkpoint: Path, config: TrainConfig, venv, log):
    """The model of ``checkpoint`` on ``venv``, with envs, statistics, buffers and generators as they were."""
    state_file = _state_path(checkpoint, "state")
    with np.load(state_file, allow_pickle=False) as data:
        state = {k: data[k] for k in data.files}
    raw = log.replay(config.seed, state["actions"])
    if not np.array_equal(raw, state["old_obs"]):
        raise ConfigurationError(
            f"replaying the actions of {state_file} did not reproduce the training envs' observations; "
            "the envs are not deterministic, or the checkpoint belongs to another run"
        )
    model = load_model(checkpoint, config, env=venv)
    model.tensorboard_log = str(Path(config.out) / "tb")
    if config.normalize_observation:
        ObservationNormalizer.load(stats_path(checkpoint)).copy_into(venv)
    venv.returns = state["returns"].copy()
    venv.old_obs = state["old_obs"].copy()
    venv.ret_rms.mean, venv.ret_rms.var = state["ret_mean"].copy(), state["ret_var"].copy()
    venv.ret_rms.count = float(state["ret_count"])
    model._last_obs = state["last_obs"].copy()
    model._last_episode_starts = state["last_episode_starts"].copy()
    if "last_original_obs" in state:
        model._last_original_obs = state["last_original_obs"].copy()
    if config.algo != "ppo":
        _load_replay_buffer(model, _state_path(checkpoint, "replay"))
    _set_rng_state(model, state)
    return model
