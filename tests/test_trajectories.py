"""Trajectories: the paper circle as in the notes, velocities as derivatives, random paths in the workspace."""

from __future__ import annotations

import numpy as np
import pytest

from pa10_gym.errors import ConfigurationError, ShapeError
from pa10_gym.motion import nominal_motion
from pa10_gym.robot import PA10_7C, PAPER_INITIAL_CONFIGURATION
from pa10_gym.tasks import RandomTask
from pa10_gym.trajectories import (
    PA10_WORKSPACE,
    Trajectory,
    circle,
    figure_eight,
    line,
    paper_circle,
)

START = PA10_7C.end_effector_position(PAPER_INITIAL_CONFIGURATION)
#: Random smooth closed paths: the ``closed`` trajectory kind of the random task.
CLOSED = RandomTask(trajectory_kinds=("closed",))


def _closed_from_start(rng) -> Trajectory:
    """A random closed path of :data:`CLOSED`, moved to start at ``START``."""
    tr = CLOSED.sample(rng).trajectory
    return Trajectory(START, tr.linear, tr.cos_coeffs, tr.sin_coeffs, float(tr.duration), bool(tr.smooth))


def test_paper_circle_is_the_formula_of_the_notes():
    T, r, psi = 10.0, 0.2, np.pi / 6
    t = np.linspace(0.0, T, 101)
    phi = 2 * np.pi * np.sin(np.pi * t / (2 * T)) ** 2
    dphi = (np.pi**2 / T) * np.sin(np.pi * t / T)
    expected = START + r * np.stack([np.cos(phi) - 1, np.cos(psi) * np.sin(phi), -np.sin(psi) * np.sin(phi)], -1)
    expected_vel = (
        r * dphi[:, None] * np.stack([-np.sin(phi), np.cos(psi) * np.cos(phi), -np.sin(psi) * np.cos(phi)], -1)
    )
    pos, vel = paper_circle(START).evaluate(t)
    np.testing.assert_allclose(pos, expected, atol=1e-14)
    np.testing.assert_allclose(vel, expected_vel, atol=1e-14)


def test_paper_circle_options_other_tilt_and_constant_speed():
    t = np.linspace(0.0, 10.0, 51)
    other = paper_circle(START, tilt=-np.pi / 6).position(t)
    paper = paper_circle(START).position(t)
    np.testing.assert_allclose(other[:, :2], paper[:, :2], atol=1e-14)
    np.testing.assert_allclose(other[:, 2] - START[2], -(paper[:, 2] - START[2]), atol=1e-14)
    const = paper_circle(START, timing="constant")
    speed = np.linalg.norm(const.velocity(t[1:-1]), axis=-1)
    np.testing.assert_allclose(speed, 2 * np.pi * 0.2 / 10.0, rtol=1e-12)


def _all_kinds(rng):
    u = np.array([0.0, 1.0, 0.0])
    v = np.array([0.0, 0.0, 1.0])
    return {
        "paper": paper_circle(START),
        "constant": paper_circle(START, timing="constant"),
        "circle": circle(START, 0.15, u, v),
        "line": line(START, START + [0.1, -0.2, 0.05]),
        "figure_eight": figure_eight(START),
        "closed": _closed_from_start(rng),
    }


def test_velocity_is_the_time_derivative_of_position(rng):
    t = np.linspace(0.05, 9.95, 60)
    h = 1e-5
    for name, tr in _all_kinds(rng).items():
        fd = (tr.position(t + h) - tr.position(t - h)) / (2 * h)
        np.testing.assert_allclose(tr.velocity(t), fd, atol=1e-8, err_msg=name)


def test_every_trajectory_starts_at_start_and_rests_after_its_end(rng):
    for name, tr in _all_kinds(rng).items():
        np.testing.assert_allclose(tr.position(0.0), START, atol=1e-15, err_msg=name)
        np.testing.assert_allclose(tr.position(12.0), tr.position(10.0), atol=1e-15, err_msg=name)
        np.testing.assert_allclose(tr.velocity(np.array([10.5, 12.0])), 0.0, atol=1e-15, err_msg=name)
        if name != "line":
            np.testing.assert_allclose(tr.position(10.0), START, atol=1e-12, err_msg=name)  # closed
    np.testing.assert_allclose(line(START, START + 0.1).position(10.0), START + 0.1, atol=1e-15)


def test_smooth_timing_starts_and_stops_at_rest(rng):
    for name, tr in _all_kinds(rng).items():
        if name == "constant":
            continue
        np.testing.assert_allclose(tr.velocity(np.array([0.0, 10.0])), 0.0, atol=1e-14, err_msg=name)


def test_random_closed_paths_stay_in_the_workspace_and_are_trackable(rng):
    check = np.linspace(0.0, 10.0, 1001)
    for _ in range(5):
        scenario = CLOSED.sample(rng)
        tr, start = scenario.trajectory, scenario.trajectory.position(0.0)
        assert np.all(tr.linear == 0.0)  # closed
        path = tr.position(check)
        assert PA10_WORKSPACE.contains(path).all()
        excursion = np.max(np.linalg.norm(path - start, axis=-1))
        assert 0.1 - 1e-9 <= excursion <= 0.25 + 1e-3  # the drawn size, checked on 201 samples
        # Reachable: the arm tracks it (resolved rate, no obstacles) to millimetres within limits.
        times, path, path_velocity = tr.samples(400)
        q = nominal_motion(PA10_7C, scenario.initial_configuration, times, path, path_velocity)
        error = np.linalg.norm(PA10_7C.end_effector_position(q) - tr.position(times), axis=-1)
        assert error.max() < 2e-3
        assert PA10_7C.within_position_limits(q).all()


def test_random_paths_depend_only_on_the_generator_state():
    a = CLOSED.sample(np.random.default_rng(7)).trajectory
    b = CLOSED.sample(np.random.default_rng(7)).trajectory
    np.testing.assert_array_equal(a.sin_coeffs, b.sin_coeffs)
    np.testing.assert_array_equal(a.cos_coeffs, b.cos_coeffs)


def test_stacked_trajectories_evaluate_like_each_one(rng):
    kinds = list(_all_kinds(rng).values())
    batch = Trajectory.stack(kinds)
    t = rng.uniform(0, 11, size=len(kinds))
    pos, vel = batch.evaluate(t)
    for i, tr in enumerate(kinds):
        p, v = tr.evaluate(t[i])
        np.testing.assert_allclose(pos[i], p, atol=1e-15)
        np.testing.assert_allclose(vel[i], v, atol=1e-15)
        np.testing.assert_allclose(batch[i].position(t[i]), p, atol=1e-15)


def test_bad_arguments_are_named():
    with pytest.raises(ConfigurationError, match="radius must be > 0"):
        paper_circle(START, radius=-0.1)
    with pytest.raises(ConfigurationError, match="timing must be one of"):
        paper_circle(START, timing="fast")
    with pytest.raises(ShapeError, match=r"start must have shape \(3,\)"):
        line(np.zeros(2), np.zeros(3))
    with pytest.raises(ConfigurationError, match="duration must be > 0"):
        line(START, START, duration=0.0)
    with pytest.raises(ConfigurationError, match="trajectory_kinds must be a non-empty subset"):
        RandomTask(trajectory_kinds=("spiral",))
