"""Tasks: the paper scenario and random obstacle sets placed where they matter."""

from __future__ import annotations

import numpy as np
import pytest

from pa10_gym.errors import ConfigurationError
from pa10_gym.geometry import proximity
from pa10_gym.motion import nominal_motion
from pa10_gym.obstacles import PAPER_OBSTACLE_CENTERS, ObstacleSet
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION
from pa10_gym.tasks import PaperTask, RandomTask, make_task


def test_paper_task_is_the_paper_scenario():
    sc = PaperTask().sample(np.random.default_rng(0))
    np.testing.assert_array_equal(sc.initial_configuration, PAPER_INITIAL_CONFIGURATION)
    np.testing.assert_array_equal(sc.obstacles.centers, PAPER_OBSTACLE_CENTERS)
    assert sc.obstacles.is_static and np.all(sc.obstacles.radii == 0)
    np.testing.assert_allclose(sc.trajectory.start, [0.0212, 0.0, 1.0446], atol=1e-4)
    assert float(sc.trajectory.duration) == 10.0


def _clearance_along(scenario, times, q):
    kin = PA10_7C.forward(q)
    centers = scenario.obstacles.state(times)[0]
    prox = proximity(*PA10_7C.link_segments(kin), PA10_7C.link_radii, centers, scenario.obstacles.radii)
    return prox.clearance  # (S, L, K)


@pytest.mark.parametrize("name", ["random", "moving"])
def test_random_obstacles_are_clear_at_start_and_matter_along_the_nominal_motion(name):
    task = make_task(name)
    rng = np.random.default_rng(3)
    near = 0
    for _ in range(20):
        sc = task.sample(rng)
        assert 1 <= sc.obstacles.count <= 3
        assert PA10_7C.within_position_limits(sc.initial_configuration)
        times, path, path_velocity = sc.trajectory.samples(50)
        q = nominal_motion(PA10_7C, sc.initial_configuration, times, path, path_velocity)
        clearance = _clearance_along(sc, times, q)
        assert clearance[0].min() >= task.initial_clearance - 1e-12  # never in collision at t = 0
        # Each obstacle was placed within the band of some link at some sample of this motion.
        per_obstacle = clearance.min(axis=(0, 1))
        assert np.all(per_obstacle <= task.placement_band[1] + 1e-9)
        near += int(np.any(per_obstacle < 0.05))
        # The desired path keeps its distance from every obstacle.
        path = sc.trajectory.position(times)
        centers = sc.obstacles.state(times)[0]
        gap = np.linalg.norm(centers - path[:, None, :], axis=-1) - sc.obstacles.radii
        assert gap.min() >= task.path_clearance - 1e-9
        assert sc.obstacles.is_static == (name == "random")
    assert near == 20  # every scenario brings a link into the danger zone of d_T = 0.05 m


def test_sampling_is_determined_by_the_generator():
    a = RandomTask(moving=True).sample(np.random.default_rng(11))
    b = RandomTask(moving=True).sample(np.random.default_rng(11))
    np.testing.assert_array_equal(a.initial_configuration, b.initial_configuration)
    np.testing.assert_array_equal(a.obstacles.centers, b.obstacles.centers)
    np.testing.assert_array_equal(a.obstacles.velocities, b.obstacles.velocities)
    np.testing.assert_array_equal(a.trajectory.sin_coeffs, b.trajectory.sin_coeffs)


def test_moving_obstacles_follow_their_motion_law():
    obs = ObstacleSet(
        centers=[[0.1, 0.2, 0.3], [0.0, 0.0, 1.0]],
        velocities=[[0.01, 0.0, 0.0], [0.0, 0.0, 0.0]],
        amplitudes=[[0.0, 0.0, 0.0], [0.0, 0.05, 0.0]],
        angular_frequencies=[0.0, 2.0],
        phases=[0.0, 0.5],
    )
    t = np.linspace(0.0, 5.0, 11)
    pos, vel = obs.state(t)
    np.testing.assert_allclose(pos[0], [[0.1, 0.2, 0.3], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(pos[:, 0, 0], 0.1 + 0.01 * t)
    np.testing.assert_allclose(pos[:, 1, 1], 0.05 * (np.sin(2 * t + 0.5) - np.sin(0.5)))
    h = 1e-6
    fd = (obs.state(t + h)[0] - obs.state(t - h)[0]) / (2 * h)
    np.testing.assert_allclose(vel, fd, atol=1e-9)


def test_task_validation_names_the_parameter():
    with pytest.raises(ConfigurationError, match="obstacle_count must be integers"):
        RandomTask(obstacle_count=(3, 1))
    with pytest.raises(ConfigurationError, match="trajectory_kinds must be a non-empty subset"):
        RandomTask(trajectory_kinds=("spiral",))
    with pytest.raises(ConfigurationError, match="task must be one of"):
        make_task("maze")
    with pytest.raises(ConfigurationError, match="radii must be >= 0"):
        ObstacleSet(np.zeros((1, 3)), radii=[-1.0])
