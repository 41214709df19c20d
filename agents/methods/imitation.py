"""Imitation of the DANN: behaviour cloning and DAgger on a stable-baselines3 ``ActorCriticPolicy``.

The ``imitation`` package is not used: its last release (1.0.1) pins gymnasium 0.29 and
stable-baselines3 2.2, older than this project's gymnasium 1.x and stable-baselines3 2.9. What
is here is the small core of the two algorithms:

- **Behaviour cloning** (BC): the expert (by default ``baselines.policy.make_policy("dann", env)``)
  drives ``N`` envs of the native vector env (``gym.make_vec(..., vectorization_mode=
  "vector_entry_point")``, one batched expert call per step); its ``(observation, action)`` pairs
  are the data; the policy's Gaussian is fitted by minimising ``-log pi(a_expert | s)`` (the
  loss of ``imitation.algorithms.bc``, entropy bonus ``ent_weight``).
- **DAgger** (Ross et al., 2011): round ``k`` rolls out the mixture that, at every step and in
  every env, applies the expert's action with probability ``beta_k`` and the learner's
  (deterministic) action otherwise; the expert labels every visited state; the data of all
  rounds are aggregated and the learner is refitted. ``beta_k = max(0, 1 - k / rampdown_rounds)``
  (imitation's ``LinearBetaSchedule``), so round 0 is plain BC.

The learner is the ``ActorCriticPolicy`` that PPO uses, fed observations normalised by fixed
statistics of the data with a floor on the scale (:func:`agents.envs.normalization.floored_moments`),
recomputed from the aggregated data before each DAgger fit (the learner's states lie outside the
expert's statistics, and would be clipped), so it can be saved as a PPO model and PPO can start
from it (the ``ppo-bc`` agent).

Vector-env bookkeeping: under next-step autoreset the step after an episode's end ignores the
action; those steps are neither labelled nor stored, and the expert is told
``episode_start`` on the first observation of the new episode.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from agents.envs.normalization import floored_moments
from agents.methods.imitation_config import BCConfig, DAggerConfig
from agents.models.normalizer import ObservationNormalizer
from pa10_gym.errors import ConfigurationError, ShapeError
from pa10_gym.scoring import PredictPolicy

__all__ = [
    "Demonstrations",
    "ImitationResult",
    "beta_schedule",
    "collect",
    "fit_bc",
    "make_learner",
    "make_vector_env",
    "train_dagger",
]


@dataclass(frozen=True, eq=False)
class Demonstrations:
    """Expert-labelled states.

    Attributes:
        observations: raw env observations, ``(M, D)`` float32.
        actions: the expert's actions there, ``(M, n)`` float32 in [-1, 1].
        expert_acted: whether the expert's action was the one applied, ``(M,)`` bool.
    """

    observations: np.ndarray
    actions: np.ndarray
    expert_acted: np.ndarray

    def __post_init__(self) -> None:
        m = len(self.observations)
        obs, act, acted = np.asarray(self.observations), np.asarray(self.actions), np.asarray(self.expert_acted)
        if obs.ndim != 2 or act.ndim != 2 or len(act) != m or acted.shape != (m,):
            raise ShapeError(
                f"observations (M, D), actions (M, n) and expert_acted (M,) must share M, got "
                f"{obs.shape}, {act.shape}, {acted.shape}"
            )

    def __len__(self) -> int:
        return len(self.observations)

    def __add__(self, other: Demonstrations) -> Demonstrations:
        """The aggregated data set (this one's rows first)."""
        return Demonstrations(
            np.concatenate([self.observations, other.observations]),
            np.concatenate([self.actions, other.actions]),
            np.concatenate([self.expert_acted, other.expert_acted]),
        )


def beta_schedule(round_index: int, rampdown_rounds: int) -> float:
    """``max(0, 1 - round_index / rampdown_rounds)``: the probability that the expert acts in a round."""
    return max(0.0, 1.0 - round_index / rampdown_rounds)


def make_vector_env(env_id: str, n_envs: int, **env_kwargs: Any) -> gym.vector.VectorEnv:
    """The native vector env of ``env_id`` (``vectorization_mode="vector_entry_point"``)."""
    return gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)


