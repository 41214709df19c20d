"""Checkpoints of a training run, and resuming from one exactly as if the run had never stopped.

A checkpoint ``checkpoints/step_NNNNNNNNN.zip`` (+ ``.obs_norm.npz``) holds the model; the newest
one also holds the training state (``.state.npz``: the training envs' actions to replay, the
normalisation and every random generator) and for SAC/TD3 the replay buffer (``.replay.npz``),
all plain arrays. The training envs are deterministic given their reset seeds and actions, so
:func:`restore` replays the recorded actions (:func:`action_log`) into fresh envs and puts
every env, statistic, buffer and generator where it was.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from agents.config import TrainConfig
from agents.models.archive import load_model
from agents.models.normalizer import ObservationNormalizer
from agents.models.policy import stats_path
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import atomic_write, write_npz

__all__ = ["action_log", "checkpoint_steps", "latest_checkpoint", "restore", "save_checkpoint", "training_state"]

_CHECKPOINT = re.compile(r"step_(\d{9})\.zip$")


def checkpoint_steps(checkpoint: Path) -> int:
    """The env steps of the checkpoint file ``checkpoints/step_NNNNNNNNN.zip``."""
    return int(_CHECKPOINT.search(Path(checkpoint).name).group(1))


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


def action_log(venv):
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


def training_state(model, log) -> dict[str, np.ndarray]:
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


def save_checkpoint(model, config: TrainConfig, path: Path, state: dict[str, np.ndarray] | None = None) -> None:
    """Save ``model`` at ``path`` with its observation statistics, and the training ``state`` if given.

    ``state`` (see :func:`training_state`) goes to ``<stem>.state.npz``; for SAC/TD3 the replay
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


def restore(checkpoint: Path, config: TrainConfig, venv, log):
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
