"""Tasks: what an episode asks of the arm, a trajectory and a set of obstacles.

A task samples a :class:`Scenario` (initial configuration, trajectory, obstacles) from the
env's random generator at every reset. Three tasks are provided:

- :class:`PaperTask`: the scenario of Liu & Wang (2005), Sec. 4, deterministic;
- :class:`RandomTask`: random start, random trajectory (circle, line, figure-eight or random
  closed path) and random obstacles placed near the links' nominal swept volume;
- the same with ``moving=True``: obstacles that move at constant velocity or periodically.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from pa10_gym.errors import ConfigurationError, ShapeError, check_finite
from pa10_gym.geometry import proximity
from pa10_gym.motion import nominal_motion
from pa10_gym.obstacles import PAPER_OBSTACLES, ObstacleSet
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION, RobotModel
from pa10_gym.trajectories import (
    PA10_WORKSPACE,
    PAPER_CIRCLE_RADIUS,
    PAPER_CIRCLE_TILT,
    PAPER_TASK_DURATION,
    TimingLaw,
    Trajectory,
    Workspace,
    circle,
    figure_eight,
    line,
    paper_circle,
    random_closed_path,
)

__all__ = ["TASK_NAMES", "TRAJECTORY_KINDS", "PaperTask", "RandomTask", "Scenario", "Task", "make_task"]

TRAJECTORY_KINDS = ("circle", "line", "figure_eight", "closed")


@dataclass(frozen=True, eq=False)
class Scenario:
    """One episode's setting.

    Attributes:
        initial_configuration: joint positions at ``t = 0`` [rad], shape ``(n,)``.
        trajectory: desired end-effector trajectory (unbatched).
        obstacles: the obstacles.
    """

    initial_configuration: np.ndarray
    trajectory: Trajectory
    obstacles: ObstacleSet

    def validate(self, model: RobotModel, max_obstacles: int) -> None:
        """Raise a :class:`ValueError` subclass if this scenario does not fit ``model``."""
        q0 = np.asarray(self.initial_configuration, dtype=float)
        if q0.shape != (model.n_joints,):
            raise ShapeError(f"initial_configuration must have shape ({model.n_joints},), got {q0.shape}")
        check_finite("initial_configuration", q0)
        if not model.within_position_limits(q0):
            raise ConfigurationError(
                f"initial_configuration must lie within the joint limits +-{np.round(model.position_limits, 4)} rad, "
                f"got {q0}"
            )
        if not isinstance(self.trajectory, Trajectory) or self.trajectory.batch_shape != ():
            raise ConfigurationError(f"trajectory must be a single Trajectory, got {self.trajectory!r}")
        if not isinstance(self.obstacles, ObstacleSet):
            raise ConfigurationError(f"obstacles must be an ObstacleSet, got {type(self.obstacles).__name__}")
        if self.obstacles.count > max_obstacles:
            raise ConfigurationError(
                f"obstacles must number at most max_obstacles={max_obstacles}, got {self.obstacles.count}"
            )


@runtime_checkable
class Task(Protocol):
    """Samples scenarios. ``duration`` [s] is the same for every scenario of a task."""

    name: str
    duration: float

    def sample(self, rng: np.random.Generator) -> Scenario:
        """A scenario drawn with ``rng``."""
        ...


@dataclass(frozen=True)
class PaperTask:
    """The paper's scenario: theta(0), the tilted circle of radius 0.2 m over 10 s, two point obstacles.

    Args:
        tilt: circle plane tilt about x [rad] (``pi/6``; ``-pi/6`` is the other reading).
        timing: ``"smooth"`` (default) or ``"constant"``.
        radius: circle radius [m].
        duration: task time [s].
    """

    tilt: float = PAPER_CIRCLE_TILT
    timing: TimingLaw = "smooth"
    radius: float = PAPER_CIRCLE_RADIUS
    duration: float = PAPER_TASK_DURATION
    name: str = "paper"

    def __post_init__(self) -> None:
        # Build once to validate the arguments.
        self.sample(np.random.default_rng(0))

    def sample(self, rng: np.random.Generator) -> Scenario:
        """The paper's scenario (``rng`` is unused: the scenario is fixed)."""
        q0 = PAPER_INITIAL_CONFIGURATION.copy()
        start = PA10_7C.end_effector_position(q0)
        return Scenario(q0, paper_circle(start, self.radius, self.tilt, self.duration, self.timing), PAPER_OBSTACLES)


def _range(name: str, value: tuple[float, float], low: float = 0.0) -> tuple[float, float]:
    lo, hi = (float(v) for v in value)
    if not (np.isfinite(lo) and np.isfinite(hi) and low <= lo <= hi):
        raise ConfigurationError(f"{name} must be (low, high) with {low} <= low <= high, got {value}")
    return lo, hi


