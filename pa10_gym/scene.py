"""The scene box: the declared workspace that bounds every observation entry.

Every position the env observes (end effector, target, obstacle centres) lies in the box,
every observed speed (target, obstacles) is at most ``max_speed``, every obstacle radius at
most ``max_radius``. The arm cannot leave the box (it contains the ball of the arm's reach,
checked by the env); targets and obstacles are checked at every reset over the task's whole
duration ``[0, T]`` (after ``T`` they rest), with the closed-form bounds of
:meth:`~pa10_gym.trajectories.Trajectory.position_bounds` and
:meth:`~pa10_gym.obstacles.ObstacleSet.position_bounds`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa10_gym.errors import ConfigurationError, check_positive

__all__ = ["DEFAULT_SCENE", "SceneBox"]

_AXES = "xyz"


@dataclass(frozen=True)
class SceneBox:
    """An axis-aligned box in the base frame with speed and size limits.

    Args:
        low: lower corner [m], three finite numbers, each < 0 (the base is inside).
        high: upper corner [m], three finite numbers, each > 0.
        max_speed: largest target or obstacle speed [m/s], > 0.
        max_radius: largest obstacle radius [m], > 0.
    """

    low: tuple[float, float, float] = (-2.0, -2.0, -2.0)
    high: tuple[float, float, float] = (2.0, 2.0, 2.0)
    max_speed: float = 2.0
    max_radius: float = 0.5

    def __post_init__(self) -> None:
        low = tuple(float(v) for v in self.low)
        high = tuple(float(v) for v in self.high)
        if len(low) != 3 or len(high) != 3:
            raise ConfigurationError(f"low and high must have 3 entries each, got {self.low} and {self.high}")
        if not (all(np.isfinite(low + high)) and all(lo < 0.0 < hi for lo, hi in zip(low, high, strict=True))):
            raise ConfigurationError(f"scene box must satisfy low < 0 < high and be finite, got {low} and {high}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        object.__setattr__(self, "max_speed", check_positive("max_speed", self.max_speed))
        object.__setattr__(self, "max_radius", check_positive("max_radius", self.max_radius))

    @property
    def diagonal(self) -> float:
        """Length of the box's diagonal [m]: an upper bound on any distance inside it."""
        return float(np.linalg.norm(np.subtract(self.high, self.low)))

    def contains_ball(self, radius: float) -> bool:
        """Whether the ball of ``radius`` [m] about the origin lies inside the box."""
        return bool(min(-max(self.low), min(self.high)) >= radius)

    def contains_bounds(self, low: np.ndarray, high: np.ndarray) -> np.ndarray:
        """Whether each box ``[low, high]`` (shape ``(..., 3)``) lies inside the scene box, ``(...)``."""
        return np.all((low >= np.array(self.low)) & (high <= np.array(self.high)), axis=-1)

    def check_positions(self, name: str, low: np.ndarray, high: np.ndarray) -> None:
        """Raise :class:`ConfigurationError` unless every position bound lies inside the box.

        Args:
            name: what is checked, for the message (e.g. ``"options['obstacles']"``).
            low, high: per-item lower and upper bounds of positions over time [m], ``(K, 3)`` or ``(3,)``.
        """
        low2, high2 = np.atleast_2d(low), np.atleast_2d(high)
        below, above = ~(low2 >= np.array(self.low)), ~(high2 <= np.array(self.high))
        if not (below.any() or above.any()):
            return
        k, axis = np.argwhere(below | above)[0]
        value = low2[k, axis] if below[k, axis] else high2[k, axis]
        item = f" (entry {k})" if np.ndim(low) == 2 else ""
        raise ConfigurationError(
            f"{name}{item} must stay inside the scene box over the task, {_AXES[axis]} in "
            f"[{self.low[axis]}, {self.high[axis]}] m, got {_AXES[axis]} = {value:.6g} m"
        )

    def check_bound(self, name: str, what: str, values: np.ndarray, limit: float, unit: str) -> None:
        """Raise :class:`ConfigurationError` if any of ``values`` exceeds ``limit``."""
        arr = np.atleast_1d(values)
        bad = np.flatnonzero(~(arr <= limit))
        if bad.size:
            raise ConfigurationError(
                f"{name} {what} must be at most the scene box's {limit} {unit}, got {arr[bad[0]]:.6g} {unit}"
            )


#: The scene of every registered id: a 4 m cube about the base, speeds up to 2 m/s, radii up to 0.5 m.
DEFAULT_SCENE = SceneBox()
