"""The frozen observation normalisation of a saved agent: applied, saved and read back as plain arrays."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.models.archive import MAX_STATS_BYTES, ModelLoadError
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import read_npz, write_npz

__all__ = ["MAX_CLIP", "ObservationNormalizer"]

#: The entries of a statistics file.
_ENTRIES = ("mean", "var", "count", "clip", "epsilon")
#: Largest bound of the normalised observation (stable-baselines3's default is 10).
MAX_CLIP = 1e6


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

        Every entry is checked: ``mean`` finite and 1-D, ``var`` of its shape, finite and >= 0,
        ``count`` finite and >= 0, ``clip`` in (0, :data:`MAX_CLIP`], ``epsilon`` in (0, 1].

        Raises:
            ModelLoadError: naming the file and the entry, if the file is not such statistics, holds
                a pickle, an entry is too big or a value is out of its range.
        """
        try:
            data = read_npz(path, "observation statistics", MAX_STATS_BYTES, names=_ENTRIES)
        except ConfigurationError as error:
            raise ModelLoadError(str(error)) from error
        arrays = {}
        for name in _ENTRIES:
            value = data[name]
            if value.dtype.kind not in "fiu" or (name in ("mean", "var")) != (value.ndim == 1) or value.size == 0:
                shape = "a 1-D real array" if name in ("mean", "var") else "a real scalar"
                raise ModelLoadError(
                    f"observation statistics {path}: {name} must be {shape}, got {value.dtype} {value.shape}"
                )
            arrays[name] = value.astype(np.float64)
        mean, var = arrays["mean"], arrays["var"]
        if var.shape != mean.shape:
            raise ModelLoadError(
                f"observation statistics {path}: var must have mean's shape {mean.shape}, got {var.shape}"
            )
        for name, ok, expected in (
            ("mean", np.isfinite(mean), "finite"),
            ("var", np.isfinite(var) & (var >= 0), "finite and >= 0"),
        ):
            if not ok.all():
                bad = np.flatnonzero(~ok)
                raise ModelLoadError(
                    f"observation statistics {path}: {name} must be {expected}, got {float(arrays[name][bad[0]])!r} at "
                    f"index {bad[0]} ({bad.size} of {ok.size} entries)"
                )
        count, clip, epsilon = (float(arrays[k]) for k in ("count", "clip", "epsilon"))
        for name, value, ok, expected in (
            ("count", count, np.isfinite(count) and count >= 0, "finite and >= 0"),
            ("clip", clip, 0 < clip <= MAX_CLIP, f"in (0, {MAX_CLIP:g}]"),
            ("epsilon", epsilon, 0 < epsilon <= 1, "in (0, 1]"),
        ):
            if not ok:
                raise ModelLoadError(f"observation statistics {path}: {name} must be {expected}, got {value!r}")
        return cls(mean, var, count, clip, epsilon)

    def copy_into(self, venv) -> None:
        """Set a ``VecNormalize``'s running statistics to these."""
        venv.obs_rms.mean = self.mean.copy()
        venv.obs_rms.var = self.var.copy()
        venv.obs_rms.count = self.count
