"""``PA10AvoidEnv``: path tracking with obstacle avoidance for the PA10-7C, as a Gymnasium env."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pa10_gym import compiled_step
from pa10_gym.actions import ActionMap, make_action_map
from pa10_gym.errors import (
    ConfigurationError,
    NonFiniteError,
    ShapeError,
    check_in_range,
    check_integer,
)
from pa10_gym.observation import ObservationLayout
from pa10_gym.obstacles import ObstacleSet, PaddedObstacles
from pa10_gym.reward import Reward, RewardV2, StepReward
from pa10_gym.robot import PA10_7C, RobotModel
from pa10_gym.scene import DEFAULT_SCENE, SceneBox
from pa10_gym.simulation import Measurement, Simulation, SimulationBatch, measure, noise_generator
from pa10_gym.tasks import RandomTask, Scenario, Task, make_task
from pa10_gym.trajectories import Trajectory

__all__ = [
    "DEFAULT_REWARD",
    "RESET_OPTIONS",
    "REWARDS",
    "EnvCore",
    "PA10AvoidEnv",
    "apply_options",
    "expose_core",
    "make_core",
    "scenario_from_options",
    "validate_action",
]

#: Keys accepted in ``reset(options=...)``.
RESET_OPTIONS = ("initial_configuration", "trajectory", "obstacles")

#: The reward of the v1 ids.
DEFAULT_REWARD = Reward()
#: The rewards by name (``reward="v2"`` in ``gym.make``): what the ids of each version use.
REWARDS = {"v1": DEFAULT_REWARD, "v2": RewardV2()}


def validate_action(action: Any, shape: tuple[int, ...], finite: bool = True) -> np.ndarray:
    """The action as a float64 array, or an error saying what is wrong with it.

    Args:
        action: the action given to ``step``.
        shape: the expected shape, ``(n,)`` or ``(N, n)``.
        finite: whether to check here that every entry is finite (the compiled step checks it
            itself, before it changes anything, and raises the same error).

    Raises:
        ShapeError: for a dtype that is not floating point or a wrong shape.
        NonFiniteError: for NaN or inf entries.
    """
    arr = action if type(action) is np.ndarray else np.asarray(action)
    if arr.dtype.kind != "f":
        raise ShapeError(f"action must be a floating-point array of shape {shape}, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ShapeError(f"action must have shape {shape}, got {arr.shape}")
    if finite and not np.isfinite(arr).all():
        raise NonFiniteError(f"action must be finite, got {arr}")
    return arr.astype(np.float64, copy=False)


@dataclass(frozen=True, eq=False)
class EnvCore:
    """The validated configuration of an env, shared by the single and the vector env.

    Attributes:
        task: the task scenarios are drawn from.
        simulation: dynamics, reward, observation and info.
        scene: the scene box bounding the observations.
        action_space, observation_space: the spaces of one env.
        action_latency: control periods between an action and its effect.
        truncate_at_horizon: whether the env truncates episodes at the task's horizon itself.
    """

    task: Task
    simulation: Simulation
    scene: SceneBox
    action_space: spaces.Box
    observation_space: spaces.Box
    action_latency: int = 0
    truncate_at_horizon: bool = False

    @property
    def layout(self) -> ObservationLayout:
        """The observation layout."""
        return self.simulation.layout

    @property
    def robot(self) -> RobotModel:
        """The nominal robot model: what a controller knows of the arm."""
        return self.simulation.nominal

    @property
    def simulated_robot(self) -> RobotModel:
        """The arm that is simulated (the nominal one unless ``model_error`` > 0)."""
        return self.simulation.robot

    @property
    def action_map(self) -> ActionMap:
        """What an action means (:mod:`pa10_gym.actions`)."""
        return self.simulation.action_map

    @property
    def dt(self) -> float:
        """The control period [s]: the time one action is held."""
        return self.simulation.control_period

    def horizon(self, duration: float) -> int:
        """Control steps of a task of ``duration`` [s]: ``round(T / control period)``."""
        return round(float(duration) / self.dt)


#: Largest ``max_obstacles``: the observation grows by 20 entries and the step by 4 link-obstacle pairs per slot.
MAX_OBSTACLES = 256
#: Range of the simulation period ``dt`` [s]: the task lasts 10 s.
DT_RANGE = (1e-5, 0.5)
#: Largest ``model_error`` [m and rad] and ``sensor_noise`` [rad and m]: beyond a tenth the arm is another arm.
MAX_PERTURBATION = 0.1
#: Largest ``action_latency`` and ``frame_skip`` (a second of delay or of hold at the default ``dt``).
MAX_PERIODS = 100


def make_core(
    task: str | Task = "paper",
    *,
    reward: StepReward | str = DEFAULT_REWARD,
    dt: float = 0.01,
    terminate_on_collision: bool = True,
    max_obstacles: int = 4,
    robot: RobotModel = PA10_7C,
    scene: SceneBox = DEFAULT_SCENE,
    action_mode: str = "joint_velocity",
    action_fine_speed: float | None = None,
    frame_skip: int = 1,
    model_error: float = 0.0,
    model_error_seed: int = 0,
    sensor_noise: float = 0.0,
    action_latency: int = 0,
    observe_obstacle_velocity: bool = True,
    obstacle_speed_scale: float = 1.0,
    truncate_at_horizon: bool = False,
    **reward_settings: float,
) -> EnvCore:
    """Validate an env's configuration and build its simulation and spaces (see :class:`PA10AvoidEnv`).

    Raises:
        ConfigurationError: naming the argument, the expected and the given value.
        TypeError: for a keyword that is neither an argument nor a field of the reward.
    """
    if isinstance(reward, str):
        if reward not in REWARDS:
            raise ConfigurationError(f"reward must be one of {tuple(REWARDS)}, a Reward or a RewardV2, got {reward!r}")
        reward = REWARDS[reward]
    if not isinstance(reward, (Reward, RewardV2)):
        raise ConfigurationError(f"reward must be a Reward or a RewardV2, got {type(reward).__name__}")
    fields = tuple(f.name for f in dataclasses.fields(reward))
    unknown = sorted(set(reward_settings) - set(fields))
    if unknown:
        raise TypeError(
            f"unexpected keyword argument {unknown[0]!r}; "
            f"the reward settings are the fields of {type(reward).__name__}: {fields}"
        )
    reward = dataclasses.replace(reward, **reward_settings) if reward_settings else reward
    if not isinstance(robot, RobotModel):
        raise ConfigurationError(f"robot must be a RobotModel, got {type(robot).__name__}")
    if not isinstance(scene, SceneBox):
        raise ConfigurationError(f"scene must be a SceneBox, got {type(scene).__name__}")
    reach = float(np.sum(robot.dh_d)) + float(np.max(robot.link_radii, initial=0.0))
    if not scene.contains_ball(reach):
        raise ConfigurationError(
            f"scene must contain the arm's reach, a ball of {reach:.3f} m about the base, got {scene.low}, {scene.high}"
        )
    max_obstacles = check_integer("max_obstacles", max_obstacles, 0, MAX_OBSTACLES)
    for name, flag in (
        ("terminate_on_collision", terminate_on_collision),
        ("observe_obstacle_velocity", observe_obstacle_velocity),
        ("truncate_at_horizon", truncate_at_horizon),
    ):
        if not isinstance(flag, (bool, np.bool_)):
            raise ConfigurationError(f"{name} must be a bool, got {flag!r}")
    frame_skip = check_integer("frame_skip", frame_skip, 1, MAX_PERIODS)
    action_latency = check_integer("action_latency", action_latency, 0, MAX_PERIODS)
    model_error = check_in_range("model_error", model_error, 0.0, MAX_PERTURBATION, "(m and rad)")
    model_error_seed = check_integer("model_error_seed", model_error_seed, 0)
    sensor_noise = check_in_range("sensor_noise", sensor_noise, 0.0, MAX_PERTURBATION, "(rad and m)")
    task = _scaled_task(make_task(task), obstacle_speed_scale, scene)
    dt = check_in_range("dt", dt, *DT_RANGE, "s")
    simulated = robot.perturbed(model_error, model_error_seed) if model_error > 0.0 else robot
    actions = make_action_map(action_mode, robot, _fine_speed(action_fine_speed, robot))
    layout = ObservationLayout(robot.n_joints, robot.n_links, int(max_obstacles))
    simulation = Simulation(
        simulated,
        reward,
        layout,
        dt,
        bool(terminate_on_collision),
        action_map=actions,
        frame_skip=frame_skip,
        nominal=robot,
        sensor_noise=sensor_noise,
        observe_obstacle_velocity=bool(observe_obstacle_velocity),
    )
    low, high = layout.bounds(robot.position_limits, robot.velocity_limits, scene, float(np.max(robot.link_radii)))
    return EnvCore(
        task=task,
        simulation=simulation,
        scene=scene,
        action_space=spaces.Box(-1.0, 1.0, (actions.size,), np.float32),
        observation_space=spaces.Box(low, high, dtype=np.float32),
        action_latency=action_latency,
        truncate_at_horizon=bool(truncate_at_horizon),
    )


def expose_core(env: Any, core: EnvCore) -> None:
    """Give an env (single or vector) its core and the parts of it that every env shows as attributes.

    Sets ``env.core``, ``simulation``, ``task``, ``robot`` (the nominal model), ``layout``,
    ``action_map`` and ``dt`` (the control period [s]).
    """
    env.core = core
    env.simulation = core.simulation
    env.task = core.task
    env.robot = core.robot
    env.layout = core.layout
    env.action_map = core.action_map
    env.dt = core.dt


def _fine_speed(value: float | None, robot: RobotModel) -> float | None:
    if value is None:
        return None
    top = float(np.max(robot.velocity_limits))
    return check_in_range("action_fine_speed", value, 1e-6, top, "rad/s (None: the v1 linear action)")


def _scaled_task(task: Task, scale: float, scene: SceneBox) -> Task:
    """``task`` with its moving obstacles' top speed times ``scale`` (``scale = 1``: ``task`` itself)."""
    if isinstance(scale, bool) or not isinstance(scale, (int, float, np.integer, np.floating)):
        raise ConfigurationError(f"obstacle_speed_scale must be a real number, got {scale!r}")
    if scale == 1.0:
        return task
    if not (isinstance(task, RandomTask) and task.moving):
        raise ConfigurationError(
            f"obstacle_speed_scale scales moving obstacles; the {task.name!r} task has none, got {scale!r} "
            "(use a moving task, e.g. PA10AvoidMoving-v2)"
        )
    top = scene.max_speed / task.max_speed
    scale = check_in_range("obstacle_speed_scale", scale, 1e-3, top, f"(the scene's {scene.max_speed} m/s)")
    return dataclasses.replace(task, max_speed=task.max_speed * scale)


