"""Rollouts and their metrics, for any policy with an SB3-style ``predict``.

Everything that scores a policy lives here, on the lowest floor, so that controllers,
trained agents and the command line are all measured by the same code.

Every per-episode metric is defined over the full horizon of ``H = round(T / dt)`` steps (1000
for the registered ids), so that no early ending can flatter it: when a collision ends the
episode at step ``k < H``, the ``H - k`` steps it forfeits count as in danger and at the
**worst tracking error**, the diagonal of the env's scene box (the largest distance between two
points of the scene, 6.93 m by default, hence above any error an episode can have). Steps
are the ones after the reset (index 1..); ``dt`` is the control period.

=========================  ========  ==========================================================
metric                     unit      definition
=========================  ========  ==========================================================
``episode_return``                   sum of the rewards of the steps taken (the env's reward
                                     already charges a collision for the steps it forfeits)
``length``                 steps     steps taken
``max_tracking_error``     m         largest tracking error over the horizon (the worst error
                                     after a collision)
``rms_tracking_error``     m         root mean square of the tracking error over the ``H``
                                     steps, the forfeited ones at the worst error
``min_clearance``          m         smallest link-obstacle clearance of the episode, reset
                                     included (``inf`` without obstacles)
``collision``                        whether any link touched an obstacle, reset included
``collision_time``         s         time of the first collision; ``H dt`` (the horizon's end)
                                     when there is none
``danger_time``            s         ``dt`` times the steps with a link inside the danger zone
                                     (``info["cost"]``), the forfeited steps all counted
``success``                          no collision and ``rms_tracking_error <=``
                                     :data:`SUCCESS_RMS_ERROR` (5 mm); see below
``joint_limit_hits``       steps     steps that stopped a joint at its position limit
``actions_clipped``        entries   action entries outside [-1, 1] clipped by the env
``action_smoothness``                mean norm of the change of action between steps taken
``compute_time_per_step``  s         mean time in ``predict`` per step taken (per env when
                                     batched)
=========================  ========  ==========================================================

Success is defined once, here, from the quantities the reward pays for: the v2 reward
(:class:`~pa10_gym.reward.RewardV2`) pays for tracking with a fine kernel whose scale is the
success tolerance, and a collision ends the episode and costs its penalty. Time in the danger
zone is not part of success: it is the constraint cost of safe RL (``info["cost"]``), which the
reward pays for only through its switchable clearance shaping, so a success that counted it
would mean different things for a reward-driven agent and a constrained one. ``danger_time`` is
reported beside success instead. (Until this definition, success also required a danger time
of at most 2 s, which the reward barely charged: return and success disagreed.)

:func:`summarize` gives each metric's mean, standard deviation and worst value over episodes
(the minimum for ``episode_return``, ``min_clearance``, ``collision_time`` and ``success``,
the maximum for the others); the mean of ``success`` is the success rate.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from pa10_gym.reward import REWARD_TERMS
from pa10_gym.scene import DEFAULT_SCENE

__all__ = [
    "LOWER_IS_WORSE",
    "METRICS",
    "SUCCESS_RMS_ERROR",
    "EpisodeMetrics",
    "EpisodeRecord",
    "Metric",
    "PredictPolicy",
    "RandomPolicy",
    "episode_metrics",
    "normalised_score",
    "run_episode",
    "run_vector_episodes",
    "summarize",
]

#: Largest RMS tracking error of a successful episode [m]: the fine tracking kernel's scale
#: (:attr:`pa10_gym.reward.RewardV2.tracking_scale`).
SUCCESS_RMS_ERROR = 0.005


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
        dt: control period [s]; horizon: the task's ``H = round(T / dt)`` steps (``None``: the
        steps taken); worst_tracking_error: the error the steps a collision forfeits count at [m].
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
    horizon: int | None = None
    worst_tracking_error: float = field(default=DEFAULT_SCENE.diagonal)

    def arrays(self) -> dict[str, np.ndarray]:
        """All series as a flat dict of arrays (for ``np.savez``)."""
        out = {k: np.asarray(v) for k, v in asdict(self).items() if k not in ("reward_terms", "horizon")}
        out["horizon"] = np.asarray(len(self.rewards) if self.horizon is None else self.horizon)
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

    horizon, worst = _horizon(env)
    record = _record(_columns(infos), actions, rewards, compute, bool(terminated), bool(truncated), env, horizon, worst)
    return record, frames


def _horizon(env: Any) -> tuple[int | None, float]:
    """The env's horizon ``round(T / dt)`` of the current scenario and its scene's diagonal."""
    base = getattr(env, "unwrapped", env)
    scenarios = getattr(base, "scenarios", None)
    scenario = scenarios[0] if scenarios is not None else getattr(base, "scenario", None)
    horizon = None if scenario is None else round(float(scenario.trajectory.duration) / float(base.dt))
    scene = getattr(base, "scene", getattr(getattr(base, "core", None), "scene", DEFAULT_SCENE))
    return horizon, scene.diagonal


#: Info entries of every row (reset and steps) that a record keeps, with their dtypes.
_STATE_KEYS = {
    "time": float,
    "q": float,
    "ee_position": float,
    "target_position": float,
    "tracking_error": float,
    "clearance": float,
    "cost": float,
    "collision": bool,
    "joint_limit_hit": bool,
}
#: Info entries of the steps only (none at the reset), with their dtypes.
_STEP_KEYS = {**{f"reward_{k}": float for k in REWARD_TERMS}, "action_clipped": int}


def _columns(infos: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """The entries a record keeps, each stacked over time, from the reset info and the steps' infos."""
    columns = {key: np.array([inf[key] for inf in infos], dtype=dtype) for key, dtype in _STATE_KEYS.items()}
    columns.update({key: np.array([inf[key] for inf in infos[1:]], dtype=dtype) for key, dtype in _STEP_KEYS.items()})
    return columns


