"""The simulation step shared by the single and the vector environment, batched over leading axes.

:func:`integrate_joints` advances the joints under a zero-order hold; :func:`measure` evaluates
everything the observation, reward and info need at one instant. Both accept a batch shape
``B`` (``()`` for the single env, ``(N,)`` for the vector env).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pa10_gym import compiled_step
from pa10_gym.actions import ActionMap, JointVelocityActions
from pa10_gym.arrays import map_arrays
from pa10_gym.errors import ShapeError
from pa10_gym.geometry import Proximity
from pa10_gym.observation import ObservationLayout
from pa10_gym.obstacles import PaddedObstacles
from pa10_gym.reward import REWARD_TERMS, StepReward, terms_by_name
from pa10_gym.robot import FrameKinematics, RobotModel
from pa10_gym.trajectories import Trajectory

__all__ = [
    "CONTACT_TOLERANCE",
    "INFO_KEYS",
    "STATE_INFO_KEYS",
    "JointStep",
    "Measurement",
    "Simulation",
    "Transition",
    "delay_actions",
    "integrate_joints",
    "measure",
    "noise_generator",
    "observe",
    "step_info",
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
    bounds checked at reset however long an episode runs.

    Args:
        model: robot model.
        q: joint positions [rad], ``B + (n,)``.
        t: time [s], ``B``.
        trajectory: trajectory with batch shape ``B``.
        obstacles: padded obstacles with batch shape ``B``.
    """
    q = np.asarray(q, dtype=float)
    zeros = np.zeros(q.shape[:-1])
    return _simulate(model, _NO_REWARD, 1.0, False, q, q, q, t, zeros, zeros, trajectory, obstacles)[1]


def _scene(t: np.ndarray, trajectory: Trajectory, obstacles: PaddedObstacles) -> tuple[np.ndarray, ...]:
    """Target position and velocity, obstacle centres and velocities at ``t`` (at rest after ``T``)."""
    target, target_velocity = trajectory.evaluate(t)
    duration = trajectory.duration
    positions, velocities = obstacles.state(np.minimum(t, duration))
    velocities = np.where((np.asarray(t) > duration)[..., None, None], 0.0, velocities)
    return target, target_velocity, positions, velocities


#: Reward parameters of a measurement without reward (unused by the kernel there).
_NO_REWARD = np.zeros(len(compiled_step.REWARD_PARAMETERS))


def _simulate(
    model: RobotModel,
    reward_parameters: np.ndarray,
    dt: float,
    advance: bool,
    q: np.ndarray,
    joint_velocity: np.ndarray,
    action: np.ndarray,
    t: np.ndarray,
    phase: np.ndarray,
    forfeited: np.ndarray,
    trajectory: Trajectory,
    obstacles: PaddedObstacles,
) -> tuple[JointStep, Measurement, np.ndarray, np.ndarray, np.ndarray]:
    """One call of :func:`pa10_gym.compiled_step.simulation_step`: ``(joint step, measurement, observation,
    reward terms (N, 6), reward)``; without ``advance`` the state ``q`` is measured as it is."""
    batch, n = q.shape[:-1], model.n_joints
    target, target_velocity, positions, velocities = _scene(t, trajectory, obstacles)
    n_obs = positions.shape[-2]
    flat, data = compiled_step.as_batch, model.kernel_data
    out = compiled_step.simulation_step(
        advance,
        flat(q, batch, (n,)),
        flat(action, batch, (n,)),
        flat(joint_velocity, batch, (n,)),
        flat(target, batch, (3,)),
        flat(target_velocity, batch, (3,)),
        flat(positions, batch, (n_obs, 3)),
        flat(velocities, batch, (n_obs, 3)),
        flat(obstacles.radii, batch, (n_obs,)),
        flat(obstacles.mask, batch, (n_obs,), np.bool_),
        flat(phase, batch, ()),
        flat(forfeited, batch, ()),
        data["cos_alpha"],
        data["sin_alpha"],
        data["dh_d"],
        data["joint_offsets"],
        data["velocity_limits"],
        data["position_limits"],
        data["link_start"],
        data["link_end"],
        data["link_radii"],
        float(dt),
        CONTACT_TOLERANCE,
        reward_parameters,
    )
    (q_next, velocity, clipped, n_clipped, hit, origins, axes, rotations, closest, s, distance, pair_clearance,
     direction, clearance, min_clearance, tracking_error, collision, observation, terms, total) = out  # fmt: skip
    pairs = batch + (model.n_links, n_obs)
    q_next = q_next.reshape(batch + (n,))
    kin = FrameKinematics(
        q=q_next,
        origins=origins.reshape(batch + (n + 1, 3)),
        axes=axes.reshape(batch + (n + 1, 3)),
        rotations=rotations.reshape(batch + (n + 1, 3, 3)),
    )
    js = JointStep(
        q=q_next,
        joint_velocity=velocity.reshape(batch + (n,)),
        action=clipped.reshape(batch + (n,)),
        action_clipped=n_clipped.reshape(batch),
        joint_limit_hit=hit.reshape(batch),
    )
    m = Measurement(
        kinematics=kin,
        ee_position=kin.origins[..., -1, :],
        target_position=target,
        target_velocity=target_velocity,
        obstacle_positions=positions,
        obstacle_velocities=velocities,
        proximity=Proximity(
            critical_points=closest.reshape(pairs + (3,)),
            segment_parameter=s.reshape(pairs),
            distance=distance.reshape(pairs),
            clearance=pair_clearance.reshape(pairs),
            direction=direction.reshape(pairs + (3,)),
        ),
        clearance=clearance.reshape(pairs),
        min_clearance=min_clearance.reshape(batch),
        tracking_error=tracking_error.reshape(batch),
        collision=collision.reshape(batch),
    )
    return js, m, observation.reshape(batch + (observation.shape[-1],)), terms, total.reshape(batch)


