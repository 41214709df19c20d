"""Critical points and clearances against brute-force sampling; critical-point Jacobians."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_configurations

from pa10_gym.geometry import critical_point_jacobians, proximity
from pa10_gym.robot import PA10_7C


def _brute_force(starts, ends, centers, samples=20001):
    """Closest distance of each segment to each point by dense sampling; ``(L, K)`` and the points."""
    s = np.linspace(0.0, 1.0, samples)
    pts = starts[:, None, :] + s[None, :, None] * (ends - starts)[:, None, :]  # (L, S, 3)
    d = np.linalg.norm(pts[:, None, :, :] - centers[None, :, None, :], axis=-1)  # (L, K, S)
    idx = np.argmin(d, axis=-1)
    return np.min(d, axis=-1), np.take_along_axis(pts[:, None], idx[..., None, None], axis=2)[:, :, 0]


def test_clearance_matches_brute_force_sampling(rng):
    for q in random_configurations(rng, 10):
        kin = PA10_7C.forward(q)
        starts, ends = PA10_7C.link_segments(kin)
        centers = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.4], size=(6, 3))
        radii = rng.uniform(0.0, 0.1, size=6)
        prox = proximity(starts, ends, PA10_7C.link_radii, centers, radii)
        dist, points = _brute_force(starts, ends, centers)
        # Sampling resolution: longest link / 20000.
        np.testing.assert_allclose(prox.distance, dist, atol=3e-5)
        np.testing.assert_allclose(prox.clearance, dist - radii, atol=3e-5)
        np.testing.assert_allclose(prox.critical_points, points, atol=3e-5)
        assert np.all(prox.distance <= dist + 1e-12)  # exact closest point never beats sampling's


def test_end_point_cases_clamp_to_the_segment_ends():
    starts = np.array([[0.0, 0.0, 0.0]])
    ends = np.array([[1.0, 0.0, 0.0]])
    centers = np.array([[-0.5, 0.3, 0.0], [1.7, 0.0, -0.2], [0.25, 0.0, 0.4]])
    prox = proximity(starts, ends, np.zeros(1), centers, np.zeros(3))
    np.testing.assert_allclose(prox.segment_parameter[0], [0.0, 1.0, 0.25])
    np.testing.assert_allclose(prox.critical_points[0], [[0, 0, 0], [1, 0, 0], [0.25, 0, 0]])
    np.testing.assert_allclose(prox.distance[0], [np.hypot(0.5, 0.3), np.hypot(0.7, 0.2), 0.4])
    np.testing.assert_allclose(prox.direction[0, 2], [0.0, 0.0, -1.0])


def test_capsule_radii_subtract_from_the_distance():
    starts, ends = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])
    prox = proximity(starts, ends, np.array([0.03]), np.array([[0.2, 0.0, 0.5]]), np.array([0.05]))
    np.testing.assert_allclose(prox.clearance, [[0.12]])


def test_obstacle_on_the_link_gives_zero_clearance_and_a_unit_perpendicular_direction():
    starts, ends = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])
    prox = proximity(starts, ends, np.zeros(1), np.array([[0.0, 0.0, 0.4]]), np.zeros(1))
    assert prox.clearance[0, 0] == 0.0
    direction = prox.direction[0, 0]
    assert np.isfinite(direction).all()
    np.testing.assert_allclose(np.linalg.norm(direction), 1.0)
    np.testing.assert_allclose(direction @ [0.0, 0.0, 1.0], 0.0, atol=1e-15)


def test_directions_are_unit_vectors_from_obstacle_to_critical_point(rng):
    kin = PA10_7C.forward(random_configurations(rng, 8))
    starts, ends = PA10_7C.link_segments(kin)
    centers = rng.uniform(-0.6, 0.6, size=(8, 3, 3)) + [0, 0, 0.6]
    prox = proximity(starts, ends, PA10_7C.link_radii, centers, np.zeros(3))
    offset = prox.critical_points - centers[:, None, :, :]
    np.testing.assert_allclose(prox.direction * prox.distance[..., None], offset, atol=1e-14)


def test_critical_point_jacobian_is_the_velocity_of_the_material_point(rng):
    """Hold the critical point fixed on its link (its segment parameter) and differentiate."""
    h = 1e-6
    for q in random_configurations(rng, 8):
        centers = rng.uniform([-0.5, -0.5, 0.2], [0.5, 0.5, 1.2], size=(3, 3))
        kin = PA10_7C.forward(q)
        starts, ends = PA10_7C.link_segments(kin)
        prox = proximity(starts, ends, PA10_7C.link_radii, centers, np.zeros(3))
        jac = critical_point_jacobians(PA10_7C, kin, prox)  # (L, K, 3, 7)
        s = prox.segment_parameter

        def material_points(qq, s=s):
            a, b = PA10_7C.link_segments(PA10_7C.forward(qq))
            return a[:, None, :] + s[..., None] * (b - a)[:, None, :]

        for j in range(7):
            e = np.zeros(7)
            e[j] = h
            fd = (material_points(q + e) - material_points(q - e)) / (2 * h)
            np.testing.assert_allclose(jac[..., j], fd, atol=1e-7)


def test_batched_proximity_equals_per_instance(rng):
    qs = random_configurations(rng, 6)
    kin = PA10_7C.forward(qs)
    starts, ends = PA10_7C.link_segments(kin)
    centers = rng.uniform(-0.5, 0.5, size=(6, 2, 3)) + [0, 0, 0.7]
    radii = rng.uniform(0, 0.05, size=(6, 2))
    batch = proximity(starts, ends, PA10_7C.link_radii, centers, radii)
    jac = critical_point_jacobians(PA10_7C, kin, batch)
    for i in range(6):
        single = proximity(starts[i], ends[i], PA10_7C.link_radii, centers[i], radii[i])
        np.testing.assert_array_equal(batch.clearance[i], single.clearance)
        np.testing.assert_array_equal(batch.critical_points[i], single.critical_points)
        single_jac = critical_point_jacobians(PA10_7C, PA10_7C.forward(qs[i]), single)
        np.testing.assert_allclose(jac[i], single_jac, rtol=0, atol=1e-15)


@pytest.mark.parametrize("link", [1, 2, 3])
def test_moving_a_critical_point_away_increases_its_distance(rng, link):
    """A joint velocity that moves the critical point along O->C raises the clearance to first order."""
    q = random_configurations(rng, 1)[0]
    kin = PA10_7C.forward(q)
    starts, ends = PA10_7C.link_segments(kin)
    mid = 0.5 * (starts[link] + ends[link])
    center = mid + 0.1 * rng.normal(size=3)
    prox = proximity(starts, ends, PA10_7C.link_radii, center[None], np.zeros(1))
    jac = critical_point_jacobians(PA10_7C, kin, prox)[link, 0]
    qdot = np.linalg.pinv(jac) @ prox.direction[link, 0]
    dt = 1e-4
    kin2 = PA10_7C.forward(q + dt * qdot)
    prox2 = proximity(*PA10_7C.link_segments(kin2), PA10_7C.link_radii, center[None], np.zeros(1))
    assert prox2.distance[link, 0] > prox.distance[link, 0]
