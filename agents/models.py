"""Saving and loading trained agents, and the ``predict``-style policy of a saved agent.

A run folder holds ``config.json`` (:class:`~agents.config.TrainConfig`), ``model.zip`` (the
stable-baselines3 model) and ``model.obs_norm.npz`` (the observation normalisation statistics);
checkpoints are ``checkpoints/step_NNNNNNNNN.zip`` with their own ``.obs_norm.npz``.

What loading executes: nothing from the file. stable-baselines3 stores a model as a zip of a
JSON ``data`` entry (with ``cloudpickle`` blobs for what JSON cannot express) and ``.pth`` tensor
files, and its own ``load`` would unpickle the blobs and pass a stored ``env`` to ``gym.make``
(which imports the module the id names). :func:`load_model` instead reads the zip entry by entry
with size caps, keeps only allow-listed entries (training counters, type-checked, and the
algorithm's tensors, read with ``torch.load(weights_only=True)``), rebuilds everything else from
the run's configuration and the env, and refuses any other entry. The normalisation statistics
are plain arrays read with ``allow_pickle=False``; ``config.json`` is JSON, validated (with caps
on network and buffer sizes and thread counts) by :class:`~agents.config.TrainConfig`.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.config import ALGORITHMS, MAX_HIDDEN_PARAMETERS, TrainConfig
from agents.envs import base_policy_of, observation_space_of, residual_action_of
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_npz
from pa10_gym.scoring import PredictPolicy

__all__ = [
    "MAX_DATA_BYTES",
    "MAX_TENSOR_BYTES",
    "AgentPolicy",
    "ModelLoadError",
    "ObservationNormalizer",
    "algorithm_class",
    "applied_normalizer",
    "find_config",
    "load_model",
    "load_policy",
    "policy_kwargs",
    "stats_path",
]


class ModelLoadError(ConfigurationError):
    """A saved model cannot be loaded safely or does not match its configuration."""


def algorithm_class(algo: str):
    """The stable-baselines3 class of ``algo``."""
    from stable_baselines3 import PPO, SAC, TD3

    classes = {"ppo": PPO, "sac": SAC, "td3": TD3}
    if algo not in classes:
        raise ConfigurationError(f"algo must be one of {tuple(classes)}, got {algo!r}")
    return classes[algo]


def stats_path(model_path: Path) -> Path:
    """Where the observation normalisation statistics of ``model_path`` (``X.zip``) live: ``X.obs_norm.npz``."""
    model_path = Path(model_path)
    return model_path.with_name(model_path.stem + ".obs_norm.npz")


def find_config(model_path: Path) -> Path:
    """``config.json`` of the run that saved ``model_path``: in its folder, or the folder above (checkpoints)."""
    model_path = Path(model_path)
    for folder in (model_path.parent, model_path.parent.parent):
        candidate = folder / "config.json"
        if candidate.is_file():
            return candidate
    raise ModelLoadError(f"no config.json next to {model_path} or in the folder above it")


@dataclass(frozen=True, eq=False)
class ObservationNormalizer:
    """``clip((obs - mean) / sqrt(var + epsilon), -clip, clip)``, as stable-baselines3's ``VecNormalize``.

    Attributes:
        mean, var: running statistics, ``(D,)``.
        count: samples behind the statistics.
        clip: bound of the normalised observation.
        epsilon: added to the variance.
    """

    mean: np.ndarray
    var: np.ndarray
    count: float
    clip: float = 10.0
    epsilon: float = 1e-8

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Normalise ``(D,)`` or ``(N, D)`` observations (float32)."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.shape[-1:] != self.mean.shape:
            raise ConfigurationError(f"observation must have shape (..., {self.mean.shape[0]}), got {obs.shape}")
        out = np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip, self.clip)
        return out.astype(np.float32)

    @classmethod
    def from_vec_normalize(cls, venv) -> ObservationNormalizer:
        """A frozen copy of the statistics of a ``VecNormalize``."""
        rms = venv.obs_rms
        mean, var = np.array(rms.mean, dtype=np.float64), np.array(rms.var, dtype=np.float64)
        return cls(mean, var, float(rms.count), float(venv.clip_obs), float(venv.epsilon))

    def save(self, path: Path) -> None:
        """Write the statistics as a plain ``.npz`` (atomically)."""
        write_npz(path, mean=self.mean, var=self.var, count=self.count, clip=self.clip, epsilon=self.epsilon)

    @classmethod
    def load(cls, path: Path) -> ObservationNormalizer:
        """Read statistics written by :meth:`save` (no pickles; entries capped at :data:`MAX_STATS_BYTES`).

        Raises:
            ModelLoadError: if the file is not such statistics, holds a pickle, or an entry is too big.
        """
        names = {f"{k}.npy" for k in ("mean", "var", "count", "clip", "epsilon")}
        try:
            with zipfile.ZipFile(path) as archive:
                sizes = {info.filename: info.file_size for info in archive.infolist()}
            if set(sizes) != names:
                raise ModelLoadError(f"{path} must hold exactly {sorted(names)}, got {sorted(sizes)}")
            big = {name: size for name, size in sizes.items() if size > MAX_STATS_BYTES}
            if big:
                raise ModelLoadError(f"{path}: entries {big} decompress to over the cap of {MAX_STATS_BYTES} bytes")
            with np.load(path, allow_pickle=False) as data:
                mean, var = np.asarray(data["mean"], dtype=np.float64), np.asarray(data["var"], dtype=np.float64)
                scalars = [float(data[k]) for k in ("count", "clip", "epsilon")]
        except (OSError, zipfile.BadZipFile, ValueError, TypeError) as error:
            if isinstance(error, ModelLoadError):
                raise
            raise ModelLoadError(f"{path} is not readable observation statistics ({error})") from error
        if mean.ndim != 1 or var.shape != mean.shape:
            raise ModelLoadError(f"{path}: mean and var must be 1-D of one shape, got {mean.shape} and {var.shape}")
        return cls(mean, var, *scalars)

    def copy_into(self, venv) -> None:
        """Set a ``VecNormalize``'s running statistics to these."""
        venv.obs_rms.mean = self.mean.copy()
        venv.obs_rms.var = self.var.copy()
        venv.obs_rms.count = self.count


