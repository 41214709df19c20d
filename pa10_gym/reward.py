"""Rewards of the obstacle-avoidance task: pay for tracking, charge for danger, effort and collision.

- :class:`Reward` (v1 ids): a bounded positive tracking term, costs below zero, and a collision
  worth the worst case of the steps it forfeits.
- :class:`RewardV2` (v2 ids): every term a share of its weight in ``[0, weight]``, a tracking term
  with slope at every error, and a bounded collision penalty.

Both have the same terms (:data:`REWARD_TERMS`), computed by one compiled function
(:func:`pa10_gym.compiled_step.reward_terms_into`), batched over any leading shape, which the fused
simulation step calls as well.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa10_gym import compiled_step
from pa10_gym.errors import ConfigurationError, check_non_negative, check_positive
from pa10_gym.scene import DEFAULT_SCENE
from pa10_gym.state import DANGER_DISTANCE

__all__ = ["REWARD_TERMS", "Reward", "RewardV2", "StepReward", "terms_by_name"]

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
        _validate(self, positive=("danger_distance", "tracking_scale"))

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
        return _parameters(self, kind=1.0, coarse_weight=0.0, coarse_scale=1.0, worst_error=1.0)

    def barrier(self, clearance: np.ndarray) -> np.ndarray:
        """``min(1, max(0, 1 - d / d_T))^2``: 0 outside the danger zone, 1 at contact and beyond."""
        return _barrier(self.danger_distance, clearance)

    def terms(self, *args: np.ndarray) -> dict[str, np.ndarray]:
        """The reward terms of a step (batch shape ``B``): see :func:`step_terms` for the arguments."""
        return step_terms(self, *args)


@dataclass(frozen=True)
class RewardV2:
    """Per-step reward of the v2 ids: ``r = tracking + clearance + action + smoothness + joint_limit + collision``.

    On a step without collision (``e`` the tracking error [m], ``d`` the smallest link-obstacle
    clearance [m], ``y`` the applied joint velocity over the velocity limits, ``y_prev`` the
    previous step's, both in [-1, 1]^n), every term is the share of its weight that the step
    earns, so it lies in ``[0, weight]``:

    - ``tracking = tracking_weight (1 - tanh(e / tracking_scale))
      + coarse_weight (1 - ln(1 + e / e0) / ln(1 + D / e0))`` with ``e0 = coarse_scale`` and
      ``D = worst_error`` (the scene's diagonal, the largest error there is), ``e`` clamped to
      ``[0, D]``: a fine kernel at the success tolerance (5 mm by default) and a logarithmic
      term that pays the same for halving the error at any error;
    - ``clearance = clearance_weight (1 - min(1, max(0, 1 - d / d_T))^2)``: the full weight outside
      the danger zone, zero at contact (``clearance_weight = 0`` switches the shaping off, for
      constrained RL on ``info["cost"]``);
    - ``action = action_weight (1 - mean(y^2))``;
    - ``smoothness = smoothness_weight (1 - mean((y - y_prev)^2) / 4)``;
    - ``joint_limit = joint_limit_weight`` unless a joint was stopped at its position limit, then 0.

    Properties (checked by ``tests/test_mdp_v2.py``):

    1. Slope everywhere. ``d tracking / d e <= -coarse_weight / ((e0 + D) ln(1 + D / e0)) < 0`` for every
       ``e`` in ``[0, D]`` (the fine kernel only adds to it): a policy far off the path is still
       paid for every millimetre it comes back (with the defaults at least 0.012 per m at
       ``D = 6.93`` m, 0.61 per m at the 12 cm a policy that never moves drifts to, against
       0.63 per m for v1's ``1 - tanh(e / 0.05)`` there and 20 per m at zero).
    2. No gain from ending early. Every step without collision earns ``r >= 0``
       (:attr:`min_step_reward`), and a step that ends the episode in a collision earns exactly
       ``-collision_penalty`` (its other terms are zero). After any history, a collision-free
       continuation earns ``>= 0``, one that collides later ``>= -collision_penalty``; so
       colliding now is worse than every collision-free continuation by at least
       ``collision_penalty`` and never better than colliding later.
    3. A bounded collision. One collision costs ``collision_penalty`` (200 by default, 0.12 of
       the best return ``H r_max = 1700`` of a 1000-step episode) plus the steps it forfeits,
       each worth at most ``r_max`` (:attr:`max_step_reward`, 1.7): never thousands of steps.

    When collisions do not end the episode, each colliding step costs ``collision_penalty`` on top
    of its ordinary terms. Success (:data:`pa10_gym.scoring.SUCCESS_RMS_ERROR`) is defined from the
    same quantities: no collision and an RMS tracking error within the fine kernel's scale.

    Args:
        danger_distance: ``d_T``, the danger-zone depth [m], > 0.
        tracking_weight: weight of the fine tracking kernel, >= 0.
        tracking_scale: error at which the fine kernel has fallen by 76 % [m], > 0.
        coarse_weight: weight of the logarithmic tracking term, > 0 (the slope everywhere needs it).
        coarse_scale: ``e0``, the error below which the logarithmic term is nearly linear [m], > 0.
        worst_error: ``D``, the largest tracking error [m] (the scene box's diagonal), > 0.
        clearance_weight: weight of the clearance shaping, >= 0 (0: off).
        action_weight: weight of the action term, >= 0.
        smoothness_weight: weight of the smoothness term, >= 0.
        joint_limit_weight: weight of the joint-limit term, >= 0.
        collision_penalty: cost of a collision beyond the steps it forfeits, >= 0.
    """

    danger_distance: float = DANGER_DISTANCE
    tracking_weight: float = 0.5
    tracking_scale: float = 0.005
    coarse_weight: float = 0.5
    coarse_scale: float = 0.02
    worst_error: float = DEFAULT_SCENE.diagonal
    clearance_weight: float = 0.5
    action_weight: float = 0.05
    smoothness_weight: float = 0.05
    joint_limit_weight: float = 0.1
    collision_penalty: float = 200.0

    def __post_init__(self) -> None:
        _validate(self, positive=("danger_distance", "tracking_scale", "coarse_weight", "coarse_scale", "worst_error"))

    @property
    def max_step_reward(self) -> float:
        """``r_max``, the largest reward of a step without collision: the sum of the weights."""
        return (
            self.tracking_weight
            + self.coarse_weight
            + self.clearance_weight
            + self.action_weight
            + self.smoothness_weight
            + self.joint_limit_weight
        )

    @property
    def min_step_reward(self) -> float:
        """``r_min = 0``, the smallest reward of a step without collision."""
        return 0.0

    @property
    def min_tracking_slope(self) -> float:
        """The smallest ``|d tracking / d e|`` over ``e`` in ``[0, D]`` [1/m] (property 1)."""
        return self.coarse_weight / (
            (self.coarse_scale + self.worst_error) * np.log1p(self.worst_error / self.coarse_scale)
        )

    def kernel_parameters(self) -> np.ndarray:
        """The weights as the compiled reward's parameter vector (:data:`pa10_gym.compiled_step.REWARD_PARAMETERS`)."""
        return _parameters(
            self,
            kind=2.0,
            coarse_weight=self.coarse_weight,
            coarse_scale=self.coarse_scale,
            worst_error=self.worst_error,
        )

    def barrier(self, clearance: np.ndarray) -> np.ndarray:
        """``min(1, max(0, 1 - d / d_T))^2``: 0 outside the danger zone, 1 at contact and beyond."""
        return _barrier(self.danger_distance, clearance)

    def terms(self, *args: np.ndarray) -> dict[str, np.ndarray]:
        """The reward terms of a step (batch shape ``B``): see :func:`step_terms` for the arguments."""
        return step_terms(self, *args)


#: Either reward.
StepReward = Reward | RewardV2

_WEIGHTS = (
    "tracking_weight",
    "clearance_weight",
    "action_weight",
    "smoothness_weight",
    "joint_limit_weight",
    "collision_penalty",
)


#: Largest reward weight: beyond it the terms of an episode lose their precision in float64 sums.
MAX_WEIGHT = 1e6
#: Largest danger-zone depth and length scale of a reward [m]: the arm is 1.3 m long.
MAX_LENGTH = 10.0


def _validate(reward: StepReward, positive: tuple[str, ...]) -> None:
    for name in positive:
        object.__setattr__(reward, name, check_positive(name, getattr(reward, name)))
        if name != "coarse_weight" and getattr(reward, name) > MAX_LENGTH:
            raise ConfigurationError(f"{name} must be <= {MAX_LENGTH} m, got {getattr(reward, name)!r}")
    for name in (*_WEIGHTS, *(("coarse_weight",) if "coarse_weight" in positive else ())):
        value = check_non_negative(name, getattr(reward, name))
        if value > MAX_WEIGHT:
            raise ConfigurationError(f"{name} must be <= {MAX_WEIGHT:g}, got {value!r}")
        object.__setattr__(reward, name, value)


def _parameters(reward: StepReward, **extra: float) -> np.ndarray:
    values = {name: getattr(reward, name) for name in compiled_step.REWARD_PARAMETERS[:8]}
    values["min_step_reward"] = reward.min_step_reward
    values.update(extra)
    return np.array([values[name] for name in compiled_step.REWARD_PARAMETERS], dtype=np.float64)


def _barrier(danger_distance: float, clearance: np.ndarray) -> np.ndarray:
    clearance = np.asarray(clearance, dtype=float)
    flat = compiled_step.reward_barrier(compiled_step.as_float(clearance.reshape(-1)), float(danger_distance))
    return flat.reshape(clearance.shape)


def step_terms(
    reward: StepReward,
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
        reward: the reward.
        tracking_error: end-effector position error norm [m], ``B``.
        min_clearance: smallest link-obstacle clearance [m], ``B`` (``+inf`` without obstacles).
        action: applied joint velocity over the velocity limits (clipped), ``B + (n,)``.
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
        reward.kernel_parameters(),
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
