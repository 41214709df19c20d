"""``PA10AvoidEnv``: path tracking with obstacle avoidance for the PA10-7C, as a Gymnasium env."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pa10_gym.core import Measurement, Simulation, Transition
from pa10_gym.errors import ConfigurationError, ShapeError, check_positive
from pa10_gym.observation import ObservationLayout
from pa10_gym.obstacles import ObstacleSet, PaddedObstacles
from pa10_gym.reward import Reward
from pa10_gym.robot import PA10_7C, RobotModel
from pa10_gym.tasks import Scenario, Task, make_task
from pa10_gym.trajectories import Trajectory

__all__ = ["RESET_OPTIONS", "PA10AvoidEnv", "validate_action"]

#: Keys accepted in ``reset(options=...)``.
RESET_OPTIONS = ("initial_configuration", "trajectory", "obstacles")


def validate_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The action as a float64 array, or a ``ValueError`` saying what is wrong with it.

    Args:
        action: the action given to ``step``.
        shape: the expected shape, ``(n,)`` or ``(N, n)``.
    """
    arr = np.asarray(action)
    if arr.dtype.kind != "f":
        raise ValueError(f"action must be a floating-point array of shape {shape}, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action must be finite, got {arr}")
    return arr.astype(np.float64, copy=False)


class PA10AvoidEnv(gym.Env[np.ndarray, np.ndarray]):
    """Track an end-effector path with the 7-DOF PA10-7C while keeping its links clear of obstacles.

    ## Description
    The kinematic obstacle-avoidance problem of Liu & Wang (ISNN 2005): the arm's flange must
    follow a desired path ``r_d(t)`` while every link stays out of each obstacle's danger zone
    (clearance below ``danger_distance``). The arm is velocity-controlled: the action sets the
    joint velocities for one control period ``dt``. A task (trajectory + obstacles) is drawn at
    every reset; the robot model, the task and the reward are separate pieces composed here.

    ## Action space
    ``Box(-1, 1, (7,), float32)``: joint velocity as a fraction of each joint's velocity limit
    (1, 1, 2, 2, 2, 2 pi, 2 pi rad/s). Entries outside [-1, 1] are clipped (``info["action_clipped"]``
    counts them); NaN, inf, integer dtypes and wrong shapes raise ``ValueError``. Positions integrate
    exactly under a zero-order hold, ``q <- q + dt * q_dot``; a joint that would pass its position
    limit stops there (``info["joint_limit_hit"]``).

    ## Observation space
    A flat float32 ``Box`` of length ``27 + 20 K`` (``K = max_obstacles``, default 4, so 107):

    =================  ==========================  =====================  ================
    index              meaning                     min                    max
    =================  ==========================  =====================  ================
    0-6                joint positions [rad]       -position limit        +position limit
    7-13               previous joint velocity     -velocity limit        +velocity limit
    14-16              end-effector position [m]   -inf                   inf
    17-19              desired position [m]        -inf                   inf
    20-22              desired velocity [m/s]      -inf                   inf
    23-25              tracking error r_d - r [m]  -inf                   inf
    26 + 20 j + 0-2    obstacle j centre [m]       -inf                   inf
    26 + 20 j + 3-5    obstacle j velocity [m/s]   -inf                   inf
    26 + 20 j + 6      obstacle j radius [m]       0                      inf
    26 + 20 j + 7      obstacle j mask (1=present) 0                      1
    26 + 20 j + 8-19   clearance vector from each  -inf                   inf
                       of the 4 links [m]
    last               task phase t / T            0                      inf
    =================  ==========================  =====================  ================

    The clearance vector of a link is its clearance times the unit vector from the obstacle's
    centre to the link's critical point. Empty obstacle slots are all zeros.
    :meth:`ObservationLayout.decode` (``env.unwrapped.layout``) names the fields of one
    observation or a batch.

    ## Rewards
    ``tracking + clearance + action + collision`` (see :class:`~pa10_gym.reward.Reward`):
    ``-tracking_weight * ||r_d - r||``, ``-clearance_weight * sum max(0, 1 - d/d_T)^2`` over all
    link-obstacle pairs, ``-action_weight * mean(a^2)``, and ``-collision_penalty`` on collision.
    Each term is in ``info["reward_terms"]``.

    ## Starting state
    The task's initial configuration (the paper's ``[0, -pi/4, 0, pi/2, 0, -pi/4, 0]`` for
    ``task="paper"``, perturbed for random tasks), zero joint velocity, ``t = 0``.

    ## Episode end
    - Termination: a link touches or overlaps an obstacle (clearance <= 1e-9 m), when
      ``terminate_on_collision`` is true.
    - Truncation: not by the env; registration's ``max_episode_steps`` (1000 = 10 s at the default
      ``dt``) ends the episode at the task's end. With another ``dt`` pass
      ``max_episode_steps=round(T / dt)`` to ``gym.make``. After ``T`` the target rests at the
      path's end.

    ## Info
    ``q``, ``ee_position``, ``target_position``, ``tracking_error`` [m], ``clearance`` (links x
    obstacle slots [m], ``inf`` for empty slots), ``min_clearance``, ``collision``, ``cost``
    (1.0 while any link is inside the danger zone or colliding, else 0.0), ``joint_limit_hit``,
    ``action_clipped``, ``time`` [s], ``reward_terms``.

    ## Arguments
    - ``task``: ``"paper"``, ``"random"``, ``"moving"`` or a :class:`~pa10_gym.tasks.Task`.
    - ``dt``: control period [s], > 0 (default 0.01).
    - ``danger_distance``: ``d_T`` [m], > 0 (default 0.05, the paper's).
    - ``tracking_weight``, ``clearance_weight``, ``action_weight``, ``collision_penalty``: reward
      weights, >= 0.
    - ``terminate_on_collision``: end the episode on collision (default True).
    - ``max_obstacles``: obstacle slots in the observation (default 4).
    - ``robot``: the :class:`~pa10_gym.robot.RobotModel` (default the PA10-7C, point links).
    - ``render_mode``: ``None``, ``"rgb_array"`` or ``"human"``; ``render_width``, ``render_height`` [px].

    ``reset(options=...)`` accepts ``initial_configuration`` (shape (7,), within limits),
    ``trajectory`` (a :class:`~pa10_gym.trajectories.Trajectory`) and ``obstacles`` (an
    :class:`~pa10_gym.obstacles.ObstacleSet`, or an array of centres ``(K, 3)`` or of centres and
    radii ``(K, 4)``). Given an initial configuration but no trajectory, the task's trajectory is
    moved to start at the new end-effector position.

    ## Version history
    - v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(
        self,
        task: str | Task = "paper",
        *,
        dt: float = 0.01,
        danger_distance: float = 0.05,
        tracking_weight: float = 10.0,
        clearance_weight: float = 1.0,
        action_weight: float = 0.01,
        collision_penalty: float = 100.0,
        terminate_on_collision: bool = True,
        max_obstacles: int = 4,
        robot: RobotModel = PA10_7C,
        render_mode: str | None = None,
        render_width: int = 480,
        render_height: int = 480,
    ) -> None:
        self.task = make_task(task)
        self.dt = check_positive("dt", dt)
        self.reward = Reward(danger_distance, tracking_weight, clearance_weight, action_weight, collision_penalty)
        if not isinstance(robot, RobotModel):
            raise ConfigurationError(f"robot must be a RobotModel, got {type(robot).__name__}")
        self.robot = robot
        if isinstance(max_obstacles, bool) or not isinstance(max_obstacles, (int, np.integer)) or max_obstacles < 0:
            raise ConfigurationError(f"max_obstacles must be an integer >= 0, got {max_obstacles!r}")
        if not isinstance(terminate_on_collision, (bool, np.bool_)):
            raise ConfigurationError(f"terminate_on_collision must be a bool, got {terminate_on_collision!r}")
        self.terminate_on_collision = bool(terminate_on_collision)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigurationError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.render_size = (int(render_width), int(render_height))
        if min(self.render_size) < 16:
            raise ConfigurationError(f"render_width and render_height must be >= 16 px, got {self.render_size}")
        self.metadata = {**type(self).metadata, "render_fps": max(1, round(1.0 / self.dt))}

        self.layout = ObservationLayout(robot.n_joints, robot.n_links, int(max_obstacles))
        self.simulation = Simulation(robot, self.reward, self.layout, self.dt, self.terminate_on_collision)
        n = robot.n_joints
        self.action_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        low, high = self.layout.bounds(robot.position_limits, robot.velocity_limits)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

        self._scenario: Scenario | None = None
        self._trajectory: Trajectory | None = None
        self._obstacles: PaddedObstacles | None = None
        self._q = np.zeros(n)
        self._joint_velocity = np.zeros(n)
        self._steps = 0
        self._time = 0.0
        self._measurement: Measurement | None = None
        self._trail: list[np.ndarray] = []
        self._path: np.ndarray | None = None
        self._renderer = None

    # ------------------------------------------------------------------------------------------
    @property
    def danger_distance(self) -> float:
        """``d_T`` [m]."""
        return self.reward.danger_distance

    @property
    def scenario(self) -> Scenario:
        """The current episode's scenario (after :meth:`reset`)."""
        if self._scenario is None:
            raise gym.error.ResetNeeded("scenario is set by reset(); call reset() first")
        return self._scenario

    @property
    def time(self) -> float:
        """Task time [s]."""
        return self._time

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode: draw a scenario from the task (or take it from ``options``)."""
        super().reset(seed=seed)
        scenario = scenario_from_options(self.task, self.robot, self.layout.max_obstacles, self.np_random, options)
        self._scenario = scenario
        self._trajectory = scenario.trajectory
        self._obstacles = scenario.obstacles.padded(self.layout.max_obstacles)
        self._steps = 0
        q0 = np.array(scenario.initial_configuration, dtype=float)
        tr = self.simulation.start(q0, self._trajectory, self._obstacles)
        self._accept(tr)
        self._trail = [tr.measurement.ee_position.copy()]
        self._path = None
        if self.render_mode == "human":
            self.render()
        return tr.observation, _scalar_info(tr.info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply ``action`` for one control period; see the class docstring for the MDP."""
        if self._measurement is None:
            raise gym.error.ResetNeeded("step() called before reset(); call reset() first")
        action = validate_action(action, self.action_space.shape)
        self._steps += 1
        tr = self.simulation.step(self._q, action, np.float64(self._steps), self._trajectory, self._obstacles)
        self._accept(tr)
        if self.render_mode is not None:  # the trail is drawn, not observed: keep it only when rendering
            self._trail.append(tr.measurement.ee_position.copy())
        if self.render_mode == "human":
            self.render()
        return tr.observation, float(tr.reward), bool(tr.terminated), False, _scalar_info(tr.info)

    def render(self) -> np.ndarray | None:
        """An ``(H, W, 3)`` uint8 frame in ``rgb_array`` mode; draws a window in ``human`` mode."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human' to gym.make"
            )
            return None
        if self._measurement is None:
            raise gym.error.ResetNeeded("render() called before reset(); call reset() first")
        from pa10_gym.rendering import ArmRenderer

        if self._renderer is None:
            self._renderer = ArmRenderer(*self.render_size, self.danger_distance, human=self.render_mode == "human")
        if self._path is None:
            T = float(self._trajectory.duration)
            self._path = self._trajectory.position(np.linspace(0.0, T, 200))
        m = self._measurement
        mask = self._obstacles.mask
        self._renderer.draw(
            origins=m.kinematics.origins,
            link_start=self.robot.link_start,
            link_end=self.robot.link_end,
            obstacle_positions=m.obstacle_positions[mask],
            obstacle_radii=self._obstacles.radii[mask],
            path=self._path,
            trail=np.array(self._trail),
            target=m.target_position,
            title=f"t = {self._time:.2f} s   error = {1e3 * float(m.tracking_error):.2f} mm   "
            f"min clearance = {float(m.min_clearance):.3f} m",
        )
        return self._renderer.rgb_array() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------------------------------
    def _accept(self, tr: Transition) -> None:
        self._q = tr.q
        self._joint_velocity = tr.joint_velocity
        self._measurement = tr.measurement
        self._time = self._steps * self.dt


def _scalar_info(info: dict[str, Any]) -> dict[str, Any]:
    """Info of one env: 0-d arrays as Python scalars, nested dicts likewise."""
    out = {}
    for key, value in info.items():
        if type(value) is dict:
            out[key] = _scalar_info(value)
        elif value.ndim == 0:
            out[key] = value.item()
        else:
            out[key] = value
    return out


def scenario_from_options(
    task: Task, robot: RobotModel, max_obstacles: int, rng: np.random.Generator, options: dict[str, Any] | None
) -> Scenario:
    """The scenario of a reset: drawn from ``task`` with ``rng``, then overridden by ``options``.

    The task is always sampled (so the generator advances the same way whatever the options).
    Given an initial configuration but no trajectory, the task's trajectory is moved to start at
    the new end-effector position.

    Raises:
        ConfigurationError, ShapeError: for unknown keys or invalid values, naming the key.
    """
    options = {} if options is None else options
    if not isinstance(options, dict):
        raise ConfigurationError(f"options must be a dict with keys from {RESET_OPTIONS}, got {type(options).__name__}")
    unknown = set(options) - set(RESET_OPTIONS)
    if unknown:
        raise ConfigurationError(f"options keys must be among {RESET_OPTIONS}, got unknown {sorted(unknown)}")
    base = task.sample(rng)
    q0 = base.initial_configuration
    trajectory = base.trajectory
    if "initial_configuration" in options:
        q0 = _as_float_array(
            "initial_configuration", options["initial_configuration"], f"an array of shape ({robot.n_joints},)"
        )
        if q0.shape != (robot.n_joints,):
            raise ShapeError(f"options['initial_configuration'] must have shape ({robot.n_joints},), got {q0.shape}")
        if "trajectory" not in options and np.all(np.isfinite(q0)):
            trajectory = trajectory.translated(robot.end_effector_position(q0) - trajectory.start)
    if "trajectory" in options:
        trajectory = options["trajectory"]
    obstacles = _as_obstacles(options["obstacles"]) if "obstacles" in options else base.obstacles
    scenario = Scenario(q0, trajectory, obstacles)
    scenario.validate(robot, max_obstacles)
    return scenario


def _as_obstacles(value: Any) -> ObstacleSet:
    if isinstance(value, ObstacleSet):
        return value
    arr = _as_float_array("obstacles", value, "an ObstacleSet or an array of shape (K, 3) or (K, 4)")
    if arr.ndim == 2 and arr.shape[1] == 3:
        return ObstacleSet(arr)
    if arr.ndim == 2 and arr.shape[1] == 4:
        return ObstacleSet(arr[:, :3], arr[:, 3])
    raise ShapeError(
        f"options['obstacles'] must be an ObstacleSet or an array of shape (K, 3) or (K, 4), got shape {arr.shape}"
    )


def _as_float_array(key: str, value: Any, expected: str) -> np.ndarray:
    """``options[key]`` as a float array, or a ``ShapeError`` naming the key when it is not numeric."""
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ShapeError(f"options[{key!r}] must be {expected} of numbers, got {value!r}") from error