def make_learner(
    observation_space: gym.spaces.Box,
    action_space: gym.spaces.Box,
    net_arch: tuple[int, ...],
    log_std_init: float,
    learning_rate: float,
    seed: int,
):
    """A fresh ``ActorCriticPolicy`` with PPO's ``MlpPolicy`` layout (``pi`` and ``vf`` of ``net_arch``)."""
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    torch.manual_seed(seed)
    arch = list(net_arch)
    return ActorCriticPolicy(
        observation_space,
        action_space,
        lr_schedule=lambda _: learning_rate,
        net_arch={"pi": arch, "vf": arch},
        log_std_init=log_std_init,
    )


def collect(
    venv: gym.vector.VectorEnv,
    expert: PredictPolicy,
    learner: Callable[[np.ndarray], np.ndarray] | None,
    steps: int,
    beta: float,
    rng: np.random.Generator,
    seeds: list[int] | None = None,
    noise: float = 0.0,
) -> Demonstrations:
    """Roll out the expert/learner mixture on ``venv``; the expert labels every state visited.

    Args:
        venv: a native vector env (next-step autoreset) of ``N`` envs.
        expert: batched ``predict``-style expert; it sees every visited observation, in order.
        learner: maps ``(N, D)`` raw observations to ``(N, n)`` actions; ``None`` only if ``beta == 1``.
        steps: vector-env steps.
        beta: probability, per env and step, that the expert's action is applied.
        rng: draws the expert/learner choice.
        seeds: reset seeds, one per env (``None``: continue the env's generators).
        noise: standard deviation of Gaussian noise added to the applied expert actions (clipped
            to [-1, 1]); the labels stay clean.

    Returns:
        The visited states (steps whose action was ignored by an autoreset left out) with the
        expert's labels.
    """
    if not 0.0 <= beta <= 1.0:
        raise ConfigurationError(f"beta must lie in [0, 1], got {beta!r}")
    if learner is None and beta < 1.0:
        raise ConfigurationError(f"learner must be given when beta < 1, got None with beta={beta}")
    n = venv.num_envs
    obs, _ = venv.reset(seed=seeds)
    episode_start = np.ones(n, dtype=bool)
    ignored = np.zeros(n, dtype=bool)  # this step's action is ignored (next-step autoreset)
    rows_obs, rows_act, rows_acted = [], [], []
    state = None
    for _ in range(steps):
        label, state = expert.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        label = np.asarray(label, dtype=np.float32).reshape(n, -1)
        use_expert = rng.random(n) < beta
        applied = np.clip(label + noise * rng.standard_normal(label.shape), -1.0, 1.0) if noise > 0 else label
        action = applied if learner is None else np.where(use_expert[:, None], applied, learner(obs))
        keep = ~ignored
        rows_obs.append(obs[keep].astype(np.float32))
        rows_act.append(label[keep])
        rows_acted.append(use_expert[keep])
        obs, _, terminated, truncated, _ = venv.step(np.asarray(action, dtype=np.float32))
        episode_start = ignored.copy()  # the observation after an ignored step starts an episode
        ignored = terminated | truncated
    return Demonstrations(np.concatenate(rows_obs), np.concatenate(rows_act), np.concatenate(rows_acted))


