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
from pa10_gym.obstacles import PAPER_OBSTACLES, ObstacleSet, PaddedObstacles
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION, RobotModel
from pa10_gym.scene import DEFAULT_SCENE, SceneBox
from pa10_gym.state import DANGER_DISTANCE
from pa10_gym.trajectories import (
    PA10_WORKSPACE,
    PAPER_CIRCLE_RADIUS,
    PAPER_CIRCLE_TILT,
    PAPER_TASK_DURATION,
    TimingLaw,
    Trajectory,
    Workspace,
    paper_circle,
)

__all__ = [
    "TASK_NAMES",
    "TRAJECTORY_KINDS",
    "PaperTask",
    "RandomTask",
    "Scenario",
    "Task",
    "make_task",
    "sample_scenarios",
]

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
    """Samples scenarios. ``duration`` [s] is the same for every scenario of a task.

    A task may also offer ``sample_batch(rngs) -> list[Scenario]``, one scenario per generator
    equal to ``sample`` of each; :func:`sample_scenarios` (used by the vector env's resets)
    calls it when present.
    """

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

    def sample_batch(self, rngs: list[np.random.Generator]) -> list[Scenario]:
        """The paper's scenario once per generator."""
        return [self.sample(rng) for rng in rngs]


def _range(name: str, value: tuple[float, float], low: float = 0.0) -> tuple[float, float]:
    lo, hi = (float(v) for v in value)
    if not (np.isfinite(lo) and np.isfinite(hi) and low <= lo <= hi):
        raise ConfigurationError(f"{name} must be (low, high) with {low} <= low <= high, got {value}")
    return lo, hi


#: Random numbers one candidate start (configuration, trajectory, obstacle count) uses:
#: uniforms (7 perturbations, kind, two sizes, count) and normals (two axes, closed-path harmonics).
_START_UNIFORMS = 11
_CLOSED_HARMONICS = 3
_START_NORMALS = 6 + 6 * _CLOSED_HARMONICS
#: Random numbers one candidate obstacle uses: uniforms (radius, time, link, gap, anchor, speed,
#: frequency, phase) and normals (placement normal, motion direction).
_OBSTACLE_UNIFORMS = 8
_OBSTACLE_NORMALS = 6
#: Samples of the nominal motion and of the path checks.
_NOMINAL_STEPS = 50
#: Rounds of obstacle draws for one start before the start itself is drawn again.
_OBSTACLE_ROUNDS = 20
_PATH_SAMPLES = 101
_CLOSED_SAMPLES = 201


