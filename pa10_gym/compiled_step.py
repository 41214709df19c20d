"""Compiled kernels of the per-step work: kinematics, proximity, Jacobians, joint integration,
reward, observation, and the whole simulation step fused in one call.

Every kernel works on a flat batch: a leading axis ``N`` of states, float64 C-contiguous arrays
and int64 indices, so that each compiles once (``cache=True`` keeps the machine code on disk).
The batched public functions of :mod:`pa10_gym.robot`, :mod:`pa10_gym.geometry` and
:mod:`pa10_gym.simulation` reshape their inputs to this form and call these kernels; the single
env, the vector env and the controllers share them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "DEGENERATE_DISTANCE",
    "N_REWARD_TERMS",
    "REWARD_PARAMETERS",
    "as_batch",
    "as_bool",
    "as_float",
    "as_index",
    "encode_observations",
    "forward_kinematics",
    "integrate_joints",
    "observe_states",
    "point_hessians",
    "point_jacobians",
    "reward_barrier",
    "reward_terms",
    "segment_proximity",
    "simulation_step",
]

#: Below this centre distance [m] the direction O->C is taken perpendicular to the link.
DEGENERATE_DISTANCE = 1e-12


def as_float(a, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``a`` as a writable C-contiguous float64 array, copied only where needed: the kernels then see
    one array type and compile once. ``shape = (-1, *tail)`` flattens the axes before ``tail``."""
    return _as_array(a, np.float64, shape)


