"""Reward of the obstacle-avoidance task (v1): pay for tracking, charge for danger, effort and collision.

The terms are computed by one compiled function (:func:`pa10_gym.compiled_step.reward_terms_into`),
batched over any leading shape, which the fused simulation step calls as well.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa10_gym import compiled_step
from pa10_gym.errors import check_non_negative, check_positive
from pa10_gym.state import DANGER_DISTANCE

__all__ = ["REWARD_TERMS", "Reward", "terms_by_name"]

#: Names of the reward terms; the env reports each as ``info["reward_<name>"]``.
REWARD_TERMS = ("tracking", "clearance", "action", "smoothness", "joint_limit", "collision")


@dataclass(frozen=True)
class Reward:
    """Per-step reward ``r = tracking + clearance + action + smoothness + joint_limit + collision``.

    On a step without collision (``e`` the tracking error [m], ``d`` the smallest link-obstacle
    clearance [m], ``a`` the clipped normalised action, ``a_prev`` the previous step's applied
    joint velocity over the velocity limits, both in [-1, 1]^n):

    - ``tracking = tracking_weight * (1 - tanh(e / tracking_scale))`` in ``[0, tracking_weight]``;
    - ``clearance = -clearance_weight * min(1, max(0, 1 - d / d_T))^2`` in ``[-clearance_weight, 0]``:
      zero outside the danger zone, ``-clearance_weight`` at contact; it acts on the nearest
      link-obstacle pair, so it is bounded whatever the number of obstacles;
    - ``action = -action_weight * mean(a^2)`` in ``[-action_weight, 0]``;
    - ``smoothness = -smoothness_weight * mean((a - a_prev)^2) / 4`` in ``[-smoothness_weight, 0]``;
    - ``joint_limit = -joint_limit_weight`` when a joint was stopped at its position limit, else 0.

    So every step's reward lies in ``[r_min, r_max]`` with ``r_max = tracking_weight``
    (:attr:`max_step_reward`) and ``r_min = -(clearance_weight + action_weight +
    smoothness_weight + joint_limit_weight)`` (:attr:`min_step_reward`).

    Collision. When a collision ends the episode, with ``F`` steps of the horizon forfeited
    (this step and every later one), the step is worth ``F * r_min - collision_penalty``: all
    other terms are zero and ``collision`` carries the whole value. Why: after any history, a
    collision-free continuation earns at least ``F * r_min`` over the same steps, and one that
    collides later at least ``F * r_min - collision_penalty``; so colliding now is worse than
    every collision-free continuation by at least ``collision_penalty`` and never better than
    colliding later. No policy gains by ending the episode early. When collisions do not end
    the episode (``F = 0``), each colliding step costs ``collision_penalty`` on top of the
    ordinary terms, which still lie in ``[r_min, r_max]``.

    Since ``tracking >= 0`` and the costs are bounded, surviving never scores below the worst
    case; a safe-RL method can set ``clearance_weight = 0`` and read the danger-zone indicator
    ``info["cost"]`` as its constraint signal. The weights balance tracking against clearance
    on the annealing network's episodes (shares in ``README.md``, from
    ``scripts/measure_mdp.py``).

    Args:
        danger_distance: ``d_T``, the danger-zone depth [m], > 0.
        tracking_weight: largest tracking reward per step, >= 0.
        tracking_scale: tracking error at which the tracking reward has fallen by 76 % [m], > 0.
        clearance_weight: clearance cost at contact per step, >= 0.
        action_weight: action cost of a full-speed action per step, >= 0.
        smoothness_weight: cost of a full reversal of every joint per step, >= 0.
        joint_limit_weight: cost of a step stopped at a joint limit, >= 0.
        collision_penalty: cost of a collision beyond the worst case of the steps it forfeits, >= 0.
    """

    danger_distance: float = DANGER_DISTANCE
    tracking_weight: float = 1.0
    tracking_scale: float = 0.05
    clearance_weight: float = 2.0
    action_weight: float = 0.02
    smoothness_weight: float = 0.02
    joint_limit_weight: float = 0.1
    collision_penalty: float = 10.0

    def __post_init__(self) -> None:
        for name in ("danger_distance", "tracking_scale"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in (
            "tracking_weight",
            "clearance_weight",
            "action_weight",
            "smoothness_weight",
            "joint_limit_weight",
            "collision_penalty",
        ):
            object.__setattr__(self, name, check_non_negative(name, getattr(self, name)))

    @property
    def max_step_reward(self) -> float:
        """``r_max``, the largest reward of a step without collision."""
        return self.tracking_weight

    @property
    def min_step_reward(self) -> float:
        """``r_min``, the smallest reward of a step without collision (<= 0)."""
        return -(self.clearance_weight + self.action_weight + self.smoothness_weight + self.joint_limit_weight)

    def kernel_parameters(self) -> np.ndarray:
        """The weights as the compiled reward's parameter vector (:data:`pa10_gym.compiled_step.REWARD_PARAMETERS`)."""
        values = {name: getattr(self, name) for name in compiled_step.REWARD_PARAMETERS[:-1]}
        values["min_step_reward"] = self.min_step_reward
        return np.array([values[name] for name in compiled_step.REWARD_PARAMETERS], dtype=np.float64)

    def barrier(self, clearance: np.ndarray) -> np.ndarray:
        """``min(1, max(0, 1 - d / d_T))^2``: 0 outside the danger zone, 1 at contact and beyond."""
        clearance = np.asarray(clearance, dtype=float)
        flat = compiled_step.reward_barrier(compiled_step.as_float(clearance.reshape(-1)), float(self.danger_distance))
        return flat.reshape(clearance.shape)

    def terms(
        self,
        tracking_error: np.ndarray,
        min_clearance: np.ndarray,
        action: np.ndarray,
        previous_action: np.ndarray,
        joint_limit_hit: np.ndarray,
        collision: np.ndarray,
        forfeited_steps: np.ndarray,
    ) -> dict[str, np.ndarray]:
        """The reward terms of a step (batch shape ``B``), by :func:`pa10_gym.compiled_step.reward_terms`.

        Args:
            tracking_error: end-effector position error norm [m], ``B``.
            min_clearance: smallest link-obstacle clearance [m], ``B`` (``+inf`` without obstacles).
            action: normalised action after clipping, ``B + (n,)``.
            previous_action: previous step's applied joint velocity over the limits, ``B + (n,)``.
            joint_limit_hit: whether a joint was stopped at its limit, ``B``.
            collision: whether the step ended in collision, ``B``.
            forfeited_steps: steps of the horizon a collision ends (this one included), ``B``;
                0 where collisions do not end the episode.

        Returns:
            ``{name: float array of shape B}`` for each name in :data:`REWARD_TERMS`; they sum
            to the reward.
        """
        action = np.asarray(action, dtype=float)
        batch, n = action.shape[:-1], action.shape[-1]
        flat = compiled_step.as_batch
        out = compiled_step.reward_terms(
            self.kernel_parameters(),
            flat(tracking_error, batch, ()),
            flat(min_clearance, batch, ()),
            flat(action, batch, (n,)),
            flat(previous_action, batch, (n,)),
            flat(joint_limit_hit, batch, (), np.bool_),
            flat(collision, batch, (), np.bool_),
            flat(forfeited_steps, batch, ()),
        )
        return terms_by_name(out, batch)


def terms_by_name(terms: np.ndarray, batch: tuple[int, ...]) -> dict[str, np.ndarray]:
    """The kernel's terms ``(N, 6)`` as ``{name: array of shape B}`` in the order of :data:`REWARD_TERMS`."""
    return {name: terms[:, i].reshape(batch) for i, name in enumerate(REWARD_TERMS)}
