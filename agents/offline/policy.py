"""A saved offline agent (``*.npz``) as a ``predict`` policy, read as untrusted data.

The file is an uncompressed ``.npz`` of plain arrays, no pickles (:func:`pa10_gym.files.read_npz`):

- ``meta``: UTF-8 JSON as ``uint8``: ``{"format": "pa10-gym offline agent", "version": 1, "env_id",
  "observation_size", "action_size", "layers", "algorithm", "dataset_id", "steps"}``;
- ``obs_mean``, ``obs_scale``: ``(D,)`` float32, the observation normalisation ``(obs - mean) / scale``;
- ``weight_0``, ``bias_0``, ..., ``weight_{L-1}``, ``bias_{L-1}``: the actor's layers (``weight_i``:
  ``(out, in)``), ReLU between them, ``tanh`` after the last: an action in ``[-1, 1]``.

Every entry's size is capped before it is read (:data:`MAX_ENTRY_BYTES`), the layer count and widths
are capped, and every shape, dtype and value is checked against the meta data and the env; each
error names the file and the entry. The forward pass is numpy: no torch is needed to score one.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pa10_gym.errors import ConfigurationError
from pa10_gym.files import read_npz, write_npz

__all__ = [
    "FORMAT",
    "MAX_ENTRY_BYTES",
    "MAX_LAYERS",
    "MAX_WIDTH",
    "OFFLINE_AGENT_SUFFIX",
    "OfflinePolicy",
    "load_offline_policy",
    "save_offline_policy",
]

#: The ``format`` of the meta data of an offline agent file.
FORMAT = "pa10-gym offline agent"
#: The file suffix of an offline agent.
OFFLINE_AGENT_SUFFIX = ".npz"
#: Most layers of the actor.
MAX_LAYERS = 16
#: Widest layer of the actor.
MAX_WIDTH = 4096
#: Largest entry of the file [bytes]: a 4096 x 4096 float32 weight is 64 MiB.
MAX_ENTRY_BYTES = 4 * MAX_WIDTH * MAX_WIDTH
#: Largest meta data entry [bytes].
MAX_META_BYTES = 64 * 1024


@dataclass(frozen=True)
class OfflinePolicy:
    """An actor network with its observation normalisation, as SB3's ``predict``, single or batched.

    Attributes:
        weights: the layers' weights, each ``(out, in)`` float32.
        biases: the layers' biases, each ``(out,)`` float32.
        obs_mean: ``(D,)`` float32.
        obs_scale: ``(D,)`` float32, > 0.
        meta: the file's meta data.
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    obs_mean: np.ndarray
    obs_scale: np.ndarray
    meta: dict[str, Any]

    def action(self, observation: np.ndarray) -> np.ndarray:
        """Actions ``(..., A)`` in ``[-1, 1]`` of observations ``(..., D)``."""
        x = (np.asarray(observation, dtype=np.float32) - self.obs_mean) / self.obs_scale
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = x @ w.T + b
            x = np.tanh(x) if i == last else np.maximum(x, 0.0)
        return x.astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's ``predict``: ``(action, state)``; the actor is deterministic."""
        obs = np.asarray(observation, dtype=np.float32)
        if obs.shape[-1:] != self.obs_mean.shape:
            raise ConfigurationError(f"observation must have shape (..., {self.obs_mean.shape[0]}), got {obs.shape}")
        return self.action(obs), state


def save_offline_policy(
    path: str | Path,
    weights: list[np.ndarray],
    biases: list[np.ndarray],
    obs_mean: np.ndarray,
    obs_scale: np.ndarray,
    meta: dict[str, Any],
) -> Path:
    """Write an offline agent file (atomically; see the module docstring for its entries)."""
    entries = {
        "meta": np.frombuffer(json.dumps({"format": FORMAT, "version": 1, **meta}).encode("utf-8"), dtype=np.uint8),
        "obs_mean": np.asarray(obs_mean, dtype=np.float32),
        "obs_scale": np.asarray(obs_scale, dtype=np.float32),
    }
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        entries[f"weight_{i}"] = np.asarray(w, dtype=np.float32)
        entries[f"bias_{i}"] = np.asarray(b, dtype=np.float32)
    return write_npz(path, **entries)


