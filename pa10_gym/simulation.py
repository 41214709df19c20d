"""The simulation step shared by the single and the vector environment.

:class:`SimulationBatch` holds the state, scenarios and outputs of ``N`` envs in preallocated
buffers; a reset and a control step of all of them are each one compiled call
(:func:`pa10_gym.compiled_step.step_envs`: the target and obstacle motion, the action map, the
``frame_skip`` periods of integration, the kinematics of the simulated arm, the link-obstacle
proximity, the reward and the observation, the nominal model's view included). The single env
holds one of ``N = 1``, the vector env one of ``N = num_envs``. :class:`Simulation` is the
configuration, with a batch-shaped :meth:`~Simulation.start` and :meth:`~Simulation.step` on top
of the same call; :func:`measure` evaluates the arm and the scene at one instant (for rendering
and the reproduction) and :func:`integrate_joints` the zero-order hold alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pa10_gym import compiled_step
from pa10_gym.actions import ActionMap, EndEffectorVelocityActions, JointVelocityActions
from pa10_gym.arrays import map_arrays
from pa10_gym.errors import ConfigurationError, NonFiniteError, ShapeError
from pa10_gym.geometry import Proximity, proximity
from pa10_gym.observation import ObservationLayout
from pa10_gym.obstacles import PaddedObstacles
from pa10_gym.reward import REWARD_TERMS, StepReward
from pa10_gym.robot import FrameKinematics, RobotModel
from pa10_gym.threads import MIN_THREADED_BATCH, KernelChoice
from pa10_gym.trajectories import Trajectory

__all__ = [
    "CONTACT_TOLERANCE",
    "INFO_KEYS",
    "STATE_INFO_KEYS",
    "JointStep",
    "Measurement",
    "Simulation",
    "SimulationBatch",
    "Transition",
    "delay_actions",
    "integrate_joints",
    "measure",
    "noise_generator",
]


#: The env's ``info`` keys of the state and events; scoring relies on them, keep them stable.
STATE_INFO_KEYS = (
    "q",
    "ee_position",
    "target_position",
    "tracking_error",
    "clearance",
    "min_clearance",
    "collision",
    "cost",
    "joint_limit_hit",
    "action_clipped",
    "time",
)

#: Every key of the env's flat ``info``: the state keys, then one float ``reward_<name>`` per
#: reward term (they sum to the step's reward). The one public list of info keys.
INFO_KEYS = STATE_INFO_KEYS + tuple(f"reward_{name}" for name in REWARD_TERMS)

#: Clearances at or below this [m] count as contact: a point obstacle placed on a link computes
#: to a distance of order 1e-17 m, not exactly zero.
CONTACT_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class JointStep:
    """Result of one control period.

    Attributes:
        q: joint positions at the end of the period [rad], ``B + (n,)``.
        joint_velocity: velocity actually applied [rad/s], ``B + (n,)`` (smaller than commanded
            where a joint reached its position limit).
        action: the action after clipping to [-1, 1], ``B + (n,)``.
        action_clipped: number of action entries outside [-1, 1], ``B`` (int).
        joint_limit_hit: whether any joint was stopped at its position limit, ``B``.
    """

    q: np.ndarray
    joint_velocity: np.ndarray
    action: np.ndarray
    action_clipped: np.ndarray
    joint_limit_hit: np.ndarray


def integrate_joints(model: RobotModel, q: np.ndarray, action: np.ndarray, dt: float) -> JointStep:
    """Apply a normalised action for ``dt`` seconds.

    The action is clipped to [-1, 1] and scaled by the velocity limits; under a zero-order hold
    the joints move exactly ``q + dt * q_dot``, then stop at their position limits.

    Args:
        model: robot model (velocity and position limits).
        q: joint positions [rad], ``B + (n,)``.
        action: normalised action, ``B + (n,)``; must be finite (checked by the caller).
        dt: control period [s].
    """
    n = model.n_joints
    batch = np.shape(q)[:-1]
    data = model.kernel_data
    q_next, velocity, clipped, n_clipped, hit = compiled_step.integrate_joints(
        compiled_step.as_float(q, (-1, n)),
        compiled_step.as_float(action, (-1, n)),
        data["velocity_limits"],
        data["position_limits"],
        float(dt),
    )
    return JointStep(
        q=q_next.reshape(batch + (n,)),
        joint_velocity=velocity.reshape(batch + (n,)),
        action=clipped.reshape(batch + (n,)),
        action_clipped=n_clipped.reshape(batch),
        joint_limit_hit=hit.reshape(batch),
    )


@dataclass(frozen=True, eq=False)
class Measurement:
    """The arm, target and obstacles at one instant (batch shape ``B``).

    Attributes:
        kinematics: forward kinematics.
        ee_position: flange position [m], ``B + (3,)``.
        target_position, target_velocity: desired position [m] and velocity [m/s], ``B + (3,)``.
        obstacle_positions, obstacle_velocities: ``B + (K, 3)``; padding slots are as given.
        proximity: link-obstacle proximity, ``B + (L, K)``.
        clearance: clearances with ``+inf`` in padding slots [m], ``B + (L, K)``.
        min_clearance: smallest clearance [m] (``+inf`` without obstacles), ``B``.
        tracking_error: ``||target_position - ee_position||`` [m], ``B``.
        collision: whether any link touches or overlaps an obstacle (clearance <=
            :data:`CONTACT_TOLERANCE`), ``B``.
    """

    kinematics: FrameKinematics
    ee_position: np.ndarray
    target_position: np.ndarray
    target_velocity: np.ndarray
    obstacle_positions: np.ndarray
    obstacle_velocities: np.ndarray
    proximity: Proximity
    clearance: np.ndarray
    min_clearance: np.ndarray
    tracking_error: np.ndarray
    collision: np.ndarray

    def clearance_vectors(self, mask: np.ndarray) -> np.ndarray:
        """Clearance times unit direction obstacle -> critical point, zero in padding, ``B + (L, K, 3)``."""
        scaled = self.proximity.clearance[..., None] * self.proximity.direction
        return np.where(mask[..., None, :, None], scaled, 0.0)


def measure(
    model: RobotModel, q: np.ndarray, t: np.ndarray, trajectory: Trajectory, obstacles: PaddedObstacles
) -> Measurement:
    """Evaluate kinematics, target and proximity at joint positions ``q`` and time ``t``.

    The task ends at its duration ``T``: after ``T`` the target rests at the path's end and the
    obstacles rest where they are at ``T`` (zero velocity), so the scene stays inside the
    bounds checked at reset however long an episode runs. The values are those of the env's
    step (:func:`pa10_gym.compiled_step.step_envs`) at the same state.

    Args:
        model: robot model.
        q: joint positions [rad], ``B + (n,)``.
        t: time [s], ``B``.
        trajectory: trajectory with batch shape ``B``.
        obstacles: padded obstacles with batch shape ``B``.
    """
    q = np.asarray(q, dtype=float)
    kin = model.forward(q)
    target, target_velocity, positions, velocities = _scene(t, trajectory, obstacles)
    starts, ends = model.link_segments(kin)
    prox = proximity(starts, ends, model.link_radii, positions, obstacles.radii)
    clearance = np.where(obstacles.mask[..., None, :], prox.clearance, np.inf)
    min_clearance = np.min(clearance, axis=(-2, -1), initial=np.inf)
    ee = kin.origins[..., -1, :]
    error = target - ee
    return Measurement(
        kinematics=kin,
        ee_position=ee,
        target_position=target,
        target_velocity=target_velocity,
        obstacle_positions=positions,
        obstacle_velocities=velocities,
        proximity=prox,
        clearance=clearance,
        min_clearance=min_clearance,
        tracking_error=np.sqrt(error[..., 0] ** 2 + error[..., 1] ** 2 + error[..., 2] ** 2),
        collision=min_clearance <= CONTACT_TOLERANCE,
    )


def _scene(t: np.ndarray, trajectory: Trajectory, obstacles: PaddedObstacles) -> tuple[np.ndarray, ...]:
    """Target position and velocity, obstacle centres and velocities at ``t`` (at rest after ``T``)."""
    target, target_velocity = trajectory.evaluate(t)
    duration = trajectory.duration
    positions, velocities = obstacles.state(np.minimum(t, duration))
    velocities = np.where((np.asarray(t) > duration)[..., None, None], 0.0, velocities)
    return target, target_velocity, positions, velocities


@dataclass(frozen=True, eq=False)
class Transition:
    """What one reset or step produces, batch shape ``B``.

    Attributes:
        q: joint positions [rad], ``B + (n,)``.
        joint_velocity: joint velocity applied over the step [rad/s] (zero at reset), ``B + (n,)``.
        measurement: the measurement at the new state.
        observation: float32 observations, ``B + (D,)``.
        reward: rewards, ``B`` (zero at reset).
        terminated: whether the episode terminates, ``B``.
        info: the env's ``info`` entries (:data:`INFO_KEYS`) as arrays of batch shape ``B``.
    """

    q: np.ndarray
    joint_velocity: np.ndarray
    measurement: Measurement
    observation: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    info: dict[str, np.ndarray]


@dataclass(frozen=True, eq=False)
class Simulation:
    """The env's dynamics, reward, observation and info, for any batch shape.

    Holds only constant configuration; the state (joint positions, step counts, scenario)
    belongs to the env that calls it. :class:`~pa10_gym.env.PA10AvoidEnv` calls it with batch
    shape ``()``, :class:`~pa10_gym.vector_env.PA10AvoidVectorEnv` with ``(N,)``.

    Args:
        robot: the simulated arm (the true one: reward, collisions and info come from it).
        reward: reward definition (carries the danger distance).
        layout: observation layout.
        dt: simulation period [s].
        terminate_on_collision: whether a collision terminates the episode.
        action_map: what an action means (:mod:`pa10_gym.actions`); default the v1 map, the joint
            velocity over its limit, of ``robot``.
        frame_skip: simulation periods per control period (the action is held, the rewards of
            the periods add up), >= 1.
        nominal: the model the observation is computed with (encoders and the nominal model, as
            a real controller has them); default ``robot``.
        sensor_noise: standard deviation of the noise on the observed joint positions [rad] and
            obstacle centres [m], >= 0; the caller draws the standard normals (:attr:`noise_size`).
        observe_obstacle_velocity: whether the observation shows the obstacle velocities (else zeros).

    ``reward_parameters`` holds the reward's weights as the compiled step takes them.

    The horizon of an episode is ``H = round(T / (dt frame_skip))`` control steps (``T`` the task
    duration); a collision at control step ``k`` forfeits ``max(H - k + 1, 1)`` of them (counted in
    simulation periods for the v1 reward) when it terminates.
    """

    robot: RobotModel
    reward: StepReward
    layout: ObservationLayout
    dt: float
    terminate_on_collision: bool
    action_map: ActionMap | None = None
    frame_skip: int = 1
    nominal: RobotModel | None = None
    sensor_noise: float = 0.0
    observe_obstacle_velocity: bool = True
    reward_parameters: np.ndarray = field(init=False, repr=False)
    _kernel_config: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "reward_parameters", self.reward.kernel_parameters())
        if self.action_map is None:
            set_(self, "action_map", JointVelocityActions(self.robot.velocity_limits))
        if self.nominal is None:
            set_(self, "nominal", self.robot)
        set_(self, "_kernel_config", _kernel_config(self))

    @property
    def control_period(self) -> float:
        """``dt * frame_skip`` [s]: the time one action is held."""
        return self.dt * self.frame_skip

    @property
    def observes_truth(self) -> bool:
        """Whether the observation is the simulated arm's own (no model error, noise or hidden velocity)."""
        return self.nominal is self.robot and self.sensor_noise == 0.0 and self.observe_obstacle_velocity

    @property
    def noise_size(self) -> int:
        """Standard normals one observation needs: ``n + 3 K`` with sensor noise, else 0."""
        return self.layout.n_joints + 3 * self.layout.max_obstacles if self.sensor_noise > 0.0 else 0

    @property
    def kernel_config(self) -> tuple[np.ndarray, np.ndarray]:
        """``(config, links)``: the compiled step's shared float64 parameters and int64 link indices
        (:mod:`pa10_gym.compiled_step`, "the env's step in preallocated buffers")."""
        return self._kernel_config

    def batch(self, num_envs: int, latency: int = 0) -> SimulationBatch:
        """:class:`SimulationBatch` buffers for ``num_envs`` envs, with ``latency`` control periods of action delay."""
        return SimulationBatch(self, num_envs, latency)

    def start(
        self, q0: np.ndarray, trajectory: Trajectory, obstacles: PaddedObstacles, noise: np.ndarray | None = None
    ) -> Transition:
        """The transition of a reset at ``t = 0`` from joint positions ``q0``, ``B + (n,)``.

        ``noise``: ``B + (noise_size,)`` standard normals where :attr:`noise_size` > 0.
        """
        q0 = np.asarray(q0, dtype=float)
        batch = q0.shape[:-1]
        buffers = self._loaded(batch, trajectory, obstacles)
        buffers.start(buffers.all_envs, q0.reshape(-1, self.layout.n_joints), self._flat_noise(noise, batch))
        return buffers.transition(batch, trajectory, obstacles)

    def step(
        self,
        q: np.ndarray,
        joint_velocity: np.ndarray,
        action: np.ndarray,
        steps: np.ndarray,
        trajectory: Trajectory,
        obstacles: PaddedObstacles,
        noise: np.ndarray | None = None,
    ) -> Transition:
        """Advance one control period: ``frame_skip`` simulation periods in one compiled call
        (:func:`pa10_gym.compiled_step.step_envs`).

        Each period maps the action at the current joint positions (:attr:`action_map`), integrates
        it under a zero-order hold and measures the arm, the scene and the reward; the rewards of
        the periods add up. A period that ends in a terminating collision ends the control step
        there: its own terms are the step's, and the periods it forfeits count as danger time.

        Args:
            q: joint positions [rad], ``B + (n,)``.
            joint_velocity: joint velocity applied over the previous step [rad/s], ``B + (n,)``.
            action: finite actions as :attr:`action_map` reads them, ``B + (action_map.size,)``.
            steps: number of control steps taken after this one, ``B`` (time is ``steps * control_period``).
            trajectory: trajectories, batch ``B``.
            obstacles: padded obstacles, batch ``B``.
            noise: ``B + (noise_size,)`` standard normals of the observation's sensor noise, or ``None``
                without sensor noise.
        """
        steps = np.asarray(steps, dtype=float)
        batch = steps.shape
        n = self.layout.n_joints
        buffers = self._loaded(batch, trajectory, obstacles)
        buffers.q[:] = np.broadcast_to(q, batch + (n,)).reshape(-1, n)
        buffers.joint_velocity[:] = np.broadcast_to(joint_velocity, batch + (n,)).reshape(-1, n)
        buffers.steps[:] = steps.reshape(-1) - 1.0
        size = self.action_map.size
        buffers.step(np.asarray(action, dtype=float).reshape(-1, size), self._flat_noise(noise, batch))
        return buffers.transition(batch, trajectory, obstacles)

    def _loaded(self, batch: tuple[int, ...], trajectory: Trajectory, obstacles: PaddedObstacles) -> SimulationBatch:
        """A :class:`SimulationBatch` of ``prod(B)`` envs with the scenarios loaded."""
        count = int(np.prod(batch, dtype=int))
        buffers = SimulationBatch(self, count)
        buffers.load(buffers.all_envs, _flat_rows(trajectory, batch), _flat_rows(obstacles, batch))
        return buffers

    def _flat_noise(self, noise: np.ndarray | None, batch: tuple[int, ...]) -> np.ndarray | None:
        if self.noise_size == 0:
            return None
        if noise is None or np.shape(noise) != batch + (self.noise_size,):
            raise ShapeError(f"noise must have shape {batch + (self.noise_size,)}, got {np.shape(noise)}")
        return np.asarray(noise, dtype=float).reshape(-1, self.noise_size)


