"""The native vector env for massively parallel training: same-step autoreset, training seeds, residual base.

:class:`ParallelEnv` runs ``n_envs`` envs of one id in the natively batched simulation
(:class:`~pa10_gym.vector_env.PA10AvoidVectorEnv`, ``autoreset_mode="Disabled"``) and resets the envs
whose episodes ended in the same step, through the vector env's ``reset_mask`` option, so that a
trainer sees:

- ``observation``: the next observation of every env (the first of the next episode where one ended);
- ``final_observation``: the last observation of the episodes that ended (the bootstrap state of a
  truncation), equal to ``observation`` elsewhere;
- ``terminated`` / ``truncated`` apart: a truncation (the 1000-step time limit) is not a terminal
  state, and every trainer of :mod:`agents.parallel` bootstraps it.

Episode ``k`` of env ``i`` resets with scenario seed :func:`training_seed` ``(seed, i, k, n_envs)``,
the formula of :meth:`agents.config.TrainConfig.training_seed`, so the scenarios never reach the
validation or test seeds.

In residual mode the base controller (``baselines.policy.make_policy(base_policy, vector_env)``,
batched) is queried once per step on the raw observations of all envs, and the applied action is
``clip(base + scale * residual)`` (:class:`~pa10_gym.wrappers.ResidualAction`, the arithmetic of the
per-env wrapper and of a loaded agent).

Exact resume: an env's state at any step is a function of its scenario seed and the actions since
its episode started. :meth:`ParallelEnv.state` returns the episode counters and those actions (at
most one episode per env), and :meth:`ParallelEnv.restore` replays them into fresh envs: every env
(arm, scenario, step count) and the residual base's internal state end up bit for bit where they
were.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

import pa10_gym  # noqa: F401  (registers the env ids)
from agents.config import SEEDS_PER_RUN, TRAINING_SEED_LIMIT
from pa10_gym.errors import ConfigurationError, ShapeError
from pa10_gym.wrappers import ResidualAction, ResidualConfig

__all__ = ["STEP_INFO_KEYS", "EnvStep", "ParallelEnv", "ParallelVecEnv", "env_task", "training_seed"]

#: Info entries of the env passed on by :meth:`ParallelEnv.step` (``(N,)`` arrays).
STEP_INFO_KEYS: tuple[str, ...] = ("cost", "collision", "tracking_error", "min_clearance")


def training_seed(seed: int, env_index: int, episode: int, n_envs: int) -> int:
    """Scenario seed of ``episode`` of training env ``env_index`` in run ``seed``: ``seed * 10**6 + i + n_envs * k``.

    Raises:
        ConfigurationError: when the index reaches :data:`~agents.config.SEEDS_PER_RUN` (the run's range).
    """
    k = env_index + n_envs * episode
    if k >= SEEDS_PER_RUN:
        raise ConfigurationError(
            f"training episode index must stay below {SEEDS_PER_RUN} (the run's seed range), got {k} "
            f"(env {env_index}, episode {episode}, {n_envs} envs)"
        )
    return seed * SEEDS_PER_RUN + k


def env_task(env_id: str, obstacle_count: tuple[int, int] | None, training_task: str = "env") -> Any:
    """The task to train on: the env's own, or it with ``obstacle_count`` obstacles, or ``"mixed"``.

    Args:
        env_id: a registered id whose task is a :class:`~pa10_gym.tasks.RandomTask` when
            ``obstacle_count`` is given.
        obstacle_count: ``(low, high)`` obstacles per scenario, or ``None`` for the env's own.
        training_task: ``"env"`` or ``"mixed"`` (:class:`agents.training_tasks.MixedTask`).

    Returns:
        A task object for ``gym.make(env_id, task=...)``, or ``None`` for the env's own task.
    """
    from agents.envs.tasks import training_task as named_task
    from pa10_gym.tasks import RandomTask, make_task

    mixed = named_task(training_task)
    if obstacle_count is None:
        return mixed
    if mixed is not None:
        raise ConfigurationError(f"obstacle_count needs training_task='env', got {training_task!r}")
    task = make_task(gym.spec(env_id).kwargs.get("task", "paper"))
    if not isinstance(task, RandomTask):
        raise ConfigurationError(f"obstacle_count needs an env with a random task, got {env_id!r} ({task!r})")
    return replace(task, obstacle_count=tuple(obstacle_count))


@dataclass(frozen=True, eq=False)
class EnvStep:
    """What :meth:`ParallelEnv.step` returns, every array with a leading ``(N,)`` axis.

    Attributes:
        observation: the agent's next observations (the next episode's first where one ended), float32 ``(N, D)``.
        reward: rewards of the step, float64 ``(N,)``.
        terminated: episodes that reached a terminal state (collision), ``(N,)`` bool.
        truncated: episodes cut by the time limit (not terminal), ``(N,)`` bool.
        final_observation: the last observation of the episodes that ended, ``observation`` elsewhere, ``(N, D)``.
        info: the entries of :data:`STEP_INFO_KEYS`, ``(N,)`` each.
    """

    observation: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    final_observation: np.ndarray
    info: dict[str, np.ndarray]


class ParallelEnv:
    """``n_envs`` envs of ``env_id`` in one batched simulation, for the trainers of :mod:`agents.parallel`.

    Args:
        env_id: a registered id (v1 or later).
        n_envs: number of envs ``N`` >= 1.
        seed: run seed in [0, 100) (training scenarios ``seed * 10**6 + ...``, :func:`training_seed`).
        env_kwargs: keyword arguments of ``gym.make_vec`` (a ``task`` among them).
        base_policy: controller name of the residual base (``baselines.policy``), or ``None`` (scratch).
        residual_scale: residual factor (fraction of the velocity limits), > 0.
        observe_base_action: append the base action to the observation (residual mode).
        record_actions: keep every env's actions since its episode start, for :meth:`state`.
    """

    def __init__(
        self,
        env_id: str,
        n_envs: int,
        seed: int,
        *,
        env_kwargs: dict[str, Any] | None = None,
        base_policy: str | None = None,
        residual_scale: float = 0.05,
        observe_base_action: bool = False,
        record_actions: bool = True,
    ) -> None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ConfigurationError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        if (
            isinstance(seed, bool)
            or not isinstance(seed, (int, np.integer))
            or not 0 <= seed < TRAINING_SEED_LIMIT // SEEDS_PER_RUN
        ):
            raise ConfigurationError(
                f"seed must be an integer in [0, {TRAINING_SEED_LIMIT // SEEDS_PER_RUN}), got {seed!r}"
            )
        self.env_id = env_id
        self.n_envs = int(n_envs)
        self.seed = int(seed)
        self.vector = gym.make_vec(
            env_id, num_envs=self.n_envs, vectorization_mode="vector_entry_point", autoreset_mode="Disabled",
            **(env_kwargs or {}),
        )  # fmt: skip
        self.max_episode_steps = int(self.vector.unwrapped.max_episode_steps)
        self.env_action_space: gym.spaces.Box = self.vector.single_action_space
        self.low = self.env_action_space.low.astype(np.float64)
        self.high = self.env_action_space.high.astype(np.float64)
        self.base = None
        self.residual: ResidualAction | None = None
        space = self.vector.single_observation_space
        if base_policy is not None:
            from baselines.policy import make_policy

            self.base = make_policy(base_policy, self.vector)
            self.residual = ResidualAction(ResidualConfig(residual_scale, observe_base_action), self.env_action_space)
            space = self.residual.observation_space(space)
        #: The agent's observation space (the env's, plus the base action if observed).
        self.observation_space: gym.spaces.Box = space
        #: The agent's action space (the env's action box; a residual lies in it too).
        self.action_space: gym.spaces.Box = self.env_action_space
        self.record_actions = bool(record_actions)
        n, a = self.n_envs, self.action_space.shape[0]
        self.episodes = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self._actions = np.zeros((n, self.max_episode_steps, a), dtype=np.float32) if self.record_actions else None
        self._base_action = np.zeros((n, a))
        self._raw_obs: np.ndarray | None = None
        #: Wall time spent in the vector env's resets (scenario sampling included) [s].
        self.reset_seconds = 0.0
        #: Env resets done (episodes started).
        self.resets = 0

    # ------------------------------------------------------------------------------------------
    def _seeds(self, mask: np.ndarray) -> list[int | None]:
        seeds = [
            training_seed(self.seed, i, int(self.episodes[i]), self.n_envs) if mask[i] else None
            for i in range(self.n_envs)
        ]
        self.episodes[mask] += 1
        self.steps[mask] = 0
        return seeds

    def _agent_observation(self, raw: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """The agent's observation of ``raw``; in residual mode the base is queried here (once per step)."""
        self._raw_obs = raw
        if self.residual is None:
            return raw
        self._base_action, _ = self.residual.base(self.base, raw, None, episode_start)
        return np.asarray(self.residual.observe(raw, self._base_action), dtype=np.float32)

    def reset(self) -> np.ndarray:
        """Reset every env with its first training seed; the agent's observations ``(N, D)``."""
        self.episodes[:] = 0
        everyone = np.ones(self.n_envs, dtype=bool)
        t0 = time.perf_counter()
        raw, _ = self.vector.reset(seed=self._seeds(everyone))
        self.reset_seconds += time.perf_counter() - t0
        self.resets += self.n_envs
        return self._agent_observation(raw, everyone)

    def applied(self, actions: np.ndarray) -> np.ndarray:
        """The env's action for the agent's ``actions`` ``(N, n)``: clipped to the box, or the residual applied."""
        clipped = np.clip(np.asarray(actions, dtype=np.float64), self.low, self.high)
        if self.residual is None:
            return clipped.astype(np.float32)
        return self.residual.applied(self._base_action, clipped)

    def step(self, actions: np.ndarray) -> EnvStep:
        """Step every env with the agent's ``actions`` ``(N, n)`` (clipped to the action box), resetting ended envs.

        Raises:
            ShapeError: for actions of the wrong shape; NonFiniteError (from the env) for NaN/inf.
        """
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != (self.n_envs, self.action_space.shape[0]):
            raise ShapeError(
                f"actions must have shape {(self.n_envs, self.action_space.shape[0])}, got {actions.shape}"
            )
        if self._actions is not None:
            self._actions[np.arange(self.n_envs), self.steps] = actions
        raw, reward, terminated, truncated, info = self.vector.step(self.applied(actions))
        self.steps += 1
        done = terminated | truncated
        last = None
        if done.any():
            # the base is not asked about a last observation that no action follows: it keeps the last base action
            last = raw if self.residual is None else self.residual.observe(raw, self._base_action)
            t0 = time.perf_counter()
            fresh, _ = self.vector.reset(seed=self._seeds(done), options={"reset_mask": done})
            self.reset_seconds += time.perf_counter() - t0
            self.resets += int(done.sum())
            raw = np.where(done[:, None], fresh, raw).astype(np.float32)
        obs = self._agent_observation(raw, done)
        final = obs if last is None else np.where(done[:, None], last, obs).astype(np.float32)
        return EnvStep(
            observation=obs,
            reward=np.asarray(reward, dtype=np.float64),
            terminated=np.asarray(terminated, dtype=bool),
            truncated=np.asarray(truncated & ~terminated, dtype=bool),
            final_observation=final,
            info={key: np.asarray(info[key]) for key in STEP_INFO_KEYS if key in info},
        )

    # ------------------------------------------------------------------------------------------
    def state(self) -> dict[str, np.ndarray]:
        """The envs' state as plain arrays: episode counters, steps and the actions of the current episodes.

        Raises:
            ConfigurationError: if the env was made with ``record_actions=False``.
        """
        if self._actions is None:
            raise ConfigurationError("state() needs record_actions=True")
        longest = int(self.steps.max(initial=0))
        return {
            "episodes": self.episodes.copy(),
            "steps": self.steps.copy(),
            "actions": self._actions[:, :longest].copy(),
        }

    def restore(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """Put every env where :meth:`state` found it, by replaying its episode's actions; the agent's observations.

        Replay step ``t`` runs all envs; env ``i`` starts its episode (reset with that episode's seed)
        at ``t = longest - steps[i]``, so that all replays end together. Before its start an env takes
        zero actions and is reset when its discarded motion ends an episode. As in :meth:`step`, the
        residual base is queried once per step, with ``episode_start`` where an env was reset. Each
        env's arithmetic only involves its own row of the batch, so the replay reproduces the same
        floating-point values and the same base controller state.

        Raises:
            ConfigurationError: for a state of other envs, or when a replayed episode ends before its last step
                (the actions do not belong to these envs).
        """
        episodes = np.asarray(state["episodes"], dtype=np.int64)
        steps = np.asarray(state["steps"], dtype=np.int64)
        actions = np.asarray(state["actions"], dtype=np.float32)
        n, a = self.n_envs, self.action_space.shape[0]
        longest = int(steps.max(initial=0))
        if episodes.shape != (n,) or steps.shape != (n,) or np.any(episodes < 1) or np.any(steps < 0):
            raise ConfigurationError(
                f"state must hold episodes (>= 1) and steps (>= 0) of shape ({n},), got {episodes.shape}, {steps.shape}"
            )
        if actions.shape != (n, longest, a):
            raise ConfigurationError(f"state['actions'] must have shape {(n, longest, a)}, got {actions.shape}")

        def seeds(mask: np.ndarray) -> list[int | None]:
            return [training_seed(self.seed, i, int(episodes[i]) - 1, n) if mask[i] else None for i in range(n)]

        start = longest - steps
        everyone = np.ones(n, dtype=bool)
        raw, _ = self.vector.reset(seed=seeds(everyone))
        obs = self._agent_observation(raw, everyone)
        rows = np.arange(n)
        for t in range(longest):
            active = start <= t
            batch = np.zeros((n, a), dtype=np.float32)
            batch[active] = actions[rows[active], t - start[active]]
            raw, _, terminated, truncated, _ = self.vector.step(self.applied(batch))
            ended = terminated | truncated
            if np.any(ended & active):
                raise ConfigurationError(
                    f"replaying the saved actions ended the episodes of envs {np.flatnonzero(ended & active)[:5]}"
                    " before the checkpoint; the state belongs to other envs or another configuration"
                )
            restart = ended | (start == t + 1)
            if restart.any():
                fresh, _ = self.vector.reset(seed=seeds(restart), options={"reset_mask": restart})
                raw = np.where(restart[:, None], fresh, raw).astype(np.float32)
            obs = self._agent_observation(raw, restart)
        self.episodes[:] = episodes
        self.steps[:] = steps
        if self._actions is not None:
            self._actions[:, :longest] = actions
        return obs

    def close(self) -> None:
        """Close the vector env."""
        self.vector.close()


class ParallelVecEnv(VecEnv):
    """:class:`ParallelEnv` as a stable-baselines3 ``VecEnv`` (same-step autoreset, as SB3 expects).

    The infos of the envs whose episodes ended hold ``terminal_observation`` (the bootstrap state),
    ``TimeLimit.truncated`` (so SB3 bootstraps the value of a truncated episode instead of treating
    it as terminal) and ``episode`` (return and length, for SB3's logs); the other envs' infos are
    empty, so a step costs no per-env Python work beyond SB3's own.

    Args:
        env: the batched envs.
    """

    def __init__(self, env: ParallelEnv) -> None:
        self.env = env
        super().__init__(env.n_envs, env.observation_space, env.action_space)
        self.render_mode = None
        self._actions: np.ndarray | None = None
        self.returns = np.zeros(env.n_envs)
        self.lengths = np.zeros(env.n_envs, dtype=np.int64)

    def reset(self) -> np.ndarray:
        """Reset every env with its first training seed."""
        self.returns[:] = 0.0
        self.lengths[:] = 0
        return self.env.reset()

    def restore(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """Restore the envs (:meth:`ParallelEnv.restore`) and the episode returns and lengths; the observations."""
        obs = self.env.restore(state)
        self.returns = np.array(state["returns"], dtype=np.float64)
        self.lengths = np.array(state["lengths"], dtype=np.int64)
        return obs

    def state(self) -> dict[str, np.ndarray]:
        """:meth:`ParallelEnv.state` plus the running episode returns and lengths."""
        return {**self.env.state(), "returns": self.returns.copy(), "lengths": self.lengths.copy()}

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions for :meth:`step_wait`."""
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)

    def step_wait(self):
        """Step all envs; ended ones are reset at once, their last observation in ``terminal_observation``."""
        st = self.env.step(self._actions)
        done = st.terminated | st.truncated
        self.returns += st.reward
        self.lengths += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i] = {
                "terminal_observation": st.final_observation[i],
                "TimeLimit.truncated": bool(st.truncated[i]),
                "episode": {"r": float(self.returns[i]), "l": int(self.lengths[i]), "t": 0.0},
            }
        self.returns[done] = 0.0
        self.lengths[done] = 0
        return st.observation, st.reward.astype(np.float32), done, infos

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Nothing to seed: the scenario seeds follow from the run seed."""
        return [None] * self.num_envs

    def close(self) -> None:
        """Close the envs."""
        self.env.close()

    def get_images(self):
        """Rendering is not offered by the training envs."""
        raise NotImplementedError("the parallel training envs do not render; use gym.make(..., render_mode=...)")

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """The vector env's attribute, once per requested index."""
        value = getattr(self.env.vector.unwrapped, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set an attribute of the vector env (shared by all envs)."""
        setattr(self.env.vector.unwrapped, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Call a vector env method once; its result for every requested index."""
        result = getattr(self.env.vector.unwrapped, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        """The envs carry no Gymnasium wrappers."""
        return [False for _ in self._get_indices(indices)]
