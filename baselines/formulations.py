"""The velocity-level problems of Liu & Wang (2005) as typed QP data, batched over leading axes.

Every scheme minimises ``1/2 ||q_dot||^2`` over the joint velocities ``q_dot`` [rad/s] subject to
the end-effector tracking rows ``J_E q_dot = r_dot`` and, depending on the scheme:

=============  ==========  ==============================================================================
scheme         paper       obstacle constraints (one critical point ``C_i`` per link-obstacle pair)
=============  ==========  ==============================================================================
``tracking``   eq. (3)     none
``escape``     eq. (4)     equalities ``J_Ci q_dot = v_esc n_i (+ v_Oi)``, ``n_i`` the unit vector O->C
``halfspace``  eq. (7/9)   ``L_i q_dot <= (O_i - C_i)^T v_Oi`` with ``L_i = (O_i - C_i)^T J_Ci`` (this paper)
``octant``     eq. (8)     ``J_Ni q_dot <= -sgn(OC_i) * v_Oi``, ``J_Ni = -sgn(OC_i) (diamond) J_Ci`` (ref. [4])
=============  ==========  ==============================================================================

plus the joint velocity bounds ``eta- <= q_dot <= eta+`` of eq. (9) (all schemes, unless
``velocity_bounds=False``; eq. (3) and (4) as printed have none). Only critical points inside the
danger zone (clearance below ``d_T``) enter; the other rows are kept as zero rows with
``active = False`` so that problems of a batch share one shape. With point obstacles at rest
(the paper) the obstacle rows reduce to the printed ones.

Options (:class:`FormulationOptions`): the task-space feedback gain ``K`` of
``r_dot = r_dot_d + K (r_d - r_E)`` (``K = 0`` is the paper; :data:`DISCRETE_FEEDBACK_GAIN` suits
the env's 10 ms step), joint position limits folded into the velocity bounds with gain ``k``
(``eta+ = min(q_dot+, k (q+ - q))``, ``eta- = max(q_dot-, k (q- - q))``), the escape speed of eq. (4)
and whether obstacle velocities enter the rows.

:func:`problem_derivatives` gives the derivatives of the problem data with respect to the joint
positions, used for the analytic Jacobian of the coupled network ODE.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from baselines import compiled_qp
from pa10_gym import compiled_step
from pa10_gym.actions import ActionMap, EndEffectorVelocityActions, JointVelocityActions
from pa10_gym.errors import ConfigurationError, ShapeError, check_in_range, check_positive
from pa10_gym.observation import ObservationLayout
from pa10_gym.reward import MAX_LENGTH
from pa10_gym.robot import PA10_7C, FrameKinematics, RobotModel, cross
from pa10_gym.state import DANGER_DISTANCE, KinematicState

__all__ = [
    "DISCRETE_FEEDBACK_GAIN",
    "MAX_DANGER_DISTANCE",
    "MAX_ESCAPE_SPEED",
    "MAX_GAIN",
    "MIN_DISTANCE",
    "SCHEMES",
    "CriticalPoints",
    "Formulation",
    "FormulationOptions",
    "ProblemDerivatives",
    "QPResiduals",
    "Scheme",
    "VelocityQP",
    "policy_parameters",
    "problem_derivatives",
]

Scheme = Literal["tracking", "escape", "halfspace", "octant"]
SCHEMES: tuple[str, ...] = get_args(Scheme)

#: Task-space feedback gain [1/s] for a controller stepped every 10 ms: the discrete error map
#: ``e <- (1 - K dt) e`` contracts by 0.8 per step, fast enough to remove the drift of the env's
#: explicit joint integration and far from the stability limit ``K dt < 2``.
DISCRETE_FEEDBACK_GAIN = 20.0

#: Smallest centre distance [m] used to scale an obstacle row: an obstacle centre on the link axis
#: keeps a constraint along the geometry's fallback direction instead of a zero row.
MIN_DISTANCE = 1e-6

#: Largest danger-zone depth ``d_T`` [m] (the env's cap, :data:`pa10_gym.reward.MAX_LENGTH`): the arm is 1.3 m long.
MAX_DANGER_DISTANCE = MAX_LENGTH
#: Largest feedback or joint-limit gain [1/s]: ``2 / dt`` at the env's smallest period (1e-5 s), beyond
#: which the error map ``e <- (1 - K dt) e`` of a controller stepped at any allowed period diverges.
MAX_GAIN = 2e5
#: Largest escape speed [m/s] of eq. (4): above what any joint of the PA10-7C can give a link point.
MAX_ESCAPE_SPEED = 10.0

#: Critical points whose escape Jacobian ``|J_C^T n|`` is below this [m/rad] cannot be moved by any
#: joint (the base link, the shoulder point); their rows are left out and flagged.
MIN_ESCAPE_GAIN = 1e-9


@dataclass(frozen=True)
class FormulationOptions:
    """Options shared by all schemes.

    Args:
        danger_distance: safety threshold ``d_T`` [m], in (0, :data:`MAX_DANGER_DISTANCE`]: pairs with
            clearance below it enter.
        feedback_gain: task-space gain ``K`` [1/s], in [0, :data:`MAX_GAIN`], in
            ``r_dot = r_dot_d + K (r_d - r_E)``.
        joint_limit_gain: gain ``k`` [1/s], in (0, :data:`MAX_GAIN`], folding the position limits into
            the velocity bounds; ``None`` (the paper) uses the velocity limits alone.
        velocity_bounds: whether the bounds ``eta-, eta+`` apply; ``False`` makes them infinite.
        escape_speed: speed ``v_esc`` [m/s], in [0, :data:`MAX_ESCAPE_SPEED`], assigned to critical
            points by ``escape`` (eq. 4).
        obstacle_velocity: whether obstacle velocities enter the rows (moving obstacles).
    """

    danger_distance: float = DANGER_DISTANCE
    feedback_gain: float = 0.0
    joint_limit_gain: float | None = None
    velocity_bounds: bool = True
    escape_speed: float = 0.05
    obstacle_velocity: bool = True

    def __post_init__(self) -> None:
        check_positive("danger_distance", self.danger_distance)
        check_in_range("danger_distance", self.danger_distance, 0.0, MAX_DANGER_DISTANCE, "m")
        check_in_range("feedback_gain", self.feedback_gain, 0.0, MAX_GAIN, "1/s")
        check_in_range("escape_speed", self.escape_speed, 0.0, MAX_ESCAPE_SPEED, "m/s")
        if self.joint_limit_gain is not None:
            check_positive("joint_limit_gain", self.joint_limit_gain)
            check_in_range("joint_limit_gain", self.joint_limit_gain, 0.0, MAX_GAIN, "1/s")
        for name in ("velocity_bounds", "obstacle_velocity"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigurationError(f"{name} must be a bool, got {getattr(self, name)!r}")


@dataclass(frozen=True, eq=False)
class CriticalPoints:
    """Critical points of every link-obstacle pair, batch shape ``B``, ``L`` links, ``K`` obstacle slots.

    Attributes:
        points: critical points ``C`` on the link segments [m], ``B + (L, K, 3)``.
        segment_parameter: position of ``C`` along its segment in [0, 1], ``B + (L, K)``.
        direction: unit vector ``n`` from obstacle centre to ``C``, ``B + (L, K, 3)``.
        distance: centre distance ``||O C||`` [m], ``B + (L, K)``.
        clearance: surface distance (centre distance less both radii) [m], ``B + (L, K)``.
        jacobians: ``J_C`` of the material points at ``C`` [m/rad], ``B + (L, K, 3, n)``.
        obstacle_positions: obstacle centres ``O`` [m], ``B + (K, 3)``.
        obstacle_velocities: ``v_O`` [m/s] (zero unless ``obstacle_velocity``), ``B + (K, 3)``.
        in_danger_zone: present pairs with clearance below ``d_T`` that a joint can move, ``B + (L, K)``.
        degenerate: present pairs in the zone whose obstacle centre lies on the link (distance
            below :data:`MIN_DISTANCE`), ``B + (L, K)``.
        immovable: present pairs in the zone whose critical point no joint moves, ``B + (L, K)``.
    """

    points: np.ndarray
    segment_parameter: np.ndarray
    direction: np.ndarray
    distance: np.ndarray
    clearance: np.ndarray
    jacobians: np.ndarray
    obstacle_positions: np.ndarray
    obstacle_velocities: np.ndarray
    in_danger_zone: np.ndarray
    degenerate: np.ndarray
    immovable: np.ndarray

    @property
    def n_pairs(self) -> int:
        """Number of link-obstacle pairs ``L K``."""
        return self.distance.shape[-1] * self.distance.shape[-2]


@dataclass(frozen=True, eq=False)
class QPResiduals:
    """How far joint velocities are from satisfying a :class:`VelocityQP`, batch shape ``B``.

    Attributes:
        equality: largest ``|A x - b|`` over active equality rows [m/s], ``B``.
        inequality: largest ``max(G x - h, 0)`` over active inequality rows (units of the rows), ``B``.
        bounds: largest violation of ``lower <= x <= upper`` [rad/s], ``B``.
    """

    equality: np.ndarray
    inequality: np.ndarray
    bounds: np.ndarray

    def feasible(self, tolerance: float) -> np.ndarray:
        """Whether all three residuals are at most ``tolerance``, shape ``B``."""
        return (self.equality <= tolerance) & (self.inequality <= tolerance) & (self.bounds <= tolerance)


@dataclass(frozen=True, eq=False)
class VelocityQP:
    """``minimise 1/2 ||x||^2  s.t.  A x = b,  G x <= h  (active rows),  lower <= x <= upper``.

    ``x`` is the joint velocity [rad/s]. The first ``n_tracking`` equality rows are the tracking
    rows ``J_E x = r_dot``; the others belong to critical points. Inactive rows are zero.

    Attributes:
        scheme: which formulation built the problem.
        equality_matrix: ``A``, ``B + (E, n)``.
        equality_target: ``b``, ``B + (E,)``.
        equality_active: ``B + (E,)`` bool (tracking rows always active).
        equality_pair: flat link-obstacle pair ``l K + k`` of each equality row (-1 for tracking), ``(E,)``.
        inequality_matrix: ``G``, ``B + (I, n)``.
        inequality_bound: ``h``, ``B + (I,)``.
        inequality_active: ``B + (I,)`` bool.
        inequality_pair: flat pair index of each inequality row, ``(I,)``.
        lower: ``eta-`` [rad/s], ``B + (n,)`` (``-inf`` without bounds).
        upper: ``eta+`` [rad/s], ``B + (n,)`` (``+inf`` without bounds).
        kinematics: forward kinematics of the state.
        critical: the critical points the rows were built from.
        end_effector: flange position ``r_E`` [m], ``B + (3,)``.
        options: the options used.
    """

    scheme: Scheme
    equality_matrix: np.ndarray
    equality_target: np.ndarray
    equality_active: np.ndarray
    equality_pair: np.ndarray
    inequality_matrix: np.ndarray
    inequality_bound: np.ndarray
    inequality_active: np.ndarray
    inequality_pair: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    kinematics: FrameKinematics
    critical: CriticalPoints
    end_effector: np.ndarray
    options: FormulationOptions
    n_tracking: int = 3

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch shape ``B``."""
        return self.lower.shape[:-1]

    @property
    def n_variables(self) -> int:
        """Number of joint velocities ``n``."""
        return self.lower.shape[-1]

    @property
    def tracking_matrix(self) -> np.ndarray:
        """``J_E`` [m/rad], ``B + (m, n)``."""
        return self.equality_matrix[..., : self.n_tracking, :]

    @property
    def tracking_target(self) -> np.ndarray:
        """``r_dot`` [m/s], ``B + (m,)``."""
        return self.equality_target[..., : self.n_tracking]

    def flat_rows(self) -> tuple[np.ndarray, ...]:
        """The rows as the compiled kernels take them, the batch flattened to ``N``.

        Returns:
            ``(equality_matrix (N, E, n), equality_target (N, E), equality_active (N, E),
            inequality_matrix (N, I, n), inequality_bound (N, I), inequality_active (N, I))``,
            float64 and bool, C-contiguous.
        """
        f64, flag = compiled_step.as_float, compiled_step.as_bool
        n, n_eq, n_in = self.n_variables, self.equality_matrix.shape[-2], self.inequality_matrix.shape[-2]
        return (
            f64(self.equality_matrix, (-1, n_eq, n)),
            f64(self.equality_target, (-1, n_eq)),
            flag(self.equality_active, (-1, n_eq)),
            f64(self.inequality_matrix, (-1, n_in, n)),
            f64(self.inequality_bound, (-1, n_in)),
            flag(self.inequality_active, (-1, n_in)),
        )

    def residuals(self, x: np.ndarray) -> QPResiduals:
        """Constraint residuals of joint velocities ``x`` [rad/s], ``B + (n,)``."""
        x = np.asarray(x, dtype=float)
        if x.shape != self.lower.shape:
            raise ShapeError(f"x must have shape {self.lower.shape}, got {x.shape}")
        f64, n = compiled_step.as_float, self.n_variables
        equality, inequality, bounds = compiled_qp.qp_residuals(
            *self.flat_rows(), f64(self.lower, (-1, n)), f64(self.upper, (-1, n)), f64(x, (-1, n))
        )
        batch = self.batch_shape
        return QPResiduals(equality.reshape(batch), inequality.reshape(batch), bounds.reshape(batch))

    def __getitem__(self, index) -> VelocityQP:
        """The problem (or sub-batch) at ``index`` of the batch."""
        kin = self.kinematics
        crit = self.critical
        return VelocityQP(
            scheme=self.scheme,
            equality_matrix=self.equality_matrix[index],
            equality_target=self.equality_target[index],
            equality_active=self.equality_active[index],
            equality_pair=self.equality_pair,
            inequality_matrix=self.inequality_matrix[index],
            inequality_bound=self.inequality_bound[index],
            inequality_active=self.inequality_active[index],
            inequality_pair=self.inequality_pair,
            lower=self.lower[index],
            upper=self.upper[index],
            kinematics=FrameKinematics(kin.q[index], kin.origins[index], kin.axes[index], kin.rotations[index]),
            critical=CriticalPoints(
                **{name: getattr(crit, name)[index] for name in CriticalPoints.__dataclass_fields__}
            ),
            end_effector=self.end_effector[index],
            options=self.options,
            n_tracking=self.n_tracking,
        )


