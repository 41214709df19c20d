"""Action maps: from a policy's action to the joint velocity the arm is commanded, and back.

An action map is the actuation half of the robot: it says what the entries of the env's action
mean. Every map turns an action into the normalised joint velocity ``y = q_dot / q_dot_max``
(each entry in [-1, 1] once the limits are applied) that the simulation integrates, and turns a
controller's joint velocity back into the action that commands it, so that every controller acts
through the same env as a learner, whatever the action mode.

- :class:`JointVelocityActions` (``action_mode="joint_velocity"``): one entry per joint.
  With ``fine_speed = None`` (v1) the action is the joint velocity over its limit. With a fine
  speed ``c`` [rad/s], joint ``j`` follows the velocity curve ``y = s_j a + (1 - s_j) a^3`` with
  ``s_j = min(1, c / q_dot_max_j)``: near zero one unit of action is ``c`` rad/s on every joint
  (so exploration noise is the size of the task's motions), and ``|a| = 1`` still reaches the
  full limit.
- :class:`EndEffectorVelocityActions` (``action_mode="ee_velocity"``): a flange velocity (3
  entries, the same curve between ``fine_speed`` and ``max_speed`` [m/s]) and a joint velocity
  whose null-space part is added (``n`` entries, the joint curve), resolved by damped least
  squares with the nominal model: ``q_dot = J^+ v + (I - J^+ J) q_dot_null`` with
  ``J^+ = J^T (J J^T + lambda^2 I)^-1`` (the operational-space convention of robosuite and Isaac
  Lab). Any joint velocity ``q_dot_c`` is commanded exactly by ``v = J q_dot_c``,
  ``q_dot_null = q_dot_c``, whatever ``lambda``: ``J^+ J q_dot_c + (I - J^+ J) q_dot_c = q_dot_c``.

Actions are clipped to [-1, 1] before the map (the env counts clipped entries); the
resolved joint velocities of the end-effector mode may exceed their limits, which the
simulation then clips and counts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from pa10_gym.errors import ConfigurationError, ShapeError, check_non_negative, check_positive
from pa10_gym.robot import RobotModel

__all__ = [
    "ACTION_MODES",
    "DEFAULT_EE_FINE_SPEED",
    "DEFAULT_EE_MAX_SPEED",
    "DEFAULT_FINE_SPEED",
    "ActionMap",
    "EndEffectorVelocityActions",
    "JointVelocityActions",
    "inverse_velocity_curve",
    "make_action_map",
    "velocity_curve",
]

#: The action modes of the env.
ACTION_MODES = ("joint_velocity", "ee_velocity")

#: Default fine joint speed of the v2 ids [rad/s]. From the annealing network's joint speeds on
#: the random and moving training tasks (``python scripts/measure_mdp.py``, table "action scale"):
#: their median (0.03-0.13 rad/s on joints 1-4) maps to ``|a|`` of 0.1-0.4 and their 99th
#: percentile (0.4-1.8 rad/s) to 0.7-0.97, so the network's actions use the whole action range
#: instead of its first tenth, while ``|a| = 1`` still reaches every limit.
DEFAULT_FINE_SPEED = 0.25
#: Default fine flange speed of the end-effector mode [m/s] (the paths peak at about 0.2 m/s).
DEFAULT_EE_FINE_SPEED = 0.1
#: Default largest flange speed of the end-effector mode [m/s].
DEFAULT_EE_MAX_SPEED = 1.0


def velocity_curve(action: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """``y = s a + (1 - s) a^3`` elementwise: slope ``s`` at zero, ``y(+-1) = +-1``, increasing.

    Args:
        action: actions, any shape (clipped to [-1, 1] by the caller).
        slope: ``s`` in (0, 1], broadcastable to ``action``.
    """
    return action * (slope + (1.0 - slope) * action * action)


def inverse_velocity_curve(y: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """The ``a`` with ``velocity_curve(a, slope) = y``, for any real ``y`` (the curve is a bijection of R).

    Cardano's formula for the one real root of ``(1 - s) a^3 + s a - y = 0`` (``p = s / (1 - s) > 0``),
    and ``a = y`` where ``s = 1``.
    """
    y = np.asarray(y, dtype=float)
    slope = np.broadcast_to(np.asarray(slope, dtype=float), y.shape)
    cubic = 1.0 - slope
    linear = cubic <= 0.0
    safe = np.where(linear, 1.0, cubic)
    p = slope / safe
    q = -y / safe
    root = np.sqrt(0.25 * q * q + p * p * p / 27.0)
    a = np.cbrt(-0.5 * q + root) + np.cbrt(-0.5 * q - root)
    # One Newton step removes the cancellation error of the two cube roots.
    a = a - (cubic * a**3 + slope * a - y) / (3.0 * cubic * a * a + slope)
    return np.where(linear, y, a)


@runtime_checkable
class ActionMap(Protocol):
    """What an action means: ``size`` entries in [-1, 1], mapped to normalised joint velocities."""

    mode: str

    @property
    def size(self) -> int:
        """Number of action entries."""
        ...

    def joint_velocity(self, action: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(y, clipped)``: normalised joint velocities ``B + (n,)`` commanded by ``action`` ``B + (size,)``
        at joint positions ``q`` ``B + (n,)``, and the number of action entries outside [-1, 1], ``B``."""
        ...

    def action(self, joint_velocity: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The action ``B + (size,)`` that commands ``joint_velocity`` [rad/s] ``B + (n,)`` at ``q``."""
        ...


def _clip(action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    action = np.asarray(action, dtype=float)
    clipped = np.clip(action, -1.0, 1.0)
    return clipped, np.count_nonzero(clipped != action, axis=-1)


@dataclass(frozen=True, eq=False)
class JointVelocityActions:
    """One action entry per joint (see the module docstring).

    Args:
        velocity_limits: joint velocity limits [rad/s], ``(n,)``, > 0.
        fine_speed: joint speed of one unit of action near zero [rad/s], > 0; ``None``: the
            action is the joint velocity over its limit (linear, the v1 action).
    """

    velocity_limits: np.ndarray
    fine_speed: float | None = None
    mode: str = field(default="joint_velocity", init=False)
    slope: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        limits = np.array(self.velocity_limits, dtype=float)
        if limits.ndim != 1 or not np.all(np.isfinite(limits) & (limits > 0)):
            raise ConfigurationError(
                f"velocity_limits must be positive finite numbers, shape (n,), got {self.velocity_limits}"
            )
        limits.setflags(write=False)
        object.__setattr__(self, "velocity_limits", limits)
        if self.fine_speed is None:
            slope = np.ones_like(limits)
        else:
            fine = check_positive("action_fine_speed", self.fine_speed)
            object.__setattr__(self, "fine_speed", fine)
            slope = np.minimum(1.0, fine / limits)
        slope.setflags(write=False)
        object.__setattr__(self, "slope", slope)

    @property
    def size(self) -> int:
        """``n``."""
        return self.velocity_limits.shape[0]

    @property
    def linear(self) -> bool:
        """Whether the action is the joint velocity over its limit (every slope 1)."""
        return bool(np.all(self.slope == 1.0))

    def joint_velocity(self, action: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clip to [-1, 1], then the velocity curve; see :class:`ActionMap`."""
        clipped, count = _clip(action)
        if self.linear:
            return clipped, count
        return velocity_curve(clipped, self.slope), count

    def action(self, joint_velocity: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The inverse curve of ``joint_velocity / velocity_limits`` (beyond [-1, 1] where the velocity is)."""
        y = np.asarray(joint_velocity, dtype=float) / self.velocity_limits
        return y if self.linear else inverse_velocity_curve(y, self.slope)


@dataclass(frozen=True, eq=False)
class EndEffectorVelocityActions:
    """A flange velocity and a null-space joint velocity, resolved by damped least squares (module docstring).

    Args:
        model: the nominal robot model whose Jacobian resolves the flange velocity.
        fine_speed: flange speed of one unit of action near zero, per axis [m/s], > 0.
        max_speed: flange speed at ``|a| = 1``, per axis [m/s], >= ``fine_speed``.
        joint_fine_speed: the null-space entries' fine speed [rad/s] (see :class:`JointVelocityActions`).
        damping: ``lambda`` of the damped least squares [m], >= 0.
    """

    model: RobotModel
    fine_speed: float = DEFAULT_EE_FINE_SPEED
    max_speed: float = DEFAULT_EE_MAX_SPEED
    joint_fine_speed: float | None = DEFAULT_FINE_SPEED
    damping: float = 0.01
    mode: str = field(default="ee_velocity", init=False)
    joint: JointVelocityActions = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.model, RobotModel):
            raise ConfigurationError(f"model must be a RobotModel, got {type(self.model).__name__}")
        fine = check_positive("ee_fine_speed", self.fine_speed)
        top = check_positive("ee_max_speed", self.max_speed)
        if top < fine:
            raise ConfigurationError(f"ee_max_speed must be >= ee_fine_speed ({fine} m/s), got {self.max_speed}")
        object.__setattr__(self, "fine_speed", fine)
        object.__setattr__(self, "max_speed", top)
        object.__setattr__(self, "damping", check_non_negative("ee_damping", self.damping))
        object.__setattr__(self, "joint", JointVelocityActions(self.model.velocity_limits, self.joint_fine_speed))

    @property
    def size(self) -> int:
        """``3 + n``."""
        return 3 + self.model.n_joints

    def _resolution(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``J`` ``B + (3, n)`` and ``J^+`` ``B + (n, 3)`` at ``q`` (nominal model)."""
        jac = self.model.end_effector_jacobian(self.model.forward(q))
        jjt = jac @ np.swapaxes(jac, -1, -2) + (self.damping**2) * np.eye(3)
        return jac, np.swapaxes(np.linalg.solve(jjt, jac), -1, -2)

    def joint_velocity(self, action: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`ActionMap`; the resolved velocity may exceed the limits (the simulation clips it)."""
        action = np.asarray(action, dtype=float)
        if action.shape[-1:] != (self.size,):
            raise ShapeError(f"action must have shape (..., {self.size}), got {action.shape}")
        clipped, count = _clip(action)
        flange = self.max_speed * velocity_curve(clipped[..., :3], self.fine_speed / self.max_speed)
        null = self.joint.joint_velocity(clipped[..., 3:], q)[0] * self.model.velocity_limits
        jac, pinv = self._resolution(q)
        correction = (pinv @ (flange - (jac @ null[..., None])[..., 0])[..., None])[..., 0]
        return (null + correction) / self.model.velocity_limits, count

    def action(self, joint_velocity: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``[curve^-1(J q_dot / max_speed), joint action of q_dot]``: commands ``q_dot`` exactly when unclipped."""
        joint_velocity = np.asarray(joint_velocity, dtype=float)
        jac, _ = self._resolution(q)
        flange = (jac @ joint_velocity[..., None])[..., 0]
        slope = self.fine_speed / self.max_speed
        return np.concatenate(
            [inverse_velocity_curve(flange / self.max_speed, slope), self.joint.action(joint_velocity, q)], axis=-1
        )


def make_action_map(
    mode: str,
    model: RobotModel,
    fine_speed: float | None,
    ee_fine_speed: float = DEFAULT_EE_FINE_SPEED,
    ee_max_speed: float = DEFAULT_EE_MAX_SPEED,
) -> ActionMap:
    """The action map of ``mode`` (one of :data:`ACTION_MODES`) for the nominal ``model``.

    Raises:
        ConfigurationError: for an unknown mode or an invalid speed, naming it.
    """
    if mode == "joint_velocity":
        return JointVelocityActions(model.velocity_limits, fine_speed)
    if mode == "ee_velocity":
        return EndEffectorVelocityActions(model, ee_fine_speed, ee_max_speed, fine_speed)
    raise ConfigurationError(f"action_mode must be one of {ACTION_MODES}, got {mode!r}")
