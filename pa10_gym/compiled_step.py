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
from numba import njit, prange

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
    "point_hessians",
    "point_jacobians",
    "reward_barrier",
    "reward_terms",
    "segment_proximity",
    "step_envs",
    "step_envs_full",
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
    ``(s, distance, clearance, nx, ny, nz)`` into ``out`` ``(6,)``, ``n`` the unit vector O->C
    (the arithmetic of :func:`pair_scalars`)."""
    s, distance, clearance, nx, ny, nz = pair_scalars(
        start[0], start[1], start[2], end[0], end[1], end[2], center[0], center[1], center[2], link_radius, radius
    )
    for i in range(3):
        closest[i] = start[i] + s * (end[i] - start[i])
    out[0] = s
    out[1] = distance
    out[2] = clearance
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
            c, over = clip_unit(action[b, j])
            n_clipped[b] += over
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


# ----------------------------------------------------------------------------------------------
# The env's step in preallocated buffers: one call per reset and per control step of N envs
# ----------------------------------------------------------------------------------------------
# Each env owns one row of the float64 buffers ``scene`` (its scenario) and ``state`` (its state
# and every value the step reports; the env's info is built from views of it), and of the float32
# ``observation``; ``config`` (the scalars, the joint action curve, the reward parameters, the
# simulated and the nominal model) and the int64 layout ``lay`` (sizes and offsets, built by
# :class:`pa10_gym.simulation.SimulationBatch`) are shared. The per-env code indexes these flat
# rows and passes scalars between its pieces (no array views per env: in compiled code each view
# costs a reference count).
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
# Scratch of one env's step (offsets below ``scratch_offsets``), in this order: the frame origins
# and axes ((n + 1) x 3 each), the flange Jacobian and the transpose of its damped inverse (3 x n
# each), obstacle centres and velocities (K x 3 each), the observed centres (K x 3), the clearance
# vectors (L x K x 3), joint vectors (angles, readings, command, clipped, previous, null-space
# velocity: n each), the applied and clipped action (m each), and 32 scalars (target velocity,
# flange command, reward terms, the 3 x 3 system).
WS_ORIGINS, WS_AXES, WS_JAC, WS_PINV, WS_POSITIONS, WS_VELOCITIES, WS_READ_POSITIONS = 0, 1, 2, 3, 4, 5, 6
WS_VECTORS, WS_ANGLES, WS_READ_Q, WS_COMMAND, WS_CLIPPED, WS_PREVIOUS, WS_NULL = 7, 8, 9, 10, 11, 12, 13
WS_APPLIED, WS_ACTION, WS_SMALL, N_WS = 14, 15, 16, 17
SM_TARGET_VELOCITY, SM_FLANGE, SM_TERMS, SM_GRAM = 0, 3, 6, 12  # within the 32 scalars


def scratch_offsets(n: int, n_links: int, n_obs: int, m: int) -> np.ndarray:
    """Offsets of the blocks of one env's scratch (``WS_*``), and the total length at ``N_WS`` (int64;
    the step reads them from the end of its layout vector, ``lay[N_LAYOUT:]``)."""
    sizes = [3 * (n + 1), 3 * (n + 1), 3 * n, 3 * n, 3 * n_obs, 3 * n_obs, 3 * n_obs, 3 * n_links * n_obs,
             n, n, n, n, n, n, m, m, 32]  # fmt: skip
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


@njit(cache=True)
def fk_flat(config, base, n, w, angles_at, origins_at, axes_at):
    """Frame origins and z-axes of the model at ``config[base:]`` at the kinematic angles
    ``w[angles_at : angles_at + n]``, into ``w`` (``(n + 1) x 3`` each, row-major); the arithmetic
    of :func:`fk_into`."""
    cos_alpha, sin_alpha, dh_d = base + MD_COS_ALPHA * n, base + MD_SIN_ALPHA * n, base + MD_DH_D * n
    r00, r01, r02 = 1.0, 0.0, 0.0
    r10, r11, r12 = 0.0, 1.0, 0.0
    r20, r21, r22 = 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    w[origins_at], w[origins_at + 1], w[origins_at + 2] = 0.0, 0.0, 0.0
    w[axes_at], w[axes_at + 1], w[axes_at + 2] = 0.0, 0.0, 1.0
    for i in range(n):
        q = w[angles_at + i]
        c, s = np.cos(q), np.sin(q)
        ca, sa = config[cos_alpha + i], config[sin_alpha + i]
        d = config[dh_d + i]
        # p_{i+1} = p_i + d_i z_i (the axis of frame i, before joint i turns it)
        px, py, pz = px + d * r02, py + d * r12, pz + d * r22
        a, b, e = -s * ca, c * ca, s * sa
        f = -c * sa
        r00, r01, r02 = r00 * c + r01 * s, r00 * a + r01 * b + r02 * sa, r00 * e + r01 * f + r02 * ca
        r10, r11, r12 = r10 * c + r11 * s, r10 * a + r11 * b + r12 * sa, r10 * e + r11 * f + r12 * ca
        r20, r21, r22 = r20 * c + r21 * s, r20 * a + r21 * b + r22 * sa, r20 * e + r21 * f + r22 * ca
        o = 3 * (i + 1)
        w[origins_at + o], w[origins_at + o + 1], w[origins_at + o + 2] = px, py, pz
        w[axes_at + o], w[axes_at + o + 1], w[axes_at + o + 2] = r02, r12, r22


@njit(cache=True)
def pair_scalars(sx, sy, sz, ex, ey, ez, cx, cy, cz, link_radius, radius):
    """``(t, distance, clearance, nx, ny, nz)`` of the segment ``s``-``e`` against the sphere at ``c``
    (``t`` the closest point's parameter along the segment, ``n`` the unit vector from ``c`` to the
    closest point; where they coincide, a unit vector perpendicular to the segment)."""
    ax, ay, az = ex - sx, ey - sy, ez - sz
    length_sq = ax * ax + ay * ay + az * az
    rx, ry, rz = cx - sx, cy - sy, cz - sz
    proj = rx * ax + ry * ay + rz * az
    t = proj / (length_sq if length_sq > 0.0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    ox = (sx + t * ax) - cx
    oy = (sy + t * ay) - cy
    oz = (sz + t * az) - cz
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
    return t, distance, distance - link_radius - radius, nx, ny, nz


@njit(cache=True)
def trajectory_scalars(scene, b, n_harmonics, t):
    """Desired position and velocity ``(x, y, z, vx, vy, vz)`` at ``t`` [s] of scene row ``b``'s
    trajectory (:meth:`pa10_gym.trajectories.Trajectory.evaluate`)."""
    duration = scene[b, SC_DURATION]
    raw = t / duration
    tau = min(max(raw, 0.0), 1.0)
    if scene[b, SC_SMOOTH] != 0.0:
        root = np.sin(0.5 * np.pi * tau)
        s = root * root
        rate = (0.5 * np.pi / duration) * np.sin(np.pi * tau)
    else:
        s = tau
        rate = 1.0 / duration
    if raw != tau:
        rate = 0.0
    x, y, z = scene[b, SC_LINEAR] * s, scene[b, SC_LINEAR + 1] * s, scene[b, SC_LINEAR + 2] * s
    vx, vy, vz = scene[b, SC_LINEAR], scene[b, SC_LINEAR + 1], scene[b, SC_LINEAR + 2]
    sines = SC_HARMONICS + 3 * n_harmonics
    for h in range(n_harmonics):
        a, e = SC_HARMONICS + 3 * h, sines + 3 * h
        a0, a1, a2 = scene[b, a], scene[b, a + 1], scene[b, a + 2]
        b0, b1, b2 = scene[b, e], scene[b, e + 1], scene[b, e + 2]
        if a0 == 0.0 and a1 == 0.0 and a2 == 0.0 and b0 == 0.0 and b1 == 0.0 and b2 == 0.0:
            continue  # a padding harmonic adds nothing
        rate_k = (2.0 * np.pi) * (h + 1.0)
        angle = s * rate_k
        c, sn = np.cos(angle), np.sin(angle)
        cm, dc, ds = c - 1.0, -sn * rate_k, c * rate_k
        x, y, z = x + (cm * a0 + sn * b0), y + (cm * a1 + sn * b1), z + (cm * a2 + sn * b2)
        vx, vy, vz = vx + (dc * a0 + ds * b0), vy + (dc * a1 + ds * b1), vz + (dc * a2 + ds * b2)
    return (
        scene[b, SC_START] + x, scene[b, SC_START + 1] + y, scene[b, SC_START + 2] + z, vx * rate, vy * rate,
        vz * rate,
    )  # fmt: skip


@njit(cache=True)
def obstacles_flat(scene, b, first, n_obs, t, w, positions_at, velocities_at):
    """Centres and velocities of scene row ``b``'s obstacles (from column ``first``) at ``t`` [s]
    into ``w`` (``K x 3`` each); after the task's duration they rest where they are at its end
    (:meth:`pa10_gym.obstacles.PaddedObstacles.state` at ``min(t, T)``, velocities zero after ``T``)."""
    duration = scene[b, SC_DURATION]
    held = min(t, duration)
    after = t > duration
    for k in range(n_obs):
        o = first + OB_SIZE * k
        p, v = positions_at + 3 * k, velocities_at + 3 * k
        if scene[b, o + OB_MOVING] != 0.0:
            arg = scene[b, o + OB_FREQUENCY] * held + scene[b, o + OB_PHASE]
            swing = np.sin(arg) - scene[b, o + OB_SIN_PHASE]
            turn = scene[b, o + OB_FREQUENCY] * np.cos(arg)
            for i in range(3):
                drift = scene[b, o + OB_CENTER + i] + scene[b, o + OB_VELOCITY + i] * held
                w[p + i] = drift + scene[b, o + OB_AMPLITUDE + i] * swing
                w[v + i] = scene[b, o + OB_VELOCITY + i] + scene[b, o + OB_AMPLITUDE + i] * turn
        else:  # no periodic part: the amplitude's terms are exactly zero
            for i in range(3):
                w[p + i] = scene[b, o + OB_CENTER + i] + scene[b, o + OB_VELOCITY + i] * held
                w[v + i] = scene[b, o + OB_VELOCITY + i]
        if after:
            w[v], w[v + 1], w[v + 2] = 0.0, 0.0, 0.0


@njit(cache=True)
def resolve_flange_flat(config, lay, w, ws):
    """The end-effector action map's joint velocity (:class:`pa10_gym.actions.EndEffectorVelocityActions`)
    from the clipped action at ``ws[WS_ACTION]`` and the nominal frames at ``ws[WS_ORIGINS]``,
    ``ws[WS_AXES]``, into ``ws[WS_COMMAND]`` (normalised)."""
    n = lay[LAY_N]
    slopes, nominal = lay[LAY_SLOPES], lay[LAY_NOMINAL]
    limits = nominal + MD_VELOCITY * n
    act, jac, pinv, null = ws[WS_ACTION], ws[WS_JAC], ws[WS_PINV], ws[WS_NULL]
    small = ws[WS_SMALL]
    flange, gram = small + SM_FLANGE, small + SM_GRAM
    origins, axes = ws[WS_ORIGINS], ws[WS_AXES]
    fx, fy, fz = w[origins + 3 * n], w[origins + 3 * n + 1], w[origins + 3 * n + 2]
    for j in range(n):  # the flange's Jacobian: z_j x (p - p_j)
        lx, ly, lz = fx - w[origins + 3 * j], fy - w[origins + 3 * j + 1], fz - w[origins + 3 * j + 2]
        zx, zy, zz = w[axes + 3 * j], w[axes + 3 * j + 1], w[axes + 3 * j + 2]
        w[jac + j], w[jac + n + j], w[jac + 2 * n + j] = zy * lz - zz * ly, zz * lx - zx * lz, zx * ly - zy * lx
    slope, top = config[CF_EE_SLOPE], config[CF_EE_SPEED]
    for i in range(3):
        c = w[act + i]
        w[flange + i] = top * (c * (slope + (1.0 - slope) * c * c))
    for j in range(n):
        c = w[act + 3 + j]
        s = config[slopes + j]
        w[null + j] = c * (s + (1.0 - s) * c * c) * config[limits + j]
    damping_sq = config[CF_DAMPING] * config[CF_DAMPING]
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for j in range(n):
                acc += w[jac + r * n + j] * w[jac + c * n + j]
            w[gram + 3 * r + c] = acc + (damping_sq if r == c else 0.0)
    # (J J^T + lambda^2 I)^-1 J by LU with partial pivoting (as LAPACK's gesv): the transpose of J^+.
    for j in range(3 * n):
        w[pinv + j] = w[jac + j]
    for col in range(3):
        pivot = col
        best = abs(w[gram + 3 * col + col])
        for r in range(col + 1, 3):
            if abs(w[gram + 3 * r + col]) > best:
                best, pivot = abs(w[gram + 3 * r + col]), r
        if pivot != col:
            for c in range(3):
                w[gram + 3 * col + c], w[gram + 3 * pivot + c] = w[gram + 3 * pivot + c], w[gram + 3 * col + c]
            for c in range(n):
                w[pinv + col * n + c], w[pinv + pivot * n + c] = w[pinv + pivot * n + c], w[pinv + col * n + c]
        for r in range(col + 1, 3):
            f = w[gram + 3 * r + col] / w[gram + 3 * col + col]
            for c in range(col + 1, 3):
                w[gram + 3 * r + c] -= f * w[gram + 3 * col + c]
            for c in range(n):
                w[pinv + r * n + c] -= f * w[pinv + col * n + c]
    for r in range(2, -1, -1):
        for c in range(n):
            acc = w[pinv + r * n + c]
            for k in range(r + 1, 3):
                acc -= w[gram + 3 * r + k] * w[pinv + k * n + c]
            w[pinv + r * n + c] = acc / w[gram + 3 * r + r]
    for r in range(3):
        acc = 0.0
        for j in range(n):
            acc += w[jac + r * n + j] * w[null + j]
        w[flange + r] = w[flange + r] - acc
    for j in range(n):
        acc = 0.0
        for r in range(3):
            acc += w[pinv + r * n + j] * w[flange + r]
        w[ws[WS_COMMAND] + j] = (w[null + j] + acc) / config[limits + j]


@njit(cache=True, inline="always")
def clip_unit(a):
    """``(clip(a, -1, 1), 1 if that changed a else 0)``."""
    c = min(max(a, -1.0), 1.0)
    return c, 1 if c != a else 0


@njit(cache=True)
def map_action_flat(config, lay, w, ws, full=None):
    """The action map (:mod:`pa10_gym.actions`): the normalised joint velocity commanded by the
    action at ``ws[WS_APPLIED]`` at the joint readings ``ws[WS_READ_Q]``, into ``ws[WS_COMMAND]``;
    returns the number of action entries outside [-1, 1]. The end-effector mode is compiled in only
    with ``full`` given (:func:`step_envs_full`)."""
    n, m = lay[LAY_N], lay[LAY_ACTION]
    slopes = lay[LAY_SLOPES]
    applied, command, act = ws[WS_APPLIED], ws[WS_COMMAND], ws[WS_ACTION]
    count = 0
    if full is None or config[CF_MODE] == MODE_JOINT:
        for j in range(n):
            c, over = clip_unit(w[applied + j])
            count += over
            s = config[slopes + j]
            w[command + j] = c * (s + (1.0 - s) * c * c)
        return count
    for i in range(m):
        c, over = clip_unit(w[applied + i])
        count += over
        w[act + i] = c
    nominal = lay[LAY_NOMINAL]
    for j in range(n):
        w[ws[WS_ANGLES] + j] = w[ws[WS_READ_Q] + j] + config[nominal + MD_OFFSETS * n + j]
    fk_flat(config, nominal, n, w, ws[WS_ANGLES], ws[WS_ORIGINS], ws[WS_AXES])
    resolve_flange_flat(config, lay, w, ws)
    return count


@njit(cache=True)
def measure_flat(lay, config, links, scene, b, state, t, w, ws):
    """The simulated arm at state row ``b``'s ``q`` and the scene at ``t`` [s]: writes the target,
    the flange position and the clearances (``+inf`` in padding) into the state row, the obstacle
    centres and velocities, the target velocity and the clearance vectors (zero in padding) into
    the scratch; returns ``(min clearance, tracking error)``."""
    n, n_links, n_obs, n_harm = lay[LAY_N], lay[LAY_LINKS], lay[LAY_OBS], lay[LAY_HARMONICS]
    true = lay[LAY_TRUE]
    first = SC_HARMONICS + 6 * n_harm
    x, y, z, vx, vy, vz = trajectory_scalars(scene, b, n_harm, t)
    target, small = lay[LAY_TARGET], ws[WS_SMALL] + SM_TARGET_VELOCITY
    state[b, target], state[b, target + 1], state[b, target + 2] = x, y, z
    w[small], w[small + 1], w[small + 2] = vx, vy, vz
    positions, vectors = ws[WS_POSITIONS], ws[WS_VECTORS]
    obstacles_flat(scene, b, first, n_obs, t, w, positions, ws[WS_VELOCITIES])
    q, angles = lay[LAY_Q], ws[WS_ANGLES]
    for j in range(n):
        w[angles + j] = state[b, q + j] + config[true + MD_OFFSETS * n + j]
    origins = ws[WS_ORIGINS]
    fk_flat(config, true, n, w, angles, origins, ws[WS_AXES])
    radii = true + MD_RADII * n
    clearance = lay[LAY_CLEARANCE]
    smallest = np.inf
    for link in range(n_links):
        s0, e0 = origins + 3 * links[link], origins + 3 * links[n_links + link]
        sx, sy, sz = w[s0], w[s0 + 1], w[s0 + 2]
        ex, ey, ez = w[e0], w[e0 + 1], w[e0 + 2]
        link_radius = config[radii + link]
        for k in range(n_obs):
            ob = first + OB_SIZE * k
            v = vectors + 3 * (link * n_obs + k)
            if scene[b, ob + OB_MASK] == 0.0:  # an empty slot: no clearance, zero vector
                state[b, clearance + link * n_obs + k] = np.inf
                w[v], w[v + 1], w[v + 2] = 0.0, 0.0, 0.0
                continue
            p = positions + 3 * k
            _, _, clear, nx, ny, nz = pair_scalars(
                sx, sy, sz, ex, ey, ez, w[p], w[p + 1], w[p + 2], link_radius, scene[b, ob + OB_RADIUS]
            )
            state[b, clearance + link * n_obs + k] = clear
            smallest = min(smallest, clear)
            w[v], w[v + 1], w[v + 2] = clear * nx, clear * ny, clear * nz
    ee = lay[LAY_EE]
    fx, fy, fz = w[origins + 3 * n], w[origins + 3 * n + 1], w[origins + 3 * n + 2]
    state[b, ee], state[b, ee + 1], state[b, ee + 2] = fx, fy, fz
    ex, ey, ez = x - fx, y - fy, z - fz
    return smallest, np.sqrt(ex * ex + ey * ey + ez * ez)


@njit(cache=True)
def observe_flat(lay, config, links, scene, b, state, phase, noise, w, ws, observation, full=None):
    """Env ``b``'s observation (float32 row of ``observation``), after :func:`measure_flat`: the
    simulated arm's own, or, where the nominal model, sensor noise or hidden obstacle velocities
    make the controller's view differ, the nominal model's view of the (noisy) encoder and obstacle
    readings (compiled in only with ``full`` given). Layout of :mod:`pa10_gym.observation`."""
    n, n_links, n_obs, n_harm = lay[LAY_N], lay[LAY_LINKS], lay[LAY_OBS], lay[LAY_HARMONICS]
    first = SC_HARMONICS + 6 * n_harm
    q, jv, target = lay[LAY_Q], lay[LAY_JV], lay[LAY_TARGET]
    read_q, read_positions, velocities = ws[WS_READ_Q], ws[WS_READ_POSITIONS], ws[WS_VELOCITIES]
    vectors, small = ws[WS_VECTORS], ws[WS_SMALL] + SM_TARGET_VELOCITY
    truth = full is None or config[CF_TRUTH] != 0.0
    sigma = config[CF_NOISE]
    for j in range(n):
        w[read_q + j] = state[b, q + j] + sigma * noise[b, j] if sigma > 0.0 else state[b, q + j]
    positions = ws[WS_POSITIONS]
    for i in range(3 * n_obs):
        w[read_positions + i] = w[positions + i] + sigma * noise[b, n + i] if sigma > 0.0 else w[positions + i]
    ee = lay[LAY_EE]
    fx, fy, fz = state[b, ee], state[b, ee + 1], state[b, ee + 2]
    if full is not None and not truth:  # the nominal model at the readings
        nominal, angles, origins = lay[LAY_NOMINAL], ws[WS_ANGLES], ws[WS_ORIGINS]
        for j in range(n):
            w[angles + j] = w[read_q + j] + config[nominal + MD_OFFSETS * n + j]
        fk_flat(config, nominal, n, w, angles, origins, ws[WS_AXES])
        fx, fy, fz = w[origins + 3 * n], w[origins + 3 * n + 1], w[origins + 3 * n + 2]
        radii = nominal + MD_RADII * n
        for link in range(n_links):
            s0, e0 = origins + 3 * links[link], origins + 3 * links[n_links + link]
            for k in range(n_obs):
                v = vectors + 3 * (link * n_obs + k)
                ob = first + OB_SIZE * k
                if scene[b, ob + OB_MASK] == 0.0:
                    w[v], w[v + 1], w[v + 2] = 0.0, 0.0, 0.0
                    continue
                p = read_positions + 3 * k
                _, _, clear, nx, ny, nz = pair_scalars(
                    w[s0], w[s0 + 1], w[s0 + 2], w[e0], w[e0 + 1], w[e0 + 2], w[p], w[p + 1], w[p + 2],
                    config[radii + link], scene[b, ob + OB_RADIUS],
                )  # fmt: skip
                w[v], w[v + 1], w[v + 2] = clear * nx, clear * ny, clear * nz
    show_velocity = truth or config[CF_SHOW_VELOCITY] != 0.0
    row = observation[b]
    for j in range(n):
        row[j] = w[read_q + j]
        row[n + j] = state[b, jv + j]
    h = 2 * n
    tx, ty, tz = state[b, target], state[b, target + 1], state[b, target + 2]
    row[h], row[h + 1], row[h + 2] = fx, fy, fz
    row[h + 3], row[h + 4], row[h + 5] = tx, ty, tz
    row[h + 6], row[h + 7], row[h + 8] = w[small], w[small + 1], w[small + 2]
    row[h + 9], row[h + 10], row[h + 11] = tx - fx, ty - fy, tz - fz
    h += 12
    size = 8 + 3 * n_links
    for k in range(n_obs):
        o = h + k * size
        ob = first + OB_SIZE * k
        present = scene[b, ob + OB_MASK] != 0.0
        for i in range(3):
            row[o + i] = w[read_positions + 3 * k + i] if present else 0.0
            row[o + 3 + i] = w[velocities + 3 * k + i] if (present and show_velocity) else 0.0
        row[o + 6] = scene[b, ob + OB_RADIUS]
        row[o + 7] = 1.0 if present else 0.0
        for link in range(n_links):
            v = vectors + 3 * (link * n_obs + k)
            row[o + 8 + 3 * link], row[o + 9 + 3 * link], row[o + 10 + 3 * link] = w[v], w[v + 1], w[v + 2]
    row[row.shape[0] - 1] = phase


@njit(cache=True)
def step_env(advance, b, lay, config, links, scene, state, action, noise, observation, w, ws, full=None):
    """Env ``b``'s reset (not ``advance``: its state's ``q`` measured at ``t = 0``) or control step
    (``advance``: ``frame_skip`` simulation periods of the action that takes effect now, the
    rewards of the periods added up), into its rows of ``state`` and ``observation``: the MDP of
    :meth:`pa10_gym.simulation.Simulation.step`. ``w``: a scratch row, ``ws``: its offsets; ``full``
    given compiles the end-effector action map and the nominal model's observation in."""
    n, m = lay[LAY_N], lay[LAY_ACTION]
    latency = lay[LAY_LATENCY]
    q, jv, sv = lay[LAY_Q], lay[LAY_JV], lay[LAY_SCALARS]
    danger_distance, contact = config[CF_DANGER], config[CF_CONTACT]
    terminate = config[CF_TERMINATE] != 0.0
    if not advance:
        for j in range(n):
            state[b, jv + j] = 0.0
        smallest, error = measure_flat(lay, config, links, scene, b, state, 0.0, w, ws)
        state[b, sv + SV_ERROR], state[b, sv + SV_MIN_CLEARANCE] = error, smallest
        state[b, sv + SV_COST] = 1.0 if smallest < danger_distance else 0.0
        for i in range(SV_TIME, N_STATE_SCALARS):
            state[b, sv + i] = 0.0  # time, terms, reward, the flags, the count and the steps
        state[b, sv + SV_COLLISION] = 1.0 if smallest <= contact else 0.0
        observe_flat(lay, config, links, scene, b, state, 0.0, noise, w, ws, observation, full)
        return
    # The action that takes effect now: the oldest in the queue (the given one without latency).
    applied = ws[WS_APPLIED]
    if latency == 0:
        for i in range(m):
            w[applied + i] = action[b * m + i]
    else:
        pending = lay[LAY_PENDING]
        for i in range(m):
            w[applied + i] = state[b, pending + i]
        for i in range((latency - 1) * m):
            state[b, pending + i] = state[b, pending + m + i]
        for i in range(m):
            state[b, pending + (latency - 1) * m + i] = action[b * m + i]
    true = lay[LAY_TRUE]
    limits, position_limits = true + MD_VELOCITY * n, true + MD_POSITION * n
    reward_params = config[lay[LAY_REWARD] : lay[LAY_REWARD] + N_REWARD_PARAMETERS]
    command, clipped, previous, read_q = ws[WS_COMMAND], ws[WS_CLIPPED], ws[WS_PREVIOUS], ws[WS_READ_Q]
    terms = ws[WS_SMALL] + SM_TERMS
    steps = state[b, sv + SV_STEPS] + 1.0
    state[b, sv + SV_STEPS] = steps
    periods = int(config[CF_FRAME_SKIP])
    dt = config[CF_DT]
    duration, horizon = scene[b, SC_DURATION], scene[b, SC_HORIZON]
    first = (steps - 1.0) * periods  # simulation periods before this control step
    danger = 0.0
    total = 0.0
    for i in range(N_REWARD_TERMS):
        state[b, sv + SV_TERMS + i] = 0.0
    mapped = 0
    t = phase = error = 0.0
    smallest = np.inf
    n_clipped = 0
    hit = collision = False
    for i in range(periods):
        t = (first + i + 1.0) * dt
        forfeited = max(horizon - (first + i + 1.0) + 1.0, 1.0) if terminate else 0.0
        phase = min(t, duration) / duration
        for j in range(n):
            w[read_q + j] = state[b, q + j]
        count = map_action_flat(config, lay, w, ws, full)
        if i == 0:
            mapped = count
        # Zero-order hold of the normalised velocity, stopped at the position limits.
        n_clipped = 0
        hit = False
        for j in range(n):
            c, over = clip_unit(w[command + j])
            n_clipped += over
            w[clipped + j] = c
            limit_j = config[limits + j]
            commanded = c * limit_j
            here = state[b, q + j]
            free = here + dt * commanded
            limit = config[position_limits + j]
            nxt = min(max(free, -limit), limit)
            w[previous + j] = state[b, jv + j] / limit_j
            if nxt != free:
                hit = True
                state[b, jv + j] = (nxt - here) / dt
            else:
                state[b, jv + j] = commanded
            state[b, q + j] = nxt
        smallest, error = measure_flat(lay, config, links, scene, b, state, t, w, ws)
        collision = smallest <= contact
        reward_terms_into(
            reward_params, error, smallest, w[clipped : clipped + n], w[previous : previous + n], hit, collision,
            forfeited, w[terms : terms + N_REWARD_TERMS],
        )  # fmt: skip
        reward = 0.0
        for k in range(N_REWARD_TERMS):
            reward += w[terms + k]
        danger += 1.0 if smallest < danger_distance else 0.0
        if collision and terminate:  # a period that ends in a collision is worth its own terms alone
            for k in range(N_REWARD_TERMS):
                state[b, sv + SV_TERMS + k] = w[terms + k]
            total = reward
            danger += periods - 1 - i  # the periods it forfeits count as danger time
            break
        for k in range(N_REWARD_TERMS):
            state[b, sv + SV_TERMS + k] = state[b, sv + SV_TERMS + k] + w[terms + k]
        total = total + reward
    state[b, sv + SV_ERROR], state[b, sv + SV_MIN_CLEARANCE] = error, smallest
    state[b, sv + SV_COST] = danger / periods
    state[b, sv + SV_TIME] = t
    state[b, sv + SV_REWARD] = total
    state[b, sv + SV_COLLISION] = 1.0 if collision else 0.0
    state[b, sv + SV_LIMIT_HIT] = 1.0 if hit else 0.0
    state[b, sv + SV_CLIPPED] = n_clipped + mapped
    state[b, sv + SV_TERMINATED] = 1.0 if (collision and terminate) else 0.0
    observe_flat(lay, config, links, scene, b, state, phase, noise, w, ws, observation, full)