@dataclass(frozen=True)
class Formulation:
    """Builds the :class:`VelocityQP` of one scheme from a :class:`~pa10_gym.observation.KinematicState`.

    Args:
        scheme: one of :data:`SCHEMES`.
        options: shared options.
        model: robot model.
    """

    scheme: Scheme = "halfspace"
    options: FormulationOptions = FormulationOptions()
    model: RobotModel = PA10_7C

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ConfigurationError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if not isinstance(self.options, FormulationOptions):
            raise ConfigurationError(f"options must be FormulationOptions, got {type(self.options).__name__}")

    @property
    def bounds_mode(self) -> int:
        """The velocity-bound mode of the kernels (:data:`baselines.compiled_qp.BOUNDS_NONE`, ``_VELOCITY``
        or ``_FOLDED``) the options select."""
        opts = self.options
        if not opts.velocity_bounds:
            return compiled_qp.BOUNDS_NONE
        return compiled_qp.BOUNDS_VELOCITY if opts.joint_limit_gain is None else compiled_qp.BOUNDS_FOLDED

    def __call__(self, state: KinematicState) -> VelocityQP:
        """The problem of ``state`` (batch shape ``B``), built by :func:`baselines.compiled_qp.velocity_qp_data`."""
        model, opts = self.model, self.options
        n = model.n_joints
        q = np.asarray(state.q, dtype=float)
        if q.shape[-1:] != (n,):
            raise ShapeError(f"state.q must have shape (..., {n}), got {q.shape}")
        batch = q.shape[:-1]
        n_obs = np.shape(state.obstacle_positions)[-2]
        out = compiled_qp.velocity_qp_data(*self.kernel_arguments(state))
        (origins, axes, rotations, _jac_e, points, s, distance, clearance, direction, jac_c,
         in_zone, degenerate, immovable, v_obs, eq_matrix, eq_target, eq_active, in_matrix,
         in_bound, in_active, lower, upper) = out  # fmt: skip
        pairs, frames = batch + (model.n_links, n_obs), batch + (n + 1,)
        kin = FrameKinematics(
            q, origins.reshape(frames + (3,)), axes.reshape(frames + (3,)), rotations.reshape(frames + (3, 3))
        )
        crit = CriticalPoints(
            points=points.reshape(pairs + (3,)),
            segment_parameter=s.reshape(pairs),
            direction=direction.reshape(pairs + (3,)),
            distance=distance.reshape(pairs),
            clearance=clearance.reshape(pairs),
            jacobians=jac_c.reshape(pairs + (3, n)),
            obstacle_positions=np.asarray(state.obstacle_positions, dtype=float),
            obstacle_velocities=v_obs.reshape(batch + (n_obs, 3)),
            in_danger_zone=in_zone.reshape(pairs),
            degenerate=degenerate.reshape(pairs),
            immovable=immovable.reshape(pairs),
        )
        eq_pair, in_pair = _row_pairs(self.scheme, model.n_links * n_obs)
        n_eq, n_in = eq_matrix.shape[1], in_matrix.shape[1]
        return VelocityQP(
            scheme=self.scheme,
            equality_matrix=eq_matrix.reshape(batch + (n_eq, n)),
            equality_target=eq_target.reshape(batch + (n_eq,)),
            equality_active=eq_active.reshape(batch + (n_eq,)),
            equality_pair=eq_pair,
            inequality_matrix=in_matrix.reshape(batch + (n_in, n)),
            inequality_bound=in_bound.reshape(batch + (n_in,)),
            inequality_active=in_active.reshape(batch + (n_in,)),
            inequality_pair=in_pair,
            lower=lower.reshape(batch + (n,)),
            upper=upper.reshape(batch + (n,)),
            kinematics=kin,
            critical=crit,
            end_effector=kin.origins[..., -1, :],
            options=opts,
        )

    def kernel_arguments(self, state: KinematicState) -> tuple:
        """The arguments of :func:`baselines.compiled_qp.velocity_qp_data` for ``state``, batch flattened."""
        model, opts = self.model, self.options
        n = model.n_joints
        q = np.asarray(state.q, dtype=float)
        batch = q.shape[:-1]
        n_obs = np.shape(state.obstacle_positions)[-2]
        f64, data = compiled_step.as_float, model.kernel_data
        return (
            SCHEME_CODES[self.scheme],
            f64(q, (-1, n)),
            f64(_batched(state.target_position, batch + (3,)), (-1, 3)),
            f64(_batched(state.target_velocity, batch + (3,)), (-1, 3)),
            f64(_batched(state.obstacle_positions, batch + (n_obs, 3)), (-1, n_obs, 3)),
            f64(_batched(state.obstacle_velocities, batch + (n_obs, 3)), (-1, n_obs, 3)),
            f64(_batched(state.obstacle_radii, batch + (n_obs,)), (-1, n_obs)),
            compiled_step.as_bool(_batched(state.obstacle_mask, batch + (n_obs,)), (-1, n_obs)),
            data["cos_alpha"],
            data["sin_alpha"],
            data["dh_d"],
            data["link_start"],
            data["link_end"],
            data["link_frames"],
            data["link_radii"],
            data["velocity_limits"],
            data["position_limits"],
            float(opts.danger_distance),
            float(opts.feedback_gain),
            float(opts.escape_speed),
            bool(opts.obstacle_velocity),
            self.bounds_mode,
            float(opts.joint_limit_gain or 0.0),
            MIN_DISTANCE,
            MIN_ESCAPE_GAIN,
        )

    def velocity_bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(eta-, eta+)`` [rad/s] at joint positions ``q`` [rad], each ``q.shape``.

        Where a joint lies beyond its position limit the folded bound is clipped so that
        ``eta- <= eta+`` still holds (the bound then only lets the joint move back).
        """
        model, opts = self.model, self.options
        q = np.asarray(q, dtype=float)
        data = model.kernel_data
        lower, upper = compiled_qp.velocity_bounds(
            compiled_step.as_float(q, (-1, model.n_joints)),
            data["velocity_limits"],
            data["position_limits"],
            self.bounds_mode,
            float(opts.joint_limit_gain or 0.0),
        )
        return lower.reshape(q.shape), upper.reshape(q.shape)


#: Scheme code of the kernel.
SCHEME_CODES = compiled_qp.SCHEME_CODES


def _batched(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to ``shape`` (no copy where it has that shape already)."""
    a = np.asarray(a)
    return a if a.shape == shape else np.broadcast_to(a, shape)