def _record(
    columns: dict[str, np.ndarray],
    actions: np.ndarray,
    rewards: np.ndarray,
    compute: np.ndarray,
    terminated: bool,
    truncated: bool,
    env: Any,
    horizon: int | None,
    worst_tracking_error: float,
) -> EpisodeRecord:
    """An :class:`EpisodeRecord` from the stacked info entries (:func:`_columns`) and the steps' actions,
    rewards and compute times (``T`` rows each)."""
    return EpisodeRecord(
        time=columns["time"],
        q=columns["q"],
        ee_position=columns["ee_position"],
        target_position=columns["target_position"],
        tracking_error=columns["tracking_error"],
        clearance=columns["clearance"],
        actions=np.asarray(actions, dtype=float).reshape(len(actions), -1),
        rewards=np.asarray(rewards, dtype=float),
        reward_terms={k: columns[f"reward_{k}"] for k in REWARD_TERMS},
        cost=columns["cost"],
        collision=columns["collision"],
        joint_limit_hit=columns["joint_limit_hit"],
        action_clipped=columns["action_clipped"],
        compute_time=np.asarray(compute, dtype=float),
        terminated=terminated,
        truncated=truncated,
        dt=float(getattr(env, "unwrapped", env).dt),
        horizon=horizon,
        worst_tracking_error=worst_tracking_error,
    )


