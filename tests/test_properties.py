"""Property-based tests (hypothesis): kinematics, geometry, scene bounds, reward and the env step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import pa10_gym
from pa10_gym.geometry import critical_point_jacobians, proximity
from pa10_gym.obstacles import ObstacleSet
from pa10_gym.reward import Reward
from pa10_gym.robot import PA10_7C
from pa10_gym.trajectories import Trajectory

LIMITS = PA10_7C.position_limits
configurations = arrays(np.float64, 7, elements=st.floats(-1.0, 1.0)).map(lambda u: u * LIMITS)
points = arrays(np.float64, (3,), elements=st.floats(-1.5, 1.5))
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(q=configurations)
def test_forward_kinematics_is_finite_and_keeps_link_lengths(q):
    kin = PA10_7C.forward(q)
    assert np.isfinite(kin.origins).all() and np.isfinite(kin.rotations).all()
    starts, ends = PA10_7C.link_segments(kin)
    np.testing.assert_allclose(np.linalg.norm(ends - starts, axis=-1), [0.317, 0.45, 0.48, 0.07], atol=1e-12)
    assert np.linalg.norm(kin.origins[-1] - kin.origins[1]) <= PA10_7C.reach + 1e-12


@SETTINGS
@given(q=configurations, centers=arrays(np.float64, (3, 3), elements=st.floats(-1.5, 1.5)))
def test_proximity_is_finite_and_no_sampled_link_point_is_closer(q, centers):
    kin = PA10_7C.forward(q)
    starts, ends = PA10_7C.link_segments(kin)
    prox = proximity(starts, ends, PA10_7C.link_radii, centers, np.zeros(3))
    assert np.isfinite(prox.clearance).all() and np.isfinite(prox.direction).all()
    np.testing.assert_allclose(np.linalg.norm(prox.direction, axis=-1), 1.0, atol=1e-12)
    s = np.linspace(0, 1, 257)
    samples = starts[:, None, :] + s[None, :, None] * (ends - starts)[:, None, :]
    sampled = np.linalg.norm(samples[:, None] - centers[None, :, None], axis=-1).min(axis=-1)
    assert np.all(prox.distance <= sampled + 1e-12)
    assert np.isfinite(critical_point_jacobians(PA10_7C, kin, prox)).all()


@SETTINGS
@given(center=points, on_link=st.integers(0, 3), s=st.floats(0.0, 1.0))
def test_obstacle_exactly_on_a_link_or_joint_gives_finite_geometry(center, on_link, s):
    kin = PA10_7C.forward(np.zeros(7))  # the singular straight-up pose
    starts, ends = PA10_7C.link_segments(kin)
    on = starts[on_link] + s * (ends[on_link] - starts[on_link])
    prox = proximity(starts, ends, PA10_7C.link_radii, np.stack([on, center]), np.zeros(2))
    assert np.isfinite(prox.direction).all() and np.isfinite(prox.clearance).all()
    assert prox.clearance[on_link, 0] <= 1e-12


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    env_id=st.sampled_from(pa10_gym.ENV_IDS),
    seed=st.integers(0, 2**31 - 1),
    actions=arrays(np.float32, (20, 7), elements=st.floats(-3.0, 3.0, width=32)),
)
def test_env_steps_stay_finite_and_inside_the_spaces(env_id, seed, actions):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    for a in actions:
        assert env.observation_space.contains(obs)
        obs, reward, terminated, _truncated, info = env.step(a)
        assert np.isfinite(obs).all() and np.isfinite(reward)
        assert np.all(np.abs(info["q"]) <= LIMITS)
        assert info["action_clipped"] == np.count_nonzero(np.abs(a) > 1)
        if terminated:
            obs, _ = env.reset()


coefficients = arrays(np.float64, (3, 3), elements=st.floats(-0.3, 0.3))


@SETTINGS
@given(
    start=points,
    linear=arrays(np.float64, (3,), elements=st.floats(-0.5, 0.5)),
    a=coefficients,
    b=coefficients,
    duration=st.floats(0.5, 20.0),
    smooth=st.booleans(),
)
def test_trajectory_bounds_contain_every_position_and_speed(start, linear, a, b, duration, smooth):
    tr = Trajectory(start, linear, a, b, duration, smooth)
    t = np.linspace(-1.0, duration + 1.0, 2001)
    pos, vel = tr.evaluate(t)
    low, high = tr.position_bounds()
    assert np.all(pos >= low - 1e-12) and np.all(pos <= high + 1e-12)
    assert np.all(np.linalg.norm(vel, axis=-1) <= tr.speed_bound() + 1e-12)
    # A single harmonic is bounded exactly: the bound is reached on a fine grid.
    one = Trajectory(start, np.zeros(3), a[:1], b[:1], duration, smooth)
    grid = one.position(np.linspace(0.0, duration, 20001))
    lo1, hi1 = one.position_bounds()
    np.testing.assert_allclose(grid.min(axis=0), lo1, atol=1e-6)
    np.testing.assert_allclose(grid.max(axis=0), hi1, atol=1e-6)


@SETTINGS
@given(
    centers=arrays(np.float64, (2, 3), elements=st.floats(-1.0, 1.0)),
    velocities=arrays(np.float64, (2, 3), elements=st.floats(-0.3, 0.3)),
    amplitudes=arrays(np.float64, (2, 3), elements=st.floats(-0.3, 0.3)),
    omegas=arrays(np.float64, (2,), elements=st.floats(0.0, 5.0)),
    phases=arrays(np.float64, (2,), elements=st.floats(-3.2, 3.2)),
    duration=st.floats(0.5, 20.0),
)
def test_obstacle_bounds_contain_every_centre_and_speed(centers, velocities, amplitudes, omegas, phases, duration):
    obstacles = ObstacleSet(centers, velocities=velocities, amplitudes=amplitudes,
                            angular_frequencies=omegas, phases=phases)  # fmt: skip
    pos, vel = obstacles.state(np.linspace(0.0, duration, 2001))
    low, high = obstacles.position_bounds(duration)
    assert np.all(pos >= low - 1e-12) and np.all(pos <= high + 1e-12)
    assert np.all(np.linalg.norm(vel, axis=-1) <= obstacles.speed_bound() + 1e-12)


@SETTINGS
@given(
    error=st.floats(0.0, 10.0),
    clearance=st.floats(-1.0, 1.0),
    action=arrays(np.float64, 7, elements=st.floats(-1.0, 1.0)),
    previous=arrays(np.float64, 7, elements=st.floats(-1.0, 1.0)),
    hit=st.booleans(),
)
def test_every_ordinary_step_reward_lies_in_the_stated_interval(error, clearance, action, previous, hit):
    reward = Reward()
    terms = reward.terms(np.float64(error), np.float64(clearance), action, previous, hit, False, np.float64(0.0))
    total = sum(terms.values())
    assert reward.min_step_reward - 1e-12 <= total <= reward.max_step_reward + 1e-12
    assert terms["collision"] == 0.0