def _flat_rows(rows: Trajectory | PaddedObstacles, batch: tuple[int, ...]) -> Trajectory | PaddedObstacles:
    """A batch ``B`` of trajectories or obstacles as a flat batch ``(prod(B),)``."""
    count = int(np.prod(batch, dtype=int))
    return map_arrays(lambda a: np.reshape(a, (count,) + np.shape(a)[len(batch) :]), rows)


def _kernel_config(simulation: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """The compiled step's ``config`` vector and link indices of ``simulation`` (layout in
    :mod:`pa10_gym.compiled_step`: scalars, joint curve slopes, reward parameters, the simulated
    model, the nominal model)."""
    cs = compiled_step
    actions = simulation.action_map
    scalars = np.zeros(cs.N_CONFIG_SCALARS)
    scalars[cs.CF_DT] = simulation.dt
    scalars[cs.CF_FRAME_SKIP] = simulation.frame_skip
    scalars[cs.CF_TERMINATE] = float(simulation.terminate_on_collision)
    scalars[cs.CF_CONTACT] = CONTACT_TOLERANCE
    scalars[cs.CF_DANGER] = simulation.reward.danger_distance
    scalars[cs.CF_NOISE] = simulation.sensor_noise
    scalars[cs.CF_SHOW_VELOCITY] = float(simulation.observe_obstacle_velocity)
    scalars[cs.CF_TRUTH] = float(simulation.observes_truth)
    if isinstance(actions, JointVelocityActions):
        scalars[cs.CF_MODE] = cs.MODE_JOINT
        slopes = actions.slope
    elif isinstance(actions, EndEffectorVelocityActions):
        if actions.model.n_joints != simulation.robot.n_joints:
            raise ConfigurationError(
                f"action_map's model must have the robot's {simulation.robot.n_joints} joints, "
                f"got {actions.model.n_joints}"
            )
        scalars[cs.CF_MODE] = cs.MODE_END_EFFECTOR
        scalars[cs.CF_EE_SLOPE] = actions.fine_speed / actions.max_speed
        scalars[cs.CF_EE_SPEED] = actions.max_speed
        scalars[cs.CF_DAMPING] = actions.damping
        slopes = actions.joint.slope
    else:
        raise ConfigurationError(
            f"action_map must be a JointVelocityActions or an EndEffectorVelocityActions, got {type(actions).__name__}"
        )
    nominal = actions.model if isinstance(actions, EndEffectorVelocityActions) else simulation.nominal

    def model_block(model: RobotModel) -> np.ndarray:
        data = model.kernel_data
        names = ("dh_d", "cos_alpha", "sin_alpha", "joint_offsets", "velocity_limits", "position_limits", "link_radii")
        return np.concatenate([data[name] for name in names])

    config = np.concatenate(
        [scalars, slopes, simulation.reward_parameters, model_block(simulation.robot), model_block(nominal)]
    )
    robot = simulation.robot
    links = np.concatenate([robot.link_start, robot.link_end]).astype(np.int64)
    return compiled_step.as_float(config), compiled_step.as_index(links)


#: What a :class:`SimulationBatch` holds beyond the views of its buffers.
_BATCH_BUFFERS = (
    "simulation", "num_envs", "latency", "config", "links", "lay", "offsets", "state", "observation", "scene",
    "scratch", "no_noise", "all_envs", "plain",
)  # fmt: skip


class SimulationBatch:
    """The state, scenarios and outputs of ``num_envs`` envs of one :class:`Simulation` in
    preallocated buffers: each reset and each control step is one compiled call
    (:func:`pa10_gym.compiled_step.step_envs`) that writes every output into them.

    The buffers are the envs' state: :attr:`q`, :attr:`joint_velocity`, :attr:`steps` (control
    steps taken) and the queue of delayed actions live in :attr:`state`, each env's scenario in
    :attr:`scene`. :meth:`info` gives the env's flat info as views of :attr:`state`; the next call
    overwrites them, so a caller that keeps results copies them.

    Args:
        simulation: the dynamics, reward and observation.
        num_envs: number of envs ``N`` >= 1.
        latency: control periods between an action and its effect, >= 0 (the queue starts empty:
            zeros).
    """

    def __init__(self, simulation: Simulation, num_envs: int, latency: int = 0) -> None:
        cs = compiled_step
        layout = simulation.layout
        n, n_links, n_obs = layout.n_joints, layout.n_links, layout.max_obstacles
        m = simulation.action_map.size
        self.simulation = simulation
        self.num_envs = int(num_envs)
        self.latency = int(latency)
        self.config, self.links = simulation.kernel_config
        lay = np.zeros(cs.N_LAYOUT, dtype=np.int64)
        lay[cs.LAY_N], lay[cs.LAY_LINKS], lay[cs.LAY_OBS], lay[cs.LAY_LATENCY], lay[cs.LAY_ACTION] = (
            n, n_links, n_obs, self.latency, m,
        )  # fmt: skip
        lay[cs.LAY_SLOPES] = cs.N_CONFIG_SCALARS
        lay[cs.LAY_REWARD] = cs.N_CONFIG_SCALARS + n
        lay[cs.LAY_TRUE] = lay[cs.LAY_REWARD] + cs.N_REWARD_PARAMETERS
        lay[cs.LAY_NOMINAL] = lay[cs.LAY_TRUE] + 6 * n + n_links
        columns = {"q": n, "joint_velocity": n, "ee_position": 3, "target_position": 3, "scalars": cs.N_STATE_SCALARS,
                   "clearance": n_links * n_obs, "pending": self.latency * m}  # fmt: skip
        offsets, width = {}, 0
        for name, size in columns.items():
            offsets[name], width = width, width + size
        for key, name in ((cs.LAY_Q, "q"), (cs.LAY_JV, "joint_velocity"), (cs.LAY_EE, "ee_position"),
                          (cs.LAY_TARGET, "target_position"), (cs.LAY_SCALARS, "scalars"),
                          (cs.LAY_CLEARANCE, "clearance"), (cs.LAY_PENDING, "pending")):  # fmt: skip
            lay[key] = offsets[name]
        self.lay = np.concatenate([lay, cs.scratch_offsets(n, n_links, n_obs, m)])
        self.offsets = offsets
        self.state = np.zeros((self.num_envs, width))
        self.observation = np.zeros((self.num_envs, layout.size), dtype=np.float32)
        self.scene = np.zeros((self.num_envs, 0))
        self.scratch = np.zeros((1, int(self.lay[cs.N_LAYOUT + cs.N_WS])))
        self.no_noise = np.zeros((self.num_envs, 0))
        self.all_envs = np.arange(self.num_envs, dtype=np.int64)
        #: Whether the lean compiled step serves (the joint action map and the simulated arm's own
        #: observation); else the one with the end-effector map and the nominal model's view.
        self.plain = simulation.observes_truth and isinstance(simulation.action_map, JointVelocityActions)
        self._set_harmonics(0)
        self._make_views()

    def __getstate__(self) -> dict[str, Any]:
        """The buffers without their views (a copy or an unpickled batch makes its own views of its own buffers)."""
        return {key: self.__dict__[key] for key in _BATCH_BUFFERS}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._make_views()

    def _make_views(self) -> None:
        """Named views of :attr:`state` and :attr:`observation`."""
        cs = compiled_step
        layout = self.simulation.layout
        n, n_links, n_obs = layout.n_joints, layout.n_links, layout.max_obstacles
        m = self.simulation.action_map.size
        offsets = self.offsets
        s = offsets["scalars"]
        view = self.state
        self.kernel = cs.step_envs if self.plain else cs.step_envs_full
        #: The thread choice of the step (:mod:`pa10_gym.threads`), ``None`` for a batch too small for threads.
        self.kernel_choice = (
            KernelChoice(
                self.kernel, cs.step_envs_threaded if self.plain else cs.step_envs_full_threaded, self.num_envs
            )
            if self.num_envs >= MIN_THREADED_BATCH
            else None
        )
        self.scratch_rows = np.zeros((0, self.scratch.shape[1]))
        self.first_state = view[0]
        self.first_observation = self.observation[0]
        self.q = view[:, offsets["q"] : offsets["q"] + n]
        self.joint_velocity = view[:, offsets["joint_velocity"] : offsets["joint_velocity"] + n]
        self.steps = view[:, s + cs.SV_STEPS]
        self.reward = view[:, s + cs.SV_REWARD]
        self.terminated_flag = view[:, s + cs.SV_TERMINATED]
        self.time = view[:, s + cs.SV_TIME]
        self.ee_position = view[:, offsets["ee_position"] : offsets["ee_position"] + 3]
        self.pending = view[:, offsets["pending"] : offsets["pending"] + self.latency * m].reshape(
            self.num_envs, self.latency, m
        )
        c = offsets["clearance"]
        self._info_views = {
            "q": self.q,
            "ee_position": self.ee_position,
            "target_position": view[:, offsets["target_position"] : offsets["target_position"] + 3],
            "tracking_error": view[:, s + cs.SV_ERROR],
            "clearance": view[:, c : c + n_links * n_obs].reshape(self.num_envs, n_links, n_obs),
            "min_clearance": view[:, s + cs.SV_MIN_CLEARANCE],
            "collision": view[:, s + cs.SV_COLLISION],
            "cost": view[:, s + cs.SV_COST],
            "joint_limit_hit": view[:, s + cs.SV_LIMIT_HIT],
            "action_clipped": view[:, s + cs.SV_CLIPPED],
            "time": self.time,
            **{f"reward_{name}": view[:, s + cs.SV_TERMS + i] for i, name in enumerate(REWARD_TERMS)},
        }

    @property
    def n_harmonics(self) -> int:
        """Harmonics each scene row holds (zero-padded where a trajectory has fewer)."""
        return int(self.lay[compiled_step.LAY_HARMONICS])

    def _set_harmonics(self, count: int) -> None:
        """Resize the scene rows to ``count`` harmonics, keeping the loaded scenarios."""
        cs = compiled_step
        old = self.n_harmonics if self.scene.shape[1] else 0
        n_obs = self.simulation.layout.max_obstacles
        scene = np.zeros((self.num_envs, cs.SC_HARMONICS + 6 * count + cs.OB_SIZE * n_obs))
        if self.scene.shape[1]:
            base = cs.SC_HARMONICS
            scene[:, :base] = self.scene[:, :base]
            scene[:, base : base + 3 * old] = self.scene[:, base : base + 3 * old]
            scene[:, base + 3 * count : base + 3 * count + 3 * old] = self.scene[:, base + 3 * old : base + 6 * old]
            scene[:, base + 6 * count :] = self.scene[:, base + 6 * old :]
        self.scene = scene
        self.lay[cs.LAY_HARMONICS] = count

    def load(self, index: np.ndarray, trajectory: Trajectory, obstacles: PaddedObstacles) -> None:
        """Write the scenarios of envs ``index`` ``(k,)``: trajectories and padded obstacles of batch
        ``(k,)`` (or unbatched, for ``k = 1``)."""
        cs = compiled_step
        count = trajectory.n_harmonics
        if count > self.n_harmonics:
            self._set_harmonics(count)
        h = self.n_harmonics
        rows = np.zeros((len(index), self.scene.shape[1]))
        rows[:, cs.SC_START : cs.SC_START + 3] = trajectory.start
        rows[:, cs.SC_LINEAR : cs.SC_LINEAR + 3] = trajectory.linear
        rows[:, cs.SC_DURATION] = trajectory.duration
        rows[:, cs.SC_SMOOTH] = trajectory.smooth
        rows[:, cs.SC_HORIZON] = np.rint(trajectory.duration / self.simulation.dt)
        base = cs.SC_HARMONICS
        rows[:, base : base + 3 * count] = trajectory.cos_coeffs.reshape(len(index), 3 * count)
        rows[:, base + 3 * h : base + 3 * h + 3 * count] = trajectory.sin_coeffs.reshape(len(index), 3 * count)
        block = rows[:, base + 6 * h :].reshape(len(index), -1, cs.OB_SIZE)
        block[..., cs.OB_CENTER : cs.OB_CENTER + 3] = obstacles.centers
        block[..., cs.OB_VELOCITY : cs.OB_VELOCITY + 3] = obstacles.velocities
        block[..., cs.OB_AMPLITUDE : cs.OB_AMPLITUDE + 3] = obstacles.amplitudes
        block[..., cs.OB_RADIUS] = obstacles.radii
        block[..., cs.OB_FREQUENCY] = obstacles.angular_frequencies
        block[..., cs.OB_PHASE] = obstacles.phases
        block[..., cs.OB_SIN_PHASE] = np.sin(obstacles.phases)
        block[..., cs.OB_MASK] = obstacles.mask
        block[..., cs.OB_MOVING] = np.any(obstacles.amplitudes != 0.0, axis=-1)
        self.scene[index] = rows

    def start(self, index: np.ndarray, q0: np.ndarray, noise: np.ndarray | None = None) -> None:
        """Reset envs ``index`` (their scenarios loaded) at joint positions ``q0`` ``(k, n)``: zero
        velocity, an empty action queue, the measurement and observation at ``t = 0``.

        ``noise``: ``(k, noise_size)`` standard normals of the observation's sensor noise (with sensor noise).
        """
        index = np.asarray(index, dtype=np.int64)
        self.q[index] = q0
        self.pending[index] = 0.0
        full = self._noise_rows(index, noise)
        self.kernel(False, index, self.lay, self.config, self.links, self.scene, self.state, self.no_action, full,
                    self.observation, self.scratch)  # fmt: skip

    def step(self, action: np.ndarray, noise: np.ndarray | None = None) -> None:
        """One control step of every env: ``action`` ``(N, m)`` (or ``(m,)`` for one env) float64,
        ``noise`` ``(N, noise_size)`` standard normals (with sensor noise).

        Raises:
            NonFiniteError: for a NaN or infinite action entry (nothing changes then).
        """
        noise = self.no_noise if noise is None else noise
        choice = self.kernel_choice
        if choice is None:
            done = self.kernel(True, self.all_envs, self.lay, self.config, self.links, self.scene, self.state,
                               action.reshape(-1), noise, self.observation, self.scratch)  # fmt: skip
        else:
            threads = choice.threads()
            if threads and self.scratch_rows.shape[0] != self.num_envs:
                self.scratch_rows = np.zeros((self.num_envs, self.scratch.shape[1]))
            done = choice(threads, True, self.all_envs, self.lay, self.config, self.links, self.scene, self.state,
                          action.reshape(-1), noise, self.observation,
                          self.scratch_rows if threads else self.scratch)  # fmt: skip
        if not done:
            raise NonFiniteError(f"action must be finite, got {action}")

    @property
    def no_action(self) -> np.ndarray:
        """An empty action vector (a reset reads none)."""
        return self.no_noise[0]

    def _noise_rows(self, index: np.ndarray, noise: np.ndarray | None) -> np.ndarray:
        if noise is None:
            return self.no_noise
        full = np.zeros((self.num_envs, noise.shape[-1]))
        full[index] = noise
        return full

    def info(self) -> dict[str, np.ndarray]:
        """The flat info of every env (:data:`INFO_KEYS`), ``(N, ...)`` each: views of :attr:`state`
        but for the flags (bool) and the clipped-action count (int64), which are converted."""
        views = self._info_views
        out = dict(views)
        out["collision"] = views["collision"] != 0.0
        out["joint_limit_hit"] = views["joint_limit_hit"] != 0.0
        out["action_clipped"] = views["action_clipped"].astype(np.int64)
        return out

    @property
    def terminated(self) -> np.ndarray:
        """Whether each env's last step ended its episode in a collision, ``(N,)`` bool."""
        return self.terminated_flag != 0.0

    def transition(self, batch: tuple[int, ...], trajectory: Trajectory, obstacles: PaddedObstacles) -> Transition:
        """The :class:`Transition` of the last call, batch shape ``B`` (copies of the buffers), with the
        measurement at each env's state."""

        def shaped(a: np.ndarray) -> np.ndarray:
            return np.array(a, copy=True).reshape(batch + a.shape[1:])

        q, time = shaped(self.q), shaped(self.time)
        info = {key: shaped(value) for key, value in self.info().items()}
        return Transition(
            q=q,
            joint_velocity=shaped(self.joint_velocity),
            measurement=measure(self.simulation.robot, q, time, trajectory, obstacles),
            observation=shaped(self.observation),
            reward=shaped(self.reward),
            terminated=shaped(self.terminated),
            info=info,
        )


def delay_actions(pending: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The action that takes effect now, and the queue after ``action`` joins it.

    Args:
        pending: the actions given but not yet applied, oldest first, ``B + (k, m)`` (``k`` the
            latency in control periods; ``k = 0``: no delay).
        action: the action given now, ``B + (m,)``.

    Returns:
        ``(applied, pending)``: the oldest pending action (``action`` itself when ``k = 0``) and
        the queue without it, ``action`` last.
    """
    if pending.shape[-2] == 0:
        return action, pending
    applied = pending[..., 0, :]
    return applied, np.concatenate([pending[..., 1:, :], action[..., None, :]], axis=-2)


def noise_generator(scenario_rng: np.random.Generator) -> np.random.Generator:
    """The generator of an env's sensor noise, derived from its scenario generator's seed.

    A child of the scenario generator's seed sequence: it draws nothing from the scenario stream,
    so sensor noise never changes which scenarios the seeds give, and scenarios can be drawn
    ahead of the episodes that use them.
    """
    return np.random.Generator(np.random.PCG64(scenario_rng.bit_generator.seed_seq.spawn(1)[0]))
