"""Independent numpy implementations of the per-step numerics, the oracle of the compiled kernels.

These are the package's numpy implementations before the kernels replaced them, kept here (not in
the package) so that the kernels are tested against a second, independently written computation.
"""

from __future__ import annotations

import numpy as np

from pa10_gym.robot import RobotModel


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def forward(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(origins, axes, rotations)`` of ``q`` ``(..., n)`` by a cumulative matrix product."""
    q = np.asarray(q, dtype=float)
    n = model.n_joints
    c, s = np.cos(q), np.sin(q)
    ca, sa = np.cos(model.dh_alpha), np.sin(model.dh_alpha)
    local = np.empty(q.shape + (3, 3))
    local[..., 0, 0] = c
    local[..., 0, 1] = -s * ca
    local[..., 0, 2] = s * sa
    local[..., 1, 0] = s
    local[..., 1, 1] = c * ca
    local[..., 1, 2] = -c * sa
    local[..., 2, 0] = 0.0
    local[..., 2, 1] = sa
    local[..., 2, 2] = ca
    batch = q.shape[:-1]
    rotations = np.empty(batch + (n + 1, 3, 3))
    rotations[..., 0, :, :] = np.eye(3)
    for i in range(n):
        np.matmul(rotations[..., i, :, :], local[..., i, :, :], out=rotations[..., i + 1, :, :])
    axes = rotations[..., :, 2]
    origins = np.zeros(batch + (n + 1, 3))
    np.cumsum(model.dh_d[:, None] * axes[..., :n, :], axis=-2, out=origins[..., 1:, :])
    return origins, axes, rotations


def point_jacobian(origins: np.ndarray, axes: np.ndarray, points: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Jacobians ``B + (P, 3, n)`` of points ``B + (P, 3)`` on ``frames`` ``(P,)``."""
    n = origins.shape[-2] - 1
    lever = points[..., :, None, :] - origins[..., None, :n, :]
    cols = cross(axes[..., None, :n, :], lever)
    active = np.arange(n) < np.asarray(frames)[..., None]
    return np.swapaxes(cols * active[..., None], -1, -2)


def proximity(starts, ends, link_radii, centers, radii):
    """``(closest, s, distance, clearance, direction)`` of every link-obstacle pair, ``B + (L, K)``."""
    axis = ends - starts
    length_sq = np.einsum("...i,...i->...", axis, axis)
    rel = centers[..., None, :, :] - starts[..., :, None, :]
    proj = np.einsum("...lki,...li->...lk", rel, axis)
    s = np.clip(proj / np.where(length_sq > 0.0, length_sq, 1.0)[..., None], 0.0, 1.0)
    closest = starts[..., :, None, :] + s[..., None] * axis[..., :, None, :]
    offset = closest - centers[..., None, :, :]
    distance = np.sqrt(np.einsum("...i,...i->...", offset, offset))
    degenerate = distance <= 1e-12
    direction = offset / np.where(degenerate, 1.0, distance)[..., None]
    if np.any(degenerate):
        use_y = np.abs(axis[..., 0:1]) > np.abs(axis[..., 1:2])
        perp = cross(axis, np.where(use_y, [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]))
        norm = np.linalg.norm(perp, axis=-1, keepdims=True)
        fallback = np.where(norm > 0.0, perp / np.where(norm > 0.0, norm, 1.0), [0.0, 0.0, 1.0])
        direction = np.where(degenerate[..., None], fallback[..., :, None, :], direction)
    clearance = distance - np.asarray(link_radii)[..., :, None] - np.asarray(radii)[..., None, :]
    return closest, s, distance, clearance, direction


def integrate(model: RobotModel, q: np.ndarray, action: np.ndarray, dt: float):
    """``(q_next, joint_velocity, clipped, n_clipped, limit_hit)`` of a zero-order hold with limits."""
    clipped = np.minimum(np.maximum(action, -1.0), 1.0)
    n_clipped = np.count_nonzero(clipped != action, axis=-1)
    commanded = clipped * model.velocity_limits
    q_free = q + dt * commanded
    q_next = np.minimum(np.maximum(q_free, -model.position_limits), model.position_limits)
    stopped = q_next != q_free
    return q_next, np.where(stopped, (q_next - q) / dt, commanded), clipped, n_clipped, np.any(stopped, axis=-1)


def qp_data(scheme: str, state, options, model: RobotModel) -> dict[str, np.ndarray]:
    """The rows and bounds of a scheme's velocity QP (the numpy construction the kernel replaced)."""
    n = model.n_joints
    q = np.asarray(state.q, dtype=float)
    batch = q.shape[:-1]
    origins, axes, _ = forward(model, q)
    ee = origins[..., -1, :]
    jac_e = point_jacobian(origins, axes, ee[..., None, :], np.array([n]))[..., 0, :, :]
    r_dot = state.target_velocity + options.feedback_gain * (state.target_position - ee)
    starts, ends = origins[..., model.link_start, :], origins[..., model.link_end, :]
    closest, _, distance, clearance, direction = proximity(
        starts, ends, model.link_radii, state.obstacle_positions, state.obstacle_radii
    )
    n_links, n_obs = distance.shape[-2:]
    n_pairs = n_links * n_obs
    flat = closest.reshape(batch + (n_pairs, 3))
    jc = point_jacobian(origins, axes, flat, np.repeat(model.link_frames, n_obs))
    escape_gain = np.linalg.norm(np.einsum("...i,...ij->...j", direction.reshape(batch + (n_pairs, 3)), jc), axis=-1)
    present = np.broadcast_to(state.obstacle_mask[..., None, :], distance.shape).reshape(batch + (n_pairs,))
    zone = present & (clearance.reshape(batch + (n_pairs,)) < options.danger_distance) & (escape_gain >= 1e-9)
    direction = direction.reshape(batch + (n_pairs, 3))
    velocities = state.obstacle_velocities if options.obstacle_velocity else np.zeros_like(state.obstacle_velocities)
    velocities = velocities * state.obstacle_mask[..., None]
    v_obs = np.broadcast_to(velocities[..., None, :, :], closest.shape).reshape(batch + (n_pairs, 3))
    out = {"clearance": clearance, "jacobians": jc, "in_danger_zone": zone}
    eq_matrix, eq_target = jac_e, r_dot
    in_matrix, in_bound = np.zeros(batch + (0, n)), np.zeros(batch + (0,))
    in_active = np.zeros(batch + (0,), dtype=bool)
    eq_active = np.ones(batch + (3,), dtype=bool)
    if scheme == "escape":
        target = options.escape_speed * direction + v_obs
        eq_matrix = np.concatenate([jac_e, (jc * zone[..., None, None]).reshape(batch + (3 * n_pairs, n))], axis=-2)
        eq_target = np.concatenate([r_dot, (target * zone[..., None]).reshape(batch + (3 * n_pairs,))], axis=-1)
        eq_active = np.concatenate([eq_active, np.repeat(zone, 3, axis=-1)], axis=-1)
    elif scheme == "halfspace":
        offset = -np.maximum(distance.reshape(batch + (n_pairs,)), 1e-6)[..., None] * direction
        in_matrix = np.einsum("...pi,...pij->...pj", offset, jc) * zone[..., None]
        in_bound = np.einsum("...pi,...pi->...p", offset, v_obs) * zone
        in_active = zone
    elif scheme == "octant":
        sign = -np.sign(direction) * zone[..., None]
        in_matrix = (sign[..., None] * jc).reshape(batch + (3 * n_pairs, n))
        in_bound = (sign * v_obs).reshape(batch + (3 * n_pairs,))
        in_active = np.repeat(zone, 3, axis=-1) & (in_matrix != 0.0).any(axis=-1)
    vlim, plim = model.velocity_limits, model.position_limits
    if not options.velocity_bounds:
        lower, upper = np.full(q.shape, -np.inf), np.full(q.shape, np.inf)
    elif options.joint_limit_gain is None:
        lower, upper = np.broadcast_to(-vlim, q.shape), np.broadcast_to(vlim, q.shape)
    else:
        k = options.joint_limit_gain
        hi, lo = np.clip(k * (plim - q), -vlim, vlim), np.clip(k * (-plim - q), -vlim, vlim)
        lower, upper = np.minimum(lo, hi), np.maximum(lo, hi)
    out.update(
        equality_matrix=eq_matrix,
        equality_target=eq_target,
        equality_active=eq_active,
        inequality_matrix=in_matrix,
        inequality_bound=in_bound,
        inequality_active=in_active,
        lower=lower,
        upper=upper,
    )
    return out


def annealing_advance(matrix, target, weight, always, lower, upper, u, coefficients, alpha, tol, max_iterations):
    """The annealing network's implicit substeps by batched numpy semismooth Newton, ``(u, iterations)``."""
    n_states, n = u.shape

    def field(u):
        violation = np.einsum("npj,nj->np", matrix, u) - target
        active = (violation > 0.0) | always
        weighted = weight * violation * active
        offset = u - np.minimum(np.maximum(u, lower), upper)
        energy = 0.5 * (np.einsum("np,np->n", weighted, violation) + np.einsum("ni,ni->n", offset, offset))
        gradient = np.einsum("np,npj->nj", weighted, matrix) + offset
        return -alpha * energy[:, None] * u - gradient, gradient, energy, active, offset

    f, gradient, energy, active, offset = field(u)
    iterations = np.zeros(n_states, dtype=int)
    u_previous = u
    for implicit, a_now, a_previous in coefficients:
        known = u if a_previous == 0.0 else a_now * u - a_previous * u_previous
        u_previous = u
        residual = u - known - implicit * f
        pending = ~(np.abs(residual).max(axis=-1) <= tol)
        for _ in range(max_iterations):
            if not pending.any():
                break
            hess = np.einsum("npi,np,npj->nij", matrix, weight * active, matrix)
            mat = implicit * (hess + alpha * u[:, :, None] * gradient[:, None, :])
            diag = 1.0 + implicit * (alpha * energy[:, None] + (offset != 0.0))
            mat[:, np.arange(n), np.arange(n)] += diag
            u = u - np.linalg.solve(mat, residual[..., None])[..., 0] * pending[:, None]
            iterations += pending
            f, gradient, energy, active, offset = field(u)
            residual = u - known - implicit * f
            pending = ~(np.abs(residual).max(axis=-1) <= tol)
    return u, iterations


def reward_terms(reward, tracking_error, min_clearance, action, previous, limit_hit, collision, forfeited):
    """The v1 reward terms by numpy, ``{name: B}`` (order of ``REWARD_TERMS``)."""
    terminal = np.asarray(collision, dtype=bool) & (np.asarray(forfeited) > 0)
    keep = np.where(terminal, 0.0, 1.0)
    change = action - previous
    depth = np.minimum(np.maximum(1.0 - min_clearance / reward.danger_distance, 0.0), 1.0)
    ordinary = {
        "tracking": reward.tracking_weight * (1.0 - np.tanh(tracking_error / reward.tracking_scale)),
        "clearance": -reward.clearance_weight * depth * depth,
        "action": -reward.action_weight * np.mean(action * action, axis=-1),
        "smoothness": -0.25 * reward.smoothness_weight * np.mean(change * change, axis=-1),
        "joint_limit": -reward.joint_limit_weight * np.asarray(limit_hit, dtype=float),
    }
    terms = {name: keep * value for name, value in ordinary.items()}
    terms["collision"] = np.where(
        terminal, reward.min_step_reward * forfeited - reward.collision_penalty, -reward.collision_penalty * collision
    )
    return terms


def encode(layout, q, velocity, ee, target, target_velocity, positions, velocities, radii, mask, vectors, phase):
    """The flat float32 observation by numpy slicing (``vectors`` ``B + (L, K, 3)``)."""
    batch = q.shape[:-1]
    out = np.empty(batch + (layout.size,), dtype=np.float32)
    n = layout.n_joints
    out[..., :n], out[..., n : 2 * n] = q, velocity
    h = 2 * n
    out[..., h : h + 3], out[..., h + 3 : h + 6], out[..., h + 6 : h + 9] = ee, target, target_velocity
    out[..., h + 9 : h + 12] = target - ee
    size = 8 + 3 * layout.n_links
    block = out[..., h + 12 : h + 12 + layout.max_obstacles * size].reshape(batch + (layout.max_obstacles, size))
    block[..., 0:3], block[..., 3:6], block[..., 6], block[..., 7] = positions, velocities, radii, mask
    block[..., 8:] = np.swapaxes(vectors, -3, -2).reshape(batch + (layout.max_obstacles, -1))
    out[..., -1] = phase
    return out


def simulation_step(sim, q, joint_velocity, action, steps, trajectory, obstacles):
    """``(q, observation, reward, terms, min_clearance)`` of one env step, composed from the numpy pieces."""
    model = sim.robot
    q_next, velocity, clipped, _, hit = integrate(model, q, action, sim.dt)
    t = steps * sim.dt
    duration = trajectory.duration
    target, target_velocity = trajectory.evaluate(t)
    positions, velocities = obstacles.state(np.minimum(t, duration))
    velocities = np.where((np.asarray(t) > duration)[..., None, None], 0.0, velocities)
    origins, _, _ = forward(model, q_next)
    ee = origins[..., -1, :]
    starts, ends = origins[..., model.link_start, :], origins[..., model.link_end, :]
    _, _, _, clearance, direction = proximity(starts, ends, model.link_radii, positions, obstacles.radii)
    mask = obstacles.mask
    masked = np.where(mask[..., None, :], clearance, np.inf)
    min_clearance = np.min(masked, axis=(-2, -1))
    error = np.linalg.norm(target - ee, axis=-1)
    collision = min_clearance <= 1e-9
    vectors = np.where(mask[..., None, :, None], clearance[..., None] * direction, 0.0)
    obs = encode(
        sim.layout, q_next, velocity, ee, target, target_velocity, np.where(mask[..., None], positions, 0.0),
        np.where(mask[..., None], velocities, 0.0), obstacles.radii, mask, vectors,
        np.minimum(t, duration) / duration,
    )  # fmt: skip
    forfeited = np.maximum(np.rint(duration / sim.dt) - steps + 1.0, 1.0) if sim.terminate_on_collision else 0.0 * t
    terms = reward_terms(
        sim.reward, error, min_clearance, clipped, joint_velocity / model.velocity_limits, hit, collision, forfeited
    )
    return q_next, obs, sum(terms.values()), terms, min_clearance


def dual_advance(matrix, lower, upper, y, coefficients, tol, max_iterations):
    """The dual network's implicit substeps by batched numpy semismooth Newton, ``(y, iterations)``."""
    gram = matrix @ np.swapaxes(matrix, -1, -2)
    n_states, n_rows = y.shape
    iterations = np.zeros(n_states, dtype=int)

    def field(y):
        gy = np.einsum("nij,nj->ni", gram, y)
        z = gy - y
        return np.clip(z, lower, upper) - gy, (z > lower) & (z < upper)

    phi, inside = field(y)
    y_previous = y
    for implicit, a_now, a_previous in coefficients:
        known = y if a_previous == 0.0 else a_now * y - a_previous * y_previous
        y_previous = y
        residual = y - known - implicit * phi
        pending = ~(np.abs(residual).max(axis=-1) <= tol)
        for _ in range(max_iterations):
            if not pending.any():
                break
            jac = implicit * ((~inside)[:, :, None] * gram)
            jac[:, np.arange(n_rows), np.arange(n_rows)] += 1.0 + implicit * inside
            y = y - np.linalg.solve(jac, residual[..., None])[..., 0] * pending[:, None]
            iterations += pending
            phi, inside = field(y)
            residual = y - known - implicit * phi
            pending = ~(np.abs(residual).max(axis=-1) <= tol)
    return y, iterations