def observe(
    layout: ObservationLayout,
    q: np.ndarray,
    joint_velocity: np.ndarray,
    m: Measurement,
    obstacles: PaddedObstacles,
    phase: np.ndarray,
) -> np.ndarray:
    """The flat float32 observation, ``B + (layout.size,)``; see :mod:`pa10_gym.observation`."""
    mask = obstacles.mask
    return layout.encode(
        q=q,
        joint_velocity=joint_velocity,
        ee_position=m.ee_position,
        target_position=m.target_position,
        target_velocity=m.target_velocity,
        obstacle_position=np.where(mask[..., None], m.obstacle_positions, 0.0),
        obstacle_velocity=np.where(mask[..., None], m.obstacle_velocities, 0.0),
        obstacle_radius=obstacles.radii,
        obstacle_mask=mask,
        clearance_vectors=m.clearance_vectors(mask),
        phase=phase,
    )


def step_info(
    q: np.ndarray,
    m: Measurement,
    danger_distance: float,
    joint_limit_hit: np.ndarray,
    action_clipped: np.ndarray,
    time: np.ndarray,
) -> dict[str, np.ndarray]:
    """The env's state ``info`` entries (:data:`STATE_INFO_KEYS`) as arrays of batch shape ``B``."""
    return {
        "q": q,
        "ee_position": m.ee_position,
        "target_position": m.target_position,
        "tracking_error": m.tracking_error,
        "clearance": m.clearance,
        "min_clearance": m.min_clearance,
        "collision": m.collision,
        "cost": np.asarray(m.min_clearance < danger_distance, dtype=float),
        "joint_limit_hit": joint_limit_hit,
        "action_clipped": action_clipped,
        "time": time,
    }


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

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "reward_parameters", self.reward.kernel_parameters())
        if self.action_map is None:
            set_(self, "action_map", JointVelocityActions(self.robot.velocity_limits))
        if self.nominal is None:
            set_(self, "nominal", self.robot)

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

    def start(
        self, q0: np.ndarray, trajectory: Trajectory, obstacles: PaddedObstacles, noise: np.ndarray | None = None
    ) -> Transition:
        """The transition of a reset at ``t = 0`` from joint positions ``q0``, ``B + (n,)``.

        ``noise``: ``B + (noise_size,)`` standard normals where :attr:`noise_size` > 0.
        """
        q0 = np.asarray(q0, dtype=float)
        batch = q0.shape[:-1]
        zeros = np.zeros(batch)
        js, m, obs, terms, reward = _simulate(
            self.robot, _NO_REWARD, self.dt, False, q0, q0, q0, zeros, zeros, zeros, trajectory, obstacles
        )
        obs = self._observe(obs, js.q, js.joint_velocity, m, obstacles, zeros, noise)
        info = step_info(js.q, m, self.reward.danger_distance, js.joint_limit_hit, js.action_clipped, zeros)
        info.update({f"reward_{name}": value for name, value in terms_by_name(terms, batch).items()})
        return Transition(js.q, js.joint_velocity, m, obs, reward, np.zeros(batch, bool), info)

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
        """Advance one control period: ``frame_skip`` calls of :func:`pa10_gym.compiled_step.simulation_step`.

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
        duration = trajectory.duration
        k = self.frame_skip
        horizon = np.rint(duration / self.dt)  # simulation periods
        first = (steps - 1.0) * k  # simulation periods before this control step
        batch = steps.shape
        total = np.zeros(batch)
        total_terms = np.zeros((int(np.prod(batch, dtype=int)), len(REWARD_TERMS)))
        danger = np.zeros(batch)
        clipped_actions = None
        ended = np.zeros(batch, bool)
        for i in range(k):
            t = (first + i + 1.0) * self.dt
            if self.terminate_on_collision:
                forfeited = np.maximum(horizon - (first + i + 1.0) + 1.0, 1.0)
            else:
                forfeited = np.zeros(batch)
            phase = np.minimum(t, duration) / duration
            velocity, clipped = self.action_map.joint_velocity(action, q)
            clipped_actions = clipped if clipped_actions is None else clipped_actions
            js, m, obs, terms, reward = _simulate(
                self.robot, self.reward_parameters, self.dt, True, q, joint_velocity, velocity, t, phase, forfeited,
                trajectory, obstacles,
            )  # fmt: skip
            if i == 0:
                last = (js, m, obs, t, phase)
            else:  # envs whose episode ended at an earlier period keep that period's state
                js, m, obs, t, phase = _keep(ended, last, (js, m, obs, t, phase))
                terms = np.where(ended.reshape(-1)[:, None], 0.0, terms)
                reward = np.where(ended, 0.0, reward)
                last = (js, m, obs, t, phase)
            danger = danger + np.where(ended, 1.0, np.asarray(m.min_clearance < self.reward.danger_distance, float))
            terminal = m.collision & self.terminate_on_collision & ~ended
            # A control period that ends in a collision is worth what that period's terms say alone.
            total_terms = np.where(terminal.reshape(-1)[:, None], terms, total_terms + terms)
            total = np.where(terminal, reward, total + reward)
            ended = ended | terminal
            q, joint_velocity = js.q, js.joint_velocity
        js, m, obs, time, phase = last
        obs = self._observe(obs, js.q, js.joint_velocity, m, obstacles, phase, noise)
        info = step_info(
            js.q, m, self.reward.danger_distance, js.joint_limit_hit, js.action_clipped + clipped_actions, time
        )
        if k > 1:
            info["cost"] = danger / k
        info.update({f"reward_{name}": value for name, value in terms_by_name(total_terms, batch).items()})
        terminated = m.collision & self.terminate_on_collision
        return Transition(js.q, js.joint_velocity, m, obs, total.reshape(batch), terminated, info)

    def _observe(
        self,
        truth: np.ndarray,
        q: np.ndarray,
        joint_velocity: np.ndarray,
        m: Measurement,
        obstacles: PaddedObstacles,
        phase: np.ndarray,
        noise: np.ndarray | None,
    ) -> np.ndarray:
        """The observation: ``truth`` (the simulated arm's) unless the nominal model, noise or hidden
        obstacle velocities make the controller's view differ."""
        if self.observes_truth:
            return truth
        batch, n, n_obs = q.shape[:-1], self.layout.n_joints, self.layout.max_obstacles
        positions = m.obstacle_positions
        if self.sensor_noise > 0.0:
            if noise is None or np.shape(noise) != batch + (self.noise_size,):
                raise ShapeError(f"noise must have shape {batch + (self.noise_size,)}, got {np.shape(noise)}")
            q = q + self.sensor_noise * noise[..., :n]
            positions = positions + self.sensor_noise * noise[..., n:].reshape(batch + (n_obs, 3))
        velocities = m.obstacle_velocities if self.observe_obstacle_velocity else np.zeros_like(positions)
        flat, data = compiled_step.as_batch, self.nominal.kernel_data
        observation = compiled_step.observe_states(
            flat(q, batch, (n,)),
            flat(joint_velocity, batch, (n,)),
            flat(m.target_position, batch, (3,)),
            flat(m.target_velocity, batch, (3,)),
            flat(positions, batch, (n_obs, 3)),
            flat(velocities, batch, (n_obs, 3)),
            flat(obstacles.radii, batch, (n_obs,)),
            flat(obstacles.mask, batch, (n_obs,), np.bool_),
            flat(phase, batch, ()),
            data["cos_alpha"],
            data["sin_alpha"],
            data["dh_d"],
            data["joint_offsets"],
            data["link_start"],
            data["link_end"],
            data["link_radii"],
        )
        return observation.reshape(batch + (self.layout.size,))


def _keep(ended: np.ndarray, kept: tuple, fresh: tuple) -> tuple:
    """``fresh`` with the batch entries where ``ended`` replaced by those of ``kept`` (nested arrays)."""
    if not np.any(ended):
        return fresh

    def pick(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        a, b = np.asarray(a), np.asarray(b)
        mask = ended.reshape(ended.shape + (1,) * (a.ndim - ended.ndim))
        return np.where(mask, a, b)

    return tuple(map_arrays(pick, a, b) for a, b in zip(kept, fresh, strict=True))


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
