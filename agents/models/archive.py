"""Loading a saved stable-baselines3 model without executing anything from the file.

stable-baselines3 stores a model as a zip of a JSON ``data`` entry (with ``cloudpickle`` blobs
for what JSON cannot express) and ``.pth`` tensor files, and its own ``load`` would unpickle the
blobs and pass a stored ``env`` to ``gym.make`` (which imports the module the id names).
:func:`load_model` instead reads the zip entry by entry with size caps, keeps only allow-listed
entries (training counters, type-checked, and the algorithm's tensors, read with
``torch.load(weights_only=True)``), rebuilds everything else from the run's configuration and the
env (:mod:`agents.models.algorithms`), and refuses any other entry. The normalisation statistics
(:class:`~agents.models.normalizer.ObservationNormalizer`) are plain arrays read with
``allow_pickle=False`` under :data:`MAX_STATS_BYTES`; ``config.json`` is JSON, validated (with caps
on network and buffer sizes and thread counts) by :class:`~agents.config.TrainConfig`.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym

from agents.config import ALGORITHMS, MAX_HIDDEN_PARAMETERS, TrainConfig
from agents.envs.training_env import observation_space_of
from agents.models.algorithms import action_noise, algorithm_class, policy_kwargs
from pa10_gym.errors import ConfigurationError

__all__ = ["MAX_DATA_BYTES", "MAX_STATS_BYTES", "MAX_TENSOR_BYTES", "ModelLoadError", "load_model"]


class ModelLoadError(ConfigurationError):
    """A saved model cannot be loaded safely or does not match its configuration."""


#: Most bytes of one decompressed entry of an observation statistics ``.npz``.
MAX_STATS_BYTES = 1024 * 1024
#: Most bytes of the decompressed ``data`` entry of a model zip (a trained model's is ~20 kB).
MAX_DATA_BYTES = 4 * 1024 * 1024
#: Most bytes of one decompressed tensor entry: parameters and two Adam moments of the largest
#: configuration allowed (4 bytes each, actor and critics), plus 1 MiB of framing.
MAX_TENSOR_BYTES = 3 * 4 * 4 * MAX_HIDDEN_PARAMETERS + 1024 * 1024

#: Entries of ``data`` taken from the file: training counters, each a non-negative integer or, for
#: the progress, a finite number.
_COUNTERS = {
    "num_timesteps": int,
    "_total_timesteps": int,
    "_num_timesteps_at_start": int,
    "_episode_num": int,
    "_n_updates": int,
    "start_time": int,
    "_current_progress_remaining": float,
}
#: Entries of ``data`` that stable-baselines3 writes with its own constants; read, never used (the
#: model keeps the constants it is built with).
_CONSTANTS = {
    "common": {"use_sde", "sde_sample_freq", "_stats_window_size"},
    "ppo": {"vf_coef", "rollout_buffer_kwargs", "clip_range_vf", "normalize_advantage", "target_kl"},
    "off_policy": {"optimize_memory_usage", "replay_buffer_kwargs", "n_steps", "use_sde_at_warmup"},
    "sac": {"ent_coef", "target_update_interval", "batch_norm_stats", "batch_norm_stats_target"},
    "td3": {
        "policy_delay",
        "target_noise_clip",
        "target_policy_noise",
        "actor_batch_norm_stats",
        "critic_batch_norm_stats",
        "actor_batch_norm_stats_target",
        "critic_batch_norm_stats_target",
    },
}
#: Tensor entries of a model zip per algorithm (read with ``torch.load(weights_only=True)``).
_TENSORS = {
    "ppo": {"policy.pth", "policy.optimizer.pth", "pytorch_variables.pth"},
    "sac": {
        "policy.pth",
        "actor.optimizer.pth",
        "critic.optimizer.pth",
        "ent_coef_optimizer.pth",
        "pytorch_variables.pth",
    },
    "td3": {"policy.pth", "actor.optimizer.pth", "critic.optimizer.pth", "pytorch_variables.pth"},
}
#: Text entries that are read (size-capped) and dropped.
_IGNORED_ENTRIES = {"_stable_baselines3_version", "system_info.txt"}


def _rebuilt_entries(config: TrainConfig, observation_space: gym.spaces.Box, action_space: gym.spaces.Box):
    """Every entry of ``data`` that is rebuilt from ``config`` and the env instead of read from the file."""
    cls = algorithm_class(config.algo)
    kwargs = config.algorithm_kwargs()
    objects: dict[str, Any] = {
        "policy_class": cls.policy_aliases["MlpPolicy"],
        "policy_kwargs": policy_kwargs(config),
        "observation_space": observation_space,
        "action_space": action_space,
        "n_envs": config.n_envs,
        "seed": config.seed,
        "verbose": 0,
        "tensorboard_log": None,
        "action_noise": action_noise(config, action_space),
        "lr_schedule": None,  # rebuilt from the learning rate by _setup_model
        "_last_obs": None,
        "_last_episode_starts": None,
        "_last_original_obs": None,
        "ep_info_buffer": None,
        "ep_success_buffer": None,
        "rollout_buffer_class": None,
        "replay_buffer_class": None,
        **kwargs,
    }
    if config.algo == "ppo":
        objects["clip_range"] = float(kwargs["clip_range"])
    else:
        objects["train_freq"] = int(kwargs["train_freq"])
    if config.algo == "sac":
        objects["target_entropy"] = -float(action_space.shape[0])  # stable-baselines3's "auto"
    return objects


def _known_entries(config: TrainConfig, algo: str) -> set[str]:
    """The ``data`` keys a stable-baselines3 model of ``algo`` may hold."""
    family = "ppo" if algo == "ppo" else "off_policy"
    keys = set(_COUNTERS) | _CONSTANTS["common"] | _CONSTANTS[family] | (_CONSTANTS[algo] if algo != "ppo" else set())
    other = TrainConfig(algo=algo, env_id=config.env_id)
    space = gym.spaces.Box(-1.0, 1.0, (1,))
    return keys | set(_rebuilt_entries(other, space, space))


def _read_entries(path: Path) -> dict[str, bytes]:
    """The entries of the zip ``path``, each decompressed with a cap (``MAX_DATA_BYTES``, ``MAX_TENSOR_BYTES``)."""
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            names = [info.filename for info in infos]
            if len(names) != len(set(names)):
                twice = sorted({n for n in names if names.count(n) > 1})
                raise ModelLoadError(f"{path} holds duplicate entries {twice}")
            allowed = set().union(*_TENSORS.values()) | _IGNORED_ENTRIES | {"data"}
            unknown = sorted(set(names) - allowed)
            if unknown:
                raise ModelLoadError(f"{path} holds entries {unknown} that are not among {sorted(allowed)}")
            entries = {}
            for info in infos:
                cap = MAX_TENSOR_BYTES if info.filename.endswith(".pth") else MAX_DATA_BYTES
                if info.file_size > cap:
                    raise ModelLoadError(
                        f"{path}: entry {info.filename!r} decompresses to {info.file_size} bytes, over the cap of {cap}"
                    )
                with archive.open(info) as handle:
                    payload = handle.read(cap + 1)
                if len(payload) > cap:
                    raise ModelLoadError(f"{path}: entry {info.filename!r} decompresses to over the cap of {cap} bytes")
                entries[info.filename] = payload
    except (OSError, zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError) as error:
        if isinstance(error, ModelLoadError):
            raise
        raise ModelLoadError(f"{path} is not a readable stable-baselines3 model zip ({error})") from error
    if "data" not in entries:
        raise ModelLoadError(f"{path} is not a stable-baselines3 model zip (no 'data' entry)")
    return entries


def _parse_data(path: Path, payload: bytes) -> dict[str, Any]:
    try:
        data = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ModelLoadError(f"{path}: entry 'data' must be UTF-8 JSON ({error})") from error
    if not isinstance(data, dict):
        raise ModelLoadError(f"{path}: entry 'data' must be a JSON object, got {type(data).__name__}")
    return data


def _check_counter(path: Path, name: str, value: Any) -> int | float:
    kind = _COUNTERS[name]
    if kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**63
    else:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok:
        expected = "an integer in [0, 2**63)" if kind is int else "a finite number"
        raise ModelLoadError(f"{path}: data[{name!r}] must be {expected}, got {value!r}")
    return value


#: Names stable-baselines3 may store in ``pytorch_variables.pth`` (it sets them on the model).
_VARIABLES = {"ppo": set(), "sac": {"log_ent_coef"}, "td3": set()}


def _load_tensors(path: Path, name: str, payload: bytes):
    """The content of the tensor entry ``name``, read with ``torch.load(weights_only=True)`` (no code)."""
    import torch

    try:
        return torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many types for a malformed or pickling file
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ModelLoadError(f"{path}: entry {name!r} is not a plain tensor file ({first})") from error


def _check_variables(path: Path, config: TrainConfig, variables) -> None:
    """``pytorch_variables.pth`` must map allowed names to tensors (stable-baselines3 assigns them)."""
    import torch

    allowed = _VARIABLES[config.algo]
    if not isinstance(variables, dict) or set(variables) - allowed:
        names = sorted(variables) if isinstance(variables, dict) else type(variables).__name__
        raise ModelLoadError(f"{path}: pytorch_variables.pth must hold only {sorted(allowed)}, got {names}")
    for name, value in variables.items():
        if not isinstance(value, torch.Tensor) or value.shape != (1,):
            raise ModelLoadError(
                f"{path}: pytorch_variables.pth[{name!r}] must be a tensor of shape (1,), got {value!r}"
            )


def _sanitized_archive(path: Path, config: TrainConfig, objects: dict[str, Any]) -> io.BytesIO:
    """A copy of the model zip ``path`` holding only what :func:`load_model` lets stable-baselines3 read.

    ``data`` keeps the counters of :data:`_COUNTERS` (type-checked) and a placeholder for every
    rebuilt entry; the tensor entries of the algorithm are kept; everything else is refused
    (unknown entries) or dropped (constants, version text).
    """
    entries = _read_entries(path)
    data = _parse_data(path, entries["data"])
    known = _known_entries(config, config.algo)
    unknown = set(data) - known
    tensors = _TENSORS[config.algo]
    present = {name for name in entries if name.endswith(".pth")}
    if unknown or present - tensors:
        for other in ALGORITHMS:
            if other != config.algo and not set(data) - _known_entries(config, other) and present <= _TENSORS[other]:
                raise ModelLoadError(f"{path} is a {other} model, but its configuration says algo={config.algo!r}")
        what = sorted(unknown) + sorted(present - tensors)
        raise ModelLoadError(f"{path} holds entries {what} that a {config.algo} model does not have; not loaded")
    if "policy.pth" not in present:
        raise ModelLoadError(f"{path} holds no 'policy.pth' (the network weights)")
    tensors_of = {name: _load_tensors(path, name, entries[name]) for name in sorted(present)}
    if "pytorch_variables.pth" in tensors_of:
        _check_variables(path, config, tensors_of["pytorch_variables.pth"])
    expected = {**config.algorithm_kwargs(), "policy_kwargs": policy_kwargs(config)}
    for name, want in expected.items():
        value = data.get(name)
        if value is None or (isinstance(value, dict) and ":serialized:" in value):
            continue
        if name == "policy_kwargs" and isinstance(value, dict):
            value = {k: value.get(k) for k in want}
        if value != json.loads(json.dumps(want)):
            raise ModelLoadError(
                f"{path} does not match its configuration: {name} is {value!r} in the file, {want!r} in config.json"
            )
    clean: dict[str, Any] = {name: _check_counter(path, name, data[name]) for name in _COUNTERS if name in data}
    clean.update(dict.fromkeys(objects))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("data", json.dumps(clean))
        for name in sorted(present):
            archive.writestr(name, entries[name])
    buffer.seek(0)
    return buffer


def load_model(path: Path, config: TrainConfig, env=None):
    """Load a stable-baselines3 model of ``config``, reading only data from the file.

    Nothing from the file reaches ``gym.make``, an import or an unpickler: every entry of the
    file's ``data`` is either a training counter (type-checked), a value rebuilt from ``config``
    and the env (spaces, policy class and sizes, hyper-parameters, schedules, noise), or a
    stable-baselines3 constant that is dropped; any other entry is refused. Tensors are read with
    ``torch.load(weights_only=True)`` and must match the configuration's network exactly.
    Decompressed entries are capped at :data:`MAX_DATA_BYTES` (``data``) and
    :data:`MAX_TENSOR_BYTES` (tensors).

    Args:
        path: the model ``.zip``.
        config: the run's configuration (gives the algorithm and what to rebuild).
        env: a VecEnv to continue training in, or ``None`` for prediction only.

    Raises:
        ModelLoadError: if the file is not such a model, holds an entry outside the allow-list,
            exceeds a cap, or does not match ``config``.
    """
    path = Path(path)
    action_space = gym.make(config.env_id).action_space
    objects = _rebuilt_entries(config, observation_space_of(config), action_space)
    archive = _sanitized_archive(path, config, objects)
    cls = algorithm_class(config.algo)
    if config.method == "sac-residual":
        from agents.methods.residual_sac import ResidualSAC

        cls = ResidualSAC
    try:
        model = cls.load(archive, env=env, device="cpu", custom_objects=objects)
    except (RuntimeError, ValueError, KeyError, EOFError, OSError, AttributeError, TypeError) as error:
        raise ModelLoadError(f"{path} does not fit its configuration's {config.algo} model ({error})") from error
    if config.method == "sac-residual":
        model.burn_in_steps = int(config.agent_options["burn_in_steps"])
        model.warmup_noise = float(config.agent_options["warmup_noise"])
    return model
