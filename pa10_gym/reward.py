"""Reward of the obstacle-avoidance task: tracking, clearance, action effort and collision."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa10_gym.errors import check_non_negative, check_positive

__all__ = ["REWARD_TERMS", "Reward"]

#: Names of the reward terms, in ``info["reward_terms"]``.
REWARD_TERMS = ("tracking", "clearance", "action", "collision")


@dataclass(frozen=True)
class Reward:
    """Per-step reward ``r = tracking + clearance + action + collision``, each term <= 0.

    - ``tracking = -tracking_weight * ||r_d - r_E||`` (error in m);
    - ``clearance = -clearance_weight * sum_pairs max(0, 1 - d / d_T)^2`` over every link-obstacle
      pair with clearance ``d``: zero outside the danger zone, 1 per pair at contact, larger
      when overlapping;
    - ``action = -action_weight * mean(a^2)`` over the normalised action;
    - ``collision = -collision_penalty`` on a step that ends in collision, else 0.

    Args:
        danger_distance: ``d_T``, the danger-zone depth [m], > 0.
        tracking_weight: weight of the tracking error [1/m], >= 0.
        clearance_weight: weight of the clearance barrier, >= 0.
        action_weight: weight of the action cost, >= 0.
        collision_penalty: penalty on collision, >= 0.
    """

    danger_distance: float = 0.05
    tracking_weight: float = 10.0
    clearance_weight: float = 1.0
    action_weight: float = 0.01
    collision_penalty: float = 100.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "danger_distance", check_positive("danger_distance", self.danger_distance))
        for name in ("tracking_weight", "clearance_weight", "action_weight", "collision_penalty"):
            object.__setattr__(self, name, check_non_negative(name, getattr(self, name)))

    def terms(
        self, tracking_error: np.ndarray, clearance: np.ndarray, action: np.ndarray, collision: np.ndarray
    ) -> dict[str, np.ndarray]:
        """The reward terms.

        Args:
            tracking_error: end-effector position error norm [m], shape ``B``.
            clearance: link-obstacle clearances [m], ``B + (L, K)``; ``+inf`` for empty slots.
            action: normalised action (after clipping), ``B + (n,)``.
            collision: whether the step ended in collision, ``B``.

        Returns:
            ``{name: array of shape B}`` for each name in :data:`REWARD_TERMS`.
        """
        barrier = np.maximum(0.0, 1.0 - clearance / self.danger_distance) ** 2
        return {
            "tracking": -self.tracking_weight * tracking_error,
            "clearance": -self.clearance_weight * np.sum(barrier, axis=(-2, -1)),
            "action": -self.action_weight * np.mean(np.square(action), axis=-1),
            "collision": -self.collision_penalty * np.asarray(collision, dtype=float),
        }