def fit_bc(policy, data: Demonstrations, normalizer: ObservationNormalizer, config: BCConfig) -> list[float]:
    """Fit ``policy`` to ``data`` by minimising ``-log pi(a | s) - ent_weight * H(pi(. | s))``.

    Returns:
        The mean loss of each epoch, ``config.epochs`` entries.
    """
    import torch

    generator = torch.Generator().manual_seed(config.seed)
    obs = torch.as_tensor(normalizer(data.observations))
    act = torch.as_tensor(np.asarray(data.actions, dtype=np.float32))
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    policy.set_training_mode(True)
    losses = []
    for _ in range(config.epochs):
        order = torch.randperm(len(obs), generator=generator)
        total = 0.0
        for start in range(0, len(obs), config.batch_size):
            index = order[start : start + config.batch_size]
            _, log_prob, entropy = policy.evaluate_actions(obs[index], act[index])
            loss = -log_prob.mean() - config.ent_weight * entropy.mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * len(index)
        losses.append(total / len(obs))
    policy.set_training_mode(False)
    return losses


@dataclass(frozen=True, eq=False)
class ImitationResult:
    """What BC or DAgger produced.

    Attributes:
        policy: the fitted ``ActorCriticPolicy`` (on normalised observations).
        normalizer: the fixed observation normalisation it was trained with.
        data: the aggregated demonstrations.
        losses: the loss per epoch, per round (``rounds`` lists).
        betas: ``beta`` of each round.
    """

    policy: Any
    normalizer: ObservationNormalizer
    data: Demonstrations
    losses: list[list[float]]
    betas: list[float]

    def act(self, observation: np.ndarray) -> np.ndarray:
        """Deterministic actions for raw observations ``(N, D)``: ``(N, n)`` float32, clipped to the action box."""
        action, _ = self.policy.predict(self.normalizer(observation), deterministic=True)
        return np.asarray(action, dtype=np.float32)


def train_dagger(
    env_id: str,
    expert_factory: Callable[[gym.vector.VectorEnv], PredictPolicy],
    bc: BCConfig,
    dagger: DAggerConfig,
    net_arch: tuple[int, ...] = (64, 64),
    log_std_init: float = -2.0,
    seeds: list[int] | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> ImitationResult:
    """DAgger (see the module docstring); ``dagger.rounds == 1`` is behaviour cloning.

    Args:
        env_id: the registered env id.
        expert_factory: builds the batched expert for the vector env.
        bc: the data and fit settings of each round.
        dagger: rounds and beta schedule.
        net_arch: hidden layers of the policy (and of its unused value net).
        log_std_init: initial log standard deviation of the Gaussian.
        seeds: reset seeds of the first round, one per env (``None``: ``bc.seed + i``); later
            rounds continue the envs' generators, so every round sees new scenarios.
        env_kwargs: keyword arguments of the env (e.g. ``task``).
    """
    venv = make_vector_env(env_id, bc.n_envs, **(env_kwargs or {}))
    expert = expert_factory(venv)
    rng = np.random.default_rng(bc.seed)
    first_seeds = list(seeds) if seeds is not None else [bc.seed + i for i in range(bc.n_envs)]
    data = collect(venv, expert, None, bc.steps, 1.0, rng, first_seeds, bc.expert_noise)
    normalizer = ObservationNormalizer(*floored_moments(data.observations, bc.std_floor), float(len(data)))
    policy = make_learner(
        venv.single_observation_space, venv.single_action_space, net_arch, log_std_init, bc.learning_rate, bc.seed
    )
    losses = [fit_bc(policy, data, normalizer, bc)]
    betas = [1.0]
    result = ImitationResult(policy, normalizer, data, losses, betas)
    for k in range(1, dagger.rounds):
        beta = beta_schedule(k, dagger.rampdown_rounds)
        data = data + collect(venv, expert, result.act, bc.steps, beta, rng, noise=bc.expert_noise)
        normalizer = ObservationNormalizer(*floored_moments(data.observations, bc.std_floor), float(len(data)))
        losses.append(fit_bc(policy, data, normalizer, bc))
        betas.append(beta)
        result = ImitationResult(policy, normalizer, data, losses, betas)
    venv.close()
    return result