def _row_pairs(scheme: Scheme, n_pairs: int) -> tuple[np.ndarray, np.ndarray]:
    """The flat pair index of each equality row (-1 for tracking) and each inequality row of a scheme."""
    tracking, pairs = np.full(3, -1), np.arange(n_pairs)
    if scheme == "escape":
        return np.concatenate([tracking, np.repeat(pairs, 3)]), np.arange(0)
    if scheme == "halfspace":
        return tracking, pairs
    if scheme == "octant":
        return tracking, np.repeat(pairs, 3)
    return tracking, np.arange(0)


@dataclass(frozen=True, eq=False)
class ProblemDerivatives:
    """Derivatives of a :class:`VelocityQP`'s data with respect to the joint positions ``q``.

    The last axis is always ``d/dq_k``, ``k = 1..n``. Row activity and the sign pattern of the
    octant rows are held fixed (they are piecewise constant).

    Attributes:
        equality_matrix: ``dA/dq``, ``B + (E, n, n)``.
        equality_target: ``db/dq``, ``B + (E, n)``.
        inequality_matrix: ``dG/dq``, ``B + (I, n, n)``.
        inequality_bound: ``dh/dq``, ``B + (I, n)``.
        clearance: ``d(clearance)/dq`` of every pair [m/rad], ``B + (L K, n)``.
        lower: ``d(eta-_j)/dq_j`` (the bounds' Jacobians are diagonal), ``B + (n,)``.
        upper: ``d(eta+_j)/dq_j``, ``B + (n,)``.
    """

    equality_matrix: np.ndarray
    equality_target: np.ndarray
    inequality_matrix: np.ndarray
    inequality_bound: np.ndarray
    clearance: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def problem_derivatives(problem: VelocityQP, formulation: Formulation) -> ProblemDerivatives:
    """Derivatives of the rows, targets, bounds and clearances of ``problem`` by the joint positions.

    Supports the ``tracking``, ``halfspace`` and ``octant`` schemes (the ones the annealing
    network's ODE runs on). Obstacle positions and velocities, and the desired motion, depend on
    time only.

    Raises:
        ConfigurationError: for the ``escape`` scheme.
    """
    if problem.scheme == "escape":
        raise ConfigurationError("problem_derivatives supports the schemes tracking, halfspace, octant, got 'escape'")
    model, opts = formulation.model, formulation.options
    n = model.n_joints
    kin, crit = problem.kinematics, problem.critical
    batch = problem.batch_shape
    n_links, n_obs = crit.distance.shape[-2:]
    n_pairs = n_links * n_obs
    # End effector: d J_E / dq and d r_dot / dq = -K J_E.
    d_eq_matrix = model.point_hessian(kin, kin.origins[..., -1:, :], n)[..., 0, :, :, :]
    d_eq_target = -opts.feedback_gain * problem.tracking_matrix
    # Critical points: C = b + s (e - b) with b, e material points of the link's frame.
    frames = np.repeat(model.link_frames, n_obs)
    pts = crit.points.reshape(batch + (n_pairs, 3))
    starts, ends = model.link_segments(kin)
    seg_start = np.repeat(starts, n_obs, axis=-2)
    seg = np.repeat(ends - starts, n_obs, axis=-2)  # a = e - b, B + (P, 3)
    cols_c = np.swapaxes(crit.jacobians.reshape(batch + (n_pairs, 3, n)), -1, -2)  # B + (P, n, 3)
    hess_c = model.point_hessian(kin, pts, frames)
    cols_b = np.swapaxes(model.point_jacobian(kin, seg_start, frames), -1, -2)
    moves = np.arange(n) < frames[:, None]  # (P, n)
    axis_rate = cross(kin.axes[..., None, :n, :], seg[..., None, :]) * moves[..., None]  # da/dq_k, B + (P, n, 3)
    s = crit.segment_parameter.reshape(batch + (n_pairs,))
    centres = np.broadcast_to(crit.obstacle_positions[..., None, :, :], crit.points.shape).reshape(batch + (n_pairs, 3))
    length_sq = np.maximum(np.einsum("...i,...i->...", seg, seg), 1e-300)
    interior = (s > 0.0) & (s < 1.0)
    ds = (
        -np.einsum("...ki,...i->...k", cols_b, seg) + np.einsum("...i,...ki->...k", centres - seg_start, axis_rate)
    ) / length_sq[..., None]
    ds = ds * interior[..., None]  # B + (P, n)
    d_point = np.swapaxes(cols_c, -1, -2) + seg[..., :, None] * ds[..., None, :]  # dC/dq, B + (P, 3, n)
    d_jac = hess_c + np.moveaxis(axis_rate, -1, -2)[..., :, :, None] * ds[..., None, None, :]  # B + (P, 3, n, n)
    direction = crit.direction.reshape(batch + (n_pairs, 3))
    jc = crit.jacobians.reshape(batch + (n_pairs, 3, n))
    d_clearance = np.einsum("...pi,...pij->...pj", direction, jc)
    zone = crit.in_danger_zone.reshape(batch + (n_pairs,))
    v_obs = np.broadcast_to(crit.obstacle_velocities[..., None, :, :], crit.points.shape).reshape(batch + (n_pairs, 3))
    if problem.scheme == "halfspace":
        offset = -np.maximum(crit.distance, MIN_DISTANCE).reshape(batch + (n_pairs,))[..., None] * direction
        d_in_matrix = -np.einsum("...ik,...ij->...jk", d_point, jc) + np.einsum("...i,...ijk->...jk", offset, d_jac)
        d_in_matrix = d_in_matrix * zone[..., None, None]
        d_in_bound = -np.einsum("...ik,...i->...k", d_point, v_obs) * zone[..., None]
    elif problem.scheme == "octant":
        sign = -np.sign(direction) * zone[..., None]
        d_in_matrix = (sign[..., None, None] * d_jac).reshape(batch + (3 * n_pairs, n, n))
        d_in_bound = np.zeros(batch + (3 * n_pairs, n))
    else:
        d_in_matrix, d_in_bound = np.zeros(batch + (0, n, n)), np.zeros(batch + (0, n))
    d_lower, d_upper = np.zeros(batch + (n,)), np.zeros(batch + (n,))
    if opts.velocity_bounds and opts.joint_limit_gain is not None:
        k, plim, vlim = opts.joint_limit_gain, model.position_limits, model.velocity_limits
        q = kin.q
        d_upper = np.where(np.abs(k * (plim - q)) < vlim, -k, 0.0) + d_upper
        d_lower = np.where(np.abs(k * (-plim - q)) < vlim, -k, 0.0) + d_lower
    return ProblemDerivatives(
        equality_matrix=d_eq_matrix,
        equality_target=d_eq_target,
        inequality_matrix=d_in_matrix,
        inequality_bound=d_in_bound,
        clearance=d_clearance,
        lower=d_lower,
        upper=d_upper,
    )