def as_batch(a, batch: tuple[int, ...], tail: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    """``a`` (shape ``batch + tail``, or broadcastable to it) as a flat ``(N,) + tail`` kernel input."""
    a = np.asarray(a, dtype=dtype)
    full = batch + tail
    if a.shape != full:
        a = np.broadcast_to(a, full)
    return _as_array(a, dtype, (-1, *tail))


def as_index(a, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``a`` as a writable C-contiguous int64 array, like :func:`as_float`."""
    return _as_array(a, np.int64, shape)


def as_bool(a, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``a`` as a writable C-contiguous bool array, like :func:`as_float`."""
    return _as_array(a, np.bool_, shape)


def _as_array(a, dtype, shape: tuple[int, ...] | None) -> np.ndarray:
    if type(a) is not np.ndarray or a.dtype != dtype:
        a = np.asarray(a, dtype=dtype)
    if shape is not None:
        if shape[0] == -1:  # flatten the leading axes, also where the array is empty
            count = 1
            for size in a.shape[: a.ndim - len(shape) + 1]:
                count *= size
            shape = (count, *shape[1:])
        if a.shape != shape:
            a = a.reshape(shape)
    flags = a.flags
    if not (flags.c_contiguous and flags.writeable):
        a = np.array(a, dtype=dtype, order="C")
    return a


@njit(cache=True)
def fk_into(q, cos_alpha, sin_alpha, dh_d, origins, axes, rotations):
    """Forward kinematics of one configuration ``q`` ``(n,)`` into ``origins``, ``axes`` ``(n + 1, 3)``
    and ``rotations`` ``(n + 1, 3, 3)`` (DH ``Rz(theta) Tz(d) Rx(alpha)``, all ``a_i = 0``)."""
    n = q.shape[0]
    for r in range(3):
        for c in range(3):
            rotations[0, r, c] = 1.0 if r == c else 0.0
        origins[0, r] = 0.0
    for i in range(n):
        c, s = np.cos(q[i]), np.sin(q[i])
        ca, sa = cos_alpha[i], sin_alpha[i]
        # local = [[c, -s ca, s sa], [s, c ca, -c sa], [0, sa, ca]]
        for r in range(3):
            r0, r1, r2 = rotations[i, r, 0], rotations[i, r, 1], rotations[i, r, 2]
            rotations[i + 1, r, 0] = r0 * c + r1 * s
            rotations[i + 1, r, 1] = r0 * (-s * ca) + r1 * (c * ca) + r2 * sa
            rotations[i + 1, r, 2] = r0 * (s * sa) + r1 * (-c * sa) + r2 * ca
    for i in range(n + 1):
        for r in range(3):
            axes[i, r] = rotations[i, r, 2]
    for i in range(n):
        for r in range(3):
            origins[i + 1, r] = origins[i, r] + dh_d[i] * axes[i, r]


@njit(cache=True)
def forward_kinematics(q, cos_alpha, sin_alpha, dh_d):
    """Frame origins ``(N, n + 1, 3)``, z-axes ``(N, n + 1, 3)`` and rotations ``(N, n + 1, 3, 3)``
    of joint positions ``q`` ``(N, n)`` [rad]."""
    count, n = q.shape
    origins = np.empty((count, n + 1, 3))
    axes = np.empty((count, n + 1, 3))
    rotations = np.empty((count, n + 1, 3, 3))
    for b in range(count):
        fk_into(q[b], cos_alpha, sin_alpha, dh_d, origins[b], axes[b], rotations[b])
    return origins, axes, rotations


@njit(cache=True)
def point_jacobian_into(origins, axes, point, frame, out):
    """Jacobian ``(3, n)`` of a point ``(3,)`` on ``frame`` into ``out``: column ``j < frame`` is
    ``z_j x (p - p_j)``, the others zero."""
    n = out.shape[1]
    for j in range(n):
        if j < frame:
            lx = point[0] - origins[j, 0]
            ly = point[1] - origins[j, 1]
            lz = point[2] - origins[j, 2]
            ax, ay, az = axes[j, 0], axes[j, 1], axes[j, 2]
            out[0, j] = ay * lz - az * ly
            out[1, j] = az * lx - ax * lz
            out[2, j] = ax * ly - ay * lx
        else:
            out[0, j] = 0.0
            out[1, j] = 0.0
            out[2, j] = 0.0


@njit(cache=True)
def point_jacobians(origins, axes, points, frames):
    """Jacobians ``(N, P, 3, n)`` of points ``(N, P, 3)`` attached to ``frames`` ``(N, P)``, from
    frame origins and axes ``(N, n + 1, 3)``."""
    count, n_points = points.shape[0], points.shape[1]
    n = origins.shape[1] - 1
    out = np.empty((count, n_points, 3, n))
    for b in range(count):
        for p in range(n_points):
            point_jacobian_into(origins[b], axes[b], points[b, p], frames[b, p], out[b, p])
    return out


@njit(cache=True)
def point_hessians(origins, axes, points, frames):
    """Derivatives ``(N, P, 3, n, n)`` of the point Jacobians of :func:`point_jacobians`:
    ``d J_j / d q_k = z_min(j,k) x J_max(j,k)`` (zero where ``max(j, k) >= frame``)."""
    count, n_points = points.shape[0], points.shape[1]
    n = origins.shape[1] - 1
    out = np.empty((count, n_points, 3, n, n))
    jac = np.empty((3, n))
    for b in range(count):
        for p in range(n_points):
            point_jacobian_into(origins[b], axes[b], points[b, p], frames[b, p], jac)
            for j in range(n):
                for k in range(n):
                    lo, hi = min(j, k), max(j, k)
                    ax, ay, az = axes[b, lo, 0], axes[b, lo, 1], axes[b, lo, 2]
                    cx, cy, cz = jac[0, hi], jac[1, hi], jac[2, hi]
                    out[b, p, 0, j, k] = ay * cz - az * cy
                    out[b, p, 1, j, k] = az * cx - ax * cz
                    out[b, p, 2, j, k] = ax * cy - ay * cx
    return out


@njit(cache=True)
def pair_proximity_into(start, end, link_radius, center, radius, closest, out):
    """Closest point of segment ``start``-``end`` to ``center`` into ``closest`` ``(3,)``; writes
    ``(s, distance, clearance, nx, ny, nz)`` into ``out`` ``(6,)``, ``n`` the unit vector O->C."""
    ax, ay, az = end[0] - start[0], end[1] - start[1], end[2] - start[2]
    length_sq = ax * ax + ay * ay + az * az
    rx, ry, rz = center[0] - start[0], center[1] - start[1], center[2] - start[2]
    proj = rx * ax + ry * ay + rz * az
    s = proj / (length_sq if length_sq > 0.0 else 1.0)
    s = min(max(s, 0.0), 1.0)
    closest[0] = start[0] + s * ax
    closest[1] = start[1] + s * ay
    closest[2] = start[2] + s * az
    ox, oy, oz = closest[0] - center[0], closest[1] - center[1], closest[2] - center[2]
    distance = np.sqrt(ox * ox + oy * oy + oz * oz)
    if distance <= DEGENERATE_DISTANCE:
        # A unit vector perpendicular to the link: axis x e_y where |a_x| > |a_y|, else axis x e_x.
        if abs(ax) > abs(ay):
            px, py, pz = -az, 0.0, ax
        else:
            px, py, pz = 0.0, az, -ay
        norm = np.sqrt(px * px + py * py + pz * pz)
        if norm > 0.0:
            nx, ny, nz = px / norm, py / norm, pz / norm
        else:
            nx, ny, nz = 0.0, 0.0, 1.0
    else:
        nx, ny, nz = ox / distance, oy / distance, oz / distance
    out[0] = s
    out[1] = distance
    out[2] = distance - link_radius - radius
    out[3] = nx
    out[4] = ny
    out[5] = nz


@njit(cache=True)
def segment_proximity(starts, ends, link_radii, centers, radii):
    """Critical points of links ``(N, L, 3)``-``(N, L, 3)`` (radii ``(N, L)``) against spheres
    ``(N, K, 3)`` (radii ``(N, K)``).

    Returns:
        ``(closest (N, L, K, 3), s (N, L, K), distance, clearance, direction (N, L, K, 3))``.
    """
    count, n_links, n_obs = starts.shape[0], starts.shape[1], centers.shape[1]
    closest = np.empty((count, n_links, n_obs, 3))
    s = np.empty((count, n_links, n_obs))
    distance = np.empty((count, n_links, n_obs))
    clearance = np.empty((count, n_links, n_obs))
    direction = np.empty((count, n_links, n_obs, 3))
    buf = np.empty(6)
    for b in range(count):
        for link in range(n_links):
            for k in range(n_obs):
                pair_proximity_into(
                    starts[b, link],
                    ends[b, link],
                    link_radii[b, link],
                    centers[b, k],
                    radii[b, k],
                    closest[b, link, k],
                    buf,
                )
                s[b, link, k] = buf[0]
                distance[b, link, k] = buf[1]
                clearance[b, link, k] = buf[2]
                direction[b, link, k, 0] = buf[3]
                direction[b, link, k, 1] = buf[4]
                direction[b, link, k, 2] = buf[5]
    return closest, s, distance, clearance, direction


@njit(cache=True)
def integrate_joints(q, action, velocity_limits, position_limits, dt):
    """Zero-order hold over ``dt`` [s] of normalised actions ``(N, n)`` from ``q`` ``(N, n)`` [rad].

    The action is clipped to [-1, 1] and scaled by ``velocity_limits``; the joints then stop at
    ``+-position_limits``.

    Returns:
        ``(q_next, joint_velocity, clipped_action, n_clipped (N,) int64, limit_hit (N,) bool)``.
    """
    count, n = q.shape
    q_next = np.empty((count, n))
    velocity = np.empty((count, n))
    clipped = np.empty((count, n))
    n_clipped = np.zeros(count, dtype=np.int64)
    hit = np.zeros(count, dtype=np.bool_)
    for b in range(count):
        for j in range(n):
            a = action[b, j]
            c = min(max(a, -1.0), 1.0)
            if c != a:
                n_clipped[b] += 1
            clipped[b, j] = c
            commanded = c * velocity_limits[j]
            free = q[b, j] + dt * commanded
            limit = position_limits[j]
            nxt = min(max(free, -limit), limit)
            q_next[b, j] = nxt
            if nxt != free:
                hit[b] = True
                velocity[b, j] = (nxt - q[b, j]) / dt
            else:
                velocity[b, j] = commanded
    return q_next, velocity, clipped, n_clipped, hit


# ----------------------------------------------------------------------------------------------
# Reward, observation and the fused simulation step
# ----------------------------------------------------------------------------------------------
#: Order of :func:`reward_terms`' parameter vector (see :class:`pa10_gym.reward.Reward` and
#: :class:`pa10_gym.reward.RewardV2`). ``kind`` is 1 (v1) or 2 (v2); the coarse entries are v2's.
REWARD_PARAMETERS = (
    "danger_distance",
    "tracking_weight",
    "tracking_scale",
    "clearance_weight",
    "action_weight",
    "smoothness_weight",
    "joint_limit_weight",
    "collision_penalty",
    "min_step_reward",
    "kind",
    "coarse_weight",
    "coarse_scale",
    "worst_error",
)
#: Number of reward terms written by :func:`reward_terms_into`.
N_REWARD_TERMS = 6
#: Length of the reward's parameter vector.
N_REWARD_PARAMETERS = len(REWARD_PARAMETERS)


@njit(cache=True)
def barrier_value(clearance, danger_distance):
    """``min(1, max(0, 1 - d / d_T))^2`` of one clearance ``d`` [m]."""
    depth = min(max(1.0 - clearance / danger_distance, 0.0), 1.0)
    return depth * depth


@njit(cache=True)
def reward_barrier(clearance, danger_distance):
    """:func:`barrier_value` of a flat array of clearances."""
    out = np.empty(clearance.shape[0])
    for i in range(clearance.shape[0]):
        out[i] = barrier_value(clearance[i], danger_distance)
    return out


@njit(cache=True)
def coarse_tracking_value(error, scale, worst):
    """``1 - ln(1 + e / e0) / ln(1 + D / e0)`` of the error ``e`` clamped to ``[0, D]``: 1 at zero, 0 at ``D``."""
    e = min(max(error, 0.0), worst)
    return 1.0 - np.log1p(e / scale) / np.log1p(worst / scale)


@njit(cache=True)
def reward_terms_into(params, tracking_error, min_clearance, action, previous, limit_hit, collision, forfeited, out):
    """The six reward terms of one step into ``out`` (order of ``pa10_gym.reward.REWARD_TERMS``).

    ``params`` follows :data:`REWARD_PARAMETERS`; ``action`` and ``previous`` are ``(n,)``
    normalised joint velocities (clipped, and the previous step's applied one).
    """
    n = action.shape[0]
    terminal = collision and forfeited > 0.0
    keep = 0.0 if terminal else 1.0
    effort = 0.0
    change = 0.0
    for j in range(n):
        effort += action[j] * action[j]
        c = action[j] - previous[j]
        change += c * c
    fine = params[1] * (1.0 - np.tanh(tracking_error / params[2]))
    barrier = barrier_value(min_clearance, params[0])
    hit = 1.0 if limit_hit else 0.0
    if params[9] == 1.0:  # v1: costs below zero, a collision worth the worst case of what it forfeits
        out[0] = keep * fine
        out[1] = keep * (-params[3] * barrier)
        out[2] = keep * (-params[4] * (effort / n))
        out[3] = keep * (-0.25 * params[5] * (change / n))
        out[4] = keep * (-params[6] * hit)
        if terminal:
            out[5] = params[8] * forfeited - params[7]
        else:
            out[5] = -params[7] * (1.0 if collision else 0.0)
    else:  # v2: every term the share of its weight earned, in [0, weight]; a collision costs the penalty
        out[0] = keep * (fine + params[10] * coarse_tracking_value(tracking_error, params[11], params[12]))
        out[1] = keep * (params[3] * (1.0 - barrier))
        out[2] = keep * (params[4] * (1.0 - effort / n))
        out[3] = keep * (params[5] * (1.0 - 0.25 * change / n))
        out[4] = keep * (params[6] * (1.0 - hit))
        out[5] = -params[7] * (1.0 if collision else 0.0)


@njit(cache=True)
def reward_terms(params, tracking_error, min_clearance, action, previous, limit_hit, collision, forfeited):
    """:func:`reward_terms_into` for ``N`` steps: terms ``(N, 6)``."""
    count = action.shape[0]
    out = np.empty((count, N_REWARD_TERMS))
    for b in range(count):
        reward_terms_into(
            params, tracking_error[b], min_clearance[b], action[b], previous[b], limit_hit[b], collision[b],
            forfeited[b], out[b],
        )  # fmt: skip
    return out


@njit(cache=True)
def encode_into(q, velocity, ee, target, target_velocity, positions, velocities, radii, mask, vectors, phase, out):
    """One flat observation into ``out`` (float32), layout of :mod:`pa10_gym.observation`.

    ``positions``, ``velocities`` ``(K, 3)`` and ``vectors`` (clearance vectors, ``(L, K, 3)``) must
    be zero in padding slots already.
    """
    n = q.shape[0]
    n_links, n_obs = vectors.shape[0], vectors.shape[1]
    for j in range(n):
        out[j] = q[j]
        out[n + j] = velocity[j]
    h = 2 * n
    for i in range(3):
        out[h + i] = ee[i]
        out[h + 3 + i] = target[i]
        out[h + 6 + i] = target_velocity[i]
        out[h + 9 + i] = target[i] - ee[i]
    h += 12
    size = 8 + 3 * n_links
    for k in range(n_obs):
        o = h + k * size
        for i in range(3):
            out[o + i] = positions[k, i]
            out[o + 3 + i] = velocities[k, i]
        out[o + 6] = radii[k]
        out[o + 7] = 1.0 if mask[k] else 0.0
        for link in range(n_links):
            for i in range(3):
                out[o + 8 + 3 * link + i] = vectors[link, k, i]
    out[out.shape[0] - 1] = phase


@njit(cache=True)
def encode_observations(q, velocity, ee, target, target_velocity, positions, velocities, radii, mask, vectors, phase):
    """:func:`encode_into` for ``N`` states: float32 ``(N, 2 n + 13 + K (8 + 3 L))``."""
    count, n = q.shape
    n_links, n_obs = vectors.shape[1], vectors.shape[2]
    out = np.empty((count, 2 * n + 13 + n_obs * (8 + 3 * n_links)), dtype=np.float32)
    for b in range(count):
        encode_into(
            q[b], velocity[b], ee[b], target[b], target_velocity[b], positions[b], velocities[b], radii[b],
            mask[b], vectors[b], phase[b], out[b],
        )  # fmt: skip
    return out


@njit(cache=True)
def simulation_step(
    advance, q, action, previous_velocity, target, target_velocity, positions, velocities, radii, mask, phase,
    forfeited, cos_alpha, sin_alpha, dh_d, joint_offsets, velocity_limits, position_limits, link_start, link_end,
    link_radii, dt, contact_tolerance, reward_params,
):  # fmt: skip
    """One control period of ``N`` envs (``advance``) or the measurement at reset (not ``advance``).

    With ``advance``: the joints integrate the action (:func:`integrate_joints`), then the arm,
    the link-obstacle proximity, the observation and the reward terms are evaluated at the new
    state. Without: the state ``q`` is measured as it is, with zero velocity and zero reward.

    Args:
        q, action, previous_velocity: ``(N, n)``; target, target_velocity: ``(N, 3)``;
            positions, velocities: obstacle centres and velocities ``(N, K, 3)``; radii, mask:
            ``(N, K)``; phase, forfeited: ``(N,)``.
        cos_alpha .. link_radii: the robot's :attr:`~pa10_gym.robot.RobotModel.kernel_data` (the
            kinematics use the angles ``q + joint_offsets``).
        dt: control period [s]; contact_tolerance: clearance [m] counted as contact.
        reward_params: :data:`REWARD_PARAMETERS`.

    Returns:
        ``(q, joint_velocity, action, n_clipped, limit_hit, origins, axes, rotations, closest, s,
        distance, pair_clearance, direction, clearance, min_clearance, tracking_error, collision,
        observation, terms, reward)``; ``clearance`` is ``+inf`` in padding slots.
    """
    count, n = q.shape
    n_links, n_obs = link_start.shape[0], positions.shape[1]
    if advance:
        q_next, velocity, clipped, n_clipped, hit = integrate_joints(q, action, velocity_limits, position_limits, dt)
    else:
        q_next, velocity, clipped = q.copy(), np.zeros((count, n)), np.zeros((count, n))
        n_clipped, hit = np.zeros(count, dtype=np.int64), np.zeros(count, dtype=np.bool_)
    origins = np.empty((count, n + 1, 3))
    axes = np.empty((count, n + 1, 3))
    rotations = np.empty((count, n + 1, 3, 3))
    closest = np.empty((count, n_links, n_obs, 3))
    s = np.empty((count, n_links, n_obs))
    distance = np.empty((count, n_links, n_obs))
    pair_clearance = np.empty((count, n_links, n_obs))
    direction = np.empty((count, n_links, n_obs, 3))
    clearance = np.empty((count, n_links, n_obs))
    min_clearance = np.empty(count)
    tracking_error = np.empty(count)
    collision = np.zeros(count, dtype=np.bool_)
    observation = np.empty((count, 2 * n + 13 + n_obs * (8 + 3 * n_links)), dtype=np.float32)
    terms = np.zeros((count, N_REWARD_TERMS))
    reward = np.zeros(count)
    buf = np.empty(6)
    vectors = np.empty((n_links, n_obs, 3))
    shown_positions = np.empty((n_obs, 3))
    shown_velocities = np.empty((n_obs, 3))
    previous = np.empty(n)
    angles = np.empty(n)
    for b in range(count):
        for j in range(n):
            angles[j] = q_next[b, j] + joint_offsets[j]
        fk_into(angles, cos_alpha, sin_alpha, dh_d, origins[b], axes[b], rotations[b])
        smallest = np.inf
        for link in range(n_links):
            start, end = origins[b, link_start[link]], origins[b, link_end[link]]
            for k in range(n_obs):
                pair_proximity_into(
                    start, end, link_radii[link], positions[b, k], radii[b, k], closest[b, link, k], buf
                )
                s[b, link, k] = buf[0]
                distance[b, link, k] = buf[1]
                pair_clearance[b, link, k] = buf[2]
                for i in range(3):
                    direction[b, link, k, i] = buf[3 + i]
                if mask[b, k]:
                    clearance[b, link, k] = buf[2]
                    smallest = min(smallest, buf[2])
                    for i in range(3):
                        vectors[link, k, i] = buf[2] * buf[3 + i]
                else:
                    clearance[b, link, k] = np.inf
                    for i in range(3):
                        vectors[link, k, i] = 0.0
        min_clearance[b] = smallest
        collision[b] = smallest <= contact_tolerance
        ee = origins[b, n]
        ex, ey, ez = target[b, 0] - ee[0], target[b, 1] - ee[1], target[b, 2] - ee[2]
        tracking_error[b] = np.sqrt(ex * ex + ey * ey + ez * ez)
        for k in range(n_obs):
            for i in range(3):
                shown_positions[k, i] = positions[b, k, i] if mask[b, k] else 0.0
                shown_velocities[k, i] = velocities[b, k, i] if mask[b, k] else 0.0
        encode_into(
            q_next[b], velocity[b], ee, target[b], target_velocity[b], shown_positions, shown_velocities,
            radii[b], mask[b], vectors, phase[b], observation[b],
        )  # fmt: skip
        if advance:
            for j in range(n):
                previous[j] = previous_velocity[b, j] / velocity_limits[j]
            reward_terms_into(
                reward_params, tracking_error[b], smallest, clipped[b], previous, hit[b], collision[b],
                forfeited[b], terms[b],
            )  # fmt: skip
            total = 0.0
            for i in range(N_REWARD_TERMS):
                total += terms[b, i]
            reward[b] = total
    return (
        q_next, velocity, clipped, n_clipped, hit, origins, axes, rotations, closest, s, distance, pair_clearance,
        direction, clearance, min_clearance, tracking_error, collision, observation, terms, reward,
    )  # fmt: skip


@njit(cache=True)
def observe_states(
    q, velocity, target, target_velocity, positions, velocities, radii, mask, phase, cos_alpha, sin_alpha, dh_d,
    joint_offsets, link_start, link_end, link_radii,
):  # fmt: skip
    """Observations of ``N`` states as a controller with the given model sees them (float32 ``(N, D)``).

    The end-effector position, tracking error and clearance vectors are computed from the joint
    readings ``q`` ``(N, n)`` and the obstacle centres ``positions`` ``(N, K, 3)`` with the given
    model (the nominal one when the simulated arm differs); padding slots show zeros.

    Args:
        q, velocity: joint readings [rad] and previous joint velocity [rad/s], ``(N, n)``.
        target, target_velocity: ``(N, 3)``.
        positions, velocities: obstacle centres and velocities as observed, ``(N, K, 3)``.
        radii, mask: ``(N, K)``; phase: ``(N,)``.
        cos_alpha .. link_radii: the model's :attr:`~pa10_gym.robot.RobotModel.kernel_data`.
    """
    count, n = q.shape
    n_links, n_obs = link_start.shape[0], positions.shape[1]
    observation = np.empty((count, 2 * n + 13 + n_obs * (8 + 3 * n_links)), dtype=np.float32)
    origins = np.empty((n + 1, 3))
    axes = np.empty((n + 1, 3))
    rotations = np.empty((n + 1, 3, 3))
    closest = np.empty(3)
    buf = np.empty(6)
    vectors = np.empty((n_links, n_obs, 3))
    shown_positions = np.empty((n_obs, 3))
    shown_velocities = np.empty((n_obs, 3))
    angles = np.empty(n)
    for b in range(count):
        for j in range(n):
            angles[j] = q[b, j] + joint_offsets[j]
        fk_into(angles, cos_alpha, sin_alpha, dh_d, origins, axes, rotations)
        for link in range(n_links):
            start, end = origins[link_start[link]], origins[link_end[link]]
            for k in range(n_obs):
                if mask[b, k]:
                    pair_proximity_into(start, end, link_radii[link], positions[b, k], radii[b, k], closest, buf)
                    for i in range(3):
                        vectors[link, k, i] = buf[2] * buf[3 + i]
                else:
                    for i in range(3):
                        vectors[link, k, i] = 0.0
        for k in range(n_obs):
            for i in range(3):
                shown_positions[k, i] = positions[b, k, i] if mask[b, k] else 0.0
                shown_velocities[k, i] = velocities[b, k, i] if mask[b, k] else 0.0
        encode_into(
            q[b], velocity[b], origins[n], target[b], target_velocity[b], shown_positions, shown_velocities,
            radii[b], mask[b], vectors, phase[b], observation[b],
        )  # fmt: skip
    return observation


# ----------------------------------------------------------------------------------------------
# The env's step in preallocated buffers: one call per reset and per control step of N envs
# ----------------------------------------------------------------------------------------------
# Each env owns one row of the float64 buffers ``scene`` (its scenario) and ``state`` (its state
# and every value the step reports; the env's info is built from views of it), and of the float32
# ``observation``; ``config`` (the scalars, the joint action curve, the reward parameters, the
# simulated and the nominal model) and the int64 layout ``lay`` (sizes and offsets, built by
# :class:`pa10_gym.simulation.SimulationBatch`) are shared.
LAY_N, LAY_LINKS, LAY_OBS, LAY_HARMONICS, LAY_LATENCY, LAY_ACTION = 0, 1, 2, 3, 4, 5
LAY_SLOPES, LAY_REWARD, LAY_TRUE, LAY_NOMINAL = 6, 7, 8, 9
LAY_Q, LAY_JV, LAY_EE, LAY_TARGET, LAY_SCALARS, LAY_CLEARANCE, LAY_PENDING = 10, 11, 12, 13, 14, 15, 16
N_LAYOUT = 17
# Scalars of ``config``.
CF_DT, CF_FRAME_SKIP, CF_TERMINATE, CF_CONTACT, CF_DANGER, CF_NOISE, CF_SHOW_VELOCITY, CF_TRUTH = 0, 1, 2, 3, 4, 5, 6, 7
CF_MODE, CF_EE_SLOPE, CF_EE_SPEED, CF_DAMPING = 8, 9, 10, 11
N_CONFIG_SCALARS = 12
# Blocks of a model in ``config`` from its offset, each ``n`` long (the link radii ``L``), in this order.
MD_DH_D, MD_COS_ALPHA, MD_SIN_ALPHA, MD_OFFSETS, MD_VELOCITY, MD_POSITION, MD_RADII = 0, 1, 2, 3, 4, 5, 6
# Scalars of a state row from ``lay[LAY_SCALARS]`` on.
SV_ERROR, SV_MIN_CLEARANCE, SV_COST, SV_TIME, SV_TERMS = 0, 1, 2, 3, 4  # SV_TERMS: the six reward terms
SV_REWARD, SV_COLLISION, SV_LIMIT_HIT, SV_CLIPPED, SV_TERMINATED, SV_STEPS = 10, 11, 12, 13, 14, 15
N_STATE_SCALARS = 16
# A scene row: the trajectory (``SC_HARMONICS``: cosine then sine coefficients, ``3 H`` each), then
# ``OB_SIZE`` values per obstacle slot.
SC_START, SC_LINEAR, SC_DURATION, SC_SMOOTH, SC_HORIZON, SC_HARMONICS = 0, 3, 6, 7, 8, 9
OB_CENTER, OB_VELOCITY, OB_AMPLITUDE, OB_RADIUS, OB_FREQUENCY, OB_PHASE, OB_SIN_PHASE, OB_MASK, OB_MOVING = (
    0, 3, 6, 9, 10, 11, 12, 13, 14,
)  # fmt: skip
OB_SIZE = 15
#: Action modes of the compiled action map.
MODE_JOINT, MODE_END_EFFECTOR = 0, 1


@njit(cache=True)
def scratch_size(n, n_links, n_obs, m):
    """Length of one scratch row of :func:`step_envs` (see :func:`scratch_views`)."""
    return 15 * (n + 1) + 12 * n + 3 * n_links * n_obs + 17 * n_obs + 2 * m + 39


@njit(cache=True)
def scratch_views(w, n, n_links, n_obs, m):
    """The working arrays of one env's step, as views of a scratch row ``w`` (:func:`scratch_size`)."""
    o = 0
    origins = w[o : o + 3 * (n + 1)].reshape((n + 1, 3))
    o += 3 * (n + 1)
    axes = w[o : o + 3 * (n + 1)].reshape((n + 1, 3))
    o += 3 * (n + 1)
    rotations = w[o : o + 9 * (n + 1)].reshape((n + 1, 3, 3))
    o += 9 * (n + 1)
    jac = w[o : o + 3 * n].reshape((3, n))
    o += 3 * n
    pinv_t = w[o : o + 3 * n].reshape((3, n))
    o += 3 * n
    vectors = w[o : o + 3 * n_links * n_obs].reshape((n_links, n_obs, 3))
    o += 3 * n_links * n_obs
    positions = w[o : o + 3 * n_obs].reshape((n_obs, 3))
    o += 3 * n_obs
    velocities = w[o : o + 3 * n_obs].reshape((n_obs, 3))
    o += 3 * n_obs
    shown_positions = w[o : o + 3 * n_obs].reshape((n_obs, 3))
    o += 3 * n_obs
    shown_velocities = w[o : o + 3 * n_obs].reshape((n_obs, 3))
    o += 3 * n_obs
    read_positions = w[o : o + 3 * n_obs].reshape((n_obs, 3))
    o += 3 * n_obs
    radii = w[o : o + n_obs]
    o += n_obs
    mask = w[o : o + n_obs]
    o += n_obs
    gram = w[o : o + 9].reshape((3, 3))
    o += 9
    # vectors of n: angles, null, read_q, command, clipped, previous
    angles = w[o : o + n]
    null = w[o + n : o + 2 * n]
    read_q = w[o + 2 * n : o + 3 * n]
    command = w[o + 3 * n : o + 4 * n]
    clipped = w[o + 4 * n : o + 5 * n]
    previous = w[o + 5 * n : o + 6 * n]
    o += 6 * n
    small = w[o : o + 30]  # closest (3), pair buffer (6), flange (3), target velocity (3), terms (6), spare
    applied = w[o + 30 : o + 30 + m]
    clipped_action = w[o + 30 + m : o + 30 + 2 * m]
    return (
        origins, axes, rotations, jac, pinv_t, vectors, positions, velocities, shown_positions, shown_velocities,
        read_positions, radii, mask, gram, angles, null, read_q, command, clipped, previous, small[0:3], small[3:9],
        small[9:12], small[12:15], small[15:21], applied, clipped_action,
    )  # fmt: skip


@njit(cache=True)
def trajectory_into(scene, n_harmonics, t, target, velocity):
    """Desired position and velocity at ``t`` [s] of a scene row's trajectory (as
    :meth:`pa10_gym.trajectories.Trajectory.evaluate`), into ``target`` and ``velocity`` ``(3,)``."""
    duration = scene[SC_DURATION]
    raw = t / duration
    tau = min(max(raw, 0.0), 1.0)
    if scene[SC_SMOOTH] != 0.0:
        root = np.sin(0.5 * np.pi * tau)
        s = root * root
        rate = (0.5 * np.pi / duration) * np.sin(np.pi * tau)
    else:
        s = tau
        rate = 1.0 / duration
    if raw != tau:
        rate = 0.0
    for i in range(3):
        target[i] = scene[SC_LINEAR + i] * s
        velocity[i] = scene[SC_LINEAR + i]
    sines = SC_HARMONICS + 3 * n_harmonics
    for h in range(n_harmonics):
        a, b = SC_HARMONICS + 3 * h, sines + 3 * h
        if scene[a] == 0.0 and scene[a + 1] == 0.0 and scene[a + 2] == 0.0:
            if scene[b] == 0.0 and scene[b + 1] == 0.0 and scene[b + 2] == 0.0:
                continue  # a padding harmonic adds nothing
        rate_k = (2.0 * np.pi) * (h + 1.0)
        angle = s * rate_k
        c, sn = np.cos(angle), np.sin(angle)
        for i in range(3):
            target[i] += (c - 1.0) * scene[a + i] + sn * scene[b + i]
            velocity[i] += (-sn * rate_k) * scene[a + i] + (c * rate_k) * scene[b + i]
    for i in range(3):
        target[i] = scene[SC_START + i] + target[i]
        velocity[i] = velocity[i] * rate


@njit(cache=True)
def obstacles_into(scene, first, n_obs, t, positions, velocities):
    """Centres and velocities ``(K, 3)`` of a scene row's obstacles (from ``first``) at ``t`` [s];
    after the task's duration they rest where they are at its end (as
    :meth:`pa10_gym.obstacles.PaddedObstacles.state` at ``min(t, T)``, velocities zero after ``T``)."""
    duration = scene[SC_DURATION]
    held = min(t, duration)
    after = t > duration
    for k in range(n_obs):
        o = first + OB_SIZE * k
        if scene[o + OB_MOVING] != 0.0:
            arg = scene[o + OB_FREQUENCY] * held + scene[o + OB_PHASE]
            swing = np.sin(arg) - scene[o + OB_SIN_PHASE]
            turn = scene[o + OB_FREQUENCY] * np.cos(arg)
            for i in range(3):
                drift = scene[o + OB_CENTER + i] + scene[o + OB_VELOCITY + i] * held
                positions[k, i] = drift + scene[o + OB_AMPLITUDE + i] * swing
                velocities[k, i] = scene[o + OB_VELOCITY + i] + scene[o + OB_AMPLITUDE + i] * turn
        else:  # no periodic part: the amplitude's terms are exactly zero
            for i in range(3):
                positions[k, i] = scene[o + OB_CENTER + i] + scene[o + OB_VELOCITY + i] * held
                velocities[k, i] = scene[o + OB_VELOCITY + i]
        if after:
            for i in range(3):
                velocities[k, i] = 0.0


@njit(cache=True)
def solve3_into(matrix, rhs, out):
    """``matrix^-1 rhs`` of a ``(3, 3)`` matrix and ``rhs`` ``(3, c)`` into ``out`` ``(3, c)``, by LU
    with partial pivoting (as LAPACK's ``gesv``); ``matrix`` is overwritten by its factors."""
    cols = rhs.shape[1]
    for r in range(3):
        for c in range(cols):
            out[r, c] = rhs[r, c]
    for col in range(3):
        pivot = col
        best = abs(matrix[col, col])
        for r in range(col + 1, 3):
            if abs(matrix[r, col]) > best:
                best, pivot = abs(matrix[r, col]), r
        if pivot != col:
            for c in range(3):
                matrix[col, c], matrix[pivot, c] = matrix[pivot, c], matrix[col, c]
            for c in range(cols):
                out[col, c], out[pivot, c] = out[pivot, c], out[col, c]
        for r in range(col + 1, 3):
            f = matrix[r, col] / matrix[col, col]
            for c in range(col + 1, 3):
                matrix[r, c] -= f * matrix[col, c]
            for c in range(cols):
                out[r, c] -= f * out[col, c]
    for r in range(2, -1, -1):
        for c in range(cols):
            acc = out[r, c]
            for k in range(r + 1, 3):
                acc -= matrix[r, k] * out[k, c]
            out[r, c] = acc / matrix[r, r]


@njit(cache=True)
def model_fk_into(config, base, n, q, angles, origins, axes, rotations):
    """Forward kinematics of the model stored at ``config[base:]`` at joint readings ``q`` (the
    kinematic angles are ``q + joint_offsets``)."""
    for j in range(n):
        angles[j] = q[j] + config[base + MD_OFFSETS * n + j]
    fk_into(
        angles,
        config[base + MD_COS_ALPHA * n : base + (MD_COS_ALPHA + 1) * n],
        config[base + MD_SIN_ALPHA * n : base + (MD_SIN_ALPHA + 1) * n],
        config[base + MD_DH_D * n : base + (MD_DH_D + 1) * n],
        origins,
        axes,
        rotations,
    )


@njit(cache=True)
def map_action_into(lay, config, action, q, velocity, ws):
    """The action map (:mod:`pa10_gym.actions`): the normalised joint velocity ``(n,)`` that
    ``action`` ``(m,)`` commands at joint readings ``q``, into ``velocity``; returns the number of
    action entries outside [-1, 1]. ``ws``: :func:`scratch_views`."""
    n, m = lay[LAY_N], lay[LAY_ACTION]
    slopes = lay[LAY_SLOPES]
    count = 0
    if config[CF_MODE] == MODE_JOINT:
        for j in range(n):
            a = action[j]
            c = min(max(a, -1.0), 1.0)
            if c != a:
                count += 1
            s = config[slopes + j]
            velocity[j] = c * (s + (1.0 - s) * c * c)
        return count
    origins, axes, rotations, jac, pinv_t = ws[0], ws[1], ws[2], ws[3], ws[4]
    gram, angles, null, flange, clipped = ws[13], ws[14], ws[15], ws[22], ws[26]
    for i in range(m):
        a = action[i]
        c = min(max(a, -1.0), 1.0)
        if c != a:
            count += 1
        clipped[i] = c
    nominal = lay[LAY_NOMINAL]
    limits = config[nominal + MD_VELOCITY * n : nominal + (MD_VELOCITY + 1) * n]
    model_fk_into(config, nominal, n, q, angles, origins, axes, rotations)
    point_jacobian_into(origins, axes, origins[n], n, jac)
    slope, top = config[CF_EE_SLOPE], config[CF_EE_SPEED]
    for i in range(3):
        c = clipped[i]
        flange[i] = top * (c * (slope + (1.0 - slope) * c * c))
    for j in range(n):
        c = clipped[3 + j]
        s = config[slopes + j]
        null[j] = c * (s + (1.0 - s) * c * c) * limits[j]
    damping_sq = config[CF_DAMPING] * config[CF_DAMPING]
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for j in range(n):
                acc += jac[r, j] * jac[c, j]
            gram[r, c] = acc + (damping_sq if r == c else 0.0)
    solve3_into(gram, jac, pinv_t)  # (J J^T + lambda^2 I)^-1 J, the transpose of J^+
    for r in range(3):
        acc = 0.0
        for j in range(n):
            acc += jac[r, j] * null[j]
        flange[r] = flange[r] - acc
    for j in range(n):
        acc = 0.0
        for r in range(3):
            acc += pinv_t[r, j] * flange[r]
        velocity[j] = (null[j] + acc) / limits[j]
    return count


@njit(cache=True)
def measure_env_into(lay, config, links, scene_row, q, t, ws, clearance, target, target_velocity, ee):
    """The simulated arm at ``q`` and the scene at ``t`` [s]: writes the target, the obstacle centres
    and velocities (``ws``), the flange position, the clearances (``+inf`` in padding) and the
    clearance vectors (zero in padding); returns ``(min clearance, tracking error)``."""
    n, n_links, n_obs, n_harm = lay[LAY_N], lay[LAY_LINKS], lay[LAY_OBS], lay[LAY_HARMONICS]
    origins, axes, rotations, vectors, positions, velocities = ws[0], ws[1], ws[2], ws[5], ws[6], ws[7]
    angles, closest, buf = ws[14], ws[20], ws[21]
    true = lay[LAY_TRUE]
    first = SC_HARMONICS + 6 * n_harm
    trajectory_into(scene_row, n_harm, t, target, target_velocity)
    obstacles_into(scene_row, first, n_obs, t, positions, velocities)
    model_fk_into(config, true, n, q, angles, origins, axes, rotations)
    radii = config[true + MD_RADII * n : true + MD_RADII * n + n_links]
    smallest = np.inf
    for link in range(n_links):
        start, end = origins[links[link]], origins[links[n_links + link]]
        for k in range(n_obs):
            ob = first + OB_SIZE * k
            pair_proximity_into(start, end, radii[link], positions[k], scene_row[ob + OB_RADIUS], closest, buf)
            if scene_row[ob + OB_MASK] != 0.0:
                clearance[link * n_obs + k] = buf[2]
                smallest = min(smallest, buf[2])
                for i in range(3):
                    vectors[link, k, i] = buf[2] * buf[3 + i]
            else:
                clearance[link * n_obs + k] = np.inf
                for i in range(3):
                    vectors[link, k, i] = 0.0
    for i in range(3):
        ee[i] = origins[n, i]
    ex, ey, ez = target[0] - ee[0], target[1] - ee[1], target[2] - ee[2]
    return smallest, np.sqrt(ex * ex + ey * ey + ez * ez)


@njit(cache=True)
def observe_env_into(lay, config, links, scene_row, q, jv, ee, target, target_velocity, phase, noise, ws, out):
    """One env's observation into ``out`` (float32), after :func:`measure_env_into`: the simulated
    arm's own, or, where the nominal model, sensor noise or hidden obstacle velocities make the
    controller's view differ, the nominal model's view of the (noisy) encoder and obstacle readings."""
    n, n_links, n_obs, n_harm = lay[LAY_N], lay[LAY_LINKS], lay[LAY_OBS], lay[LAY_HARMONICS]
    origins, axes, rotations, vectors, positions, velocities = ws[0], ws[1], ws[2], ws[5], ws[6], ws[7]
    shown_positions, shown_velocities, read_positions, radii, mask = ws[8], ws[9], ws[10], ws[11], ws[12]
    angles, read_q, closest, buf = ws[14], ws[16], ws[20], ws[21]
    first = SC_HARMONICS + 6 * n_harm
    for k in range(n_obs):
        radii[k] = scene_row[first + OB_SIZE * k + OB_RADIUS]
        mask[k] = scene_row[first + OB_SIZE * k + OB_MASK]
    if config[CF_TRUTH] != 0.0:
        for k in range(n_obs):
            present = mask[k] != 0.0
            for i in range(3):
                shown_positions[k, i] = positions[k, i] if present else 0.0
                shown_velocities[k, i] = velocities[k, i] if present else 0.0
        encode_masked_into(q, jv, ee, target, target_velocity, shown_positions, shown_velocities, radii, mask,
                           vectors, phase, out)  # fmt: skip
        return
    nominal = lay[LAY_NOMINAL]
    sigma = config[CF_NOISE]
    for j in range(n):
        read_q[j] = q[j] + sigma * noise[j] if sigma > 0.0 else q[j]
    for k in range(n_obs):
        for i in range(3):
            read_positions[k, i] = positions[k, i] + sigma * noise[n + 3 * k + i] if sigma > 0.0 else positions[k, i]
    model_fk_into(config, nominal, n, read_q, angles, origins, axes, rotations)
    link_radii = config[nominal + MD_RADII * n : nominal + MD_RADII * n + n_links]
    for link in range(n_links):
        start, end = origins[links[link]], origins[links[n_links + link]]
        for k in range(n_obs):
            if mask[k] != 0.0:
                pair_proximity_into(start, end, link_radii[link], read_positions[k], radii[k], closest, buf)
                for i in range(3):
                    vectors[link, k, i] = buf[2] * buf[3 + i]
            else:
                for i in range(3):
                    vectors[link, k, i] = 0.0
    show_velocity = config[CF_SHOW_VELOCITY] != 0.0
    for k in range(n_obs):
        present = mask[k] != 0.0
        for i in range(3):
            shown_positions[k, i] = read_positions[k, i] if present else 0.0
            shown_velocities[k, i] = velocities[k, i] if (present and show_velocity) else 0.0
    encode_masked_into(read_q, jv, origins[n], target, target_velocity, shown_positions, shown_velocities, radii,
                       mask, vectors, phase, out)  # fmt: skip


@njit(cache=True)
def encode_masked_into(
    q, velocity, ee, target, target_velocity, positions, velocities, radii, mask, vectors, phase, out
):
    """:func:`encode_into` with the mask as floats (1 present, 0 padding)."""
    n = q.shape[0]
    n_links, n_obs = vectors.shape[0], vectors.shape[1]
    for j in range(n):
        out[j] = q[j]
        out[n + j] = velocity[j]
    h = 2 * n
    for i in range(3):
        out[h + i] = ee[i]
        out[h + 3 + i] = target[i]
        out[h + 6 + i] = target_velocity[i]
        out[h + 9 + i] = target[i] - ee[i]
    h += 12
    size = 8 + 3 * n_links
    for k in range(n_obs):
        o = h + k * size
        for i in range(3):
            out[o + i] = positions[k, i]
            out[o + 3 + i] = velocities[k, i]
        out[o + 6] = radii[k]
        out[o + 7] = 1.0 if mask[k] != 0.0 else 0.0
        for link in range(n_links):
            for i in range(3):
                out[o + 8 + 3 * link + i] = vectors[link, k, i]
    out[out.shape[0] - 1] = phase


@njit(cache=True)
def step_env(advance, b, lay, config, links, scene, state, action, noise, observation, ws):
    """Env ``b``'s reset (not ``advance``: its state's ``q`` measured at ``t = 0``) or control step
    (``advance``: ``frame_skip`` simulation periods of the action that takes effect now, the
    rewards of the periods added up), into its rows of ``state`` and ``observation``; the MDP of
    :class:`pa10_gym.simulation.Simulation`. ``ws``: :func:`scratch_views` of a scratch row."""
    n, n_links, n_obs, m = lay[LAY_N], lay[LAY_LINKS], lay[LAY_OBS], lay[LAY_ACTION]
    latency = lay[LAY_LATENCY]
    row = state[b]
    scene_row = scene[b]
    q = row[lay[LAY_Q] : lay[LAY_Q] + n]
    jv = row[lay[LAY_JV] : lay[LAY_JV] + n]
    ee = row[lay[LAY_EE] : lay[LAY_EE] + 3]
    target = row[lay[LAY_TARGET] : lay[LAY_TARGET] + 3]
    sv = row[lay[LAY_SCALARS] : lay[LAY_SCALARS] + N_STATE_SCALARS]
    clearance = row[lay[LAY_CLEARANCE] : lay[LAY_CLEARANCE] + n_links * n_obs]
    command, clipped, previous = ws[17], ws[18], ws[19]
    target_velocity, terms, applied = ws[23], ws[24], ws[25]
    danger_distance, contact = config[CF_DANGER], config[CF_CONTACT]
    terminate = config[CF_TERMINATE] != 0.0
    if not advance:
        for j in range(n):
            jv[j] = 0.0
        smallest, error = measure_env_into(lay, config, links, scene_row, q, 0.0, ws, clearance, target,
                                           target_velocity, ee)  # fmt: skip
        sv[SV_ERROR], sv[SV_MIN_CLEARANCE] = error, smallest
        sv[SV_COST] = 1.0 if smallest < danger_distance else 0.0
        sv[SV_TIME] = 0.0
        for i in range(6):
            sv[SV_TERMS + i] = 0.0
        sv[SV_REWARD] = 0.0
        sv[SV_COLLISION] = 1.0 if smallest <= contact else 0.0
        sv[SV_LIMIT_HIT], sv[SV_CLIPPED], sv[SV_TERMINATED], sv[SV_STEPS] = 0.0, 0.0, 0.0, 0.0
        observe_env_into(lay, config, links, scene_row, q, jv, ee, target, target_velocity, 0.0, noise[b], ws,
                         observation[b])  # fmt: skip
        return
    # The action that takes effect now: the oldest in the queue (the given one without latency).
    if latency == 0:
        for i in range(m):
            applied[i] = action[b * m + i]
    else:
        pending = row[lay[LAY_PENDING] : lay[LAY_PENDING] + latency * m]
        for i in range(m):
            applied[i] = pending[i]
        for i in range((latency - 1) * m):
            pending[i] = pending[m + i]
        for i in range(m):
            pending[(latency - 1) * m + i] = action[b * m + i]
    true = lay[LAY_TRUE]
    limits = config[true + MD_VELOCITY * n : true + (MD_VELOCITY + 1) * n]
    position_limits = config[true + MD_POSITION * n : true + (MD_POSITION + 1) * n]
    reward_params = config[lay[LAY_REWARD] : lay[LAY_REWARD] + N_REWARD_PARAMETERS]
    steps = sv[SV_STEPS] + 1.0
    sv[SV_STEPS] = steps
    periods = int(config[CF_FRAME_SKIP])
    dt = config[CF_DT]
    duration, horizon = scene_row[SC_DURATION], scene_row[SC_HORIZON]
    first = (steps - 1.0) * periods  # simulation periods before this control step
    danger = 0.0
    total = 0.0
    for i in range(N_REWARD_TERMS):
        sv[SV_TERMS + i] = 0.0
    mapped = 0
    t = phase = error = 0.0
    smallest = np.inf
    n_clipped = 0
    hit = collision = False
    for i in range(periods):
        t = (first + i + 1.0) * dt
        forfeited = max(horizon - (first + i + 1.0) + 1.0, 1.0) if terminate else 0.0
        phase = min(t, duration) / duration
        count = map_action_into(lay, config, applied, q, command, ws)
        if i == 0:
            mapped = count
        # Zero-order hold of the normalised velocity, stopped at the position limits.
        n_clipped = 0
        hit = False
        for j in range(n):
            a = command[j]
            c = min(max(a, -1.0), 1.0)
            if c != a:
                n_clipped += 1
            clipped[j] = c
            commanded = c * limits[j]
            free = q[j] + dt * commanded
            limit = position_limits[j]
            nxt = min(max(free, -limit), limit)
            previous[j] = jv[j] / limits[j]
            if nxt != free:
                hit = True
                jv[j] = (nxt - q[j]) / dt
            else:
                jv[j] = commanded
            q[j] = nxt
        smallest, error = measure_env_into(lay, config, links, scene_row, q, t, ws, clearance, target,
                                           target_velocity, ee)  # fmt: skip
        collision = smallest <= contact
        reward_terms_into(reward_params, error, smallest, clipped, previous, hit, collision, forfeited, terms)
        reward = 0.0
        for k in range(N_REWARD_TERMS):
            reward += terms[k]
        danger += 1.0 if smallest < danger_distance else 0.0
        if collision and terminate:  # a period that ends in a collision is worth its own terms alone
            for k in range(N_REWARD_TERMS):
                sv[SV_TERMS + k] = terms[k]
            total = reward
            danger += periods - 1 - i  # the periods it forfeits count as danger time
            break
        for k in range(N_REWARD_TERMS):
            sv[SV_TERMS + k] = sv[SV_TERMS + k] + terms[k]
        total = total + reward
    sv[SV_ERROR], sv[SV_MIN_CLEARANCE] = error, smallest
    sv[SV_COST] = danger / periods
    sv[SV_TIME] = t
    sv[SV_REWARD] = total
    sv[SV_COLLISION] = 1.0 if collision else 0.0
    sv[SV_LIMIT_HIT] = 1.0 if hit else 0.0
    sv[SV_CLIPPED] = n_clipped + mapped
    sv[SV_TERMINATED] = 1.0 if (collision and terminate) else 0.0
    observe_env_into(lay, config, links, scene_row, q, jv, ee, target, target_velocity, phase, noise[b], ws,
                     observation[b])  # fmt: skip


@njit(cache=True)
def step_envs(advance, index, lay, config, links, scene, state, action, noise, observation, scratch):
    """:func:`step_env` of the envs ``index`` in turn, with one scratch row (``scratch`` ``(1, W)``)."""
    n, n_links, n_obs, m = lay[LAY_N], lay[LAY_LINKS], lay[LAY_OBS], lay[LAY_ACTION]
    ws = scratch_views(scratch[0], n, n_links, n_obs, m)
    for i in range(index.shape[0]):
        step_env(advance, index[i], lay, config, links, scene, state, action, noise, observation, ws)
