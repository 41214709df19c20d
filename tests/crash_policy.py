"""A policy that drives the link nearest an obstacle into it: the worst case the MDP tests score."""

from __future__ import annotations

import numpy as np

from pa10_gym.geometry import critical_point_jacobians, proximity


class CrashPolicy:
    """Drives the link nearest an obstacle straight into it as fast as the joints go.

    From the observation alone: the critical point of the nearest link-obstacle pair should move
    straight at the obstacle's centre, ``C_dot = -n`` (``n`` the unit vector from the centre to
    the point); the joint velocity is the least-norm solution ``J_C^+ (-n)`` of the critical
    point's Jacobian, scaled so that the fastest joint runs at its limit, and commanded through
    the env's action map (v1: ``q_dot / velocity_limits``).

    Args:
        env: a single or vector env of :mod:`pa10_gym` (its ``unwrapped`` gives the layout, the
            nominal robot model and the action map).
    """

    def __init__(self, env) -> None:
        base = env.unwrapped
        self.layout, self.model, self.actions = base.layout, base.robot, base.action_map

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.atleast_2d(observation)
        actions = np.array([self._action(row) for row in obs], dtype=np.float32)
        return (actions if np.ndim(observation) == 2 else actions[0]), state

    def _action(self, observation: np.ndarray) -> np.ndarray:
        s = self.layout.decode(observation).kinematic_state()
        kin = self.model.forward(s.q)
        prox = proximity(*self.model.link_segments(kin), self.model.link_radii, s.obstacle_positions, s.obstacle_radii)
        clearance = np.where(s.obstacle_mask[None, :], prox.clearance, np.inf)
        link, obstacle = np.unravel_index(np.argmin(clearance), clearance.shape)
        jacobian = critical_point_jacobians(self.model, kin, prox)[link, obstacle]
        q_dot = np.linalg.pinv(jacobian) @ -prox.direction[link, obstacle]
        q_dot = q_dot * np.min(self.model.velocity_limits / np.maximum(np.abs(q_dot), 1e-12))
        return self.actions.action(q_dot, s.q)