@dataclass(frozen=True)
class RandomTask:
    """Random starts, trajectories and obstacles that matter.

    The initial configuration is the paper's theta(0) plus a uniform perturbation. Each obstacle
    is placed at a random time of the arm's nominal (obstacle-free) motion next to a random point
    of link 2 or 3, at a surface distance drawn from ``placement_band``, so the nominal motion
    brings that link into or near the danger zone. Placements are rejected if the obstacle lies
    within ``initial_clearance`` of any link at ``t = 0`` or within ``path_clearance`` of the
    desired end-effector path (which must stay reachable).

    Args:
        obstacle_count: ``(low, high)`` number of obstacles, inclusive.
        obstacle_radius: ``(low, high)`` of obstacle radii [m].
        placement_band: ``(low, high)`` surface distance to the nominal link at placement [m].
        initial_clearance: least link clearance at ``t = 0`` [m], > 0.
        path_clearance: least clearance between obstacle and desired path [m].
        configuration_spread: half-width of the uniform perturbation of theta(0) [rad].
        trajectory_kinds: kinds drawn uniformly from ``TRAJECTORY_KINDS``.
        moving: whether obstacles move (half at constant velocity, half periodically).
        max_speed: largest obstacle speed [m/s] for moving obstacles.
        duration: task time [s].
        timing: timing law of the trajectories.
        workspace: region every trajectory stays in.
        max_tries: scenario draws before giving up.
    """

    obstacle_count: tuple[int, int] = (1, 3)
    obstacle_radius: tuple[float, float] = (0.0, 0.04)
    placement_band: tuple[float, float] = (0.0, 0.04)
    initial_clearance: float = 0.02
    path_clearance: float = 0.06
    configuration_spread: float = 0.3
    trajectory_kinds: tuple[str, ...] = TRAJECTORY_KINDS
    moving: bool = False
    max_speed: float = 0.05
    duration: float = PAPER_TASK_DURATION
    timing: TimingLaw = "smooth"
    workspace: Workspace = field(default=PA10_WORKSPACE)
    max_tries: int = 100
    name: str = "random"

    def __post_init__(self) -> None:
        lo, hi = self.obstacle_count
        if not (isinstance(lo, (int, np.integer)) and isinstance(hi, (int, np.integer)) and 0 <= lo <= hi):
            raise ConfigurationError(f"obstacle_count must be integers 0 <= low <= high, got {self.obstacle_count}")
        _range("obstacle_radius", self.obstacle_radius)
        _range("placement_band", self.placement_band)
        for name in ("initial_clearance", "path_clearance", "configuration_spread", "max_speed", "duration"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigurationError(f"{name} must be > 0, got {value!r}")
        unknown = set(self.trajectory_kinds) - set(TRAJECTORY_KINDS)
        if not self.trajectory_kinds or unknown:
            raise ConfigurationError(
                f"trajectory_kinds must be a non-empty subset of {TRAJECTORY_KINDS}, got {self.trajectory_kinds}"
            )
        if self.max_tries < 1:
            raise ConfigurationError(f"max_tries must be >= 1, got {self.max_tries}")

    @property
    def max_obstacles(self) -> int:
        """Largest number of obstacles a scenario can have."""
        return self.obstacle_count[1]

    # ------------------------------------------------------------------------------------------
    def sample(self, rng: np.random.Generator) -> Scenario:
        """A random scenario drawn with ``rng``."""
        for _ in range(self.max_tries):
            scenario = self._try_sample(rng)
            if scenario is not None:
                return scenario
        raise ConfigurationError(
            f"RandomTask found no scenario in max_tries={self.max_tries} draws; widen placement_band "
            f"or lower obstacle_count ({self.obstacle_count})"
        )

    def _try_sample(self, rng: np.random.Generator) -> Scenario | None:
        model = PA10_7C
        spread = self.configuration_spread
        q0 = PAPER_INITIAL_CONFIGURATION + rng.uniform(-spread, spread, model.n_joints)
        if not model.within_position_limits(q0):
            return None
        start = model.end_effector_position(q0)
        if not self.workspace.contains(start):
            return None
        trajectory = self._sample_trajectory(rng, start)
        if trajectory is None:
            return None
        times, q_nominal = nominal_motion(model, q0, trajectory, n_steps=50)
        n_obstacles = int(rng.integers(self.obstacle_count[0], self.obstacle_count[1] + 1))
        obstacles = self._place_obstacles(rng, model, q0, trajectory, times, q_nominal, n_obstacles)
        if obstacles is None:
            return None
        return Scenario(q0, trajectory, obstacles)

    def _sample_trajectory(self, rng: np.random.Generator, start: np.ndarray) -> Trajectory | None:
        kind = self.trajectory_kinds[int(rng.integers(len(self.trajectory_kinds)))]
        args = {"duration": self.duration, "timing": self.timing}
        if kind == "closed":
            try:
                return random_closed_path(rng, start, workspace=self.workspace, **args)
            except ConfigurationError:
                return None
        u, v = _orthonormal_pair(rng)
        if kind == "circle":
            trajectory = circle(start, rng.uniform(0.08, 0.2), u, v, **args)
        elif kind == "line":
            trajectory = line(start, start + rng.uniform(0.1, 0.3) * u, **args)
        else:
            trajectory = figure_eight(start, rng.uniform(0.15, 0.35), rng.uniform(0.08, 0.2), u, v, **args)
        path = trajectory.position(np.linspace(0.0, self.duration, 101))
        return trajectory if np.all(self.workspace.contains(path)) else None

    def _place_obstacles(
        self,
        rng: np.random.Generator,
        model: RobotModel,
        q0: np.ndarray,
        trajectory: Trajectory,
        times: np.ndarray,
        q_nominal: np.ndarray,
        n_obstacles: int,
    ) -> ObstacleSet | None:
        kin = model.forward(q_nominal)
        starts, ends = model.link_segments(kin)  # (S, L, 3)
        path = trajectory.position(times)  # (S, 3)
        centers, radii, velocities, amplitudes, omegas, phases = [], [], [], [], [], []
        for i in range(n_obstacles):
            radius = rng.uniform(*self.obstacle_radius)
            k = int(rng.integers(len(times)))
            link = int(rng.choice([1, 2]))  # links 2 and 3 sweep the workspace
            a, b = starts[k, link], ends[k, link]
            axis = (b - a) / np.linalg.norm(b - a)
            normal = rng.normal(size=3)
            normal -= (normal @ axis) * axis
            normal /= np.linalg.norm(normal)
            gap = rng.uniform(*self.placement_band)
            anchor = a + rng.uniform(0.2, 0.9) * (b - a)
            target = anchor + normal * (model.link_radii[link] + radius + gap)
            velocity, amplitude, omega, phase = np.zeros(3), np.zeros(3), 0.0, 0.0
            if self.moving:
                direction = rng.normal(size=3)
                direction /= np.linalg.norm(direction)
                if i % 2 == 0:
                    velocity = direction * rng.uniform(0.2, 1.0) * self.max_speed
                else:
                    omega = 2 * np.pi * rng.uniform(0.1, 0.3)
                    amplitude = direction * rng.uniform(0.2, 1.0) * self.max_speed / omega
                    phase = rng.uniform(0.0, 2 * np.pi)
            # Choose c0 so that the obstacle is at `target` when the arm passes there.
            probe = ObstacleSet(target[None], [radius], velocity[None], amplitude[None], [omega], [phase])
            displacement = probe.state(times[k])[0][0] - target
            obstacle = ObstacleSet(
                (target - displacement)[None], [radius], velocity[None], amplitude[None], [omega], [phase]
            )
            moving_centers = obstacle.state(times)[0][:, 0]  # (S, 3)
            start_prox = proximity(starts[0], ends[0], model.link_radii, moving_centers[:1], np.array([radius]))
            if np.min(start_prox.clearance) < self.initial_clearance:
                return None
            if np.min(np.linalg.norm(moving_centers - path, axis=-1)) < radius + self.path_clearance:
                return None
            centers.append(obstacle.centers[0])
            radii.append(radius)
            velocities.append(velocity)
            amplitudes.append(amplitude)
            omegas.append(omega)
            phases.append(phase)
        if n_obstacles == 0:
            return ObstacleSet(np.zeros((0, 3)))
        return ObstacleSet(np.array(centers), radii, np.array(velocities), np.array(amplitudes), omegas, phases)


def _orthonormal_pair(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    v = rng.normal(size=3)
    v -= (v @ u) * u
    return u, v / np.linalg.norm(v)


TASK_NAMES = ("paper", "random", "moving")


def make_task(task: str | Task) -> Task:
    """A task from its name (``"paper"``, ``"random"``, ``"moving"``) or a :class:`Task` as is."""
    if isinstance(task, str):
        if task == "paper":
            return PaperTask()
        if task == "random":
            return RandomTask()
        if task == "moving":
            return RandomTask(moving=True, name="moving")
        raise ConfigurationError(f"task must be one of {TASK_NAMES} or a Task, got {task!r}")
    if not isinstance(task, Task):
        raise ConfigurationError(f"task must be one of {TASK_NAMES} or a Task, got {type(task).__name__}")
    return task