@njit(cache=True)
def all_finite(values):
    """Whether every entry of the 1-D array ``values`` is finite."""
    for i in range(values.shape[0]):
        if not np.isfinite(values[i]):
            return False
    return True


@njit(cache=True)
def step_envs(advance, index, lay, config, links, scene, state, action, noise, observation, scratch):
    """:func:`step_env` of the envs ``index`` in turn, with one scratch row (``scratch`` ``(1, W)``):
    the joint-velocity action map and the simulated arm's own observation (no model error, sensor
    noise or hidden obstacle velocity; :func:`step_envs_full` for those).

    Returns ``False`` (and changes nothing) when an action entry is not finite, else ``True``."""
    if advance and not all_finite(action):
        return False
    ws = lay[N_LAYOUT:]
    w = scratch[0]
    for i in range(index.shape[0]):
        step_env(advance, index[i], lay, config, links, scene, state, action, noise, observation, w, ws)
    return True


@njit(cache=True)
def step_envs_full(advance, index, lay, config, links, scene, state, action, noise, observation, scratch):
    """:func:`step_envs` with every action mode and observation: the end-effector action map and the
    nominal model's view of noisy readings as ``config`` says."""
    if advance and not all_finite(action):
        return False
    ws = lay[N_LAYOUT:]
    w = scratch[0]
    for i in range(index.shape[0]):
        step_env(advance, index[i], lay, config, links, scene, state, action, noise, observation, w, ws, True)
    return True


@njit(cache=True, parallel=True)
def step_envs_threaded(advance, index, lay, config, links, scene, state, action, noise, observation, scratch):
    """:func:`step_envs` over threads (``prange`` over the envs), one scratch row per env (``scratch``
    ``(N, W)``); the same per-env arithmetic, so the same results."""
    if advance and not all_finite(action):
        return False
    ws = lay[N_LAYOUT:]
    for i in prange(index.shape[0]):
        b = index[i]
        step_env(advance, b, lay, config, links, scene, state, action, noise, observation, scratch[b], ws)
    return True


@njit(cache=True, parallel=True)
def step_envs_full_threaded(advance, index, lay, config, links, scene, state, action, noise, observation, scratch):
    """:func:`step_envs_full` over threads, as :func:`step_envs_threaded`."""
    if advance and not all_finite(action):
        return False
    ws = lay[N_LAYOUT:]
    for i in prange(index.shape[0]):
        b = index[i]
        step_env(advance, b, lay, config, links, scene, state, action, noise, observation, scratch[b], ws, True)
    return True