def policy_parameters(
    formulation: Formulation,
    layout: ObservationLayout,
    velocity_limits: np.ndarray,
    action_map: ActionMap | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The layout ``pl`` (int64) and parameters ``pc`` (float64) of the compiled policies of
    :mod:`baselines.compiled_qp` (:func:`~baselines.compiled_qp.annealing_policy`,
    :func:`~baselines.compiled_qp.qp_policy_data`) for ``formulation`` (scheme ``halfspace``), the
    env's observation ``layout``, the policy's ``velocity_limits`` [rad/s] and the env's
    ``action_map`` (``None``: the joint velocity over ``velocity_limits``). The network's scalars
    are zero here; :class:`baselines.annealing.AnnealingPolicy` sets them."""
    cq = compiled_qp
    model, opts = formulation.model, formulation.options
    n, n_links = model.n_joints, model.n_links
    scalars = np.zeros(cq.N_POLICY_SCALARS)
    scalars[cq.PC_DANGER] = opts.danger_distance
    scalars[cq.PC_GAIN] = opts.feedback_gain
    scalars[cq.PC_OBSTACLE_VELOCITY] = float(opts.obstacle_velocity)
    scalars[cq.PC_BOUNDS] = formulation.bounds_mode
    scalars[cq.PC_LIMIT_GAIN] = float(opts.joint_limit_gain or 0.0)
    scalars[cq.PC_MIN_DISTANCE], scalars[cq.PC_MIN_ESCAPE] = MIN_DISTANCE, MIN_ESCAPE_GAIN
    map_model, slopes, map_limits = model, np.ones(n), model.velocity_limits
    if action_map is None:
        scalars[cq.PC_MAP] = cq.MAP_NONE
    elif isinstance(action_map, JointVelocityActions):
        scalars[cq.PC_MAP] = cq.MAP_JOINT
        slopes, map_limits = action_map.slope, action_map.velocity_limits
    elif isinstance(action_map, EndEffectorVelocityActions):
        scalars[cq.PC_MAP] = cq.MAP_END_EFFECTOR
        scalars[cq.PC_EE_SLOPE] = action_map.fine_speed / action_map.max_speed
        scalars[cq.PC_EE_SPEED] = action_map.max_speed
        map_model = action_map.model
        slopes, map_limits = action_map.joint.slope, action_map.joint.velocity_limits
    else:
        raise ConfigurationError(
            f"action_map must be None, a JointVelocityActions or an EndEffectorVelocityActions, got "
            f"{type(action_map).__name__}"
        )
    blocks = [scalars, _model_block(model), _model_block(map_model), slopes, map_limits, velocity_limits]
    offsets = np.cumsum([0] + [len(block) for block in blocks])
    lay = np.zeros(cq.PL_LINK_START + 3 * n_links, dtype=np.int64)
    lay[cq.PL_N], lay[cq.PL_LINKS], lay[cq.PL_OBS] = n, n_links, layout.max_obstacles
    lay[cq.PL_ACTION] = n if action_map is None else action_map.size
    lay[cq.PL_MODEL], lay[cq.PL_MAP_MODEL], lay[cq.PL_SLOPES], lay[cq.PL_MAP_LIMITS], lay[cq.PL_LIMITS] = offsets[1:6]
    lay[cq.PL_LINK_START :] = np.concatenate([model.link_start, model.link_end, model.link_frames])
    return lay, compiled_step.as_float(np.concatenate(blocks))


def compiled_policy_supported(
    formulation: Formulation, layout: ObservationLayout, action_map: ActionMap | None
) -> bool:
    """Whether the compiled policies can run ``formulation`` for the env: scheme ``halfspace``, a
    model with the layout's joints and links, and no action map, a joint or an end-effector map of
    as many joints."""
    model = formulation.model
    if formulation.scheme != "halfspace" or (model.n_joints, model.n_links) != (layout.n_joints, layout.n_links):
        return False
    if isinstance(action_map, EndEffectorVelocityActions):
        return action_map.model.n_joints == model.n_joints
    if isinstance(action_map, JointVelocityActions):
        return action_map.size == model.n_joints
    return action_map is None


def _model_block(model: RobotModel) -> np.ndarray:
    """A model's kinematic data in the block layout of :mod:`pa10_gym.compiled_step` (``dh_d``,
    ``cos_alpha``, ``sin_alpha``, ``joint_offsets``, velocity and position limits, link radii)."""
    data = model.kernel_data
    names = ("dh_d", "cos_alpha", "sin_alpha", "joint_offsets", "velocity_limits", "position_limits", "link_radii")
    return np.concatenate([data[name] for name in names])
