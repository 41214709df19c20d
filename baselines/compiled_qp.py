"""Compiled kernels of the controllers: the QP data of every scheme, the annealing network and the
dual network, each advanced by implicit substeps solved with semismooth Newton.

As in :mod:`pa10_gym.compiled_step`, every kernel takes a flat batch (leading axis ``N``) of
C-contiguous float64 / int64 / bool arrays so that it compiles once. The Python classes of
:mod:`baselines.formulations`, :mod:`baselines.annealing` and :mod:`baselines.dual_network`
reshape their data to this form and call these kernels.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from pa10_gym.compiled_step import fk_flat, fk_into, pair_proximity_into, pair_scalars, point_jacobian_into

__all__ = [
    "BOUNDS_FOLDED",
    "BOUNDS_NONE",
    "BOUNDS_VELOCITY",
    "SCHEME_CODES",
    "advance_annealing",
    "advance_annealing_qp",
    "advance_dual",
    "annealing_field_of_state",
    "network_fields",
    "obstacle_row_weights",
    "qp_residuals",
    "solve_linear",
    "stack_penalty_rows",
    "velocity_bounds",
    "velocity_qp_data",
]

#: Integer code of each scheme in :func:`velocity_qp_data`.
SCHEME_CODES = {"tracking": 0, "escape": 1, "halfspace": 2, "octant": 3}
#: Velocity-bound modes of :func:`velocity_qp_data`: none, the velocity limits, limits folded in.
BOUNDS_NONE, BOUNDS_VELOCITY, BOUNDS_FOLDED = 0, 1, 2


# ----------------------------------------------------------------------------------------------
# QP data
# ----------------------------------------------------------------------------------------------
@njit(cache=True)
def joint_bounds(q, velocity_limit, position_limit, mode, gain):
    """``(eta-, eta+)`` of one joint at position ``q`` [rad] under a bounds ``mode``: none (infinite),
    the velocity limit, or the position limit folded in with ``gain`` (``eta+ = min(v+, k (q+ - q))``,
    ``eta- = max(v-, k (q- - q))``, ordered so that ``eta- <= eta+`` beyond a limit)."""
    if mode == BOUNDS_NONE:
        return -np.inf, np.inf
    if mode == BOUNDS_VELOCITY:
        return -velocity_limit, velocity_limit
    hi = min(max(gain * (position_limit - q), -velocity_limit), velocity_limit)
    lo = min(max(gain * (-position_limit - q), -velocity_limit), velocity_limit)
    return min(lo, hi), max(lo, hi)


@njit(cache=True)
def velocity_bounds(q, velocity_limits, position_limits, mode, gain):
    """:func:`joint_bounds` of configurations ``(N, n)``: ``(lower, upper)``, each ``(N, n)``."""
    count, n = q.shape
    lower = np.empty((count, n))
    upper = np.empty((count, n))
    for b in range(count):
        for j in range(n):
            lower[b, j], upper[b, j] = joint_bounds(q[b, j], velocity_limits[j], position_limits[j], mode, gain)
    return lower, upper


@njit(cache=True)
def velocity_qp_data(
    scheme,
    q,
    target_position,
    target_velocity,
    obstacle_positions,
    obstacle_velocities,
    obstacle_radii,
    obstacle_mask,
    cos_alpha,
    sin_alpha,
    dh_d,
    link_start,
    link_end,
    link_frames,
    link_radii,
    velocity_limits,
    position_limits,
    danger_distance,
    feedback_gain,
    escape_speed,
    use_obstacle_velocity,
    bounds_mode,
    joint_limit_gain,
    min_distance,
    min_escape_gain,
):
    """Kinematics, critical points and the rows of a scheme's QP for ``N`` states.

    Args:
        scheme: a code of :data:`SCHEME_CODES`.
        q: ``(N, n)`` [rad]; target_position, target_velocity: ``(N, 3)``.
        obstacle_positions, obstacle_velocities: ``(N, K, 3)``; obstacle_radii: ``(N, K)``;
            obstacle_mask: ``(N, K)`` bool.
        cos_alpha, sin_alpha, dh_d: DH data ``(n,)``; link_start, link_end, link_frames: ``(L,)``
            int64; link_radii: ``(L,)``; velocity_limits, position_limits: ``(n,)``.
        danger_distance, feedback_gain, escape_speed: as in ``FormulationOptions``.
        use_obstacle_velocity: whether obstacle velocities enter the rows.
        bounds_mode: :data:`BOUNDS_NONE`, :data:`BOUNDS_VELOCITY` or :data:`BOUNDS_FOLDED`.
        joint_limit_gain: ``k`` [1/s] of the folded bounds.
        min_distance, min_escape_gain: the formulation's thresholds.

    Returns:
        A tuple ``(origins, axes, rotations, jac_e, closest, s, distance, clearance, direction,
        jac_c, in_zone, degenerate, immovable, v_obs, eq_matrix, eq_target, eq_active, in_matrix,
        in_bound, in_active, lower, upper)`` with the shapes of ``VelocityQP`` flattened to ``N``.
    """
    count, n = q.shape
    n_links, n_obs = link_start.shape[0], obstacle_positions.shape[1]
    n_pairs = n_links * n_obs
    origins = np.empty((count, n + 1, 3))
    axes = np.empty((count, n + 1, 3))
    rotations = np.empty((count, n + 1, 3, 3))
    jac_e = np.empty((count, 3, n))
    closest = np.empty((count, n_links, n_obs, 3))
    s = np.empty((count, n_links, n_obs))
    distance = np.empty((count, n_links, n_obs))
    clearance = np.empty((count, n_links, n_obs))
    direction = np.empty((count, n_links, n_obs, 3))
    jac_c = np.empty((count, n_links, n_obs, 3, n))
    in_zone = np.zeros((count, n_links, n_obs), dtype=np.bool_)
    degenerate = np.zeros((count, n_links, n_obs), dtype=np.bool_)
    immovable = np.zeros((count, n_links, n_obs), dtype=np.bool_)
    v_obs = np.zeros((count, n_obs, 3))
    n_eq = 3 + (3 * n_pairs if scheme == 1 else 0)
    n_in = n_pairs if scheme == 2 else (3 * n_pairs if scheme == 3 else 0)
    eq_matrix = np.zeros((count, n_eq, n))
    eq_target = np.zeros((count, n_eq))
    eq_active = np.zeros((count, n_eq), dtype=np.bool_)
    in_matrix = np.zeros((count, n_in, n))
    in_bound = np.zeros((count, n_in))
    in_active = np.zeros((count, n_in), dtype=np.bool_)
    lower = np.empty((count, n))
    upper = np.empty((count, n))
    buf = np.empty(6)
    for b in range(count):
        fk_into(q[b], cos_alpha, sin_alpha, dh_d, origins[b], axes[b], rotations[b])
        point_jacobian_into(origins[b], axes[b], origins[b, n], n, jac_e[b])
        for i in range(3):
            ee = origins[b, n, i]
            eq_target[b, i] = target_velocity[b, i] + feedback_gain * (target_position[b, i] - ee)
            eq_active[b, i] = True
            for j in range(n):
                eq_matrix[b, i, j] = jac_e[b, i, j]
        for k in range(n_obs):
            if obstacle_mask[b, k] and use_obstacle_velocity:
                for i in range(3):
                    v_obs[b, k, i] = obstacle_velocities[b, k, i]
        for link in range(n_links):
            start, end = origins[b, link_start[link]], origins[b, link_end[link]]
            frame = link_frames[link]
            for k in range(n_obs):
                point = closest[b, link, k]
                pair_proximity_into(
                    start, end, link_radii[link], obstacle_positions[b, k], obstacle_radii[b, k], point, buf
                )
                s[b, link, k] = buf[0]
                distance[b, link, k] = buf[1]
                clearance[b, link, k] = buf[2]
                nx, ny, nz = buf[3], buf[4], buf[5]
                direction[b, link, k, 0] = nx
                direction[b, link, k, 1] = ny
                direction[b, link, k, 2] = nz
                jac = jac_c[b, link, k]
                point_jacobian_into(origins[b], axes[b], point, frame, jac)
                zone = obstacle_mask[b, k] and buf[2] < danger_distance
                if not zone:
                    continue
                gain_sq = 0.0
                for j in range(n):
                    g = nx * jac[0, j] + ny * jac[1, j] + nz * jac[2, j]
                    gain_sq += g * g
                if np.sqrt(gain_sq) < min_escape_gain:
                    immovable[b, link, k] = True
                else:
                    in_zone[b, link, k] = True
                degenerate[b, link, k] = buf[1] < min_distance
                if not in_zone[b, link, k]:
                    continue
                p = link * n_obs + k
                vx, vy, vz = v_obs[b, k, 0], v_obs[b, k, 1], v_obs[b, k, 2]
                if scheme == 1:
                    tx, ty, tz = escape_speed * nx + vx, escape_speed * ny + vy, escape_speed * nz + vz
                    for i in range(3):
                        row = 3 + 3 * p + i
                        eq_active[b, row] = True
                        for j in range(n):
                            eq_matrix[b, row, j] = jac[i, j]
                    eq_target[b, 3 + 3 * p] = tx
                    eq_target[b, 3 + 3 * p + 1] = ty
                    eq_target[b, 3 + 3 * p + 2] = tz
                elif scheme == 2:
                    scale = max(buf[1], min_distance)
                    ox, oy, oz = -scale * nx, -scale * ny, -scale * nz  # O - C
                    in_active[b, p] = True
                    for j in range(n):
                        in_matrix[b, p, j] = ox * jac[0, j] + oy * jac[1, j] + oz * jac[2, j]
                    in_bound[b, p] = ox * vx + oy * vy + oz * vz
                elif scheme == 3:
                    for i in range(3):
                        sign = -np.sign(direction[b, link, k, i])
                        row = 3 * p + i
                        nonzero = False
                        for j in range(n):
                            value = sign * jac[i, j]
                            in_matrix[b, row, j] = value
                            nonzero |= value != 0.0
                        in_bound[b, row] = sign * v_obs[b, k, i]
                        in_active[b, row] = nonzero
        for j in range(n):
            lower[b, j], upper[b, j] = joint_bounds(
                q[b, j], velocity_limits[j], position_limits[j], bounds_mode, joint_limit_gain
            )
    return (
        origins,
        axes,
        rotations,
        jac_e,
        closest,
        s,
        distance,
        clearance,
        direction,
        jac_c,
        in_zone,
        degenerate,
        immovable,
        v_obs,
        eq_matrix,
        eq_target,
        eq_active,
        in_matrix,
        in_bound,
        in_active,
        lower,
        upper,
    )


@njit(cache=True)
def qp_residuals(eq_matrix, eq_target, eq_active, in_matrix, in_bound, in_active, lower, upper, x):
    """Largest violations ``(equality, inequality, bounds)``, each ``(N,)``, of ``x`` ``(N, n)`` in
    the active rows of ``N`` QPs (NaN propagates as in :func:`numpy.max`)."""
    count, n = x.shape
    equality = np.zeros(count)
    inequality = np.zeros(count)
    bounds = np.zeros(count)
    for b in range(count):
        for r in range(eq_matrix.shape[1]):
            if eq_active[b, r]:
                v = -eq_target[b, r]
                for j in range(n):
                    v += eq_matrix[b, r, j] * x[b, j]
                equality[b] = nan_max(equality[b], v)
        for r in range(in_matrix.shape[1]):
            if in_active[b, r]:
                v = -in_bound[b, r]
                for j in range(n):
                    v += in_matrix[b, r, j] * x[b, j]
                inequality[b] = nan_max(inequality[b], v if v != v else max(v, 0.0))
        for j in range(n):
            v = max(lower[b, j] - x[b, j], x[b, j] - upper[b, j])
            if x[b, j] != x[b, j]:
                v = x[b, j]
            bounds[b] = nan_max(bounds[b], v if v != v else max(v, 0.0))
    return equality, inequality, bounds


# ----------------------------------------------------------------------------------------------
# Linear algebra
# ----------------------------------------------------------------------------------------------
@njit(cache=True)
def nan_max(worst, x):
    """``max(worst, |x|)`` that propagates NaN (as :func:`numpy.max` does)."""
    a = abs(x)
    return a if (a > worst or a != a) else worst


@njit(cache=True)
def min_norm_solve(matrix, rhs):
    """Minimum-norm least-squares solution of ``matrix x = rhs`` (``(m, m)``) by a one-sided Jacobi
    SVD ``matrix = U S V^T``: ``x = sum_i v_i (u_i . rhs) / s_i`` over ``s_i > m eps s_max``."""
    m = rhs.shape[0]
    a = matrix.copy()
    v = np.zeros((m, m))
    for i in range(m):
        v[i, i] = 1.0
    eps = np.finfo(np.float64).eps
    for _sweep in range(60):
        rotated = False
        for p in range(m - 1):
            for q in range(p + 1, m):
                alpha = beta = gamma = 0.0
                for i in range(m):
                    alpha += a[i, p] * a[i, p]
                    beta += a[i, q] * a[i, q]
                    gamma += a[i, p] * a[i, q]
                if gamma == 0.0 or abs(gamma) <= eps * np.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = np.sign(zeta) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta)) if zeta != 0.0 else 1.0
                c = 1.0 / np.sqrt(1.0 + t * t)
                sn = c * t
                for i in range(m):
                    ap, aq = a[i, p], a[i, q]
                    a[i, p], a[i, q] = c * ap - sn * aq, sn * ap + c * aq
                    vp, vq = v[i, p], v[i, q]
                    v[i, p], v[i, q] = c * vp - sn * vq, sn * vp + c * vq
        if not rotated:
            break
    sigma = np.empty(m)
    for j in range(m):
        acc = 0.0
        for i in range(m):
            acc += a[i, j] * a[i, j]
        sigma[j] = np.sqrt(acc)
    cutoff = m * eps * sigma.max()
    x = np.zeros(m)
    for j in range(m):
        if sigma[j] > cutoff:
            coefficient = 0.0
            for i in range(m):
                coefficient += a[i, j] * rhs[i]  # (u_j . rhs) s_j, with u_j = a_j / s_j
            coefficient /= sigma[j] * sigma[j]
            for i in range(m):
                x[i] += v[i, j] * coefficient
    return x


@njit(cache=True)
def solve_linear_into(matrix, rhs, x, work):
    """``matrix^-1 rhs`` into ``x`` ``(m,)`` by Gaussian elimination with partial pivoting, with ``work``
    ``(m, m)`` for the factors (``matrix`` is left untouched; no allocation unless a pivot is exactly
    zero, where ``x`` gets the minimum-norm least-squares solution, :func:`min_norm_solve`)."""
    m = rhs.shape[0]
    for r in range(m):
        x[r] = rhs[r]
        for c in range(m):
            work[r, c] = matrix[r, c]
    for col in range(m):
        pivot = col
        best = abs(work[col, col])
        for r in range(col + 1, m):
            v = abs(work[r, col])
            if v > best:
                best, pivot = v, r
        if best == 0.0:
            fallback = min_norm_solve(matrix, rhs)
            for r in range(m):
                x[r] = fallback[r]
            return
        if pivot != col:
            for c in range(m):
                work[col, c], work[pivot, c] = work[pivot, c], work[col, c]
            x[col], x[pivot] = x[pivot], x[col]
        inv = 1.0 / work[col, col]
        for r in range(col + 1, m):
            f = work[r, col] * inv
            if f != 0.0:
                for c in range(col + 1, m):
                    work[r, c] -= f * work[col, c]
                x[r] -= f * x[col]
    for r in range(m - 1, -1, -1):
        acc = x[r]
        for c in range(r + 1, m):
            acc -= work[r, c] * x[c]
        x[r] = acc / work[r, r]


@njit(cache=True)
def solve_linear(matrix, rhs):
    """``matrix^-1 rhs`` (``matrix`` ``(m, m)``, ``rhs`` ``(m,)``) as a new array: :func:`solve_linear_into`
    with its output and factors allocated."""
    m = rhs.shape[0]
    x = np.empty(m)
    solve_linear_into(matrix, rhs, x, np.empty((m, m)))
    return x


# ----------------------------------------------------------------------------------------------
# The annealing network
# ----------------------------------------------------------------------------------------------
@njit(cache=True)
def row_weight(active, clearance, eq11, gamma, danger_distance, min_clearance):
    """Weight of one inequality row: 1 (eq. 10) or ``gamma ln(d_T / max(c, c_min))`` floored at 0 (eq. 11)."""
    if not active:
        return 0.0
    if not eq11:
        return 1.0
    ratio = danger_distance / max(clearance, min_clearance)
    return gamma * np.log(max(ratio, 1.0))


@njit(cache=True)
def obstacle_row_weights(active, clearance, eq11, gamma, danger_distance, min_clearance):
    """:func:`row_weight` of rows ``(N, I)``."""
    out = np.zeros(active.shape)
    for b in range(active.shape[0]):
        for i in range(active.shape[1]):
            out[b, i] = row_weight(active[b, i], clearance[b, i], eq11, gamma, danger_distance, min_clearance)
    return out


@njit(cache=True)
def stack_penalty_rows(
    eq_matrix, eq_target, eq_active, in_matrix, in_bound, in_active, in_clearance, eq11, gamma, d_t, c_min
):
    """Rows ``[A; G]`` ``(N, E + I, n)``, right-hand sides and weights ``(N, E + I)`` of the network."""
    count, n_eq, n = eq_matrix.shape
    n_in = in_matrix.shape[1]
    matrix = np.empty((count, n_eq + n_in, n))
    target = np.empty((count, n_eq + n_in))
    weight = np.empty((count, n_eq + n_in))
    for b in range(count):
        for r in range(n_eq):
            for j in range(n):
                matrix[b, r, j] = eq_matrix[b, r, j]
            target[b, r] = eq_target[b, r]
            weight[b, r] = 1.0 if eq_active[b, r] else 0.0
        for r in range(n_in):
            for j in range(n):
                matrix[b, n_eq + r, j] = in_matrix[b, r, j]
            target[b, n_eq + r] = in_bound[b, r]
            weight[b, n_eq + r] = row_weight(in_active[b, r], in_clearance[b, r], eq11, gamma, d_t, c_min)
    return matrix, target, weight


@njit(cache=True)
def field_into(
    matrix, target, weight, always, lower, upper, u, alpha, floor, violation, active, weighted, offset, out, rows=-1
):
    """The network's field at ``u`` ``(n,)`` for one state's rows ``(P, n)`` (the first ``rows`` of them
    where ``rows >= 0``).

    Writes ``violation``, ``active``, ``weighted`` (``w h(violation)``, ``(P,)``), ``offset``
    (``h(u - eta+) - h(eta- - u)``, ``(n,)``) and ``out[:n] = grad p``, ``out[n:] = F(u)``;
    returns ``p(u)``.
    """
    n_rows, n = matrix.shape
    if rows >= 0:
        n_rows = rows
    energy_rows = 0.0
    for j in range(n):
        out[j] = 0.0
    for r in range(n_rows):
        w = weight[r]
        v = -target[r]
        for j in range(n):
            v += matrix[r, j] * u[j]
        violation[r] = v
        act = v > 0.0 or always[r]
        active[r] = act
        wv = w * v if act else 0.0
        weighted[r] = wv
        energy_rows += wv * v
        if wv != 0.0:
            for j in range(n):
                out[j] += wv * matrix[r, j]
    energy_box = 0.0
    for j in range(n):
        o = u[j] - min(max(u[j], lower[j]), upper[j])
        offset[j] = o
        energy_box += o * o
        out[j] += o
    energy = 0.5 * (energy_rows + energy_box)
    scale = -alpha * (energy + floor)
    for j in range(n):
        out[n + j] = scale * u[j] - out[j]
    return energy


@njit(cache=True)
def stiffness_into(matrix, weight, active, offset, u, gradient, energy, alpha, floor, out, rows=-1):
    """``-dF/du = alpha ((p + floor) I + u grad p^T) + sum_active w_r a_r a_r^T + D_bounds`` into ``out`` ``(n, n)``
    (the first ``rows`` rows where ``rows >= 0``)."""
    n_rows, n = matrix.shape
    if rows >= 0:
        n_rows = rows
    for i in range(n):
        for j in range(n):
            out[i, j] = alpha * u[i] * gradient[j]
        out[i, i] += alpha * (energy + floor) + (1.0 if offset[i] != 0.0 else 0.0)
    for r in range(n_rows):
        w = weight[r]
        if w == 0.0 or not active[r]:
            continue
        for i in range(n):
            wi = w * matrix[r, i]
            if wi != 0.0:
                for j in range(n):
                    out[i, j] += wi * matrix[r, j]


@njit(cache=True)
def network_fields(matrix, target, weight, always, lower, upper, u, alpha, floor):
    """Batched :func:`field_into` and :func:`stiffness_into` for ``N`` states.

    Returns:
        ``(energy (N,), gradient (N, n), field (N, n), violation (N, P), active (N, P),
        offset (N, n), stiffness (N, n, n))``.
    """
    count, n_rows, n = matrix.shape
    energy = np.empty(count)
    gradient = np.empty((count, n))
    field = np.empty((count, n))
    violation = np.empty((count, n_rows))
    active = np.empty((count, n_rows), dtype=np.bool_)
    weighted = np.empty(n_rows)
    offset = np.empty((count, n))
    stiffness = np.empty((count, n, n))
    out = np.empty(2 * n)
    for b in range(count):
        energy[b] = field_into(
            matrix[b], target[b], weight[b], always, lower[b], upper[b], u[b], alpha, floor,
            violation[b], active[b], weighted, offset[b], out, -1,
        )  # fmt: skip
        for j in range(n):
            gradient[b, j] = out[j]
            field[b, j] = out[n + j]
        stiffness_into(
            matrix[b], weight[b], active[b], offset[b], u[b], gradient[b], energy[b], alpha, floor, stiffness[b], -1
        )
    return energy, gradient, field, violation, active, offset, stiffness


@njit(cache=True)
def advance_annealing_qp(
    eq_matrix, eq_target, eq_active, in_matrix, in_bound, in_active, in_clearance, eq11, gamma, d_t, c_min,
    lower, upper, u0, coefficients, alpha, floor, tol, max_iterations,
):  # fmt: skip
    """:func:`advance_annealing` on a QP's rows, stacked and weighted by :func:`stack_penalty_rows` first."""
    matrix, target, weight = stack_penalty_rows(
        eq_matrix, eq_target, eq_active, in_matrix, in_bound, in_active, in_clearance, eq11, gamma, d_t, c_min
    )
    always = np.zeros(matrix.shape[1], dtype=np.bool_)
    for r in range(eq_matrix.shape[1]):
        always[r] = True
    return advance_annealing(
        matrix, target, weight, always, lower, upper, u0, coefficients, alpha, floor, tol, max_iterations
    )


