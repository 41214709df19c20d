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
  :data:`agents.training.EVALUATION_FIELDS`;
- ``training.json``: steps, updates, wall time and where it went (start-up, collection and
  updates, evaluations, checkpoints, env resets), env steps/s end to end and in collection and updates;
- ``manifest.json``: ``"running"`` from the start, ``"complete"`` with every file's size and
  SHA-256 once the run is done (written last).

Every file is written under a temporary name and renamed into place (:mod:`pa10_gym.files`).
"""

from __future__ import annotations

import json
import random
import re
import shutil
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
from agents.models.policy import AgentPolicy, applied_normalizer, stats_path
from agents.parallel.config import ParallelConfig
from agents.parallel.vec import ParallelEnv, ParallelVecEnv
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import MANIFEST, OutputError, read_manifest, write_json, write_manifest, write_npz, write_text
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

#: Columns of ``evaluations.csv`` (those of ``agents.training``).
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
#: Files and folders a run writes (a fresh run with ``overwrite`` removes only these).
RUN_FILES = ("parallel.json", "config.json", "model.zip", "model.obs_norm.npz", "evaluations.csv", "training.json",
             MANIFEST, "checkpoints")  # fmt: skip

_CHECKPOINT = re.compile(r"step_(\d{9})\.zip$")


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
        return {
            "return_mean": summary["episode_return"]["mean"],
            "return_std": summary["episode_return"]["std"],
            "rms_tracking_error_mean": summary["rms_tracking_error"]["mean"],
            "max_tracking_error_mean": summary["max_tracking_error"]["mean"],
            "min_clearance_worst": summary["min_clearance"]["worst"],
            "collision_rate": summary["collision"]["mean"],
            "danger_time_mean": summary["danger_time"]["mean"],
        }

    def close(self) -> None:
        """Close the validation envs."""
        self.vector.close()


# ----------------------------------------------------------------------------------------------
# Checkpoints


def _rng_state(model) -> dict[str, np.ndarray]:
    """Every random generator that training draws from, as plain arrays: torch, numpy, Python, the action space."""
    import torch

    _, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002  (the global generator SB3 draws from)
    _, internal, gauss_next = random.getstate()
    return {
        "rng_torch": torch.get_rng_state().numpy(),
        "rng_numpy_keys": np.asarray(keys),
        "rng_numpy_scalars": np.array([pos, has_gauss, cached], dtype=np.float64),
        "rng_python": np.array(internal, dtype=np.uint64),
        "rng_python_gauss": np.array(np.nan if gauss_next is None else gauss_next),
        "rng_action_space": np.array(json.dumps(model.action_space.np_random.bit_generator.state, default=str)),
    }


def _set_rng_state(model, state: dict[str, np.ndarray]) -> None:
    import torch

    torch.set_rng_state(torch.from_numpy(np.array(state["rng_torch"], dtype=np.uint8)))
    pos, has_gauss, cached = state["rng_numpy_scalars"]
    np.random.set_state(  # noqa: NPY002
        ("MT19937", np.array(state["rng_numpy_keys"], dtype=np.uint32), int(pos), int(has_gauss), cached)
    )
    gauss = float(state["rng_python_gauss"])
    random.setstate((3, tuple(int(v) for v in state["rng_python"]), None if np.isnan(gauss) else gauss))
    space_state = json.loads(str(state["rng_action_space"]))
    space_state["state"] = {k: int(v) for k, v in space_state["state"].items()}
    model.action_space.np_random.bit_generator.state = space_state


_REPLAY_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _training_state(model) -> dict[str, np.ndarray]:
    """What a checkpoint needs beyond the model zip to continue exactly: envs, normalisation, last step, RNGs."""
    venv = model.get_vec_normalize_env()
    envs = {f"env_{k}": v for k, v in venv.venv.state().items()}
    state = {
        **envs,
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


def save_checkpoint(model, config: ParallelConfig, path: Path, with_state: bool = True) -> None:
    """Save ``model`` at ``path`` with its observation statistics, and (``with_state``) the training state.

    The state goes to ``<stem>.state.npz`` and, for SAC/TD3, the replay buffer to ``<stem>.replay.npz``;
    the model zip is written last, so a killed save never leaves a model without the rest. Once
    it is in place, the state and replay files of older checkpoints are removed.
    """
    from pa10_gym.files import atomic_write

    path = Path(path)
    ObservationNormalizer.from_vec_normalize(model.get_vec_normalize_env()).save(stats_path(path))
    if with_state:
        write_npz(_state_path(path, "state"), **_training_state(model))
        if config.algo != "ppo":
            buffer = model.replay_buffer
            end = buffer.buffer_size if buffer.full else buffer.pos
            arrays = {name: getattr(buffer, name)[:end] for name in _REPLAY_FIELDS}
            write_npz(_state_path(path, "replay"), **arrays, pos=np.array(buffer.pos), full=np.array(buffer.full))
    atomic_write(path, model.save)
    if with_state:
        for older in path.parent.glob("step_*.*.npz"):
            stem, kind = older.name.split(".")[:2]
            if stem < path.stem and kind in ("state", "replay"):
                older.unlink()


def latest_checkpoint(out: Path) -> Path | None:
    """The checkpoint with the most steps in ``out/checkpoints`` that can be resumed from, or ``None``."""
    found = sorted(p for p in (Path(out) / "checkpoints").glob("step_*.zip") if _CHECKPOINT.search(p.name))
    resumable = [p for p in found if _state_path(p, "state").exists()]
    return resumable[-1] if resumable else None


def _restore(checkpoint: Path, config: ParallelConfig, venv):
    """The model of ``checkpoint`` on ``venv``, with envs, statistics, buffers and generators as they were."""
    with np.load(_state_path(checkpoint, "state"), allow_pickle=False) as data:
        state = {k: data[k] for k in data.files}
    envs = {k.removeprefix("env_"): v for k, v in state.items() if k.startswith("env_")}
    venv.venv.restore(envs)
    model = load_model(checkpoint, config.train_config(), env=venv)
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
        buffer = model.replay_buffer
        with np.load(_state_path(checkpoint, "replay"), allow_pickle=False) as data:
            end = data["observations"].shape[0]
            if end > buffer.buffer_size:
                raise ConfigurationError(f"replay buffer of {checkpoint} holds {end} rows, over {buffer.buffer_size}")
            for name in _REPLAY_FIELDS:
                getattr(buffer, name)[:end] = data[name]
            buffer.pos, buffer.full = int(data["pos"]), bool(data["full"])
    _set_rng_state(model, state)
    return model


# ----------------------------------------------------------------------------------------------
# The run


def _read_rows(curve: Path) -> list[dict[str, str]]:
    import csv

    if not curve.exists():
        return []
    with curve.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _write_rows(curve: Path, rows: list[dict[str, Any]]) -> None:
    import csv
    import io

    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=EVALUATION_FIELDS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(curve, text.getvalue())


def _next_multiple(steps: int, every: int) -> int:
    return (steps // every + 1) * every if every else 0


def _prepare_fresh_folder(out: Path, overwrite: bool) -> None:
    """Refuse a non-empty run folder unless ``overwrite``; with it, remove an earlier run's files."""
    if out.exists() and not out.is_dir():
        raise OutputError(f"out must be a folder, got the existing file {out}")
    present = sorted(p.name for p in out.iterdir()) if out.exists() else []
    if not present:
        return
    if not overwrite:
        raise OutputError(
            f"out {out} is not empty (holds {present[:5]}); pass resume=True to continue the run in it, "
            "overwrite=True to replace it, or choose another folder"
        )
    foreign = [name for name in present if name not in RUN_FILES]
    if foreign:
        raise OutputError(f"out {out} holds files that are not a run's ({foreign[:5]}); overwrite leaves it alone")
    for name in present:
        target = out / name
        shutil.rmtree(target) if target.is_dir() else target.unlink()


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
            self.next_eval = _next_multiple(start_steps, config.eval_every)
            self.next_checkpoint = _next_multiple(start_steps, config.checkpoint_every)
            self.last_evaluation: int | None = None

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            import torch

            torch.set_num_threads(config.torch_threads)  # the update: large batches

        def _on_rollout_start(self) -> None:
            import torch

            torch.set_num_threads(1)  # collection and evaluation: small batches, where more threads only wait
            steps = self.num_timesteps
            if config.eval_every and steps >= self.next_eval:
                self.evaluate()
                self.next_eval = _next_multiple(steps, config.eval_every)
            if config.checkpoint_every and steps >= self.next_checkpoint and steps > start_steps:
                self.checkpoint()
                self.next_checkpoint = _next_multiple(steps, config.checkpoint_every)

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
            _write_rows(curve, [*_read_rows(curve), row])
            clock.add("evaluation", time.perf_counter() - t0)
            if on_evaluation is not None:
                on_evaluation(row)
            return row

    return Bookkeeping()


def _finished_steps(out: Path) -> int | None:
    manifest = read_manifest(out)
    if manifest is None or manifest.get("status") != "complete" or not (out / "model.zip").is_file():
        return None
    return int(json.loads((out / "training.json").read_text())["timesteps"])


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
        finished = _finished_steps(out)
        if finished is not None and finished >= config.total_steps:
            from agents.models.policy import load_policy

            policy = load_policy(out / "model.zip", gym.make(config.env_id), config.train_config(out))
            return ParallelResult(out / "model.zip", finished, 0.0, {}, policy)
        checkpoint = latest_checkpoint(out)
        if checkpoint is None:
            raise ConfigurationError(f"resume needs a checkpoint in {out / 'checkpoints'}, found none")
        if (out / "training.json").is_file():
            previous = json.loads((out / "training.json").read_text())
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
        done_steps = int(_CHECKPOINT.search(checkpoint.name).group(1))
        rows = [r for r in _read_rows(out / "evaluations.csv") if int(r["timesteps"]) <= done_steps]
        _write_rows(out / "evaluations.csv", rows)  # rows after the checkpoint are written again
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