def policy_kwargs(config: TrainConfig) -> dict[str, Any]:
    """The ``policy_kwargs`` of a stable-baselines3 model of ``config`` (network sizes, initial log std)."""
    arch = list(config.net_arch)
    if config.algo == "ppo":
        return {"net_arch": {"pi": arch, "vf": arch}, "log_std_init": config.log_std_init}
    return {"net_arch": arch}


def action_noise(config: TrainConfig, action_space: gym.spaces.Box):
    """The exploration noise of TD3 (Gaussian, ``sigma = 0.1`` of the action range), ``None`` otherwise."""
    if config.algo != "td3":
        return None
    from stable_baselines3.common.noise import NormalActionNoise

    n = action_space.shape[0]
    return NormalActionNoise(np.zeros(n), 0.1 * np.ones(n))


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
        from agents.residual_rl import ResidualSAC

        cls = ResidualSAC
    try:
        model = cls.load(archive, env=env, device="cpu", custom_objects=objects)
    except (RuntimeError, ValueError, KeyError, EOFError, OSError, AttributeError, TypeError) as error:
        raise ModelLoadError(f"{path} does not fit its configuration's {config.algo} model ({error})") from error
    if config.method == "sac-residual":
        model.burn_in_steps = int(config.agent_options["burn_in_steps"])
        model.warmup_noise = float(config.agent_options["warmup_noise"])
    return model