@njit(cache=True)
def substep_start(y, y_previous, a_now, a_previous, known):
    """Start an implicit substep: ``known = a y_k - b y_{k-1}`` (``y_k`` itself where ``b = 0``), then
    ``y_previous <- y``; the same for every network."""
    for i in range(y.shape[0]):
        known[i] = y[i] if a_previous == 0.0 else a_now * y[i] - a_previous * y_previous[i]
        y_previous[i] = y[i]


@njit(cache=True)
def substep_residual(y, known, implicit, field, residual):
    """``residual = y - known - c field`` of an implicit substep; returns ``max |residual|`` (NaN propagates)."""
    worst = 0.0
    for i in range(y.shape[0]):
        residual[i] = y[i] - known[i] - implicit * field[i]
        worst = nan_max(worst, residual[i])
    return worst


@njit(cache=True)
def substeps_end(y, field, b, y_out, final):
    """After a state's substeps: ``y_out[b] = y`` and ``final[b] = max |field|`` (NaN propagates); the same
    for every network."""
    worst = 0.0
    for i in range(y.shape[0]):
        y_out[b, i] = y[i]
        worst = nan_max(worst, field[i])
    final[b] = worst


@njit(cache=True)
def advance_state(
    matrix, target, weight, always, lower, upper, u, coefficients, alpha, floor, tol, max_iterations, rows, guess,
    use_guess, first, vectors, out, squares, per_row, active,
):  # fmt: skip
    """Integrate one state's ``du/dtau = F(u)`` over implicit substeps, ``u`` ``(n,)`` in place, on the
    first ``rows`` rows of ``matrix`` ``(P, n)`` (all of them where ``rows < 0``).

    Substep ``k`` solves ``u - c F(u) = a u_k - b u_{k-1}`` (``coefficients[k] = (c, a, b)``) by
    semismooth Newton with the generalized Jacobian, stopping when ``max |residual| <= tol``. With
    ``use_guess`` the first substep's Newton iteration starts from ``guess`` ``(n,)`` instead of the
    period's start ``u`` (the substep's solution is the same, to the tolerance); ``first`` ``(n,)``
    receives the first substep's solution.

    Working arrays: ``vectors`` ``(5, n)``, ``out`` ``(2 n,)``, ``squares`` ``(2, n, n)``, ``per_row``
    ``(2, P)``, ``active`` ``(P,)`` bool.

    Returns:
        ``(iterations, converged, max |F(u)|)``.
    """
    n_rows, n = matrix.shape
    p = n_rows if rows < 0 else rows
    offset, known, residual, u_previous, step = vectors[0], vectors[1], vectors[2], vectors[3], vectors[4]
    gradient, field = out[:n], out[n:]
    newton, factors = squares[0], squares[1]
    violation, weighted = per_row[0], per_row[1]
    iterations = 0
    converged = True
    for j in range(n):
        u_previous[j] = u[j]
    energy = field_into(
        matrix, target, weight, always, lower, upper, u, alpha, floor, violation, active, weighted, offset, out, p
    )
    for k in range(coefficients.shape[0]):
        implicit, a_now, a_previous = coefficients[k, 0], coefficients[k, 1], coefficients[k, 2]
        substep_start(u, u_previous, a_now, a_previous, known)
        if k == 0 and use_guess:
            for j in range(n):
                u[j] = guess[j]
            energy = field_into(
                matrix, target, weight, always, lower, upper, u, alpha, floor, violation, active, weighted, offset,
                out, p,
            )  # fmt: skip
        pending = not substep_residual(u, known, implicit, field, residual) <= tol
        for _ in range(max_iterations):
            if not pending:
                break
            stiffness_into(matrix, weight, active, offset, u, gradient, energy, alpha, floor, newton, p)
            for i in range(n):
                for j in range(n):
                    newton[i, j] *= implicit
                newton[i, i] += 1.0
            solve_linear_into(newton, residual, step, factors)
            for j in range(n):
                u[j] -= step[j]
            iterations += 1
            energy = field_into(
                matrix, target, weight, always, lower, upper, u, alpha, floor, violation, active, weighted, offset,
                out, p,
            )  # fmt: skip
            pending = not substep_residual(u, known, implicit, field, residual) <= tol
        if pending:
            converged = False
        if k == 0:
            for j in range(n):
                first[j] = u[j]
    worst = 0.0
    for j in range(n):
        worst = nan_max(worst, field[j])
    return iterations, converged, worst