def run_vector_episodes(vector_env: Any, policy: PredictPolicy, seeds: list[int]) -> list[EpisodeRecord]:
    """The first episode of every env of a vector env, one seed per env, with a batched policy.

    Gives the same records as :func:`run_episode` on single envs with the same seeds (for a
    policy whose actions do not depend on the batch), at the cost of one batched ``predict``
    per step; the policy's compute time is split evenly over the envs. The batch's info entries
    are stacked once per step and cut per env when the batch is done.

    Args:
        vector_env: a :class:`~pa10_gym.vector_env.PA10AvoidVectorEnv` (or ``gym.make_vec`` of one)
            with ``len(seeds)`` envs.
        policy: any :class:`PredictPolicy`, called on the ``(N, D)`` batch.
        seeds: one reset seed per env.
    """
    n = vector_env.num_envs
    if len(seeds) != n:
        raise ValueError(f"seeds must hold one seed per env ({n}), got {len(seeds)}")
    obs, info = vector_env.reset(seed=list(seeds))
    _, worst = _horizon(vector_env)
    scenarios = vector_env.unwrapped.scenarios
    horizons = [round(float(sc.trajectory.duration) / float(vector_env.unwrapped.dt)) for sc in scenarios]
    states = {key: [np.array(info[key], dtype=dtype)] for key, dtype in _STATE_KEYS.items()}
    steps: dict[str, list[np.ndarray]] = {key: [] for key in (*_STEP_KEYS, "action", "reward", "compute")}
    length = np.zeros(n, dtype=int)  # steps of each env's first episode, final once it ended
    ended = np.zeros(n, dtype=bool)
    flags = [(False, False)] * n
    state, episode_start = None, np.ones(n, dtype=bool)
    while not ended.all():
        t0 = time.perf_counter()
        action, state = policy.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        share = (time.perf_counter() - t0) / n
        episode_start = np.zeros(n, dtype=bool)
        obs, reward, terminated, truncated, info = vector_env.step(action)
        for key, dtype in _STATE_KEYS.items():
            states[key].append(np.array(info[key], dtype=dtype))
        for key, dtype in _STEP_KEYS.items():
            steps[key].append(np.array(info[key], dtype=dtype))
        steps["action"].append(np.array(action, dtype=float).reshape(n, -1))
        steps["reward"].append(np.array(reward, dtype=float))
        steps["compute"].append(np.full(n, share))
        length[~ended] += 1
        for i in np.flatnonzero(~ended & (np.asarray(terminated) | np.asarray(truncated))):
            ended[i] = True
            flags[i] = (bool(terminated[i]), bool(truncated[i]))
    state_series = {key: np.stack(rows, axis=1) for key, rows in states.items()}  # (N, T + 1, ...)
    step_series = {key: np.stack(rows, axis=1) for key, rows in steps.items()}  # (N, T, ...)
    records = []
    for i in range(n):
        t = length[i]
        columns = {key: series[i, : t + 1].copy() for key, series in state_series.items()}
        columns.update({key: step_series[key][i, :t].copy() for key in _STEP_KEYS})
        records.append(
            _record(
                columns,
                step_series["action"][i, :t].copy(),
                step_series["reward"][i, :t].copy(),
                step_series["compute"][i, :t].copy(),
                *flags[i],
                vector_env,
                horizons[i],
                worst,
            )
        )
    return records


