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

from agents.config import MAX_TOTAL_STEPS, TrainConfig
from agents.models.archive import ModelLoadError, load_model
from agents.models.normalizer import ObservationNormalizer
from agents.models.policy import stats_path
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import atomic_write, read_npz, write_npz

__all__ = [
    "MAX_STATE_ENTRY_BYTES",
    "action_log",
    "checkpoint_steps",
    "latest_checkpoint",
    "learner_state",
    "read_training_state",
    "restore",
    "restore_learner_state",
    "save_checkpoint",
    "training_state",
]

_CHECKPOINT = re.compile(r"step_(\d{9})\.zip$")


def checkpoint_steps(checkpoint: Path) -> int:
    """The env steps of the checkpoint file ``checkpoints/step_NNNNNNNNN.zip``."""
    return int(_CHECKPOINT.search(Path(checkpoint).name).group(1))


def _replay_buffer_arrays(model) -> dict[str, np.ndarray]:
    buffer = model.replay_buffer
    end = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {name: getattr(buffer, name)[:end] for name in _BUFFER_ARRAYS}
    return {**arrays, "pos": np.array(buffer.pos), "full": np.array(buffer.full)}


_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _load_replay_buffer(model, path: Path) -> None:
    """Fill the model's replay buffer from ``path``, each entry capped by and checked against the buffer's array."""
    buffer = model.replay_buffer
    caps = {name: getattr(buffer, name).nbytes + _NPY_HEADER for name in _BUFFER_ARRAYS}
    caps.update(pos=_NPY_HEADER, full=_NPY_HEADER)
    data = _read(path, "replay buffer", caps, (*_BUFFER_ARRAYS, "pos", "full"))
    end = data["observations"].shape[0] if data["observations"].ndim else -1
    for name in _BUFFER_ARRAYS:
        target, value = getattr(buffer, name), data[name]
        if value.shape != (end, *target.shape[1:]) or not np.can_cast(value.dtype, target.dtype, "same_kind"):
            expected = (end, *target.shape[1:])
            raise ModelLoadError(
                f"replay buffer {path}: {name} must be {target.dtype} of shape {expected} (at most "
                f"{buffer.buffer_size} rows), got {value.dtype} {value.shape}"
            )
    if end > buffer.buffer_size:
        raise ModelLoadError(f"replay buffer {path} holds {end} transitions, over buffer_size {buffer.buffer_size}")
    pos, full = data["pos"], data["full"]
    if pos.shape != () or pos.dtype.kind not in "iu" or not 0 <= int(pos) < max(buffer.buffer_size, 1):
        raise ModelLoadError(f"replay buffer {path}: pos must be an integer in [0, {buffer.buffer_size}), got {pos!r}")
    if full.shape != () or full.dtype != bool or (not bool(full) and int(pos) != end):
        raise ModelLoadError(
            f"replay buffer {path}: full must be a bool, and pos the row count unless full; got {full!r}, {pos!r}"
        )
    for name in _BUFFER_ARRAYS:
        getattr(buffer, name)[:end] = data[name]
    buffer.pos = int(pos)
    buffer.full = bool(full)


#: Action batches per block of the action log: blocks of plain arrays, so the log costs its data
#: (7 float32 per env step, 2.8 GB at :data:`~agents.config.MAX_TOTAL_STEPS`) and not an object per step.
_LOG_BLOCK = 4096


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
            self.blocks: list[np.ndarray] = []  # blocks of action batches; the last one filled up to `filled`
            self.filled = 0

        def reset(self):
            return self.venv.reset()

        def step_async(self, actions: np.ndarray) -> None:
            batch = np.asarray(actions)
            if not self.blocks or self.filled == len(self.blocks[-1]) or batch.dtype != self.blocks[-1].dtype:
                if self.blocks:
                    self.blocks[-1] = self.blocks[-1][: self.filled]
                self.blocks.append(np.empty((_LOG_BLOCK, *batch.shape), dtype=batch.dtype))
                self.filled = 0
            self.blocks[-1][self.filled] = batch
            self.filled += 1
            self.venv.step_async(actions)

        def step_wait(self):
            return self.venv.step_wait()

        def history(self) -> np.ndarray:
            """The recorded actions, ``(T, n_envs, n)``."""
            if not self.blocks:
                return np.zeros((0, self.num_envs, self.action_space.shape[0]), dtype=np.float32)
            return np.concatenate([*self.blocks[:-1], self.blocks[-1][: self.filled]])

        def replay(self, seed: int, actions: np.ndarray) -> np.ndarray:
            """Reset with ``seed`` as the model did at the start, step through ``actions``; the last raw observation."""
            self.venv.seed(seed)
            obs = self.venv.reset()
            for batch in actions:
                self.venv.step_async(batch)
                obs = self.venv.step_wait()[0]
            self.blocks, self.filled = [np.asarray(actions)], len(actions)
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


