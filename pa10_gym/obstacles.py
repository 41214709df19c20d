"""Spherical obstacles, static or moving, padded to a fixed count for observations.

An obstacle's centre moves as ``c(t) = c0 + v t + A (sin(w t + phi) - sin(phi))``: a constant
velocity ``v`` plus a periodic motion of amplitude ``A`` (per axis), angular frequency ``w`` and
phase ``phi``; ``c(0) = c0``. The paper's obstacles are points (radius 0) at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa10_gym.arrays import map_arrays
from pa10_gym.errors import ConfigurationError, ShapeError, check_finite

__all__ = ["PADDING_CENTER", "PAPER_OBSTACLES", "PAPER_OBSTACLE_CENTERS", "ObstacleSet", "PaddedObstacles"]

#: The paper's two obstacle points O1, O2 [m].
PAPER_OBSTACLE_CENTERS = np.array([[-0.0454, -0.0737, 0.8367], [-0.1541, -0.0609, 0.5145]])
PAPER_OBSTACLE_CENTERS.setflags(write=False)

#: Where empty obstacle slots sit [m]: far from any robot, so they never touch a link.
PADDING_CENTER = np.array([1e3, 1e3, 1e3])


@dataclass(frozen=True, eq=False)
class PaddedObstacles:
    """Obstacle arrays padded to a fixed count ``K`` with a mask; may carry a batch shape ``B``.

    Padding entries have ``mask = False``, centre :data:`PADDING_CENTER`, zero radius and zero motion.

    Attributes:
        centers: ``B + (K, 3)`` [m]; radii: ``B + (K,)`` [m]; velocities: ``B + (K, 3)`` [m/s];
        amplitudes: ``B + (K, 3)`` [m]; angular_frequencies: ``B + (K,)`` [rad/s];
        phases: ``B + (K,)`` [rad]; mask: ``B + (K,)`` bool.
    """

    centers: np.ndarray
    radii: np.ndarray
    velocities: np.ndarray
    amplitudes: np.ndarray
    angular_frequencies: np.ndarray
    phases: np.ndarray
    mask: np.ndarray

    def state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres [m] and velocities [m/s] at times ``t`` (shape ``B`` or broadcastable).

        Returns:
            ``(positions, velocities)``, each ``B + (K, 3)``.
        """
        t = np.asarray(t, dtype=float)[..., None]
        arg = self.angular_frequencies * t + self.phases  # B + (K,)
        pos = (
            self.centers
            + self.velocities * t[..., None]
            + self.amplitudes * (np.sin(arg) - np.sin(self.phases))[..., None]
        )
        vel = self.velocities + self.amplitudes * (self.angular_frequencies * np.cos(arg))[..., None]
        return pos, vel

    def position_bounds(self, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """Per-axis bounds of each centre over ``t in [0, duration]`` [m], each ``B + (K, 3)``.

        ``c0 + v t`` is extreme at the ends of the interval; the periodic part
        ``A (sin(w t + phi) - sin(phi))`` adds at most ``2 |A|`` per axis.
        """
        drift = self.velocities * duration
        periodic = 2.0 * np.abs(self.amplitudes) * (self.angular_frequencies[..., None] > 0)
        return self.centers + np.minimum(drift, 0.0) - periodic, self.centers + np.maximum(drift, 0.0) + periodic

    def with_rows(self, index: np.ndarray, rows: PaddedObstacles) -> PaddedObstacles:
        """A copy of this batch ``(N,)`` with entries ``index`` replaced by the batch ``rows``."""

        def put(arr: np.ndarray, new: np.ndarray) -> np.ndarray:
            out = arr.copy()
            out[index] = new
            return out

        return map_arrays(put, self, rows)

    @staticmethod
    def stack(items: list[PaddedObstacles]) -> PaddedObstacles:
        """Stack padded sets of equal ``K`` into a batch."""
        return map_arrays(lambda *arrays: np.stack(arrays), *items)


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """A set of ``K`` spherical obstacles.

    Args:
        centers: centres at ``t = 0`` [m], shape ``(K, 3)``.
        radii: radii [m], shape ``(K,)``, >= 0; default 0 (points, as in the paper).
        velocities: constant linear velocities [m/s], shape ``(K, 3)``; default 0.
        amplitudes: periodic-motion amplitudes per axis [m], shape ``(K, 3)``; default 0.
        angular_frequencies: periodic-motion angular frequencies [rad/s], shape ``(K,)``, >= 0.
        phases: periodic-motion phases [rad], shape ``(K,)``.
    """

    centers: np.ndarray
    radii: np.ndarray | None = None
    velocities: np.ndarray | None = None
    amplitudes: np.ndarray | None = None
    angular_frequencies: np.ndarray | None = None
    phases: np.ndarray | None = None

    def __post_init__(self) -> None:
        centers = np.array(self.centers, dtype=float)
        if centers.ndim != 2 or centers.shape[1] != 3:
            raise ShapeError(f"centers must have shape (K, 3), got {centers.shape}")
        k = centers.shape[0]
        values = {"centers": centers}
        for name, shape in (
            ("radii", (k,)),
            ("velocities", (k, 3)),
            ("amplitudes", (k, 3)),
            ("angular_frequencies", (k,)),
            ("phases", (k,)),
        ):
            raw = getattr(self, name)
            arr = np.zeros(shape) if raw is None else np.array(raw, dtype=float)
            if arr.shape != shape:
                raise ShapeError(f"{name} must have shape {shape} for {k} obstacles, got {arr.shape}")
            values[name] = arr
        for name, arr in values.items():
            check_finite(name, arr)
        if np.any(values["radii"] < 0):
            raise ConfigurationError(f"radii must be >= 0 m, got {values['radii']}")
        if np.any(values["angular_frequencies"] < 0):
            raise ConfigurationError(f"angular_frequencies must be >= 0 rad/s, got {values['angular_frequencies']}")
        for name, arr in values.items():
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def count(self) -> int:
        """Number of obstacles ``K``."""
        return self.centers.shape[0]

    @property
    def is_static(self) -> bool:
        """Whether no obstacle moves."""
        return not (np.any(self.velocities) or np.any(self.amplitudes * self.angular_frequencies[:, None]))

    def position_bounds(self, duration: float) -> tuple[np.ndarray, np.ndarray]:
        """Per-axis bounds of each centre over ``t in [0, duration]`` [m], each ``(K, 3)``."""
        return self.padded(self.count).position_bounds(duration)

    def speed_bound(self) -> np.ndarray:
        """An upper bound of each obstacle's speed, ``|v| + w |A|`` [m/s], ``(K,)``."""
        return np.linalg.norm(self.velocities, axis=-1) + self.angular_frequencies * np.linalg.norm(
            self.amplitudes, axis=-1
        )

    def state(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres [m] and velocities [m/s] at time(s) ``t``, each ``shape(t) + (K, 3)``."""
        return self.padded(self.count).state(t)

    def padded(self, max_count: int) -> PaddedObstacles:
        """These obstacles padded to ``max_count`` entries with a mask."""
        k = self.count
        if k > max_count:
            raise ConfigurationError(f"obstacles must number at most max_obstacles={max_count}, got {k}")
        pad = max_count - k

        def grow(arr: np.ndarray) -> np.ndarray:
            return np.concatenate([arr, np.zeros((pad,) + arr.shape[1:])], axis=0)

        return PaddedObstacles(
            centers=np.concatenate([self.centers, np.broadcast_to(PADDING_CENTER, (pad, 3))], axis=0),
            radii=grow(self.radii),
            velocities=grow(self.velocities),
            amplitudes=grow(self.amplitudes),
            angular_frequencies=grow(self.angular_frequencies),
            phases=grow(self.phases),
            mask=np.arange(max_count) < k,
        )


#: The paper's two point obstacles at rest.
PAPER_OBSTACLES = ObstacleSet(centers=PAPER_OBSTACLE_CENTERS)
