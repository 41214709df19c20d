"""Envs for training: scenario seeds from the run's training range, the residual action, monitoring.

The training env is the native vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``,
one batched simulation for all ``n_envs`` envs) behind :class:`~agents.envs.sb3_vec_env.SB3VecEnv`;
:class:`TrainingSeedsVector` gives every episode of every env its scenario seed from the run's
training range, in full and in masked resets alike.

The residual base is a controller of :mod:`baselines` named by ``TrainConfig.base_policy`` (the
DANN by default; ``pa10_gym`` takes the base as an argument and never imports the controllers).
The residual arithmetic and the agent's observation space are
:class:`~pa10_gym.wrappers.ResidualAction`'s, the same as the per-env wrapper's and a loaded agent's.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

import pa10_gym  # noqa: F401  (registers the env ids)
from agents.config import TrainConfig
from agents.envs.tasks import training_task
from baselines.policy import ControllerPolicy, make_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import PredictPolicy
from pa10_gym.wrappers import ResidualAction, ResidualConfig

__all__ = [
    "TRAINING_INFO_KEYS",
    "TrainingSeeds",
    "TrainingSeedsVector",
    "VecResidualAction",
    "VecTrainingSeeds",
    "base_policy_of",
    "make_training_env",
    "observation_space_of",
    "residual_action_of",
    "training_env_kwargs",
]

#: The env's per-env info entries that the training env passes on to SB3's info dicts (callbacks
#: read them: ``cost`` for PPO-Lagrangian, the others for logging).
TRAINING_INFO_KEYS: tuple[str, ...] = ("cost", "collision", "min_clearance", "tracking_error", "joint_limit_hit")


def base_policy_of(config: TrainConfig, env: Any) -> ControllerPolicy | None:
    """The residual base of ``config`` as a policy of ``env`` (any env or vector env), ``None`` in scratch mode."""
    return make_policy(config.base_policy, env) if config.residual else None


def residual_action_of(config: TrainConfig, action_space: gym.spaces.Box) -> ResidualAction:
    """The residual arithmetic of ``config`` on ``action_space``."""
    return ResidualAction(ResidualConfig(config.residual_scale, config.observe_base_action), action_space)


class TrainingSeeds(gym.Wrapper):
    """Reset every episode with the next scenario seed of the run's training range.

    Episode ``k`` of training env ``i`` uses ``config.training_seed(i, first_episode + k)``, so the
    training scenarios are reproducible and never overlap the validation or test seeds. A reset
    with an explicit seed is passed through unchanged.

    Args:
        env: the env.
        config: the run's configuration.
        env_index: index of this env among the run's parallel envs.
        first_episode: episode index to start from (a resumed run continues past the episodes done).
    """

    def __init__(self, env: gym.Env, config: TrainConfig, env_index: int, first_episode: int = 0) -> None:
        super().__init__(env)
        self._config = config
        self._env_index = env_index
        self._episode = first_episode

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset with the next training seed unless ``seed`` is given."""
        if seed is None:
            seed = self._config.training_seed(self._env_index, self._episode)
            self._episode += 1
        return self.env.reset(seed=seed, options=options)