def applied_normalizer(normalizer: ObservationNormalizer | None, config: TrainConfig) -> ObservationNormalizer | None:
    """The normalisation an agent of ``config`` applies, given its saved running statistics.

    With ``config.normalization`` ``"floor"`` or ``"bounds"`` the statistics pass through
    :func:`agents.normalization.effective_statistics`; with ``"running"`` they are used as they are.
    """
    if normalizer is None or config.normalization == "running":
        return normalizer
    from agents.normalization import effective_statistics

    mean, var = effective_statistics(
        normalizer.mean,
        normalizer.var,
        observation_space_of(config),
        config.std_floor,
        config.normalization,
        normalizer.epsilon,
    )
    return ObservationNormalizer(mean, var, normalizer.count, normalizer.clip, normalizer.epsilon)


class AgentPolicy:
    """A trained agent as a ``predict``-style policy on the plain env's observations.

    It applies what training applied around the network: in residual mode the base policy's
    action, the observation and the applied action of :class:`~pa10_gym.wrappers.ResidualAction`
    (the one residual implementation); then the observation normalisation.
    Observations may be ``(D,)`` or ``(N, D)``; ``state`` and ``episode_start`` are passed to the
    base policy.

    Args:
        model: the stable-baselines3 model.
        config: its training configuration.
        normalizer: the observation normalisation, or ``None``.
        base_policy: the residual base (residual mode only).
        action_low, action_high: bounds of the env's action, ``(n,)``.
    """

    def __init__(
        self,
        model,
        config: TrainConfig,
        normalizer: ObservationNormalizer | None,
        base_policy: PredictPolicy | None,
        action_low: np.ndarray,
        action_high: np.ndarray,
    ) -> None:
        if config.residual and base_policy is None:
            raise ConfigurationError("base_policy must be given for a residual agent, got None")
        self.model = model
        self.config = config
        self.normalizer = normalizer
        self.base_policy = base_policy
        self.action_low = np.asarray(action_low, dtype=np.float64)
        self.action_high = np.asarray(action_high, dtype=np.float64)
        space = gym.spaces.Box(self.action_low, self.action_high, dtype=np.float64)
        self.residual_action = residual_action_of(config, space) if config.residual else None

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Applied actions ``(n,)`` or ``(N, n)`` (float32) and the base policy's state."""
        obs = np.asarray(observation, dtype=np.float32)
        base = None
        net_obs = obs
        if self.residual_action is not None:
            base, state = self.residual_action.base(self.base_policy, obs, state, episode_start)
            net_obs = self.residual_action.observe(obs, base)
        if self.normalizer is not None:
            net_obs = self.normalizer(net_obs)
        action, _ = self.model.predict(net_obs, deterministic=deterministic)
        if base is None:
            return np.asarray(action, dtype=np.float32), state
        return self.residual_action.applied(base, action).astype(np.float32), state


def load_policy(path: str | Path, env: gym.Env, config: TrainConfig | None = None) -> AgentPolicy:
    """A saved model ``.zip`` as a ``predict``-style policy for ``env`` (see :class:`AgentPolicy`).

    Args:
        path: the model file; its run's ``config.json`` is found with :func:`find_config` unless
            ``config`` is given, its statistics at :func:`stats_path`.
        env: the plain env the policy will act in (gives the action bounds and the residual base).
        config: the run's configuration, if known.

    Torch is set to the configuration's ``torch_threads`` (process-wide).

    Raises:
        ModelLoadError: if the file, its configuration or its statistics are missing or unsafe.
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise ModelLoadError(f"model file {path} does not exist")
    config = config or TrainConfig.load(find_config(path))
    torch.set_num_threads(config.torch_threads)
    model = load_model(path, config)
    normalizer = None
    if config.normalize_observation:
        stats = stats_path(path)
        if not stats.is_file():
            raise ModelLoadError(f"observation statistics {stats} of {path} are missing")
        normalizer = ObservationNormalizer.load(stats)
        expected = observation_space_of(config).shape
        if normalizer.mean.shape != expected:
            raise ModelLoadError(
                f"observation statistics {stats} must have shape {expected}, got {normalizer.mean.shape}"
            )
        normalizer = applied_normalizer(normalizer, config)
    return AgentPolicy(
        model, config, normalizer, base_policy_of(config, env), env.action_space.low, env.action_space.high
    )