@dataclass(frozen=True)
class EpisodeMetrics:
    """Scores of one episode, over the full horizon (see the module's table for each definition).

    Attributes:
        episode_return: sum of rewards.
        length: number of steps taken.
        max_tracking_error, rms_tracking_error: over the horizon, forfeited steps at the worst error [m].
        min_clearance: smallest link-obstacle clearance over the episode [m] (``inf`` without obstacles).
        collision: whether any link touched an obstacle.
        collision_time: time of the first collision, ``H dt`` without one [s].
        danger_time: time with a link inside the danger zone, forfeited steps included [s].
        success: no collision and RMS error <= :data:`SUCCESS_RMS_ERROR` (the module docstring says why).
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
    collision_time: float
    danger_time: float
    success: bool
    joint_limit_hits: int
    actions_clipped: int
    action_smoothness: float
    compute_time_per_step: float


def episode_metrics(record: EpisodeRecord) -> EpisodeMetrics:
    """The :class:`EpisodeMetrics` of a record, over its full horizon."""
    steps = len(record.rewards)
    horizon = steps if record.horizon is None else max(int(record.horizon), steps)
    err = record.tracking_error[1:] if len(record.tracking_error) > 1 else record.tracking_error
    collided = bool(np.any(record.collision))
    # Steps a collision forfeits: only when the collision ended the episode before the horizon.
    forfeited = horizon - steps if (record.terminated and collided) else 0
    full_err = np.concatenate([err, np.full(forfeited, record.worst_tracking_error)])
    first = int(np.argmax(record.collision)) if collided else None
    da = np.diff(np.clip(record.actions, -1.0, 1.0), axis=0)
    danger_time = float((np.sum(record.cost[1:]) + forfeited) * record.dt)
    rms = float(np.sqrt(np.mean(full_err**2)))
    return EpisodeMetrics(
        episode_return=float(np.sum(record.rewards)),
        length=steps,
        max_tracking_error=float(np.max(full_err)),
        rms_tracking_error=rms,
        min_clearance=float(np.min(record.clearance)) if record.clearance.size else float("inf"),
        collision=collided,
        collision_time=float(record.time[first]) if first is not None else float(horizon * record.dt),
        danger_time=danger_time,
        success=(not collided) and rms <= SUCCESS_RMS_ERROR,
        joint_limit_hits=int(np.sum(record.joint_limit_hit)),
        actions_clipped=int(np.sum(record.action_clipped)),
        action_smoothness=float(np.mean(np.linalg.norm(da, axis=-1))) if len(da) else 0.0,
        compute_time_per_step=float(np.mean(record.compute_time)) if len(record.compute_time) else 0.0,
    )


def normalised_score(value, zero, reference):
    """``(R - R_zero) / (R_ref - R_zero)``: 0 for the zero-velocity policy, 1 for the reference (the DANN).

    The one normalisation every learned result is reported in, with the zero-velocity policy's and
    the reference's returns on the same scenarios. Works on floats and arrays alike.

    Raises:
        ValueError: where the reference does not score above the zero policy (the scale is undefined).
    """
    zero, reference = np.asarray(zero, dtype=float), np.asarray(reference, dtype=float)
    if np.any(reference <= zero):
        raise ValueError(f"reference return must exceed the zero policy's, got {reference} against {zero}")
    return (np.asarray(value, dtype=float) - zero) / (reference - zero)


def summarize(metrics: list[EpisodeMetrics]) -> dict[str, dict[str, float]]:
    """Mean, standard deviation and worst value of each metric over episodes.

    "Worst" is the minimum for the metrics in :data:`LOWER_IS_WORSE`, the maximum for the others.
    """
    if not metrics:
        raise ValueError("metrics must hold at least one episode, got none")
    rows = [asdict(m) for m in metrics]
    out = {}
    for key in rows[0]:
        values = np.array([r[key] for r in rows], dtype=float)
        worst = np.min(values) if key in LOWER_IS_WORSE else np.max(values)
        out[key] = {"mean": float(np.mean(values)), "std": float(np.std(values)), "worst": float(worst)}
    return out


# ---------------------------------------------------------------------------------------------
# The metric table: what every document calls each metric, its unit, scale and better direction.


@dataclass(frozen=True)
class Metric:
    """How documents show one per-episode metric of :class:`EpisodeMetrics`.

    Attributes:
        name: the field of :class:`EpisodeMetrics`.
        title: what the metric is called in a column, an axis or a sentence (lower case).
        unit: the unit it is shown in; ``""`` for a count, a flag or a pure number.
        scale: the shown value is ``scale`` times the metric's value (1000 for a length in m shown in mm).
        higher_is_better: whether a larger value is better (default: a smaller one is); ``None`` where
            neither is (``length``: a short episode is worse only when a collision ended it, which
            ``collision`` says).
    """

    name: str
    title: str
    unit: str = ""
    scale: float = 1.0
    higher_is_better: bool | None = False

    def label(self, statistic: str = "") -> str:
        """The title with the unit in brackets and ``statistic`` in parentheses: ``"min clearance [mm] (worst)"``."""
        unit = f" [{self.unit}]" if self.unit else ""
        return f"{self.title}{unit}" + (f" ({statistic})" if statistic else "")

    def shown(self, value: float) -> float:
        """``value`` (the metric's own unit) in the shown unit."""
        return self.scale * float(value)


#: Every metric of :class:`EpisodeMetrics`, in field order: the one table of names, units, scales
#: and better directions that every document writer uses.
METRICS: dict[str, Metric] = {
    metric.name: metric
    for metric in (
        Metric("episode_return", "return", higher_is_better=True),
        Metric("length", "steps taken", higher_is_better=None),
        Metric("max_tracking_error", "max tracking error", "mm", 1e3),
        Metric("rms_tracking_error", "RMS tracking error", "mm", 1e3),
        Metric("min_clearance", "min clearance", "mm", 1e3, higher_is_better=True),
        Metric("collision", "collision"),
        Metric("collision_time", "time of the first collision", "s", higher_is_better=True),
        Metric("danger_time", "danger time", "s"),
        Metric("success", "success", higher_is_better=True),
        Metric("joint_limit_hits", "joint-limit hits"),
        Metric("actions_clipped", "clipped action entries"),
        Metric("action_smoothness", "action change per step"),
        Metric("compute_time_per_step", "compute time per step", "ms", 1e3),
    )
}

#: Metrics whose smallest value over episodes is the worst (:func:`summarize`): the higher-is-better ones.
LOWER_IS_WORSE: tuple[str, ...] = tuple(name for name, metric in METRICS.items() if metric.higher_is_better)
