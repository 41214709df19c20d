"""Numerical edge cases with every named controller as a policy on the env.

Each case runs ten env steps with the controller's policy (collisions do not end the episode, so
the controller keeps acting on the degenerate geometry) and checks that the env keeps stepping,
that actions stay finite and inside the action space, and that the controller's result reports
the degradation where it can (status, ``slack``, ``degenerate``, or only the residuals).
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the env ids)
from baselines.policy import CONTROLLER_NAMES, make_policy
from baselines.results import ControlResult, SolveStatus
from pa10_gym.robot import PA10_7C
from pa10_gym.scene import SceneBox
from pa10_gym.trajectories import line

Q0 = np.array([0.0, -np.pi / 4, 0.0, np.pi / 2, 0.0, -np.pi / 4, 0.0])
KIN0 = PA10_7C.forward(Q0)
STARTS0, ENDS0 = PA10_7C.link_segments(KIN0)
EE0 = PA10_7C.end_effector_position(Q0)
STEPS = 10


@dataclass
class Rollout:
    """What one short run of a policy produced."""

    reset_info: dict
    results: list[ControlResult]
    infos: list[dict]
    actions: list[np.ndarray]


def _rollout(name: str, options: dict, max_obstacles: int = 4, **env_kwargs) -> Rollout:
    env = gym.make("PA10Avoid-v1", terminate_on_collision=False, max_obstacles=max_obstacles, **env_kwargs)
    obs, reset_info = env.reset(seed=0, options=options)
    policy = make_policy(name, env)
    out = Rollout(reset_info, [], [], [])
    for _ in range(STEPS):
        action, _ = policy.predict(obs)
        obs, reward, _terminated, _truncated, info = env.step(action)
        outside = np.count_nonzero(np.abs(action) > 1.0)
        assert info["action_clipped"] == outside, f"{name}: the env must count the controller's excursion"
        excursion = max(float(np.max(np.abs(action))) - 1.0, 0.0)
        assert np.isclose(policy.last_excursion, excursion, rtol=1e-6, atol=1e-6), (
            f"{name}: the policy must report its excursion"
        )
        assert np.isfinite(obs).all() and np.isfinite(reward), f"{name}: non-finite observation or reward"
        result = policy.last_result
        assert np.isfinite(result.joint_velocity).all()
        assert result.status != SolveStatus.FAILED, f"{name}: solve failed"
        out.results.append(result)
        out.infos.append(info)
        out.actions.append(action)
    return out


def _statuses(run: Rollout) -> np.ndarray:
    return np.array([int(r.status) for r in run.results])


def _many_obstacles() -> np.ndarray:
    rng = np.random.default_rng(0)
    points = np.concatenate([STARTS0 + f * (ENDS0 - STARTS0) for f in (0.2, 0.5, 0.8, 1.0)])
    return np.column_stack([points + rng.normal(0.0, 0.03, points.shape), np.full(16, 0.01)])


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_singular_straight_up_pose(name):
    run = _rollout(name, {"initial_configuration": np.zeros(7)})
    first = run.results[0]
    if name in ("qp", "jn"):  # eq. (9)/(8) with the rank-deficient Jacobian: relaxed, not exact
        assert first.status == SolveStatus.RELAXED
    if name == "eq4":
        assert first.status == SolveStatus.RELAXED and first.degenerate


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_target_outside_the_reachable_workspace(name):
    far = line(EE0 + [3.0, 0.0, 0.0], EE0 + [3.1, 0.0, 0.0], 2.0)
    assert np.linalg.norm(far.start - KIN0.origins[1]) > PA10_7C.reach
    wide = SceneBox(low=(-4.0, -4.0, -4.0), high=(4.0, 4.0, 4.0))  # the default box refuses such a target
    run = _rollout(name, {"initial_configuration": Q0, "trajectory": far}, scene=wide)
    assert run.infos[-1]["tracking_error"] > PA10_7C.reach
    statuses = _statuses(run)
    if name in ("qp", "jn"):
        assert np.all(statuses == SolveStatus.RELAXED)
        assert all(r.slack > 1.0 for r in run.results)
    elif name == "dual-net":  # eq. (8) infeasible: the network heads for its relaxation, inside the box
        residuals = [float(r.network_residual) for r in run.results]
        assert all(r.residuals.equality > 1.0 and r.residuals.bounds <= 1e-12 for r in run.results)
        assert max(residuals[1:]) < residuals[0]  # without slacks it would grow: no equilibrium
    elif name in ("eq4", "pinv"):  # solved without bounds: the action leaves the box and the env clips it
        assert all(r.residuals.bounds > 1.0 for r in run.results)
        assert all(
            np.any(np.abs(a) > 1.0) and info["action_clipped"] > 0
            for a, info in zip(run.actions, run.infos, strict=True)
        )
    else:  # dann, dann-eq10, zero: the status stays SOLVED; only the tracking residual shows it
        assert all(r.residuals.equality > 1.0 for r in run.results)


@pytest.mark.parametrize("where", ["link", "joint"])
@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_obstacle_centre_exactly_on_a_link_or_a_joint(name, where):
    centre = 0.5 * (STARTS0[2] + ENDS0[2]) if where == "link" else KIN0.origins[3]
    run = _rollout(name, {"initial_configuration": Q0, "obstacles": np.array([[*centre, 0.0]])})
    assert run.reset_info["collision"]
    assert run.results[0].degenerate, f"{name}: obstacle on the {where} not flagged degenerate"


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_sixteen_obstacles_and_infeasible_obstacle_rows(name):
    run = _rollout(name, {"initial_configuration": Q0, "obstacles": _many_obstacles()}, max_obstacles=16)
    assert run.infos[0]["clearance"].shape == (4, 16)
    assert np.isfinite(run.infos[0]["clearance"]).all()
    if name in ("qp", "jn", "eq4"):  # obstacle rows conflict with tracking: slack fallback / least squares
        assert np.all(_statuses(run) == SolveStatus.RELAXED)
        assert all(r.slack > 0.0 for r in run.results)
    if name in ("dann", "dann-eq10", "qp", "jn", "eq4", "dual-net"):
        assert run.results[0].active_constraints > 0