class TrainingSeedsVector(gym.vector.VectorWrapper):
    """:class:`TrainingSeeds` for a vector env: each reset of each env takes the env's next training seed.

    Episode ``k`` of env ``i`` uses ``config.training_seed(i, first_episode + k)``, whether the env
    is reset with all others (a full reset) or alone (``options["reset_mask"]``, the autoresets of
    :class:`~agents.envs.sb3_vec_env.SB3VecEnv`). A reset with explicit seeds is passed through
    unchanged and counts no episode.

    Args:
        env: a vector env with a ``reset_mask`` reset option (:class:`~pa10_gym.vector_env.PA10AvoidVectorEnv`).
        config: the run's configuration (``n_envs`` must be ``env.num_envs``).
        first_episode: episode index to start from (a resumed run continues past the episodes done).
    """

    def __init__(self, env: gym.vector.VectorEnv, config: TrainConfig, first_episode: int = 0) -> None:
        super().__init__(env)
        if env.num_envs != config.n_envs:
            raise ConfigurationError(f"env.num_envs must be config.n_envs = {config.n_envs}, got {env.num_envs}")
        self._config = config
        self._first_episode = first_episode
        #: The next episode index of every env, ``(num_envs,)``.
        self.episodes = np.full(env.num_envs, first_episode, dtype=np.int64)

    def restart(self) -> None:
        """Start every env's seed sequence again at ``first_episode``."""
        self.episodes[:] = self._first_episode

    def first_seeds(self) -> list[int]:
        """The seeds of every env's first episode (``first_episode``)."""
        return [self._config.training_seed(i, self._first_episode) for i in range(self.num_envs)]

    def next_seeds(self, mask: np.ndarray) -> list[int | None]:
        """The seeds of the next reset of the envs in ``mask`` (``None`` elsewhere); counts their episodes."""
        seeds = [self._config.training_seed(i, int(self.episodes[i])) if mask[i] else None for i in range(len(mask))]
        self.episodes[mask] += 1
        return seeds

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset the envs (all, or ``options["reset_mask"]``) with their next training seeds, or with ``seed``."""
        if seed is not None:
            return self.env.reset(seed=seed, options=options)
        n = self.num_envs
        mask = np.asarray((options or {}).get("reset_mask", np.ones(n, dtype=bool)))
        if mask.shape != (n,) or mask.dtype != bool:
            return self.env.reset(options=options)  # the env names the bad reset_mask
        return self.env.reset(seed=self.next_seeds(mask), options=options)


class VecTrainingSeeds(VecEnvWrapper):
    """The SB3 side of :class:`TrainingSeedsVector`: ``seed()`` restarts the training seed sequence.

    stable-baselines3 calls ``venv.seed(run_seed)`` when it builds or loads a model (and the resume
    replay does the same); SB3's default would seed env ``i`` with ``run_seed + i`` at the next
    ``reset()``. Here the scenario seeds already follow from the run seed (``config.training_seed``),
    so ``seed()`` only makes the next ``reset()`` start their sequence again: every episode, the
    first included, gets its training seed. As with SB3's seeds, nothing changes before that
    ``reset()`` (a model loaded onto envs mid-episode keeps their seed counts).

    Args:
        venv: the SB3 ``VecEnv`` over ``seeds``.
        seeds: the vector env wrapper that gives the seeds.
    """

    def __init__(self, venv: VecEnv, seeds: TrainingSeedsVector) -> None:
        super().__init__(venv)
        self.seeds = seeds
        self._restart = False

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Restart the seed sequence at the next ``reset()`` (``seed``, the run seed, is in the config already)."""
        self._restart = True
        return list(self.seeds.first_seeds())

    def reset(self) -> np.ndarray:
        """Reset every env with its next training seed (the first ones after :meth:`seed`)."""
        if self._restart:
            self.seeds.restart()
            self._restart = False
        return self.venv.reset()

    def step_wait(self):
        """The envs' step (autoresets take the next training seeds)."""
        return self.venv.step_wait()