def _set_rng_state(model, state, path: Path) -> None:
    """Set every generator from ``state``; a state a generator refuses is an error naming ``path`` and the entry."""
    import random

    import torch

    def set_torch() -> None:
        torch.set_rng_state(torch.from_numpy(np.array(state["rng_torch"], dtype=np.uint8)))

    def set_numpy() -> None:
        pos, has_gauss, cached = state["rng_numpy_scalars"]
        keys = state["rng_numpy_keys"]
        if keys.dtype.kind not in "iu" or keys.shape != (624,) or keys.min() < 0 or keys.max() >= 2**32:
            raise ValueError(f"the keys must be 624 integers in [0, 2^32), got {keys.dtype} {keys.shape}")
        state_tuple = ("MT19937", keys.astype(np.uint32), int(pos), int(has_gauss), float(cached))
        np.random.set_state(state_tuple)  # noqa: NPY002

    def set_python() -> None:
        gauss = float(state["rng_python_gauss"])
        internal = state["rng_python"]
        if internal.dtype.kind not in "iu" or internal.shape != (625,):
            raise ValueError(f"the state must be 625 integers, got {internal.dtype} {internal.shape}")
        random.setstate((3, tuple(int(v) for v in internal), None if np.isnan(gauss) else gauss))

    def set_action_space() -> None:
        space_state = json.loads(str(state["rng_action_space"]))
        space_state["state"] = {k: int(v) for k, v in space_state["state"].items()}
        model.action_space.np_random.bit_generator.state = space_state

    for entry, setter in (
        ("rng_torch", set_torch),
        ("rng_numpy_keys, rng_numpy_scalars", set_numpy),
        ("rng_python, rng_python_gauss", set_python),
        ("rng_action_space", set_action_space),
    ):
        try:
            setter()
        except (ValueError, TypeError, KeyError, AttributeError, RuntimeError, OverflowError) as error:
            raise ModelLoadError(f"checkpoint state {path}: {entry} is not a generator state ({error})") from None