@dataclass(frozen=True)
class RandomTask:
    """Random starts, trajectories and obstacles that matter, every scenario starting safe.

    The initial configuration is the paper's theta(0) plus a uniform perturbation. Each obstacle
    is placed at a random time of the arm's nominal (obstacle-free) motion next to a random point
    of link 2 or 3, at a surface distance drawn from ``placement_band``, so the nominal motion
    brings that link into or near the danger zone; a moving obstacle is placed so that it is
    there at that time, moving mostly toward the link (along the placement normal, tilted by a
    random quarter), so that it comes into the arm's way. Placements are rejected if the obstacle's surface lies within
    ``initial_clearance`` (default ``d_T``) of any link at ``t = 0``, so every scenario starts
    with every link outside the danger zone, or within ``path_clearance`` of the desired
    end-effector path (which must stay reachable).

    Sampling is rejection sampling vectorised over a batch of generators
    (:meth:`sample_batch`): each env's scenario is a function of its own generator only, so a
    batch gives the same scenarios as one :meth:`sample` per generator. Every candidate draws a
    fixed block of random numbers from its generator, candidates are checked together, and
    rejected ones draw again: first the start and trajectory (and their nominal motion), then
    each obstacle (up to 20 rounds, after which the start is drawn again); ``max_tries``
    bounds the rounds of each.

    Args:
        obstacle_count: ``(low, high)`` number of obstacles, inclusive.
        obstacle_radius: ``(low, high)`` of obstacle radii [m].
        placement_band: ``(low, high)`` surface distance to the nominal link at placement [m].
        initial_clearance: least link clearance at ``t = 0`` [m], > 0.
        path_clearance: least clearance between obstacle and desired path [m].
        configuration_spread: half-width of the uniform perturbation of theta(0) [rad].
        trajectory_kinds: kinds drawn uniformly from ``TRAJECTORY_KINDS``.
        moving: whether obstacles move (even slots at constant velocity, odd ones periodically).
        max_speed: largest obstacle speed [m/s] for moving obstacles.
        duration: task time [s].
        timing: timing law of the trajectories.
        workspace: region every trajectory stays in.
        scene: the scene box every obstacle stays in over ``[0, duration]`` (placements leaving
            it are rejected).
        max_tries: rounds of draws before giving up (for the start, and for each start's obstacles).
    """

    obstacle_count: tuple[int, int] = (1, 3)
    obstacle_radius: tuple[float, float] = (0.0, 0.04)
    placement_band: tuple[float, float] = (0.0, 0.04)
    initial_clearance: float = DANGER_DISTANCE
    path_clearance: float = 0.06
    configuration_spread: float = 0.3
    trajectory_kinds: tuple[str, ...] = TRAJECTORY_KINDS
    moving: bool = False
    max_speed: float = 0.2
    duration: float = PAPER_TASK_DURATION
    timing: TimingLaw = "smooth"
    workspace: Workspace = field(default=PA10_WORKSPACE)
    scene: SceneBox = field(default=DEFAULT_SCENE)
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
        if self.timing not in ("smooth", "constant"):
            raise ConfigurationError(f"timing must be 'smooth' or 'constant', got {self.timing!r}")
        if isinstance(self.max_tries, bool) or not isinstance(self.max_tries, (int, np.integer)) or self.max_tries < 1:
            raise ConfigurationError(f"max_tries must be an integer >= 1, got {self.max_tries!r}")

    @property
    def max_obstacles(self) -> int:
        """Largest number of obstacles a scenario can have."""
        return self.obstacle_count[1]

    # ------------------------------------------------------------------------------------------
    def sample(self, rng: np.random.Generator) -> Scenario:
        """A random scenario drawn with ``rng``."""
        return self.sample_batch([rng])[0]

    def sample_batch(self, rngs: list[np.random.Generator]) -> list[Scenario]:
        """One random scenario per generator, each a function of its own generator only.

        Raises:
            ConfigurationError: if some generator finds no scenario in ``max_tries`` rounds.
        """
        n = len(rngs)
        scenarios: list[Scenario | None] = [None] * n
        pending = np.arange(n)
        for _ in range(self.max_tries):
            if pending.size == 0:
                break
            starts = self._draw_starts([rngs[i] for i in pending])
            q0, trajectory, count = starts
            obstacles, placed = self._place_obstacles([rngs[i] for i in pending], q0, trajectory, count)
            for row in np.flatnonzero(placed):
                scenarios[pending[row]] = Scenario(q0[row], trajectory[row], obstacles[row])
            pending = pending[~placed]
        if pending.size:
            raise ConfigurationError(
                f"RandomTask found no scenario in max_tries={self.max_tries} rounds; widen placement_band, "
                f"lower initial_clearance ({self.initial_clearance}) or lower obstacle_count ({self.obstacle_count})"
            )
        return scenarios  # type: ignore[return-value]

    # ------------------------------------------------------------------------------------------
    def _draw_starts(self, rngs: list[np.random.Generator]) -> tuple[np.ndarray, Trajectory, np.ndarray]:
        """Accepted starts for every generator: ``q0 (M, n)``, trajectories ``(M,)``, counts ``(M,)``."""
        m = len(rngs)
        q0 = np.empty((m, PA10_7C.n_joints))
        blocks: list[np.ndarray | None] = [None] * m
        pending = np.arange(m)
        for _ in range(self.max_tries):
            if pending.size == 0:
                break
            uniforms = np.stack([rngs[i].random(_START_UNIFORMS) for i in pending])
            normals = np.stack([rngs[i].standard_normal(_START_NORMALS) for i in pending])
            candidate_q0, trajectory, ok = self._candidate_starts(uniforms, normals)
            for row in np.flatnonzero(ok):
                q0[pending[row]] = candidate_q0[row]
                blocks[pending[row]] = np.concatenate([uniforms[row], normals[row]])
            pending = pending[~ok]
        if pending.size:
            raise ConfigurationError(
                f"RandomTask found no start and trajectory in max_tries={self.max_tries} draws; "
                f"lower configuration_spread ({self.configuration_spread}) or widen the workspace"
            )
        block = np.stack(blocks)  # type: ignore[arg-type]
        _, trajectory, _ = self._candidate_starts(block[:, :_START_UNIFORMS], block[:, _START_UNIFORMS:])
        lo, hi = self.obstacle_count
        count = lo + np.minimum((block[:, 10] * (hi - lo + 1)).astype(int), hi - lo)
        return q0, trajectory, count

    def _candidate_starts(self, uniforms: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, Trajectory, np.ndarray]:
        """Start configurations, trajectories ``(M,)`` and whether each is acceptable, from random blocks."""
        model = PA10_7C
        m = uniforms.shape[0]
        spread = self.configuration_spread
        q0 = PAPER_INITIAL_CONFIGURATION + spread * (2.0 * uniforms[:, :7] - 1.0)
        start = model.end_effector_position(q0)
        kinds = np.array(self.trajectory_kinds)[
            np.minimum((uniforms[:, 7] * len(self.trajectory_kinds)).astype(int), len(self.trajectory_kinds) - 1)
        ]
        u = _unit_rows(normals[:, 0:3])
        v = normals[:, 3:6] - np.sum(normals[:, 3:6] * u, axis=-1, keepdims=True) * u
        v = _unit_rows(v)
        size_a, size_b = uniforms[:, 8], uniforms[:, 9]
        h = _CLOSED_HARMONICS
        linear = np.zeros((m, 3))
        cos_coeffs = np.zeros((m, h, 3))
        sin_coeffs = np.zeros((m, h, 3))
        circle_rows = kinds == "circle"
        radius = 0.08 + 0.12 * size_a
        cos_coeffs[circle_rows, 0] = (radius[:, None] * u)[circle_rows]
        sin_coeffs[circle_rows, 0] = (radius[:, None] * v)[circle_rows]
        line_rows = kinds == "line"
        linear[line_rows] = ((0.1 + 0.2 * size_a)[:, None] * u)[line_rows]
        eight_rows = kinds == "figure_eight"
        width, height = 0.15 + 0.2 * size_a, 0.08 + 0.12 * size_b
        sin_coeffs[eight_rows, 0] = (0.5 * width[:, None] * u)[eight_rows]
        sin_coeffs[eight_rows, 1] = (0.5 * height[:, None] * v)[eight_rows]
        closed_rows = kinds == "closed"
        closed_ok = np.ones(m, dtype=bool)
        if np.any(closed_rows):
            decay = 1.0 / np.arange(1, h + 1) ** 2
            harmonics = normals[closed_rows, 6:].reshape(-1, 2, h, 3) * decay[:, None]
            c = int(np.sum(closed_rows))
            unit = Trajectory(start[closed_rows], np.zeros((c, 3)), harmonics[:, 0], harmonics[:, 1], np.ones(c),
                              np.ones(c, bool))  # fmt: skip
            s = np.linspace(0.0, 1.0, _CLOSED_SAMPLES)
            excursion = np.max(np.linalg.norm(unit.offset(s[:, None])[0], axis=-1), axis=0)  # (C,)
            closed_ok[closed_rows] = excursion > 1e-9
            scale = (0.1 + 0.15 * size_a[closed_rows]) / np.where(excursion > 1e-9, excursion, 1.0)
            cos_coeffs[closed_rows] = harmonics[:, 0] * scale[:, None, None]
            sin_coeffs[closed_rows] = harmonics[:, 1] * scale[:, None, None]
        trajectory = Trajectory(
            start, linear, cos_coeffs, sin_coeffs, np.full(m, self.duration), np.full(m, self.timing == "smooth")
        )
        path = trajectory.position(np.linspace(0.0, self.duration, _PATH_SAMPLES)[:, None])  # (S, M, 3)
        ok = (
            model.within_position_limits(q0)
            & self.workspace.contains(start)
            & np.all(self.workspace.contains(path), axis=0)
            & (closed_ok | ~closed_rows)
        )
        return q0, trajectory, ok

    def _place_obstacles(
        self, rngs: list[np.random.Generator], q0: np.ndarray, trajectory: Trajectory, count: np.ndarray
    ) -> tuple[list[ObstacleSet], np.ndarray]:
        """Obstacles for every start, and whether all of each start's obstacles were placed."""
        model = PA10_7C
        m, slots = len(rngs), self.obstacle_count[1]
        times, path, path_velocity = trajectory.samples(_NOMINAL_STEPS)  # (S, M), (S, M, 3), (S, M, 3)
        q_nominal = nominal_motion(model, q0, times, path, path_velocity)  # (S, M, n)
        fields = ("centers", "radii", "velocities", "amplitudes", "angular_frequencies", "phases")
        chosen = {
            "centers": np.zeros((m, slots, 3)),
            "radii": np.zeros((m, slots)),
            "velocities": np.zeros((m, slots, 3)),
            "amplitudes": np.zeros((m, slots, 3)),
            "angular_frequencies": np.zeros((m, slots)),
            "phases": np.zeros((m, slots)),
        }
        filled = np.arange(slots) >= count[:, None]  # slots beyond the count need nothing
        pending = np.flatnonzero(~np.all(filled, axis=1))
        for _ in range(min(self.max_tries, _OBSTACLE_ROUNDS)):
            if pending.size == 0:
                break
            uniforms = np.stack([rngs[i].random((slots, _OBSTACLE_UNIFORMS)) for i in pending])
            normals = np.stack([rngs[i].standard_normal((slots, _OBSTACLE_NORMALS)) for i in pending])
            candidate, ok = self._candidate_obstacles(
                uniforms, normals, times[:, pending], q_nominal[:, pending], path[:, pending]
            )
            take = ok & ~filled[pending]
            rows, cols = np.nonzero(take)
            for name in fields:
                chosen[name][pending[rows], cols] = candidate[name][rows, cols]
            filled[pending] |= take
            pending = pending[~np.all(filled[pending], axis=1)]
        placed = np.all(filled, axis=1)
        sets = [
            ObstacleSet(**{name: chosen[name][i, : count[i]] for name in fields}) if placed[i] else None
            for i in range(m)
        ]
        return sets, placed  # type: ignore[return-value]

    def _candidate_obstacles(
        self,
        uniforms: np.ndarray,
        normals: np.ndarray,
        times: np.ndarray,
        q_nominal: np.ndarray,
        path: np.ndarray,
    ) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Candidate obstacles ``(M, slots)`` from random blocks, and whether each is acceptable.

        Args:
            uniforms, normals: random blocks, ``(M, slots, 8)`` and ``(M, slots, 6)``.
            times: nominal-motion times [s], ``(S, M)``.
            q_nominal: nominal joint positions [rad], ``(S, M, n)``.
            path: desired path at ``times`` [m], ``(S, M, 3)``.
        """
        model = PA10_7C
        m, slots = uniforms.shape[:2]
        n_samples = times.shape[0]
        rows = np.arange(m)[:, None]
        r_lo, r_hi = self.obstacle_radius
        radius = r_lo + (r_hi - r_lo) * uniforms[..., 0]
        k = np.minimum((uniforms[..., 1] * n_samples).astype(int), n_samples - 1)  # (M, slots)
        link = 1 + (uniforms[..., 2] >= 0.5).astype(int)  # links 2 and 3 sweep the workspace
        starts, ends = model.link_segments(model.forward(q_nominal[k, rows]))  # (M, slots, L, 3)
        a = np.take_along_axis(starts, link[..., None, None], axis=-2)[..., 0, :]  # (M, slots, 3)
        b = np.take_along_axis(ends, link[..., None, None], axis=-2)[..., 0, :]
        axis = _unit_rows(b - a)
        normal = normals[..., 0:3] - np.sum(normals[..., 0:3] * axis, axis=-1, keepdims=True) * axis
        normal = _unit_rows(normal)
        g_lo, g_hi = self.placement_band
        gap = g_lo + (g_hi - g_lo) * uniforms[..., 3]
        anchor = a + (0.2 + 0.7 * uniforms[..., 4])[..., None] * (b - a)
        target = anchor + normal * (model.link_radii[link] + radius + gap)[..., None]
        velocity = np.zeros((m, slots, 3))
        amplitude = np.zeros((m, slots, 3))
        omega = np.zeros((m, slots))
        phase = np.zeros((m, slots))
        if self.moving:
            # Mostly head-on: at the placement time the obstacle moves into the link's way.
            direction = _unit_rows(-normal + 0.25 * _unit_rows(normals[..., 3:6]))
            speed = (0.2 + 0.8 * uniforms[..., 5]) * self.max_speed
            constant = (np.arange(slots) % 2 == 0)[None, :]
            velocity = np.where(constant[..., None], direction * speed[..., None], 0.0)
            omega = np.where(constant, 0.0, 2.0 * np.pi * (0.1 + 0.2 * uniforms[..., 6]))
            amplitude = np.where(
                constant[..., None], 0.0, direction * (speed / np.where(constant, 1.0, omega))[..., None]
            )
            phase = np.where(constant, 0.0, 2.0 * np.pi * uniforms[..., 7])
        # Choose c0 so that the obstacle is at `target` when the arm passes there: one obstacle
        # per (start, slot), batch shape (M, slots).
        t_k = times[k, rows]  # (M, slots)

        def motion(centers: np.ndarray) -> PaddedObstacles:
            return PaddedObstacles(
                centers[..., None, :],
                radius[..., None],
                velocity[..., None, :],
                amplitude[..., None, :],
                omega[..., None],
                phase[..., None],
                np.ones((m, slots, 1), dtype=bool),
            )

        if self.moving:
            centers = 2.0 * target - motion(target).state(t_k)[0][..., 0, :]
            obstacles = motion(centers)
            moving_centers = obstacles.state(times[:, :, None])[0][..., 0, :]  # (S, M, slots, 3)
        else:
            centers = target
            obstacles = motion(centers)
            moving_centers = centers[None]
        start_links = model.link_segments(model.forward(q_nominal[0]))  # each (M, L, 3)
        start_prox = proximity(*start_links, model.link_radii, centers, radius)  # (M, L, slots)
        clear_at_start = np.min(start_prox.clearance, axis=-2) >= self.initial_clearance
        path_gap = np.min(np.linalg.norm(moving_centers - path[:, :, None, :], axis=-1), axis=0)  # (M, slots)
        clear_of_path = path_gap >= radius + self.path_clearance
        in_scene = self.scene.contains_bounds(*obstacles.position_bounds(self.duration))[..., 0]
        candidate = {
            "centers": centers,
            "radii": radius,
            "velocities": velocity,
            "amplitudes": amplitude,
            "angular_frequencies": omega,
            "phases": phase,
        }
        return candidate, clear_at_start & clear_of_path & in_scene


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """Each row of ``v`` (``(..., 3)``) scaled to unit length (zero rows become ``+x``)."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(norm > 0.0, v / np.where(norm > 0.0, norm, 1.0), np.array([1.0, 0.0, 0.0]))


def sample_scenarios(task: Task, rngs: list[np.random.Generator]) -> list[Scenario]:
    """One scenario per generator: in one batch where the task can (``sample_batch``), else one by one."""
    batch = getattr(task, "sample_batch", None)
    if callable(batch):
        return list(batch(rngs))
    return [task.sample(rng) for rng in rngs]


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
