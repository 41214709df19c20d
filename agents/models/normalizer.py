"""The frozen observation normalisation of a saved agent: applied, saved and read back as plain arrays."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.models.archive import MAX_STATS_BYTES, ModelLoadError
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_npz

__all__ = ["ObservationNormalizer"]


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