@njit(cache=True)
def advance_annealing(
    matrix, target, weight, always, lower, upper, u0, coefficients, alpha, floor, tol, max_iterations
):
    """Integrate ``du/dtau = F(u)`` over implicit substeps for ``N`` fixed problems (:func:`advance_state`
    from ``u0`` ``(N, n)``).

    Returns:
        ``(u (N, n), iterations (N,) int64, converged (N,) bool, max |F(u)| (N,))``.
    """
    count, n_rows, n = matrix.shape
    u_out = np.empty((count, n))
    iterations = np.zeros(count, dtype=np.int64)
    converged = np.ones(count, dtype=np.bool_)
    final = np.empty(count)
    vectors, out, squares = np.empty((5, n)), np.empty(2 * n), np.empty((2, n, n))
    per_row, active = np.empty((2, n_rows)), np.empty(n_rows, dtype=np.bool_)
    first = np.empty(n)
    for b in range(count):
        for j in range(n):
            u_out[b, j] = u0[b, j]
        iterations[b], converged[b], final[b] = advance_state(
            matrix[b], target[b], weight[b], always, lower[b], upper[b], u_out[b], coefficients, alpha, floor, tol,
            max_iterations, -1, first, False, first, vectors, out, squares, per_row, active,
        )  # fmt: skip
    return u_out, iterations, converged, final


