"""Kinematic model of the Mitsubishi PA10-7C, batched over leading axes.

The arm is described by standard Denavit-Hartenberg parameters with all ``a_i = 0``:
frame ``i`` is reached from frame ``i - 1`` by ``Rz(theta_i) Tz(d_i) Rx(alpha_i)``. With
``a_i = 0`` the origin of frame ``i`` is ``p_i = p_{i-1} + d_i z_{i-1}``, so the eight frame
origins (base + 7) and the joint axes follow from one cumulative product of rotations.

Every function takes joint positions of shape ``(..., 7)``: a single configuration is
``(7,)`` and a batch is any number of leading axes. The same code serves both: the
numerics are the compiled kernels of :mod:`pa10_gym.compiled_step`, called on the flattened batch.

The parameters, limits and the reading of the paper behind them are in ``docs/paper-notes.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from pa10_gym import compiled_step
from pa10_gym.errors import ConfigurationError, ShapeError, check_integer, check_non_negative

__all__ = [
    "PA10_7C",
    "PA10_DH_ALPHA",
    "PA10_DH_D",
    "PA10_JOINT_NAMES",
    "PA10_POSITION_LIMITS",
    "PA10_VELOCITY_LIMITS",
    "PAPER_INITIAL_CONFIGURATION",
    "FrameKinematics",
    "RobotModel",
    "cross",
]

# ----------------------------------------------------------------------------------------------
# PA10-7C constants: the single place where the robot's numbers live.
# ----------------------------------------------------------------------------------------------
PA10_JOINT_NAMES: tuple[str, ...] = ("S1", "S2", "S3", "E1", "E2", "W1", "W2")
#: DH twist alpha_i of joints 1..7 [rad].
PA10_DH_ALPHA = np.array([-np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, 0.0])
#: DH offset d_i of joints 1..7 [m]: shoulder height, upper arm, forearm, wrist-to-flange.
PA10_DH_D = np.array([0.317, 0.0, 0.45, 0.0, 0.48, 0.0, 0.07])
#: Symmetric joint position limits |theta_i| <= limit [rad].
PA10_POSITION_LIMITS = np.deg2rad([177.0, 94.0, 174.0, 137.0, 255.0, 165.0, 255.0])
#: Symmetric joint velocity limits |theta_dot_i| <= limit [rad/s].
PA10_VELOCITY_LIMITS = np.array([1.0, 1.0, 2.0, 2.0, 2.0, 2 * np.pi, 2 * np.pi])
#: The paper's initial configuration theta(0) [rad].
PAPER_INITIAL_CONFIGURATION = np.array([0.0, -np.pi / 4, 0.0, np.pi / 2, 0.0, -np.pi / 4, 0.0])

for _arr in (PA10_DH_ALPHA, PA10_DH_D, PA10_POSITION_LIMITS, PA10_VELOCITY_LIMITS, PAPER_INITIAL_CONFIGURATION):
    _arr.setflags(write=False)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (length 3), broadcasting the leading axes.

    Faster than :func:`numpy.cross` for the small arrays of this package.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


@dataclass(frozen=True, eq=False)
class FrameKinematics:
    """Forward kinematics of one configuration or a batch.

    Attributes:
        q: joint positions [rad], shape ``(..., n)``.
        origins: origins of frames 0..n in the base frame [m], shape ``(..., n + 1, 3)``;
            ``origins[..., 0]`` is the base, ``origins[..., n]`` the flange.
        axes: z-axes of frames 0..n (unit vectors), shape ``(..., n + 1, 3)``; joint ``j``
            (1-based) turns about ``axes[..., j - 1]``.
        rotations: orientation of frames 0..n, shape ``(..., n + 1, 3, 3)``.
    """

    q: np.ndarray
    origins: np.ndarray
    axes: np.ndarray
    rotations: np.ndarray


def _frozen(values, name: str, n: int, dtype=float) -> np.ndarray:
    arr = np.array(values, dtype=dtype)
    if arr.shape != (n,):
        raise ShapeError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigurationError(f"{name} must be finite, got {arr!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A serial arm of revolute joints with standard DH parameters and ``a_i = 0``.

    Links are straight segments between two frame origins, each rigidly attached to one
    frame: a point on link ``k`` moves with the joints ``1..link_frames[k]``.

    Args:
        name: model name.
        dh_alpha: DH twist angles [rad], shape ``(n,)``.
        dh_d: DH offsets along the previous z-axis [m], shape ``(n,)``.
        position_limits: symmetric joint position limits [rad], shape ``(n,)``, > 0.
        velocity_limits: symmetric joint velocity limits [rad/s], shape ``(n,)``, > 0.
        link_start: index of the frame origin where each link starts, shape ``(L,)``.
        link_end: index of the frame origin where each link ends, shape ``(L,)``.
        link_frames: frame each link is attached to, shape ``(L,)``.
        link_radii: capsule radius of each link [m], shape ``(L,)``, >= 0.
        joint_names: one name per joint.
        joint_offsets: angle added to each joint's reading before the kinematics [rad], shape
            ``(n,)`` (default zeros): the joint's true angle is ``q + joint_offsets``. A calibrated
            model has zeros; :meth:`perturbed` gives an arm with a calibration gap.

    ``kernel_data`` holds writable float64/int64 copies of the arrays the compiled kernels take.
    """

    name: str
    dh_alpha: np.ndarray
    dh_d: np.ndarray
    position_limits: np.ndarray
    velocity_limits: np.ndarray
    link_start: np.ndarray
    link_end: np.ndarray
    link_frames: np.ndarray
    link_radii: np.ndarray
    joint_names: tuple[str, ...]
    joint_offsets: np.ndarray | None = None
    _cos_alpha: np.ndarray = field(init=False, repr=False)
    _sin_alpha: np.ndarray = field(init=False, repr=False)
    lower_position_limits: np.ndarray = field(init=False, repr=False)
    kernel_data: dict[str, np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = len(np.atleast_1d(self.dh_alpha))
        set_ = object.__setattr__
        set_(self, "dh_alpha", _frozen(self.dh_alpha, "dh_alpha", n))
        set_(self, "dh_d", _frozen(self.dh_d, "dh_d", n))
        set_(self, "position_limits", _frozen(self.position_limits, "position_limits", n))
        set_(self, "velocity_limits", _frozen(self.velocity_limits, "velocity_limits", n))
        n_links = len(np.atleast_1d(self.link_start))
        set_(self, "link_start", _frozen(self.link_start, "link_start", n_links, int))
        set_(self, "link_end", _frozen(self.link_end, "link_end", n_links, int))
        set_(self, "link_frames", _frozen(self.link_frames, "link_frames", n_links, int))
        set_(self, "link_radii", _frozen(self.link_radii, "link_radii", n_links))
        offsets = np.zeros(n) if self.joint_offsets is None else self.joint_offsets
        set_(self, "joint_offsets", _frozen(offsets, "joint_offsets", n))
        if np.any(self.position_limits <= 0):
            raise ConfigurationError(f"position_limits must be > 0, got {self.position_limits}")
        if np.any(self.velocity_limits <= 0):
            raise ConfigurationError(f"velocity_limits must be > 0, got {self.velocity_limits}")
        if np.any(self.link_radii < 0):
            raise ConfigurationError(f"link_radii must be >= 0, got {self.link_radii}")
        for label, idx in (
            ("link_start", self.link_start),
            ("link_end", self.link_end),
            ("link_frames", self.link_frames),
        ):
            if np.any(idx < 0) or np.any(idx > n):
                raise ConfigurationError(f"{label} must lie in [0, {n}], got {idx}")
        if len(self.joint_names) != n:
            raise ConfigurationError(f"joint_names must have {n} entries, got {len(self.joint_names)}")
        set_(self, "_cos_alpha", _frozen(np.cos(self.dh_alpha), "cos_alpha", n))
        set_(self, "_sin_alpha", _frozen(np.sin(self.dh_alpha), "sin_alpha", n))
        set_(self, "lower_position_limits", _frozen(-self.position_limits, "lower_position_limits", n))
        names = ("dh_d", "velocity_limits", "position_limits", "link_radii", "joint_offsets")
        data = {name: compiled_step.as_float(getattr(self, name)) for name in names}
        data["cos_alpha"], data["sin_alpha"] = (
            compiled_step.as_float(self._cos_alpha),
            compiled_step.as_float(self._sin_alpha),
        )
        data.update(
            {name: compiled_step.as_index(getattr(self, name)) for name in ("link_start", "link_end", "link_frames")}
        )
        set_(self, "kernel_data", data)

    # ------------------------------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Number of joints ``n``."""
        return self.dh_alpha.shape[0]

    @property
    def n_links(self) -> int:
        """Number of links ``L``."""
        return self.link_start.shape[0]

    @property
    def end_effector_frame(self) -> int:
        """Index of the flange frame (the last one)."""
        return self.n_joints

    @property
    def calibrated(self) -> bool:
        """Whether every joint offset is zero (the joint readings are the kinematic angles)."""
        return not np.any(self.joint_offsets)

    def perturbed(self, std: float, seed: int) -> RobotModel:
        """This arm with a calibration gap: the same arm, its lengths and joint zeros slightly off.

        Every non-zero DH length ``d_i`` [m] gets a Gaussian error of standard deviation ``std``
        (the zero ones stay zero, so the arm keeps its structure: links still join frame origins),
        and every joint gets an angle offset [rad] of the same standard deviation. The errors are
        a function of ``seed`` only: the same seed gives the same arm.

        Args:
            std: standard deviation of the errors, in m for the lengths and rad for the offsets, >= 0.
            seed: seed of the errors, an integer >= 0.

        Raises:
            ConfigurationError: for a negative or non-finite ``std`` or a seed that is not an integer >= 0.
        """
        std = check_non_negative("std", std)
        rng = np.random.default_rng(check_integer("seed", seed, 0))
        length_error, offset_error = rng.standard_normal((2, self.n_joints)) * std
        lengths = np.where(self.dh_d != 0.0, self.dh_d + length_error, 0.0)
        return replace(
            self,
            name=f"{self.name} (calibration gap {std:g}, seed {int(seed)})",
            dh_d=lengths,
            joint_offsets=self.joint_offsets + offset_error,
        )

    @property
    def reach(self) -> float:
        """Sum of the link lengths beyond the shoulder [m]: an upper bound on reach from it."""
        return float(np.sum(self.dh_d[1:]))

    def forward(self, q: np.ndarray) -> FrameKinematics:
        """Forward kinematics of all frames (compiled: :func:`pa10_gym.compiled_step.forward_kinematics`).

        Args:
            q: joint positions [rad], shape ``(..., n)``.

        Returns:
            The frame origins, axes and rotations, batched like ``q``.
        """
        q = np.asarray(q, dtype=float)
        n = self.n_joints
        if q.shape[-1:] != (n,):
            raise ShapeError(f"q must have shape (..., {n}), got {q.shape}")
        batch = q.shape[:-1]
        data = self.kernel_data
        angles = q if self.calibrated else q + self.joint_offsets
        origins, axes, rotations = compiled_step.forward_kinematics(
            compiled_step.as_float(angles, (-1, n)), data["cos_alpha"], data["sin_alpha"], data["dh_d"]
        )
        return FrameKinematics(
            q=q,
            origins=origins.reshape(batch + (n + 1, 3)),
            axes=axes.reshape(batch + (n + 1, 3)),
            rotations=rotations.reshape(batch + (n + 1, 3, 3)),
        )

    def end_effector_position(self, q: np.ndarray) -> np.ndarray:
        """Flange position [m], shape ``(..., 3)``, for joint positions of shape ``(..., n)``."""
        return self.forward(q).origins[..., -1, :]

    def point_jacobian(self, kin: FrameKinematics, points: np.ndarray, frames: np.ndarray | int) -> np.ndarray:
        """Position Jacobian of points rigidly attached to given frames.

        Column ``j`` of the Jacobian of a point ``p`` on frame ``k`` is ``z_j x (p - p_j)`` for
        ``j < k`` and zero otherwise: only the joints before the frame move the point.

        Args:
            kin: forward kinematics, batch shape ``B``.
            points: point positions in the base frame [m], shape ``B + (P, 3)``.
            frames: frame of each point, int or shape ``(P,)`` (or broadcastable to ``B + (P,)``).

        Returns:
            Jacobians d(point)/d(q) [m/rad], shape ``B + (P, 3, n)``.
        """
        args, batch = self._point_arguments(kin, points, frames)
        return compiled_step.point_jacobians(*args).reshape(batch + (args[2].shape[1], 3, self.n_joints))

    def point_hessian(self, kin: FrameKinematics, points: np.ndarray, frames: np.ndarray | int) -> np.ndarray:
        """Derivatives of :meth:`point_jacobian` by the joint positions, the points held on their frames.

        For a point on frame ``f``, ``d J_j / d q_k = z_min(j,k) x J_max(j,k)`` (zero where
        ``max(j, k) >= f``).

        Args:
            kin: forward kinematics, batch shape ``B``.
            points: point positions [m], ``B + (P, 3)``.
            frames: frame of each point, int or ``(P,)`` (or broadcastable to ``B + (P,)``).

        Returns:
            ``H`` [m/rad^2], shape ``B + (P, 3, n, n)`` with ``H[..., :, j, k] = d J_j / d q_k``.
        """
        args, batch = self._point_arguments(kin, points, frames)
        n_points = args[2].shape[1]
        return compiled_step.point_hessians(*args).reshape(batch + (n_points, 3, self.n_joints, self.n_joints))

    def _point_arguments(
        self, kin: FrameKinematics, points: np.ndarray, frames: np.ndarray | int
    ) -> tuple[tuple[np.ndarray, ...], tuple[int, ...]]:
        """The flat kernel arguments of :meth:`point_jacobian` and :meth:`point_hessian`, and ``B``."""
        n = self.n_joints
        points = np.asarray(points, dtype=float)
        if points.shape[-1:] != (3,) or points.ndim < 2:
            raise ShapeError(f"points must have shape (..., P, 3), got {points.shape}")
        batch = np.broadcast_shapes(kin.origins.shape[:-2], points.shape[:-2])
        n_points = points.shape[-2]
        frames = np.broadcast_to(np.asarray(frames, dtype=np.int64), batch + (n_points,))
        args = (
            compiled_step.as_batch(kin.origins, batch, (n + 1, 3)),
            compiled_step.as_batch(kin.axes, batch, (n + 1, 3)),
            compiled_step.as_batch(points, batch, (n_points, 3)),
            compiled_step.as_index(frames, (-1, n_points)),
        )
        return args, batch

    def end_effector_jacobian(self, kin: FrameKinematics) -> np.ndarray:
        """Flange position Jacobian [m/rad], shape ``(..., 3, n)``."""
        flange = kin.origins[..., -1:, :]
        return self.point_jacobian(kin, flange, self.end_effector_frame)[..., 0, :, :]

    def link_segments(self, kin: FrameKinematics) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points of every link [m], each of shape ``(..., L, 3)``."""
        return kin.origins[..., self.link_start, :], kin.origins[..., self.link_end, :]

    def within_position_limits(self, q: np.ndarray) -> np.ndarray:
        """Whether every joint lies within its position limits, shape ``(...)``."""
        return np.all(np.abs(q) <= self.position_limits, axis=-1)


#: The Mitsubishi PA10-7C. Links: 1 base -> shoulder, 2 shoulder -> elbow,
#: 3 elbow -> wrist, 4 wrist -> flange; radius 0 as in the paper.
PA10_7C = RobotModel(
    name="PA10-7C",
    dh_alpha=PA10_DH_ALPHA,
    dh_d=PA10_DH_D,
    position_limits=PA10_POSITION_LIMITS,
    velocity_limits=PA10_VELOCITY_LIMITS,
    link_start=np.array([0, 2, 4, 6]),
    link_end=np.array([1, 3, 5, 7]),
    link_frames=np.array([0, 2, 4, 6]),
    link_radii=np.zeros(4),
    joint_names=PA10_JOINT_NAMES,
)