def _meta(path: Path, raw: np.ndarray) -> dict[str, Any]:
    what = f"offline agent {path}"
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise ConfigurationError(f"{what}: entry 'meta' must be uint8 JSON text, got {raw.dtype} {raw.shape}")
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except ValueError as error:
        raise ConfigurationError(f"{what}: entry 'meta' must be UTF-8 JSON ({error})") from error
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("version") != 1:
        raise ConfigurationError(f"{what}: entry 'meta' must name format {FORMAT!r} version 1")
    for key in ("observation_size", "action_size", "layers"):
        value = meta.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= max(MAX_WIDTH, MAX_LAYERS):
            raise ConfigurationError(f"{what}: meta {key} must be an integer in [1, {MAX_WIDTH}], got {value!r}")
    if meta["layers"] > MAX_LAYERS:
        raise ConfigurationError(f"{what}: meta layers must be at most {MAX_LAYERS} (cap), got {meta['layers']}")
    if not isinstance(meta.get("env_id"), str):
        raise ConfigurationError(f"{what}: meta env_id must be an env id, got {meta.get('env_id')!r}")
    return meta


def _layer_count(path: Path) -> int:
    """The number of ``weight_i`` entries of the file (at most :data:`MAX_LAYERS`), from its listing alone."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            listed = archive.namelist()
    except FileNotFoundError as error:
        raise ConfigurationError(f"offline agent {path} does not exist") from error
    except (OSError, zipfile.BadZipFile) as error:
        raise ConfigurationError(f"offline agent {path} is not an .npz archive ({error})") from error
    layers = sum(name.startswith("weight_") for name in listed)
    if not 1 <= layers <= MAX_LAYERS:
        raise ConfigurationError(f"offline agent {path} must hold 1 to {MAX_LAYERS} layers (cap), got {layers}")
    return layers


def load_offline_policy(path: str | Path, env: Any = None) -> OfflinePolicy:
    """The offline agent in ``path``, checked entry by entry (and against ``env``'s spaces and version, if given).

    Raises:
        ConfigurationError: naming the file and the entry: a missing file, other entries, an entry over
            its cap, a wrong shape or dtype, a non-finite value, a scale <= 0, or an env whose
            observation or action size, or MDP version, differs from the agent's.
    """
    path = Path(path)
    what = f"offline agent {path}"
    layers = _layer_count(path)
    names = ["meta", "obs_mean", "obs_scale", *(f"{k}_{i}" for i in range(layers) for k in ("weight", "bias"))]
    caps = {"meta": MAX_META_BYTES, **dict.fromkeys(names[1:], MAX_ENTRY_BYTES)}
    arrays = read_npz(path, "offline agent", caps, names=names)  # sizes checked before anything is read
    meta = _meta(path, arrays["meta"])
    if meta["layers"] != layers:
        raise ConfigurationError(f"{what}: meta layers is {meta['layers']}, the file holds {layers} layers")
    d, a = meta["observation_size"], meta["action_size"]

    def checked(name: str, shape: tuple[int | None, ...]) -> np.ndarray:
        value = arrays[name]
        if (
            value.dtype != np.float32
            or value.ndim != len(shape)
            or any(s is not None and s != v for s, v in zip(shape, value.shape, strict=True))
        ):
            raise ConfigurationError(f"{what}: entry {name!r} must be float32 of shape {shape}, got {value.dtype} "
                                     f"{value.shape}")  # fmt: skip
        if not np.all(np.isfinite(value)):
            raise ConfigurationError(f"{what}: entry {name!r} holds non-finite values")
        if any(v > MAX_WIDTH for v in value.shape):
            raise ConfigurationError(f"{what}: entry {name!r} is wider than {MAX_WIDTH} (cap): {value.shape}")
        return value

    mean, scale = checked("obs_mean", (d,)), checked("obs_scale", (d,))
    if not np.all(scale > 0):
        raise ConfigurationError(f"{what}: entry 'obs_scale' must be > 0 everywhere")
    weights, biases, width = [], [], d
    for i in range(layers):
        out = a if i == layers - 1 else None
        w = checked(f"weight_{i}", (out, width))
        weights.append(w)
        biases.append(checked(f"bias_{i}", (w.shape[0],)))
        width = w.shape[0]
    if env is not None:
        obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
        if obs_shape != (d,) or act_shape != (a,):
            raise ConfigurationError(f"{what} takes observations ({d},) and gives actions ({a},); the env has "
                                     f"{obs_shape} and {act_shape}")  # fmt: skip
        spec = getattr(env, "spec", None) or getattr(getattr(env, "unwrapped", None), "spec", None)
        trained = meta["env_id"].rsplit("-v", 1)[-1]
        if spec is not None and spec.version is not None and str(spec.version) != trained:
            raise ConfigurationError(
                f"{what} was trained on {meta['env_id']} (MDP version v{trained}); the env is {spec.id}: "
                "its actions and rewards mean something else"
            )
    return OfflinePolicy(tuple(weights), tuple(biases), mean, scale, meta)