class VecResidualAction(VecEnvWrapper):
    """A stable-baselines3 ``VecEnv`` whose action is a residual on ``base_policy``, queried once per batch.

    The arithmetic of :class:`~pa10_gym.wrappers.ResidualActionWrapper` (both call ``residual``, a
    :class:`~pa10_gym.wrappers.ResidualAction`), but the base policy sees the ``(N, D)``
    observations of all envs in one call, with ``episode_start`` true for the envs that were just
    reset, so a batched controller runs once per step instead of ``N`` times. ``infos`` gain
    ``base_action``, ``residual_action`` and ``applied_action``. The ``terminal_observation`` of a
    finished episode is given the base action of its last step (the base is not asked about an
    observation no action follows).

    Args:
        venv: a ``VecEnv`` of plain envs.
        base_policy: a batched ``predict``-style policy keeping per-env state across calls.
        residual: the residual arithmetic on ``venv``'s action space.
    """

    def __init__(self, venv: VecEnv, base_policy: PredictPolicy, residual: ResidualAction) -> None:
        super().__init__(venv, observation_space=residual.observation_space(venv.observation_space))
        self.base_policy = base_policy
        self.residual_action = residual
        self.base = np.zeros((venv.num_envs, venv.action_space.shape[0]))
        self.base_state: Any = None
        self.applied = self.residual = self.base

    def _query(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        self.base, self.base_state = self.residual_action.base(self.base_policy, obs, self.base_state, episode_start)
        return self.residual_action.observe(obs, self.base)

    def reset(self) -> np.ndarray:
        """Reset every env and the base policy's state."""
        obs = self.venv.reset()
        self.base_state = None
        return self._query(obs, np.ones(self.num_envs, dtype=bool))

    def step_async(self, actions: np.ndarray) -> None:
        """Send ``clip(base + scale * actions)`` to the envs; ``actions`` are the residuals, ``(N, n)``."""
        self.residual = np.asarray(actions, dtype=np.float64).reshape(self.base.shape)
        self.applied = self.residual_action.applied(self.base, self.residual)
        self.venv.step_async(self.applied)

    def step_wait(self):
        """The envs' step, with the next base actions queried (and observed, if configured)."""
        obs, rewards, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            info["base_action"] = self.base[i].copy()
            info["residual_action"] = self.residual[i].copy()
            info["applied_action"] = self.applied[i].copy()
            if "terminal_observation" in info:
                info["terminal_observation"] = self.residual_action.observe(info["terminal_observation"], self.base[i])
        return self._query(obs, np.asarray(dones, dtype=bool)), rewards, dones, infos


def training_env_kwargs(config: TrainConfig) -> dict[str, Any]:
    """Keyword arguments of the training and validation envs: ``config.env_options`` and the task of
    ``config.training_task`` (none for ``"env"``)."""
    task = training_task(config.training_task)
    return dict(config.env_options) if task is None else {**config.env_options, "task": task}


def make_training_env(config: TrainConfig, first_episode: int = 0, **env_kwargs: Any) -> VecEnv:
    """The run's vectorised training env: the native vector env of ``n_envs`` envs as an SB3 ``VecEnv``.

    ``gym.make_vec(config.env_id, num_envs=n_envs, vectorization_mode="vector_entry_point")`` (one
    batched simulation step for all envs) with :class:`TrainingSeedsVector` (every episode's
    scenario seed from the run's training range), :class:`~agents.envs.sb3_vec_env.SB3VecEnv` (the
    same-step autoreset SB3 expects, with :data:`TRAINING_INFO_KEYS` in the infos),
    :class:`VecTrainingSeeds` and SB3's ``VecMonitor`` (episode returns and lengths). In residual
    mode :class:`VecResidualAction` adds the base policy on top: one batched controller, queried
    once per step with the ``(n_envs, D)`` observations of all envs.

    Args:
        config: the run's configuration.
        first_episode: episode index each env starts from.
        **env_kwargs: keyword arguments of the env (passed to ``gym.make_vec`` after those of
            :func:`training_env_kwargs`).
    """
    from stable_baselines3.common.vec_env import VecMonitor

    from agents.envs.sb3_vec_env import SB3VecEnv

    kwargs = {**training_env_kwargs(config), **env_kwargs}
    vector = gym.make_vec(config.env_id, num_envs=config.n_envs, vectorization_mode="vector_entry_point", **kwargs)
    seeds = TrainingSeedsVector(vector, config, first_episode)
    venv: VecEnv = VecMonitor(VecTrainingSeeds(SB3VecEnv(seeds, info_keys=TRAINING_INFO_KEYS), seeds))
    if not config.residual:
        return venv
    return VecResidualAction(venv, base_policy_of(config, venv), residual_action_of(config, venv.action_space))


def observation_space_of(config: TrainConfig) -> gym.spaces.Space:
    """The agent's observation space for ``config`` (the env's, plus the base action if observed)."""
    env = gym.make(config.env_id)
    space = env.observation_space
    if config.residual:
        space = residual_action_of(config, env.action_space).observation_space(space)
    env.close()
    return space