#: Largest render width and height [px] (a 4096 x 4096 frame is 48 MiB).
MAX_RENDER_SIZE = 4096


def check_render_size(width: int, height: int) -> tuple[int, int]:
    """``(width, height)`` as ints, or a :class:`ConfigurationError` outside [16, :data:`MAX_RENDER_SIZE`] px."""
    return (
        check_integer("render_width", width, 16, MAX_RENDER_SIZE),
        check_integer("render_height", height, 16, MAX_RENDER_SIZE),
    )


class PA10AvoidEnv(gym.Env[np.ndarray, np.ndarray]):
    """Track an end-effector path with the 7-DOF PA10-7C while keeping its links clear of obstacles.

    ## Description
    The kinematic obstacle-avoidance problem of Liu & Wang (ISNN 2005): the arm's flange must
    follow a desired path ``r_d(t)`` while every link stays out of each obstacle's danger zone
    (clearance below ``danger_distance``). The arm is velocity-controlled: the action sets the
    joint velocities for one control period ``dt * frame_skip``. A task (trajectory + obstacles)
    is drawn at every reset; the robot model, the action map, the task and the reward are separate
    pieces composed here. Two versions of the MDP are registered: ``-v2`` (to learn on, the
    defaults below marked v2) and ``-v1`` (the keyword defaults).

    ## Action space
    ``Box(-1, 1, (m,), float32)``, by ``action_mode`` (:mod:`pa10_gym.actions`):

    - ``"joint_velocity"`` (``m = 7``). v1 (``action_fine_speed=None``): the joint velocity as a
      fraction of each joint's limit (1, 1, 2, 2, 2, 2 pi, 2 pi rad/s). v2 (``action_fine_speed=0.25``
      rad/s): joint ``j`` moves at ``q_dot_max_j (s_j a + (1 - s_j) a^3)``, ``s_j = min(1, 0.25 /
      q_dot_max_j)``: one unit of action near zero is 0.25 rad/s on every joint (the size of the
      annealing network's motions: its median speed maps to ``|a|`` of 0.1-0.4 instead of 0.01-0.13),
      and ``|a| = 1`` still reaches every limit.
    - ``"ee_velocity"`` (``m = 10``): a flange velocity (3 entries; the same curve, 0.1 m/s per
      unit near zero, 1 m/s at ``|a| = 1``) and a joint velocity (7 entries, the joint curve) whose
      null-space part is added, resolved by damped least squares with the nominal model
      (``q_dot = J^+ v + (I - J^+ J) q_dot_null``, ``lambda = 0.01`` m).

    Entries outside [-1, 1] are clipped (``info["action_clipped"]`` counts them, and in the
    end-effector mode the resolved joint velocities beyond their limits); integer dtypes and wrong
    shapes raise ``ShapeError``, NaN and inf ``NonFiniteError`` (both ``ValueError``). Positions
    integrate exactly under a zero-order hold, ``q <- q + dt * q_dot``, ``frame_skip`` times per
    action; a joint that would pass its position limit stops there (``info["joint_limit_hit"]``).
    With ``action_latency = k`` each action takes effect ``k`` control periods after it is given
    (zeros before the first; a reset empties the queue). Controllers act through the same map
    (:meth:`~pa10_gym.actions.ActionMap.action` turns their joint velocity into the action).

    ## Observation space
    A flat float32 ``Box`` of length ``27 + 20 K`` (``K = max_obstacles``, default 4, so 107),
    every bound finite (``S`` the :class:`~pa10_gym.scene.SceneBox`, default the cube
    ``[-2, 2]^3`` m, speeds up to 2 m/s, radii up to 0.5 m):

    =================  ==========================  =====================  ================
    index              meaning                     min                    max
    =================  ==========================  =====================  ================
    0-6                joint positions [rad]       -position limit        +position limit
    7-13               previous joint velocity     -velocity limit        +velocity limit
    14-16              end-effector position [m]   S.low                  S.high
    17-19              desired position [m]        S.low                  S.high
    20-22              desired velocity [m/s]      -S.max_speed           S.max_speed
    23-25              tracking error r_d - r [m]  S.low - S.high         S.high - S.low
    26 + 20 j + 0-2    obstacle j centre [m]       S.low                  S.high
    26 + 20 j + 3-5    obstacle j velocity [m/s]   -S.max_speed           S.max_speed
    26 + 20 j + 6      obstacle j radius [m]       0                      S.max_radius
    26 + 20 j + 7      obstacle j mask (1=present) 0                      1
    26 + 20 j + 8-19   clearance vector from each  -c                     c
                       of the 4 links [m]
    last               task phase min(t, T) / T    0                      1
    =================  ==========================  =====================  ================

    with ``c = S.diagonal + max link radius + S.max_radius``. The clearance vector of a link is
    its clearance times the unit vector from the obstacle's centre to the link's critical point.
    Empty obstacle slots are all zeros. :meth:`ObservationLayout.decode` (``env.unwrapped.layout``)
    names the fields of one observation or a batch. The observation is what a real controller
    has: the joint readings and the nominal PA10-7C model (``env.unwrapped.robot``), from which
    the end-effector position, the tracking error and the clearance vectors are computed, so
    under ``model_error`` they differ from the simulated arm's, and under ``sensor_noise`` they
    follow the noisy readings. The arm cannot leave the scene box (it holds the ball of the arm's
    reach); every reset checks that the target and the obstacles stay in it over ``[0, T]``
    (closed-form bounds), and after ``T`` both rest, so no observation leaves its bounds. A reset
    option outside the box raises a ``ConfigurationError`` naming the option, the bound and the value.

    ## Rewards
    ``tracking + clearance + action + smoothness + joint_limit + collision``, each reported as
    ``info["reward_<name>"]``, summed over the simulation periods of a control step.

    - v2 (:class:`~pa10_gym.reward.RewardV2`, ``reward="v2"``): every term is the share of its
      weight that the step earns, so every step without collision earns ``r`` in ``[0, 1.7]``;
      tracking ``0.5 (1 - tanh(e / 5 mm)) + 0.5 (1 - ln(1 + e / 2 cm) / ln(1 + D / 2 cm))`` (``D``
      the scene's diagonal) has a slope of at least 0.012 per m at every error; clearance
      ``0.5 (1 - barrier)`` (0 switches the shaping off); action and smoothness ``0.05 (1 - cost)``;
      joint limit 0.1 unless a joint stopped at its limit. A collision that ends the episode is
      worth exactly ``-200`` (its other terms zero): since no other step is negative, ending early
      never pays, and one collision costs 200 plus the steps it forfeits, not thousands of steps.
    - v1 (:class:`~pa10_gym.reward.Reward`): ``1 - tanh(e / 5 cm)`` in [0, 1], costs below zero, a
      collision worth ``F * r_min - 10`` with ``F`` the steps it forfeits (about -2150 early on).

    ``info["cost"]`` is the safety signal of constrained RL: the share of the control step's
    simulation periods with a link inside the danger zone ``d_T = 0.05`` m (1.0 or 0.0 without
    frame skip, 1.0 on a collision). See the reward classes for the definitions and proofs.

    ## Starting state
    The task's initial configuration (the paper's ``[0, -pi/4, 0, pi/2, 0, -pi/4, 0]`` for
    ``task="paper"``, perturbed for random tasks), zero joint velocity, ``t = 0``. Random and
    moving scenarios start safe: every link at least ``d_T`` from every obstacle surface. Moving
    obstacles still come into the arm's way (placed next to a link of the nominal motion, moving
    toward it, up to 0.2 m/s times ``obstacle_speed_scale``); with the DANN on the first 100
    scenarios of each suite (``python scripts/measure_mdp.py``) the moving suite is the harder
    test: collision rate 0.11 against 0.01, mean smallest clearance 33.3 mm against 43.1 mm
    (danger time 1.54 s against 2.15 s: moving obstacles pass by rather than stay).

    ## Episode end
    - Termination: a link touches or overlaps an obstacle (clearance <= 1e-9 m), when
      ``terminate_on_collision`` is true.
    - Truncation: at the task's horizon ``H = round(T / (dt * frame_skip))`` control steps (1000 by
      default), by the env itself with ``truncate_at_horizon`` (v2), else by registration's
      ``max_episode_steps`` (v1: with another ``dt`` pass ``max_episode_steps=round(T / dt)`` to
      ``gym.make``). After ``T`` the target rests at the path's end and the obstacles where they are.

    ## Info
    Flat, only scalars and arrays (:data:`pa10_gym.simulation.INFO_KEYS`), all of the simulated
    arm: ``q``, ``ee_position``, ``target_position``, ``tracking_error`` [m], ``clearance`` (links x
    obstacle slots [m], ``inf`` for empty slots), ``min_clearance``, ``collision``, ``cost``,
    ``joint_limit_hit``, ``action_clipped``, ``time`` [s], and ``reward_tracking``,
    ``reward_clearance``, ``reward_action``, ``reward_smoothness``, ``reward_joint_limit``,
    ``reward_collision`` (floats summing to the reward). Scores (:mod:`pa10_gym.scoring`) come from it.

    ## Arguments
    - ``task``: ``"paper"``, ``"random"``, ``"moving"`` or a :class:`~pa10_gym.tasks.Task`.
    - ``reward``: ``"v1"``, ``"v2"``, a :class:`~pa10_gym.reward.Reward` or a
      :class:`~pa10_gym.reward.RewardV2` (default v1; v2 ids ``"v2"``); any of its fields
      (``danger_distance``, ``tracking_weight``, ``clearance_weight``, ...) may also be given as a
      keyword and replaces that field.
    - ``dt``: simulation period [s], > 0 (default 0.01).
    - ``frame_skip``: simulation periods per action, an integer in [1, 100] (default 1).
    - ``action_mode``: ``"joint_velocity"`` (default) or ``"ee_velocity"``.
    - ``action_fine_speed``: joint speed of one unit of action near zero [rad/s], or ``None`` for
      the v1 linear action (default ``None``; v2 ids 0.25).
    - ``terminate_on_collision``: end the episode on collision (default True).
    - ``truncate_at_horizon``: truncate at the task's horizon (default False; v2 ids True).
    - ``max_obstacles``: obstacle slots in the observation (default 4).
    - ``robot``: the nominal :class:`~pa10_gym.robot.RobotModel` (default the PA10-7C, point links).
    - ``scene``: the :class:`~pa10_gym.scene.SceneBox` bounding the observations.
    - ``render_mode``: ``None``, ``"rgb_array"`` or ``"human"``; ``render_width``, ``render_height`` [px].

    Handicaps, all off by default, applied the same way to every policy (each raises one
    ``ConfigurationError`` naming it when out of range):

    - ``model_error`` [m and rad], in [0, 0.1], and ``model_error_seed`` (integer >= 0, default 0): a
      calibration gap. The simulated arm's non-zero DH lengths and its joint zeros get Gaussian
      errors of this standard deviation, drawn once from the seed (the same arm at every reset,
      :meth:`~pa10_gym.robot.RobotModel.perturbed`); the observation and every controller keep
      the nominal model, while reward, cost, collisions, info and scores are of the simulated arm.
    - ``sensor_noise`` [rad and m], in [0, 0.1]: Gaussian noise of this standard deviation on the
      observed joint positions and obstacle centres (drawn each step from a generator derived
      from the reset seed, apart from the scenario stream).
    - ``action_latency``: control periods between an action and its effect, an integer in [0, 100].
    - ``observe_obstacle_velocity`` (default True): False shows zeros for the obstacle velocities.
    - ``obstacle_speed_scale``: moving obstacles up to this multiple of 0.2 m/s, in (0, 10] (the
      scene's 2 m/s); only for tasks with moving obstacles.

    ``reset(options=...)`` accepts ``initial_configuration`` (shape (7,), within limits),
    ``trajectory`` (a :class:`~pa10_gym.trajectories.Trajectory`) and ``obstacles`` (an
    :class:`~pa10_gym.obstacles.ObstacleSet`, or an array of centres ``(K, 3)`` or of centres and
    radii ``(K, 4)``). Given an initial configuration but no trajectory, the task's trajectory is
    moved to start at the new end-effector position.

    ## Version history
    - v0: initial version. Every reward term <= 0 with a collision penalty of 100 made crashing
      pay (a policy driving a link into its obstacle scored -116 on the random suite, better than
      learned agents); most random scenarios started inside the danger zone; observation bounds
      were infinite; ``info["reward_terms"]`` was a nested dict.
    - v1: reward with a bounded positive tracking term, a bounded clearance barrier, action,
      smoothness and joint-limit costs, and a collision worth the worst case of the steps it
      forfeits (no policy gains by ending early); random and moving scenarios start with every
      link outside the danger zone, and moving obstacles head for the link they are placed beside
      at up to 0.2 m/s (v0: 0.05 m/s in random directions, which made the moving suite easier than
      the static one); finite observation bounds from the scene box (``check_env``
      silent) and reset options checked against it; flat info (``reward_<name>``); phase and
      obstacles rest after ``T``.
    - v2: a reward a learner can climb from anywhere (every term in ``[0, weight]``, a
      logarithmic tracking term with slope at every error, a collision worth -200 instead of about
      -2150: v1's tracking slope at 12 cm was 3 % of its slope at zero, and PPO from scratch scored
      below standing still); joint actions on a curve whose fine scale fits the task (v1's white
      exploration noise was larger than the whole signal on five joints); an end-effector action
      mode; ``frame_skip``; truncation at the horizon; the handicaps; success no longer counts
      danger time (:mod:`pa10_gym.scoring`). Same scenarios for the same seeds as v1.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    def __init__(
        self,
        task: str | Task = "paper",
        *,
        render_mode: str | None = None,
        render_width: int = 480,
        render_height: int = 480,
        **settings: Any,
    ) -> None:
        expose_core(self, make_core(task, **settings))
        self.reward = self.simulation.reward
        self.scene = self.core.scene
        self.terminate_on_collision = self.simulation.terminate_on_collision
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigurationError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.render_size = check_render_size(render_width, render_height)
        self.metadata = {**type(self).metadata, "render_fps": max(1, round(1.0 / self.dt))}
        self.action_space = self.core.action_space
        self.observation_space = self.core.observation_space
        self._scenario: Scenario | None = None
        self._trajectory: Trajectory | None = None
        self._obstacles: PaddedObstacles | None = None
        self._buffers = self.simulation.batch(1, self.core.action_latency)
        self._noise_size = self.simulation.noise_size
        self._action_shape = self.action_space.shape
        self._info_layout = _InfoLayout.of(self._buffers)
        self._noise_rng: np.random.Generator | None = None
        self._started = False
        self._steps = 0
        self._horizon = 0
        self._time = 0.0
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
        if self.simulation.noise_size and (seed is not None or self._noise_rng is None):
            self._noise_rng = noise_generator(self.np_random)
        scenario = scenario_from_options(self.core, self.np_random, options)
        self._scenario = scenario
        self._trajectory = scenario.trajectory
        self._obstacles = scenario.obstacles.padded(self.layout.max_obstacles)
        self._steps = 0
        self._time = 0.0
        self._horizon = self.core.horizon(self._trajectory.duration)
        buffers = self._buffers
        buffers.load(buffers.all_envs, self._trajectory, self._obstacles)
        q0 = np.array(scenario.initial_configuration, dtype=float)
        buffers.start(buffers.all_envs, q0[None], self._noise())
        self._started = True
        observation, _, _, info = self._outputs()
        self._trail = [info["ee_position"].copy()]
        self._path = None
        if self.render_mode == "human":
            self.render()
        return observation, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply ``action`` for one control period; see the class docstring for the MDP."""
        if not self._started:
            raise gym.error.ResetNeeded("step() called before reset(); call reset() first")
        # The compiled step checks that the action is finite before it changes anything; with sensor
        # noise the check comes first, so that a refused action draws no noise.
        action = validate_action(action, self._action_shape, finite=self._noise_size > 0)
        self._buffers.step(action, self._noise() if self._noise_size else None)
        self._steps += 1
        self._time = self._steps * self.dt
        observation, reward, terminated, info = self._outputs()
        if self.render_mode is not None:  # the trail is drawn, not observed: keep it only when rendering
            self._trail.append(info["ee_position"].copy())
        if self.render_mode == "human":
            self.render()
        truncated = self.core.truncate_at_horizon and self._steps >= self._horizon
        return observation, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """An ``(H, W, 3)`` uint8 frame in ``rgb_array`` mode; draws a window in ``human`` mode."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human' to gym.make"
            )
            return None
        if not self._started:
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
    def _noise(self) -> np.ndarray | None:
        """Standard normals of the observation's sensor noise, ``(1, noise_size)`` (``None`` without),
        from the noise generator."""
        size = self.simulation.noise_size
        return self._noise_rng.standard_normal(size)[None] if size else None

    def _outputs(self) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        """``(observation, reward, terminated, info)`` of the last reset or step, copied out of the buffers."""
        buffers = self._buffers
        return buffers.first_observation.copy(), *self._info_layout.scalar_info(buffers.first_state.copy())

    @property
    def _q(self) -> np.ndarray:
        """Joint positions [rad], ``(n,)`` (a view of the buffers)."""
        return self._buffers.q[0]

    @property
    def _joint_velocity(self) -> np.ndarray:
        """Joint velocity applied over the last step [rad/s], ``(n,)`` (a view of the buffers)."""
        return self._buffers.joint_velocity[0]

    @property
    def _measurement(self) -> Measurement:
        """The simulated arm and the scene at the current state (what :meth:`render` draws)."""
        time = float(self._buffers.time[0])
        return measure(self.simulation.robot, self._q.copy(), np.float64(time), self._trajectory, self._obstacles)


@dataclass(frozen=True)
class _InfoLayout:
    """Where each info key of a single env sits in its state row (:class:`~pa10_gym.simulation.SimulationBatch`)."""

    q: slice
    ee_position: slice
    target_position: slice
    clearance: slice
    clearance_shape: tuple[int, int]
    scalars: slice

    @classmethod
    def of(cls, buffers: SimulationBatch) -> _InfoLayout:
        offsets = buffers.offsets
        layout = buffers.simulation.layout
        n, pairs = layout.n_joints, layout.n_links * layout.max_obstacles
        return cls(
            q=slice(offsets["q"], offsets["q"] + n),
            ee_position=slice(offsets["ee_position"], offsets["ee_position"] + 3),
            target_position=slice(offsets["target_position"], offsets["target_position"] + 3),
            clearance=slice(offsets["clearance"], offsets["clearance"] + pairs),
            clearance_shape=(layout.n_links, layout.max_obstacles),
            scalars=slice(offsets["scalars"], offsets["scalars"] + compiled_step.N_STATE_SCALARS),
        )

    def scalar_info(self, values: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        """``(reward, terminated, info)`` from a copy ``values`` of a state row: the arrays are views
        of it, the scalars Python numbers (the types a single env's info has)."""
        (error, smallest, cost, time, tracking, clearance, action, smoothness, joint_limit, collision_term,
         reward, collision, hit, clipped, terminated, _steps) = values[self.scalars].tolist()  # fmt: skip
        info = {
            "q": values[self.q],
            "ee_position": values[self.ee_position],
            "target_position": values[self.target_position],
            "tracking_error": error,
            "clearance": values[self.clearance].reshape(self.clearance_shape),
            "min_clearance": smallest,
            "collision": collision != 0.0,
            "cost": cost,
            "joint_limit_hit": hit != 0.0,
            "action_clipped": int(clipped),
            "time": time,
            "reward_tracking": tracking,
            "reward_clearance": clearance,
            "reward_action": action,
            "reward_smoothness": smoothness,
            "reward_joint_limit": joint_limit,
            "reward_collision": collision_term,
        }
        return reward, terminated != 0.0, info


def scenario_from_options(core: EnvCore, rng: np.random.Generator, options: dict[str, Any] | None) -> Scenario:
    """The scenario of a reset: drawn from the task with ``rng``, then overridden by ``options``.

    The task is always sampled (so the generator advances the same way whatever the options).

    Raises:
        ConfigurationError, ShapeError, NonFiniteError: for unknown keys or invalid values, naming the key.
    """
    check_options(options)
    return apply_options(core, core.task.sample(rng), options)


def check_options(options: dict[str, Any] | None) -> None:
    """Raise a :class:`ConfigurationError` for options that are not a dict of known keys."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise ConfigurationError(f"options must be a dict with keys from {RESET_OPTIONS}, got {type(options).__name__}")
    unknown = set(options) - set(RESET_OPTIONS)
    if unknown:
        raise ConfigurationError(f"options keys must be among {RESET_OPTIONS}, got unknown {sorted(unknown)}")


def apply_options(core: EnvCore, base: Scenario, options: dict[str, Any] | None) -> Scenario:
    """``base`` (a scenario of the task) overridden by ``options``, validated against ``core``.

    Given an initial configuration but no trajectory, the task's trajectory is moved to start at
    the new end-effector position. Every scenario, drawn or given, must fit the robot and the
    obstacle slots and keep its target and obstacles inside the scene box over ``[0, T]``.

    Raises:
        ConfigurationError, ShapeError, NonFiniteError: naming the option (or the task), the
            bound and the value.
    """
    check_options(options)
    options = {} if options is None else options
    robot = core.robot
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
    scenario.validate(robot, core.layout.max_obstacles)
    _check_scene(core.scene, scenario, options, core.task.name)
    return scenario


def _check_scene(scene: SceneBox, scenario: Scenario, options: dict[str, Any], task_name: str) -> None:
    """Raise a :class:`ConfigurationError` if the scenario leaves the scene box over ``[0, T]``."""

    def name(key: str) -> str:
        if key in options:
            return f"options[{key!r}]"
        if key == "trajectory" and "initial_configuration" in options:
            return "the trajectory moved by options['initial_configuration']"
        return f"the {task_name!r} task's {key}"

    trajectory, obstacles = scenario.trajectory, scenario.obstacles
    scene.check_positions(name("trajectory"), *trajectory.position_bounds())
    scene.check_bound(name("trajectory"), "speed", trajectory.speed_bound(), scene.max_speed, "m/s")
    if obstacles.count:
        scene.check_positions(name("obstacles"), *obstacles.position_bounds(float(trajectory.duration)))
        scene.check_bound(name("obstacles"), "speed", obstacles.speed_bound(), scene.max_speed, "m/s")
        scene.check_bound(name("obstacles"), "radius", obstacles.radii, scene.max_radius, "m")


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