@njit(cache=True)
def annealing_field_of_state(qp_arguments, u, eq11, gamma, min_clearance, alpha, floor):
    """``F(u)`` ``(n,)`` of the network for one state: :func:`velocity_qp_data` (its arguments as a
    tuple, batch of one), :func:`stack_penalty_rows` and :func:`field_into` in one call (the
    right-hand side of the coupled ODE)."""
    data = velocity_qp_data(*qp_arguments)
    clearance, eq_matrix, eq_target, eq_active = data[7], data[14], data[15], data[16]
    in_matrix, in_bound, in_active, lower, upper = data[17], data[18], data[19], data[20], data[21]
    n_eq, n_in = eq_matrix.shape[1], in_matrix.shape[1]
    flat_clearance = clearance.reshape(1, -1)
    n_pairs = flat_clearance.shape[1]
    per_row = n_in // n_pairs if n_pairs > 0 else 1
    in_clearance = np.empty((1, n_in))
    for r in range(n_in):
        in_clearance[0, r] = flat_clearance[0, r // per_row]
    matrix, target, weight = stack_penalty_rows(
        eq_matrix, eq_target, eq_active, in_matrix, in_bound, in_active, in_clearance, eq11, gamma,
        qp_arguments[17], min_clearance,
    )  # fmt: skip
    n_rows, n = matrix.shape[1], matrix.shape[2]
    always = np.zeros(n_rows, dtype=np.bool_)
    for r in range(n_eq):
        always[r] = True
    out = np.empty(2 * n)
    field_into(
        matrix[0], target[0], weight[0], always, lower[0], upper[0], u, alpha, floor,
        np.empty(n_rows), np.empty(n_rows, dtype=np.bool_), np.empty(n_rows), np.empty(n), out, -1,
    )  # fmt: skip
    return out[n:]


# ----------------------------------------------------------------------------------------------
# The dual network
# ----------------------------------------------------------------------------------------------
@njit(cache=True)
def dual_field_into(gram, lower, upper, y, gy, inside, out):
    """``out = P_Omega(G y - y) - G y`` at ``y`` ``(M,)``; ``inside`` marks rows strictly inside ``Omega``."""
    m = y.shape[0]
    for i in range(m):
        acc = 0.0
        for j in range(m):
            acc += gram[i, j] * y[j]
        gy[i] = acc
    for i in range(m):
        z = gy[i] - y[i]
        inside[i] = z > lower[i] and z < upper[i]
        out[i] = min(max(z, lower[i]), upper[i]) - gy[i]


@njit(cache=True)
def advance_dual(matrix, lower, upper, y0, coefficients, tol, max_iterations, regularization):
    """Integrate the dual network ``dy/dtau = P(G y - y) - G y``, ``G = E E^T + diag(regularization)``,
    over implicit substeps solved by semismooth Newton with the Jacobian ``-((I - D) G + D)``, each
    substep converged when ``max |residual| <= tol * max(1, max |y_known|)`` (relative, per state).

    Args:
        matrix: ``E``, ``(N, M, n)``; lower, upper: the box ``Omega``, ``(N, M)``; y0: ``(N, M)``.
        coefficients: ``(S, 3)`` substep coefficients ``(c, a, b)``.
        regularization: ``1 / rho`` of the rows whose slack is penalised by ``rho`` (0 for none), ``(N, M)``.

    Returns:
        ``(y (N, M), iterations (N,) int64, converged (N,) bool, max |dy/dtau| (N,))``.
    """
    count, m, n = matrix.shape
    y_out = np.empty((count, m))
    iterations = np.zeros(count, dtype=np.int64)
    converged = np.ones(count, dtype=np.bool_)
    final = np.empty(count)
    gram = np.empty((m, m))
    gy = np.empty(m)
    inside = np.empty(m, dtype=np.bool_)
    phi = np.empty(m)
    jac = np.empty((m, m))
    known = np.empty(m)
    residual = np.empty(m)
    for b in range(count):
        e = matrix[b]
        for i in range(m):
            for j in range(i, m):
                acc = 0.0
                for c in range(n):
                    acc += e[i, c] * e[j, c]
                gram[i, j] = acc
                gram[j, i] = acc
            gram[i, i] += regularization[b, i]
        y = y0[b].copy()
        y_previous = y.copy()
        dual_field_into(gram, lower[b], upper[b], y, gy, inside, phi)
        for k in range(coefficients.shape[0]):
            implicit, a_now, a_previous = coefficients[k, 0], coefficients[k, 1], coefficients[k, 2]
            substep_start(y, y_previous, a_now, a_previous, known)
            # Relative to the state's own size (y can be in the thousands), so the decision does not
            # depend on rounding: a state converges alike alone and in a batch.
            bound = 1.0
            for i in range(m):
                bound = max(bound, abs(known[i]))
            bound *= tol
            pending = not substep_residual(y, known, implicit, phi, residual) <= bound
            for _ in range(max_iterations):
                if not pending:
                    break
                for i in range(m):
                    for j in range(m):
                        jac[i, j] = 0.0 if inside[i] else implicit * gram[i, j]
                    jac[i, i] += 1.0 + (implicit if inside[i] else 0.0)
                step = solve_linear(jac, residual)
                for i in range(m):
                    y[i] -= step[i]
                iterations[b] += 1
                dual_field_into(gram, lower[b], upper[b], y, gy, inside, phi)
                pending = not substep_residual(y, known, implicit, phi, residual) <= bound
            if pending:
                converged[b] = False
        substeps_end(y, phi, b, y_out, final)
    return y_out, iterations, converged, final


# ----------------------------------------------------------------------------------------------
# The annealing network as a policy: from the env's observation to its action in one call
# ----------------------------------------------------------------------------------------------
# Layout ``pl`` (int64) and parameters ``pc`` (float64) of :func:`annealing_policy`, built by
# :class:`baselines.annealing.AnnealingPolicy`. ``pc`` holds the scalars below, then the
# controller's model, the action map's model (the block layout of :mod:`pa10_gym.compiled_step`),
# the action map's joint slopes and velocity limits, and the policy's velocity limits.
PL_N, PL_LINKS, PL_OBS, PL_ACTION, PL_MODEL, PL_MAP_MODEL, PL_SLOPES, PL_MAP_LIMITS, PL_LIMITS = range(9)
PL_LINK_START = 9  # then link_start (L), link_end (L), link_frames (L)
PC_DANGER, PC_GAIN, PC_OBSTACLE_VELOCITY, PC_BOUNDS, PC_LIMIT_GAIN, PC_MIN_DISTANCE, PC_MIN_ESCAPE = range(7)
PC_EQ11, PC_GAMMA, PC_MIN_CLEARANCE, PC_ALPHA, PC_FLOOR, PC_TOL, PC_MAX_ITERATIONS = range(7, 14)
PC_MAP, PC_EE_SLOPE, PC_EE_SPEED, PC_WARM_START = range(14, 18)
N_POLICY_SCALARS = 18
#: Action maps of :func:`annealing_policy`: the joint velocity over the policy's limits (no map), the
#: joint map (its curve), the end-effector map.
MAP_NONE, MAP_JOINT, MAP_END_EFFECTOR = 0, 1, 2
#: Per-state outputs of :func:`annealing_policy` (``stats`` columns).
ST_ITERATIONS, ST_CONVERGED, ST_RESIDUAL, ST_EXCURSION, ST_ROWS = range(5)


@njit(cache=True)
def inverse_curve(y, slope):
    """The ``a`` with ``a (s + (1 - s) a^2) = y`` (:func:`pa10_gym.actions.inverse_velocity_curve`)."""
    cubic = 1.0 - slope
    if cubic <= 0.0:
        return y
    p = slope / cubic
    q = -y / cubic
    root = np.sqrt(0.25 * q * q + p * p * p / 27.0)
    a = np.cbrt(-0.5 * q + root) + np.cbrt(-0.5 * q - root)
    return a - (cubic * a**3.0 + slope * a - y) / (3.0 * cubic * a * a + slope)


@njit(cache=True)
def policy_rows(obs, b, pl, pc, w, origins_at, axes_at, angles_at, matrix, target, weight, always, lower, upper):
    """The eq. (9) rows of observation ``b`` (:func:`velocity_qp_data`, scheme ``halfspace``) that the
    network penalises: the tracking rows, then the obstacle rows of the pairs in the danger zone,
    compacted in pair order (the other rows have zero weight); and the velocity bounds.

    Returns the number of rows."""
    n, n_links, n_obs = pl[PL_N], pl[PL_LINKS], pl[PL_OBS]
    base = pl[PL_MODEL]
    h = 2 * n
    size = 8 + 3 * n_links
    for j in range(n):
        w[angles_at + j] = np.float64(obs[b, j])  # the formulation's model is calibrated: readings are angles
    fk_flat(pc, base, n, w, angles_at, origins_at, axes_at)
    fx, fy, fz = w[origins_at + 3 * n], w[origins_at + 3 * n + 1], w[origins_at + 3 * n + 2]
    gain = pc[PC_GAIN]
    for j in range(n):
        lx, ly, lz = fx - w[origins_at + 3 * j], fy - w[origins_at + 3 * j + 1], fz - w[origins_at + 3 * j + 2]
        zx, zy, zz = w[axes_at + 3 * j], w[axes_at + 3 * j + 1], w[axes_at + 3 * j + 2]
        matrix[0, j], matrix[1, j], matrix[2, j] = zy * lz - zz * ly, zz * lx - zx * lz, zx * ly - zy * lx
    ee = (fx, fy, fz)
    for i in range(3):
        target[i] = np.float64(obs[b, h + 6 + i]) + gain * (np.float64(obs[b, h + 3 + i]) - ee[i])
        weight[i] = 1.0
        always[i] = True
    rows = 3
    danger, min_distance, min_escape = pc[PC_DANGER], pc[PC_MIN_DISTANCE], pc[PC_MIN_ESCAPE]
    eq11, gamma, c_min = pc[PC_EQ11] != 0.0, pc[PC_GAMMA], pc[PC_MIN_CLEARANCE]
    use_velocity = pc[PC_OBSTACLE_VELOCITY] != 0.0
    radii = base + 6 * n
    starts, ends, frames = PL_LINK_START, PL_LINK_START + n_links, PL_LINK_START + 2 * n_links
    for link in range(n_links):
        s0, e0 = origins_at + 3 * pl[starts + link], origins_at + 3 * pl[ends + link]
        sx, sy, sz = w[s0], w[s0 + 1], w[s0 + 2]
        ax, ay, az = w[e0] - sx, w[e0 + 1] - sy, w[e0 + 2] - sz
        frame = pl[frames + link]
        for k in range(n_obs):
            o = h + 12 + k * size
            if not np.float64(obs[b, o + 7]) > 0.5:
                continue
            cx, cy, cz = np.float64(obs[b, o]), np.float64(obs[b, o + 1]), np.float64(obs[b, o + 2])
            t, distance, clearance, nx, ny, nz = pair_scalars(
                sx, sy, sz, w[e0], w[e0 + 1], w[e0 + 2], cx, cy, cz, pc[radii + link], np.float64(obs[b, o + 6])
            )
            if not clearance < danger:
                continue
            px, py, pz = sx + t * ax, sy + t * ay, sz + t * az  # the critical point
            scale = max(distance, min_distance)
            ox, oy, oz = -scale * nx, -scale * ny, -scale * nz  # O - C
            gain_sq = 0.0
            for j in range(n):
                if j < frame:
                    lx, ly, lz = (
                        px - w[origins_at + 3 * j],
                        py - w[origins_at + 3 * j + 1],
                        pz - w[origins_at + 3 * j + 2],
                    )
                    zx, zy, zz = w[axes_at + 3 * j], w[axes_at + 3 * j + 1], w[axes_at + 3 * j + 2]
                    j0, j1, j2 = zy * lz - zz * ly, zz * lx - zx * lz, zx * ly - zy * lx
                else:
                    j0, j1, j2 = 0.0, 0.0, 0.0
                g = nx * j0 + ny * j1 + nz * j2
                gain_sq += g * g
                matrix[rows, j] = ox * j0 + oy * j1 + oz * j2
            if np.sqrt(gain_sq) < min_escape:
                continue  # no joint moves this critical point: its row is left out (and flagged)
            if use_velocity:
                vx, vy, vz = np.float64(obs[b, o + 3]), np.float64(obs[b, o + 4]), np.float64(obs[b, o + 5])
                target[rows] = ox * vx + oy * vy + oz * vz
            else:
                target[rows] = ox * 0.0 + oy * 0.0 + oz * 0.0
            weight[rows] = row_weight(True, clearance, eq11, gamma, danger, c_min)
            always[rows] = False
            rows += 1
    mode, limit_gain = int(pc[PC_BOUNDS]), pc[PC_LIMIT_GAIN]
    for j in range(n):
        lower[j], upper[j] = joint_bounds(
            w[angles_at + j], pc[base + 4 * n + j], pc[base + 5 * n + j], mode, limit_gain
        )
    return rows


@njit(cache=True)
def observation_finite(obs, b, pl):
    """Whether every value of observation ``b`` that the controller reads (joints, target, obstacle
    slots) is finite."""
    n, n_links, n_obs = pl[PL_N], pl[PL_LINKS], pl[PL_OBS]
    h = 2 * n
    for j in range(n):
        if not np.isfinite(obs[b, j]):
            return False
    for i in range(3, 9):
        if not np.isfinite(obs[b, h + i]):
            return False
    size = 8 + 3 * n_links
    for k in range(n_obs):
        for i in range(8):
            if not np.isfinite(obs[b, h + 12 + k * size + i]):
                return False
    return True


@njit(cache=True)
def policy_action(obs, b, pl, pc, u, w, origins_at, axes_at, angles_at, actions, full=None):
    """The env's action that commands the joint velocity ``u`` ``(n,)`` at observation ``b``'s joint
    readings (:meth:`pa10_gym.actions.ActionMap.action`), into ``actions[b]`` (float32); returns the
    excursion ``max(max_j |u_j| / limit_j - 1, 0)`` past the policy's velocity limits. The
    end-effector map is compiled in only with ``full`` given."""
    n = pl[PL_N]
    limits, map_limits, slopes = pl[PL_LIMITS], pl[PL_MAP_LIMITS], pl[PL_SLOPES]
    worst = 0.0
    for j in range(n):
        worst = max(worst, abs(u[j] / pc[limits + j]))
    mode = int(pc[PC_MAP])
    if mode == MAP_NONE:
        for j in range(n):
            actions[b, j] = u[j] / pc[limits + j]
        return max(worst - 1.0, 0.0)
    joints = 3 if mode == MAP_END_EFFECTOR else 0
    for j in range(n):
        actions[b, joints + j] = inverse_curve(u[j] / pc[map_limits + j], pc[slopes + j])
    if full is not None and mode == MAP_END_EFFECTOR:
        base = pl[PL_MAP_MODEL]
        for j in range(n):
            w[angles_at + j] = np.float64(obs[b, j]) + pc[base + 3 * n + j]
        fk_flat(pc, base, n, w, angles_at, origins_at, axes_at)
        fx, fy, fz = w[origins_at + 3 * n], w[origins_at + 3 * n + 1], w[origins_at + 3 * n + 2]
        vx = vy = vz = 0.0
        for j in range(n):
            lx, ly, lz = fx - w[origins_at + 3 * j], fy - w[origins_at + 3 * j + 1], fz - w[origins_at + 3 * j + 2]
            zx, zy, zz = w[axes_at + 3 * j], w[axes_at + 3 * j + 1], w[axes_at + 3 * j + 2]
            vx += (zy * lz - zz * ly) * u[j]
            vy += (zz * lx - zx * lz) * u[j]
            vz += (zx * ly - zy * lx) * u[j]
        top, slope = pc[PC_EE_SPEED], pc[PC_EE_SLOPE]
        actions[b, 0] = inverse_curve(vx / top, slope)
        actions[b, 1] = inverse_curve(vy / top, slope)
        actions[b, 2] = inverse_curve(vz / top, slope)
    return max(worst - 1.0, 0.0)


def policy_scratch_size(n: int, n_links: int, n_obs: int) -> tuple[int, int]:
    """Lengths of the float and the bool scratch of :func:`annealing_policy` and :func:`qp_policy_data`
    (:func:`policy_arrays`)."""
    p = 3 + n_links * n_obs
    return p * n + 4 * p + 11 * n + 2 * n * n + 9 * (n + 1), 2 * p


@njit(cache=True)
def policy_arrays(pl, scratch, scratch_bool):
    """The working arrays of one observation's policy step, views of a scratch row: ``(matrix (P, n),
    rows (2, P): target and weight, bounds (2, n): lower and upper, frames (9 (n + 1),), guesses
    (2, n): warm-start guess and first-substep solution, vectors (5, n), out (2 n,), squares
    (2, n, n), per_row (2, P), always (P,), active (P,))``."""
    n, n_links, n_obs = pl[PL_N], pl[PL_LINKS], pl[PL_OBS]
    p = 3 + n_links * n_obs
    matrix = scratch[: p * n].reshape((p, n))
    o = p * n
    rows = scratch[o : o + 2 * p].reshape((2, p))
    per_row = scratch[o + 2 * p : o + 4 * p].reshape((2, p))
    o += 4 * p
    bounds = scratch[o : o + 2 * n].reshape((2, n))
    guesses = scratch[o + 2 * n : o + 4 * n].reshape((2, n))
    vectors = scratch[o + 4 * n : o + 9 * n].reshape((5, n))
    o += 9 * n
    squares = scratch[o : o + 2 * n * n].reshape((2, n, n))
    o += 2 * n * n
    frames = scratch[o : o + 9 * (n + 1)]
    out = scratch[o + 9 * (n + 1) : o + 9 * (n + 1) + 2 * n]
    return matrix, rows, bounds, frames, guesses, vectors, out, squares, per_row, scratch_bool[:p], scratch_bool[p:]


@njit(cache=True)
def annealing_policy(obs, pl, pc, coefficients, u, memory, warm, actions, stats, scratch, scratch_bool):
    """The annealing network as a policy for ``N`` observations ``(N, D)`` (float32), in one call.

    Per observation: the eq. (9) rows (:func:`policy_rows`), one control period of the network from
    its neurons ``u`` ``(N, n)`` (updated in place; :func:`advance_state`), non-finite neurons set to
    zero, and the env's action ``(N, m)`` (float32) that commands them (:func:`policy_action`; no
    map or the joint map: :func:`annealing_policy_full` for the end-effector map). The first
    substep's Newton iteration starts from the previous period's first-substep solution moved by the
    change of the period's start (``memory`` ``(N, 2, n)``: that solution and that start, valid where
    ``warm``; both rewritten here), unless ``pc[PC_WARM_START]`` is zero.

    ``stats`` ``(N, 5)`` receives the Newton iterations, convergence, ``max |F(u)|``, the excursion
    past the velocity limits and the number of rows. ``scratch``, ``scratch_bool``: one row of
    :func:`policy_scratch_size`.

    Returns ``False`` (nothing changed) when an observation holds a value that is not finite.
    """
    for b in range(obs.shape[0]):
        if not observation_finite(obs, b, pl):
            return False  # the caller falls back to the path that reports the failure
    matrix, rows, bounds, frames, guesses, vectors, out, squares, per_row, always, active = policy_arrays(
        pl, scratch, scratch_bool
    )
    for b in range(obs.shape[0]):
        policy_step(obs, b, pl, pc, coefficients, u, memory, warm, actions, stats, matrix, rows, bounds, frames,
                    guesses, vectors, out, squares, per_row, always, active)  # fmt: skip
    return True


@njit(cache=True)
def annealing_policy_full(obs, pl, pc, coefficients, u, memory, warm, actions, stats, scratch, scratch_bool):
    """:func:`annealing_policy` with every action map (the end-effector map compiled in)."""
    for b in range(obs.shape[0]):
        if not observation_finite(obs, b, pl):
            return False
    matrix, rows, bounds, frames, guesses, vectors, out, squares, per_row, always, active = policy_arrays(
        pl, scratch, scratch_bool
    )
    for b in range(obs.shape[0]):
        policy_step(obs, b, pl, pc, coefficients, u, memory, warm, actions, stats, matrix, rows, bounds, frames,
                    guesses, vectors, out, squares, per_row, always, active, True)  # fmt: skip
    return True


@njit(cache=True, parallel=True)
def annealing_policy_threaded(obs, pl, pc, coefficients, u, memory, warm, actions, stats, scratch, scratch_bool):
    """:func:`annealing_policy_full` over threads (``prange`` over the observations), one scratch row
    per observation (``scratch`` ``(N, W)``, ``scratch_bool`` ``(N, 2 P)``): the same results."""
    for b in range(obs.shape[0]):
        if not observation_finite(obs, b, pl):
            return False
    for b in prange(obs.shape[0]):
        matrix, rows, bounds, frames, guesses, vectors, out, squares, per_row, always, active = policy_arrays(
            pl, scratch[b], scratch_bool[b]
        )
        policy_step(obs, b, pl, pc, coefficients, u, memory, warm, actions, stats, matrix, rows, bounds, frames,
                    guesses, vectors, out, squares, per_row, always, active, True)  # fmt: skip
    return True


@njit(cache=True)
def policy_step(obs, b, pl, pc, coefficients, u, memory, warm, actions, stats, matrix, rows_f, bounds, frames,
                guesses, vectors, out, squares, per_row, always, active, full=None):  # fmt: skip
    """Observation ``b`` of :func:`annealing_policy` (the arrays: :func:`policy_arrays`)."""
    n = pl[PL_N]
    target, weight, lower, upper, guess, first = rows_f[0], rows_f[1], bounds[0], bounds[1], guesses[0], guesses[1]
    origins_at, axes_at, angles_at = 0, 3 * (n + 1), 6 * (n + 1)
    rows = policy_rows(obs, b, pl, pc, frames, origins_at, axes_at, angles_at, matrix, target, weight, always,
                       lower, upper)  # fmt: skip
    start = u[b]
    use_guess = pc[PC_WARM_START] != 0.0 and warm[b]
    if use_guess:
        for j in range(n):
            guess[j] = memory[b, 0, j] + (start[j] - memory[b, 1, j])
    for j in range(n):
        memory[b, 1, j] = start[j]
    iterations, converged, residual = advance_state(
        matrix, target, weight, always, lower, upper, start, coefficients, pc[PC_ALPHA], pc[PC_FLOOR], pc[PC_TOL],
        int(pc[PC_MAX_ITERATIONS]), rows, guess, use_guess, first, vectors, out, squares, per_row, active,
    )  # fmt: skip
    for j in range(n):
        memory[b, 0, j] = first[j]
    warm[b] = True
    finite = True
    for j in range(n):
        finite = finite and np.isfinite(start[j])
    if not finite:
        for j in range(n):
            start[j] = 0.0
        warm[b] = False
    stats[b, ST_ITERATIONS] = iterations
    stats[b, ST_CONVERGED] = 1.0 if converged else 0.0
    stats[b, ST_RESIDUAL] = residual
    stats[b, ST_ROWS] = rows
    if full is None:
        stats[b, ST_EXCURSION] = policy_action(obs, b, pl, pc, start, frames, origins_at, axes_at, angles_at, actions)
    else:
        stats[b, ST_EXCURSION] = policy_action(
            obs, b, pl, pc, start, frames, origins_at, axes_at, angles_at, actions, True
        )


@njit(cache=True)
def qp_policy_data(obs, pl, pc, constraints, bounds, sizes, scratch, scratch_bool):
    """The eq. (9) QP of ``N`` observations ``(N, D)`` (float32) in quadprog's form, in one call: for
    each, ``constraints[b, :, :m]`` ``(n, m)`` and ``bounds[b, :m]`` with ``C^T x >= c`` (the first
    ``sizes[b, 1]`` as equalities; ``m = sizes[b, 0]``): the tracking rows, the danger-zone obstacle
    rows ``-G``, then the finite velocity bounds (the rows of :func:`baselines.exact.solve_velocity_qp`,
    from :func:`policy_rows`).

    Returns ``False`` (nothing written) when an observation holds a value that is not finite."""
    count = obs.shape[0]
    n = pl[PL_N]
    matrix, rows_f, bounds_nm, frames, _, _, _, _, _, always, _ = policy_arrays(pl, scratch, scratch_bool)
    target, weight, lower, upper = rows_f[0], rows_f[1], bounds_nm[0], bounds_nm[1]
    for b in range(count):
        if not observation_finite(obs, b, pl):
            return False
    for b in range(count):
        rows = policy_rows(obs, b, pl, pc, frames, 0, 3 * (n + 1), 6 * (n + 1), matrix, target, weight, always,
                           lower, upper)  # fmt: skip
        m = 0
        for r in range(rows):
            sign = 1.0 if always[r] else -1.0
            for j in range(n):
                constraints[b, j, m] = sign * matrix[r, j]
            bounds[b, m] = sign * target[r]
            m += 1
        for side in range(2):
            for j in range(n):
                value = lower[j] if side == 0 else upper[j]
                if np.isfinite(value):
                    for i in range(n):
                        constraints[b, i, m] = 0.0
                    constraints[b, j, m] = 1.0 if side == 0 else -1.0
                    bounds[b, m] = value if side == 0 else -value
                    m += 1
        sizes[b, 0], sizes[b, 1] = m, 3
    return True


@njit(cache=True)
def policy_actions(obs, pl, pc, u, actions, excursion, scratch):
    """:func:`policy_action` of ``N`` joint velocities ``u`` ``(N, n)`` at their observations' readings:
    the actions into ``actions`` ``(N, m)`` (float32), the excursions into ``excursion`` ``(N,)`` (no map
    or the joint map; :func:`policy_actions_full` for the end-effector map)."""
    n = pl[PL_N]
    for b in range(obs.shape[0]):
        excursion[b] = policy_action(obs, b, pl, pc, u[b], scratch, 0, 3 * (n + 1), 6 * (n + 1), actions)


@njit(cache=True)
def policy_actions_full(obs, pl, pc, u, actions, excursion, scratch):
    """:func:`policy_actions` with every action map."""
    n = pl[PL_N]
    for b in range(obs.shape[0]):
        excursion[b] = policy_action(obs, b, pl, pc, u[b], scratch, 0, 3 * (n + 1), 6 * (n + 1), actions, True)
