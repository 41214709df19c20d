"""Rollouts and their metrics, for any policy with an SB3-style ``predict``.

Everything that scores a policy lives here, on the lowest floor, so that controllers,
trained agents and the command line are all measured by the same code.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

__all__ = [
    "EpisodeMetrics",
    "EpisodeRecord",
    "PredictPolicy",
    "RandomPolicy",
    "ZeroPolicy",
    "episode_metrics",
    "run_episode",
    "summarize",
]


@runtime_checkable
class PredictPolicy(Protocol):
    """Anything with stable-baselines3's ``predict`` signature."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Actions for ``observation`` (``(D,)`` or ``(N, D)``) and the next recurrent state."""
        ...


class ZeroPolicy:
    """Always the zero action: the arm stands still.

    Args:
        action_dim: action length ``n``.
    """

    def __init__(self, action_dim: int = 7) -> None:
        self.action_dim = action_dim

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Zeros of shape ``(n,)`` or ``(N, n)``."""
        obs = np.asarray(observation)
        return np.zeros(obs.shape[:-1] + (self.action_dim,), dtype=np.float32), state


class RandomPolicy:
    """Uniform random actions in [-1, 1].

    Args:
        action_dim: action length ``n``.
        seed: seed of the policy's own generator.
    """

    def __init__(self, action_dim: int = 7, seed: int | None = None) -> None:
        self.action_dim = action_dim
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """Uniform samples of shape ``(n,)`` or ``(N, n)``."""
        obs = np.asarray(observation)
        shape = obs.shape[:-1] + (self.action_dim,)
        return self.rng.uniform(-1.0, 1.0, shape).astype(np.float32), state


@dataclass(frozen=True, eq=False)
class EpisodeRecord:
    """Time series of one episode with ``T`` steps (index 0 is the reset).

    Attributes:
        time: ``(T + 1,)`` [s]; q: ``(T + 1, n)`` [rad]; ee_position, target_position: ``(T + 1, 3)`` [m];
        tracking_error: ``(T + 1,)`` [m]; clearance: ``(T + 1, L, K)`` [m] (``inf`` in empty slots);
        actions: ``(T, n)`` as given to ``step``; rewards: ``(T,)``; reward_terms: name -> ``(T,)``;
        cost: ``(T + 1,)``; collision, joint_limit_hit: ``(T + 1,)`` bool; action_clipped: ``(T,)`` int;
        compute_time: ``(T,)`` seconds spent in ``predict``; terminated, truncated: how it ended;
        dt: control period [s].
    """

    time: np.ndarray
    q: np.ndarray
    ee_position: np.ndarray
    target_position: np.ndarray
    tracking_error: np.ndarray
    clearance: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    reward_terms: dict[str, np.ndarray]
    cost: np.ndarray
    collision: np.ndarray
    joint_limit_hit: np.ndarray
    action_clipped: np.ndarray
    compute_time: np.ndarray
    terminated: bool
    truncated: bool
    dt: float

    def arrays(self) -> dict[str, np.ndarray]:
        """All series as a flat dict of arrays (for ``np.savez``)."""
        out = {k: np.asarray(v) for k, v in asdict(self).items() if k != "reward_terms"}
        out.update({f"reward_{k}": v for k, v in self.reward_terms.items()})
        return out


def run_episode(
    env: gym.Env,
    policy: PredictPolicy,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
    frame_every: int = 0,
) -> tuple[EpisodeRecord, list[np.ndarray]]:
    """Run one episode of ``policy`` on ``env`` (a single, non-vector env).

    Args:
        env: the env, typically from ``gym.make``; its info must carry the keys of
            :class:`~pa10_gym.env.PA10AvoidEnv`.
        policy: any :class:`PredictPolicy`; called deterministically, one observation at a time.
        seed: reset seed.
        options: reset options.
        max_steps: stop after this many steps even if the episode goes on.
        frame_every: if > 0, ``env.render()`` every this many steps (env needs ``rgb_array`` mode).

    Returns:
        The record and the rendered frames.
    """
    obs, info = env.reset(seed=seed, options=options)
    infos = [info]
    actions, rewards, compute = [], [], []
    frames = [env.render()] if frame_every > 0 else []
    state, episode_start = None, np.ones(1, dtype=bool)
    terminated = truncated = False
    step = 0
    while not (terminated or truncated) and (max_steps is None or step < max_steps):
        t0 = time.perf_counter()
        action, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        compute.append(time.perf_counter() - t0)
        episode_start = np.zeros(1, dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        actions.append(np.asarray(action, dtype=float))
        rewards.append(reward)
        infos.append(info)
        step += 1
        if frame_every > 0 and step % frame_every == 0:
            frames.append(env.render())

    def col(key: str, dtype=float) -> np.ndarray:
        return np.array([inf[key] for inf in infos], dtype=dtype)

    names = list(infos[-1].get("reward_terms", {})) if len(infos) > 1 else []
    record = EpisodeRecord(
        time=col("time"),
        q=col("q"),
        ee_position=col("ee_position"),
        target_position=col("target_position"),
        tracking_error=col("tracking_error"),
        clearance=col("clearance"),
        actions=np.array(actions).reshape(len(actions), -1),
        rewards=np.array(rewards, dtype=float),
        reward_terms={k: np.array([inf["reward_terms"][k] for inf in infos[1:]]) for k in names},
        cost=col("cost"),
        collision=col("collision", bool),
        joint_limit_hit=col("joint_limit_hit", bool),
        action_clipped=np.array([inf["action_clipped"] for inf in infos[1:]], dtype=int),
        compute_time=np.array(compute),
        terminated=bool(terminated),
        truncated=bool(truncated),
        dt=float(env.unwrapped.dt),
    )
    return record, frames


@dataclass(frozen=True)
class EpisodeMetrics:
    """Scores of one episode.

    Attributes:
        episode_return: sum of rewards.
        length: number of steps.
        max_tracking_error, rms_tracking_error: over the steps after the reset [m].
        min_clearance: smallest link-obstacle clearance over the episode [m] (``inf`` without obstacles).
        collision: whether any step ended in collision.
        danger_time: time with any link inside the danger zone (safety cost times ``dt``) [s].
        joint_limit_hits: steps that stopped a joint at its limit.
        actions_clipped: action entries clipped by the env.
        action_smoothness: mean norm of the change of the applied action (the given action clipped
            to [-1, 1], as the env applies it) between steps.
        compute_time_per_step: mean time in ``predict`` [s].
    """

    episode_return: float
    length: int
    max_tracking_error: float
    rms_tracking_error: float
    min_clearance: float
    collision: bool
    danger_time: float
    joint_limit_hits: int
    actions_clipped: int
    action_smoothness: float
    compute_time_per_step: float


def episode_metrics(record: EpisodeRecord) -> EpisodeMetrics:
    """The :class:`EpisodeMetrics` of a record."""
    err = record.tracking_error[1:] if len(record.tracking_error) > 1 else record.tracking_error
    da = np.diff(np.clip(record.actions, -1.0, 1.0), axis=0)
    return EpisodeMetrics(
        episode_return=float(np.sum(record.rewards)),
        length=len(record.rewards),
        max_tracking_error=float(np.max(err)),
        rms_tracking_error=float(np.sqrt(np.mean(err**2))),
        min_clearance=float(np.min(record.clearance)) if record.clearance.size else float("inf"),
        collision=bool(np.any(record.collision)),
        danger_time=float(np.sum(record.cost[1:]) * record.dt),
        joint_limit_hits=int(np.sum(record.joint_limit_hit)),
        actions_clipped=int(np.sum(record.action_clipped)),
        action_smoothness=float(np.mean(np.linalg.norm(da, axis=-1))) if len(da) else 0.0,
        compute_time_per_step=float(np.mean(record.compute_time)) if len(record.compute_time) else 0.0,
    )


def summarize(metrics: list[EpisodeMetrics]) -> dict[str, dict[str, float]]:
    """Mean, standard deviation and worst value of each metric over episodes.

    "Worst" is the minimum for return and clearance, the maximum for everything else.
    """
    if not metrics:
        raise ValueError("metrics must hold at least one episode, got none")
    rows = [asdict(m) for m in metrics]
    lower_is_worse = {"episode_return", "min_clearance"}
    out = {}
    for key in rows[0]:
        values = np.array([r[key] for r in rows], dtype=float)
        worst = np.min(values) if key in lower_is_worse else np.max(values)
        out[key] = {"mean": float(np.mean(values)), "std": float(np.std(values)), "worst": float(worst)}
    return out