def learner_state(model) -> dict[str, np.ndarray]:
    """What a checkpoint needs of ``model`` beyond its zip to continue exactly: normalisation, last step, RNGs.

    The return statistics of its ``VecNormalize``, the last observations and episode starts the
    model collects from, and every random generator; not the envs themselves, which each trainer
    puts back its own way (:func:`training_state`, :mod:`agents.parallel.train`).
    """
    venv = model.get_vec_normalize_env()
    state = {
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


def training_state(model, log) -> dict[str, np.ndarray]:
    """What a checkpoint needs beyond the model zip to continue exactly: env replay, normalisation, RNGs."""
    return {"actions": log.history(), **learner_state(model)}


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


#: Room for an ``.npy`` header beside an entry's data [bytes].
_NPY_HEADER = 4096
#: Most bytes of an entry of a checkpoint's state file other than the action log (observations of
#: 1024 envs take 0.4 MB; torch's generator state 5 kB).
MAX_STATE_ENTRY_BYTES = 16 * 1024 * 1024
#: Entries of a checkpoint's state file (:func:`training_state`), and the one it may hold beside them.
_STATE_ENTRIES = (
    "actions", "returns", "old_obs", "ret_mean", "ret_var", "ret_count", "last_obs", "last_episode_starts",
    "rng_torch", "rng_numpy_keys", "rng_numpy_scalars", "rng_python", "rng_python_gauss", "rng_action_space",
)  # fmt: skip
_STATE_OPTIONAL = ("last_original_obs",)


def _read(path: Path, what: str, caps: dict[str, int], names: tuple[str, ...], optional=()) -> dict[str, np.ndarray]:
    try:
        return read_npz(path, what, caps, names=names, optional=optional)
    except ConfigurationError as error:
        raise ModelLoadError(str(error)) from error


def read_training_state(checkpoint: Path, config: TrainConfig, venv) -> dict[str, np.ndarray]:
    """The state file of ``checkpoint``, read as untrusted data and checked entry by entry against the run.

    The action log must hold exactly the checkpoint's env steps (``steps / n_envs`` batches of
    ``n_envs`` actions), at most :data:`~agents.config.MAX_TOTAL_STEPS`: the replay that puts the
    envs back is never longer than the training that wrote the checkpoint. Every other entry must
    have the run's shape, be finite where it is a statistic, and fit its generator.

    Raises:
        ModelLoadError: naming the file and the entry.
    """
    import torch

    state_file = _state_path(checkpoint, "state")
    steps, n_envs = checkpoint_steps(checkpoint), config.n_envs
    n_actions = venv.action_space.shape[0]
    if steps > MAX_TOTAL_STEPS or steps % n_envs:
        raise ModelLoadError(
            f"checkpoint {checkpoint} is at {steps} env steps, which must be a multiple of n_envs = {n_envs} and at "
            f"most {MAX_TOTAL_STEPS} (cap)"
        )
    caps = dict.fromkeys((*_STATE_ENTRIES, *_STATE_OPTIONAL), MAX_STATE_ENTRY_BYTES)
    caps["actions"] = steps * n_actions * 8 + _NPY_HEADER
    state = _read(state_file, "checkpoint state", caps, _STATE_ENTRIES, _STATE_OPTIONAL)
    observation = (n_envs, *venv.observation_space.shape)
    shapes = {
        "actions": ((steps // n_envs, n_envs, n_actions), "f"),
        "returns": ((n_envs,), "f"),
        "old_obs": (observation, "f"),
        "last_original_obs": (observation, "f"),
        "last_obs": (observation, "f"),
        "ret_mean": ((), "f"),
        "ret_var": ((), "f"),
        "ret_count": ((), "f"),
        "last_episode_starts": ((n_envs,), "b"),
        "rng_torch": (tuple(torch.get_rng_state().shape), "u"),
        "rng_numpy_scalars": ((3,), "f"),
        "rng_python_gauss": ((), "f"),
        "rng_action_space": ((), "U"),
    }
    for name, (shape, kind) in shapes.items():
        if name not in state:
            continue
        value = state[name]
        if value.shape != shape or value.dtype.kind != kind:
            raise ModelLoadError(
                f"checkpoint state {state_file}: {name} must have shape {shape} and dtype kind {kind!r}, got "
                f"{value.dtype} {value.shape}"
                + (f" ({value.shape[0]} batches of actions for {steps} env steps)" if name == "actions" else "")
            )
        if kind == "f" and name != "rng_python_gauss" and not np.all(np.isfinite(value)):
            raise ModelLoadError(f"checkpoint state {state_file}: {name} must be finite")
    if state["ret_var"] < 0 or state["ret_count"] < 0:
        raise ModelLoadError(f"checkpoint state {state_file}: ret_var and ret_count must be >= 0")
    return state


def restore(checkpoint: Path, config: TrainConfig, venv, log):
    """The model of ``checkpoint`` on ``venv``, with envs, statistics, buffers and generators as they were."""
    state_file = _state_path(checkpoint, "state")
    state = read_training_state(checkpoint, config, venv)
    raw = log.replay(config.seed, state["actions"])
    if not np.array_equal(raw, state["old_obs"]):
        raise ConfigurationError(
            f"replaying the actions of {state_file} did not reproduce the training envs' observations; "
            "the envs are not deterministic, or the checkpoint belongs to another run"
        )
    model = load_model(checkpoint, config, env=venv)
    model.tensorboard_log = str(Path(config.out) / "tb")
    restore_learner_state(model, checkpoint, config, venv, state)
    return model


def restore_learner_state(model, checkpoint: Path, config: TrainConfig, venv, state: dict[str, np.ndarray]) -> None:
    """Put back what :func:`learner_state` saved in ``state``, and the statistics and replay buffer of ``checkpoint``.

    Args:
        model: the model loaded from ``checkpoint`` on ``venv``.
        checkpoint: the checkpoint's model file (``checkpoints/step_NNNNNNNNN.zip``).
        config: the configuration that loads the model (its ``algo`` and ``normalize_observation``).
        venv: the model's ``VecNormalize`` training env.
        state: the checkpoint's state file, read.

    Raises:
        ModelLoadError: for a replay buffer or generator state that does not fit the model.
    """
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
    _set_rng_state(model, state, _state_path(checkpoint, "state"))


# ------------------------------------------------------------------------------------------ method state
def method_state_path(checkpoint: Path, method: str) -> Path:
    """The file of a training method's own state beside ``checkpoint``: ``step_NNNNNNNNN.<method>.npz``."""
    return _state_path(Path(checkpoint), method)


def save_method_state(checkpoint: Path, method: str, arrays: dict[str, np.ndarray]) -> None:
    """Write a method's own state (plain arrays, e.g. PPO-Lagrangian's) for the coming checkpoint ``checkpoint``.

    Call it before :func:`save_checkpoint` writes the model, so that a checkpoint
    :func:`latest_checkpoint` picks always has its method state. The method state of checkpoints
    older than the newest resumable one is removed (only the newest is needed to resume).
    """
    checkpoint = Path(checkpoint)
    write_npz(method_state_path(checkpoint, method), **arrays)
    latest = latest_checkpoint(checkpoint.parent.parent)
    if latest is not None:
        for older in checkpoint.parent.glob(f"step_*.{method}.npz"):
            if older.name.split(".")[0] < latest.stem:
                older.unlink()


def read_method_state(checkpoint: Path, method: str) -> dict[str, np.ndarray]:
    """The method state of ``checkpoint`` (:func:`save_method_state`), read as untrusted data, each entry capped.

    Raises:
        ModelLoadError: naming the file, when it is missing, not an ``.npz`` of plain arrays, or over the caps.
    """
    return _read(method_state_path(checkpoint, method), f"{method} state", MAX_STATE_ENTRY_BYTES, None)
