"""Kinematics of the PA10-7C: reference positions, Jacobians against finite differences, batching."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_configurations

from pa10_gym.errors import ConfigurationError, ShapeError
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION, RobotModel, cross


def test_straight_up_pose_puts_flange_at_1_317():
    kin = PA10_7C.forward(np.zeros(7))
    np.testing.assert_allclose(kin.origins[-1], [0.0, 0.0, 1.317], atol=1e-12)
    np.testing.assert_allclose(kin.origins[:, :2], 0.0, atol=1e-12)


def test_paper_initial_configuration_positions_from_the_notes():
    kin = PA10_7C.forward(PAPER_INITIAL_CONFIGURATION)
    elbow, wrist, flange = kin.origins[3], kin.origins[5], kin.origins[7]
    np.testing.assert_allclose(elbow, [-0.3182, 0.0, 0.6352], atol=1e-4)
    np.testing.assert_allclose(wrist, [0.0212, 0.0, 0.9746], atol=1e-4)
    np.testing.assert_allclose(flange, [0.0212, 0.0, 1.0446], atol=1e-4)


def test_rotations_are_orthonormal_and_axes_are_their_z_columns(rng):
    kin = PA10_7C.forward(random_configurations(rng, 20))
    r = kin.rotations
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    np.testing.assert_array_equal(kin.axes, r[..., :, 2])


def _central_difference(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """d f / d q by central differences, ``f(q) -> (..., 3)``; returns ``(..., 3, n)``."""
    cols = []
    for j in range(q.shape[-1]):
        e = np.zeros(q.shape[-1])
        e[j] = h
        cols.append((f(q + e) - f(q - e)) / (2 * h))
    return np.stack(cols, axis=-1)


def test_end_effector_jacobian_matches_finite_differences(rng):
    for q in random_configurations(rng, 25):
        jac = PA10_7C.end_effector_jacobian(PA10_7C.forward(q))
        fd = _central_difference(PA10_7C.end_effector_position, q)
        np.testing.assert_allclose(jac, fd, atol=1e-7)


@pytest.mark.parametrize("frame", range(8))
def test_point_jacobian_of_a_body_fixed_point_matches_finite_differences(rng, frame):
    local = rng.normal(size=3) * 0.2  # a point fixed in the frame, in frame coordinates

    def world(q):
        kin = PA10_7C.forward(q)
        return kin.origins[..., frame, :] + kin.rotations[..., frame, :, :] @ local

    for q in random_configurations(rng, 10):
        kin = PA10_7C.forward(q)
        jac = PA10_7C.point_jacobian(kin, world(q)[None], frame)[0]
        np.testing.assert_allclose(jac, _central_difference(world, q), atol=1e-7)


def test_batched_kinematics_equal_per_configuration_results(rng):
    qs = random_configurations(rng, 12).reshape(3, 4, 7)
    kin = PA10_7C.forward(qs)
    jac = PA10_7C.end_effector_jacobian(kin)
    assert kin.origins.shape == (3, 4, 8, 3)
    assert jac.shape == (3, 4, 3, 7)
    for idx in np.ndindex(3, 4):
        single = PA10_7C.forward(qs[idx])
        np.testing.assert_allclose(kin.origins[idx], single.origins, rtol=0, atol=1e-15)
        np.testing.assert_allclose(kin.axes[idx], single.axes, rtol=0, atol=1e-15)
        np.testing.assert_allclose(jac[idx], PA10_7C.end_effector_jacobian(single), rtol=0, atol=1e-15)


@pytest.mark.parametrize("joint", range(7))
def test_moving_joint_k_moves_nothing_before_link_k(rng, joint):
    q = random_configurations(rng, 1)[0]
    moved = q.copy()
    moved[joint] += 0.3
    before, after = PA10_7C.forward(q), PA10_7C.forward(moved)
    starts0, ends0 = PA10_7C.link_segments(before)
    starts1, ends1 = PA10_7C.link_segments(after)
    # Frame origins 0..joint do not depend on joint `joint + 1` (1-based); frame `joint + 1` turns.
    np.testing.assert_allclose(after.origins[: joint + 1], before.origins[: joint + 1], atol=1e-15)
    np.testing.assert_allclose(after.rotations[: joint + 1], before.rotations[: joint + 1], atol=1e-15)
    assert not np.allclose(after.rotations[joint + 1], before.rotations[joint + 1])
    # Links attached to frames before the joint stay put.
    fixed = PA10_7C.link_frames <= joint
    np.testing.assert_allclose(starts1[fixed], starts0[fixed], atol=1e-15)
    np.testing.assert_allclose(ends1[fixed], ends0[fixed], atol=1e-15)


def test_link_segments_have_the_pa10_lengths(rng):
    starts, ends = PA10_7C.link_segments(PA10_7C.forward(random_configurations(rng, 5)))
    np.testing.assert_allclose(
        np.linalg.norm(ends - starts, axis=-1), np.broadcast_to([0.317, 0.45, 0.48, 0.07], (5, 4))
    )


def test_cross_matches_numpy(rng):
    a, b = rng.normal(size=(2, 6, 5, 3))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), atol=1e-15)


def test_bad_configuration_shape_is_named():
    with pytest.raises(ShapeError, match=r"q must have shape \(\.\.\., 7\), got \(6,\)"):
        PA10_7C.forward(np.zeros(6))


def test_model_validation_names_the_parameter():
    with pytest.raises(ConfigurationError, match="velocity_limits must be > 0"):
        RobotModel(
            name="bad",
            dh_alpha=np.zeros(2),
            dh_d=np.ones(2),
            position_limits=np.ones(2),
            velocity_limits=np.array([1.0, -1.0]),
            link_start=[0],
            link_end=[2],
            link_frames=[1],
            link_radii=[0.0],
            joint_names=("a", "b"),
        )
