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

Checkpoints (:func:`train_dagger` with ``checkpoints``): after each round's collection the round's
data and the actions applied to the envs are written once (:func:`round_path`), and after it and
after each epoch of each fit the progress file (:data:`IMITATION_STATE`: the learner, the fit's
Adam state and minibatch generator, the collection generator, the losses). A resumed run reads
them back, replays the applied actions into fresh envs (the envs are deterministic given their
seeds and actions; every observation is checked), and continues exactly as if never stopped.

Vector-env bookkeeping: under next-step autoreset the step after an episode's end ignores the
action; those steps are neither labelled nor stored, and the expert is told
``episode_start`` on the first observation of the new episode.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.envs.normalization import floored_moments
from agents.methods.imitation_config import BCConfig, DAggerConfig
from agents.methods.torch_state import (
    generator_array,
    load_module_arrays,
    load_optimizer_arrays,
    module_arrays,
    numpy_generator_state,
    optimizer_arrays,
    set_generator_array,
    set_numpy_generator_state,
)
from agents.models.normalizer import ObservationNormalizer
from pa10_gym.errors import ConfigurationError, ShapeError
from pa10_gym.files import read_npz, write_npz
from pa10_gym.scoring import PredictPolicy

__all__ = [
    "IMITATION_STATE",
    "DAggerProgress",
    "Demonstrations",
    "FitProgress",
    "ImitationResult",
    "beta_schedule",
    "collect",
    "fit_bc",
    "has_progress",
    "load_progress",
    "make_learner",
    "make_vector_env",
    "replay_collections",
    "round_path",
    "save_progress",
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
    applied: list[np.ndarray] | None = None,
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
        applied: if given, gets the ``(N, n)`` float32 action batch sent to the env at each step
            (what :func:`replay_collections` needs to put fresh envs where these are).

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
        noisy = np.clip(label + noise * rng.standard_normal(label.shape), -1.0, 1.0) if noise > 0 else label
        action = noisy if learner is None else np.where(use_expert[:, None], noisy, learner(obs))
        action = np.asarray(action, dtype=np.float32)
        keep = ~ignored
        rows_obs.append(obs[keep].astype(np.float32))
        rows_act.append(label[keep])
        rows_acted.append(use_expert[keep])
        if applied is not None:
            applied.append(action)
        obs, _, terminated, truncated, _ = venv.step(action)
        episode_start = ignored.copy()  # the observation after an ignored step starts an episode
        ignored = terminated | truncated
    return Demonstrations(np.concatenate(rows_obs), np.concatenate(rows_act), np.concatenate(rows_acted))


@dataclass(frozen=True, eq=False)
class FitProgress:
    """A fit stopped after some epochs: what continues it exactly.

    Attributes:
        losses: the mean loss of each epoch done.
        optimizer: the Adam state (:func:`~agents.methods.torch_state.optimizer_arrays`).
        generator: the state of the minibatch-order generator (:func:`~agents.methods.torch_state.generator_array`).
    """

    losses: tuple[float, ...]
    optimizer: dict[str, np.ndarray]
    generator: np.ndarray


def fit_bc(
    policy,
    data: Demonstrations,
    normalizer: ObservationNormalizer,
    config: BCConfig,
    start: FitProgress | None = None,
    on_epoch: Callable[[FitProgress], None] | None = None,
) -> list[float]:
    """Fit ``policy`` to ``data`` by minimising ``-log pi(a | s) - ent_weight * H(pi(. | s))``.

    Args:
        policy: the learner; with ``start``, as it was after ``start``'s epochs.
        data: the demonstrations.
        normalizer: the fixed observation normalisation.
        config: epochs, batches, step size, entropy weight, seed of the minibatch order.
        start: continue a fit stopped after these epochs (``None``: from the first).
        on_epoch: called after each epoch with the fit's progress (to checkpoint it).

    Returns:
        The mean loss of each epoch, ``config.epochs`` entries (``start``'s first).
    """
    import torch

    generator = torch.Generator().manual_seed(config.seed)
    obs = torch.as_tensor(normalizer(data.observations))
    act = torch.as_tensor(np.asarray(data.actions, dtype=np.float32))
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    losses: list[float] = []
    if start is not None:
        if len(start.losses) > config.epochs:
            raise ConfigurationError(f"start holds {len(start.losses)} epochs, over epochs = {config.epochs}")
        set_generator_array(generator, start.generator, "the fit's minibatch generator")
        load_optimizer_arrays(optimizer, start.optimizer, "the fit's optimizer state")
        losses = list(start.losses)
    policy.set_training_mode(True)
    for _ in range(len(losses), config.epochs):
        order = torch.randperm(len(obs), generator=generator)
        total = 0.0
        for begin in range(0, len(obs), config.batch_size):
            index = order[begin : begin + config.batch_size]
            _, log_prob, entropy = policy.evaluate_actions(obs[index], act[index])
            loss = -log_prob.mean() - config.ent_weight * entropy.mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * len(index)
        losses.append(total / len(obs))
        if on_epoch is not None:
            on_epoch(FitProgress(tuple(losses), optimizer_arrays(optimizer), generator_array(generator)))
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
        earlier_wall_time_s: wall time of the work done before the checkpoint this run resumed
            from, summed over earlier invocations [s] (0 for a run that did not resume).
    """

    policy: Any
    normalizer: ObservationNormalizer
    data: Demonstrations
    losses: list[list[float]]
    betas: list[float]
    earlier_wall_time_s: float = 0.0

    def act(self, observation: np.ndarray) -> np.ndarray:
        """Deterministic actions for raw observations ``(N, D)``: ``(N, n)`` float32, clipped to the action box."""
        action, _ = self.policy.predict(self.normalizer(observation), deterministic=True)
        return np.asarray(action, dtype=np.float32)


def _aggregate(rounds: list[Demonstrations]) -> Demonstrations:
    """The rounds' demonstrations in one data set, round 0's rows first."""
    return Demonstrations(
        np.concatenate([r.observations for r in rounds]),
        np.concatenate([r.actions for r in rounds]),
        np.concatenate([r.expert_acted for r in rounds]),
    )


def _normalizer(data: Demonstrations, bc: BCConfig) -> ObservationNormalizer:
    return ObservationNormalizer(*floored_moments(data.observations, bc.std_floor), float(len(data)))


def train_dagger(
    env_id: str,
    expert_factory: Callable[[gym.vector.VectorEnv], PredictPolicy],
    bc: BCConfig,
    dagger: DAggerConfig,
    net_arch: tuple[int, ...] = (64, 64),
    log_std_init: float = -2.0,
    seeds: list[int] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    checkpoints: str | Path | None = None,
    resume: bool = False,
) -> ImitationResult:
    """DAgger (see the module docstring); ``dagger.rounds == 1`` is behaviour cloning.

    With ``checkpoints``, the progress is saved in that folder after each round's collection and
    after each epoch of each fit (see :func:`save_progress`); with ``resume`` too, the run
    continues from the progress saved there exactly as if it had never stopped: the collected
    rounds are read back, their actions replayed into the fresh envs (so later rounds draw the
    scenarios the uninterrupted run draws), and the learner, the fit's optimiser and minibatch
    order, and the collection generator are set as they were.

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
        checkpoints: folder of the progress files (``None``: none are written).
        resume: continue from the progress in ``checkpoints``.

    Raises:
        ConfigurationError: on ``resume`` without ``checkpoints`` or without progress there, or
            with progress that does not belong to this run (naming the file and the entry).
    """
    import time

    if resume and (checkpoints is None or not has_progress(checkpoints)):
        raise ConfigurationError(f"resume needs the progress file {IMITATION_STATE} in checkpoints, got {checkpoints}")
    started = time.monotonic()
    folder = None if checkpoints is None else Path(checkpoints)
    venv = make_vector_env(env_id, bc.n_envs, **(env_kwargs or {}))
    expert = expert_factory(venv)
    rng = np.random.default_rng(bc.seed)
    first_seeds = list(seeds) if seeds is not None else [bc.seed + i for i in range(bc.n_envs)]

    def learner():
        return make_learner(
            venv.single_observation_space, venv.single_action_space, net_arch, log_std_init, bc.learning_rate, bc.seed
        )

    policy = None
    progress = DAggerProgress()
    if resume:
        policy = learner()
        progress = load_progress(folder, venv, policy, rng, bc, dagger)
        if len(progress.rounds) < dagger.rounds:  # collections are left: put the envs where they were
            replay_collections(venv, first_seeds, progress.rounds, progress.applied)

    def save(fit: FitProgress | None = None) -> None:
        if folder is not None:
            wall = progress.earlier_wall_time_s + time.monotonic() - started
            save_progress(folder, progress, module_arrays(policy), rng, fit, wall)

    cached: list = [0, None, None]  # rounds aggregated, data, normalizer

    def aggregated() -> tuple[Demonstrations, ObservationNormalizer]:
        if cached[0] != len(progress.rounds):
            data = _aggregate(progress.rounds)
            cached[:] = [len(progress.rounds), data, _normalizer(data, bc)]
        return cached[1], cached[2]

    for k in range(dagger.rounds):
        if k == len(progress.rounds):
            beta = beta_schedule(k, dagger.rampdown_rounds)
            act = None
            if k > 0:
                data_so_far, normalizer_so_far = aggregated()
                act = ImitationResult(policy, normalizer_so_far, data_so_far, [], []).act
            actions: list[np.ndarray] = []
            seeds_k = first_seeds if k == 0 else None
            data_k = collect(venv, expert, act, bc.steps, beta, rng, seeds_k, bc.expert_noise, applied=actions)
            progress.rounds.append(data_k)
            progress.applied.append(np.stack(actions))
            progress.betas.append(beta)
            if policy is None:
                policy = learner()
            save()
        if len(progress.losses) == k:  # the fit of round k is not done
            data, normalizer = aggregated()

            def on_epoch(fit: FitProgress) -> None:
                if len(fit.losses) == bc.epochs:
                    progress.losses.append(list(fit.losses))
                    save()
                    progress.losses.pop()  # appended again once fit_bc returns
                else:
                    save(fit)

            losses = fit_bc(policy, data, normalizer, bc, progress.fit, on_epoch if folder is not None else None)
            progress.losses.append(losses)
            progress.fit = None
    venv.close()
    data, normalizer = aggregated()
    return ImitationResult(policy, normalizer, data, progress.losses, progress.betas, progress.earlier_wall_time_s)


# ----------------------------------------------------------------------------------------- checkpoints
#: The progress file of a checkpointed run, in its checkpoint folder (rewritten at every checkpoint).
IMITATION_STATE = "imitation.npz"
#: Most bytes of one entry of the progress file (a policy layer of 1024 x 1024 float32 takes 4 MB).
MAX_PROGRESS_ENTRY_BYTES = 64 * 1024 * 1024
_NPY_HEADER = 4096


@dataclass(eq=False)
class DAggerProgress:
    """Where a DAgger (or BC) run stands: the rounds collected and the fits done (the run appends to it).

    Attributes:
        rounds: the demonstrations of each round collected.
        applied: the actions sent to the envs in each round, ``(steps, N, n)`` float32.
        betas: ``beta`` of each round collected.
        losses: the epochs' losses of each round whose fit is done.
        fit: the fit of the last round, stopped between epochs, or ``None``.
        earlier_wall_time_s: wall time of the work up to the checkpoint resumed from [s].
        on_disk: rounds whose file is written.
    """

    rounds: list[Demonstrations] = field(default_factory=list)
    applied: list[np.ndarray] = field(default_factory=list)
    betas: list[float] = field(default_factory=list)
    losses: list[list[float]] = field(default_factory=list)
    fit: FitProgress | None = None
    earlier_wall_time_s: float = 0.0
    on_disk: int = 0


def round_path(folder: str | Path, index: int) -> Path:
    """The file of round ``index``'s demonstrations and applied actions in the checkpoint ``folder``."""
    return Path(folder) / f"imitation_round_{index:03d}.npz"


def has_progress(folder: str | Path) -> bool:
    """Whether the checkpoint ``folder`` holds an imitation run's progress file."""
    return (Path(folder) / IMITATION_STATE).is_file()


def save_progress(
    folder: Path,
    progress: DAggerProgress,
    policy: dict[str, np.ndarray],
    rng: np.random.Generator,
    fit: FitProgress | None,
    wall_time_s: float,
) -> None:
    """Write the rounds not yet on disk, then the progress file (each atomically: the progress file last).

    Each round's file (:func:`round_path`) holds its demonstrations (``observations``,
    ``actions``, ``expert_acted``) and ``applied``, the ``(steps, N, n)`` actions sent to the
    envs; it is written once. The progress file holds ``betas``, ``loss_counts`` and ``losses``
    (the epochs' losses of every round, flattened), the learner (``policy.<name>``), the
    collection generator (``rng``), the wall time of the work so far, and for a fit stopped
    between epochs its optimiser (``optimizer.<index>.<key>``) and minibatch ``generator``. A
    process killed at any point leaves the previous progress file, whose rounds are all on disk.
    """
    folder.mkdir(parents=True, exist_ok=True)
    for index in range(progress.on_disk, len(progress.rounds)):
        data = progress.rounds[index]
        write_npz(
            round_path(folder, index),
            observations=data.observations,
            actions=data.actions,
            expert_acted=data.expert_acted,
            applied=progress.applied[index],
        )
    progress.on_disk = len(progress.rounds)
    losses = [*progress.losses, list(fit.losses)] if fit is not None else progress.losses
    arrays = {
        "betas": np.asarray(progress.betas, dtype=np.float64),
        "loss_counts": np.asarray([len(x) for x in losses], dtype=np.int64),
        "losses": np.asarray([v for x in losses for v in x], dtype=np.float64),
        "rng": numpy_generator_state(rng),
        "wall_time_s": np.array(float(wall_time_s)),
        **{f"policy.{name}": value for name, value in policy.items()},
    }
    if fit is not None:
        arrays["generator"] = fit.generator
        arrays.update({f"optimizer.{name}": value for name, value in fit.optimizer.items()})
    write_npz(folder / IMITATION_STATE, **arrays)


def _entry(arrays: dict[str, np.ndarray], name: str, what: str, shape, kind: str) -> np.ndarray:
    value = arrays.get(name)
    if value is None:
        raise ConfigurationError(f"{what} must hold the entry {name!r}, got {sorted(arrays)}")
    if (shape is not None and value.shape != shape) or value.dtype.kind != kind:
        raise ConfigurationError(
            f"{what}: {name} must have shape {shape} and dtype kind {kind!r}, got {value.dtype} {value.shape}"
        )
    if kind == "f" and not np.all(np.isfinite(value)):
        raise ConfigurationError(f"{what}: {name} must be finite")
    return value


def load_progress(
    folder: str | Path,
    venv: gym.vector.VectorEnv,
    policy,
    rng: np.random.Generator,
    bc: BCConfig,
    dagger: DAggerConfig,
) -> DAggerProgress:
    """Read the progress saved by :func:`save_progress` as untrusted data, checked entry by entry against the run.

    Sets ``policy``'s parameters and ``rng``'s state; returns the rounds, their applied actions,
    the betas and losses, and the stopped fit if any.

    Raises:
        ConfigurationError: naming the file and the entry, for anything that is not what this
            run (``bc``, ``dagger``, ``venv``'s spaces, ``policy``'s layers) would have written.
    """
    import torch

    folder = Path(folder)
    path = folder / IMITATION_STATE
    what = f"imitation progress {path}"
    arrays = read_npz(path, "imitation progress", MAX_PROGRESS_ENTRY_BYTES)
    betas = _entry(arrays, "betas", what, None, "f")
    expected = [beta_schedule(k, dagger.rampdown_rounds) for k in range(len(betas))]
    if betas.ndim != 1 or not 1 <= len(betas) <= dagger.rounds or betas.tolist() != expected:
        raise ConfigurationError(
            f"{what}: betas must be the first 1 to {dagger.rounds} betas of the schedule, "
            f"{[beta_schedule(k, dagger.rampdown_rounds) for k in range(dagger.rounds)]}, got {betas.tolist()}"
        )
    n_rounds = len(betas)
    counts = _entry(arrays, "loss_counts", what, None, "i")
    counts_ok = (
        counts.ndim == 1 and len(counts) in (n_rounds - 1, n_rounds) and np.all(counts[: n_rounds - 1] == bc.epochs)
    )
    if not counts_ok or (len(counts) == n_rounds and not 1 <= counts[-1] <= bc.epochs):
        raise ConfigurationError(
            f"{what}: loss_counts must be {bc.epochs} (epochs) for every round but the last, and in [1, {bc.epochs}] "
            f"for the last if it is there ({n_rounds} rounds), got {counts.tolist()}"
        )
    flat = _entry(arrays, "losses", what, (int(counts.sum()),), "f")
    wall = _entry(arrays, "wall_time_s", what, (), "f")
    if wall < 0:
        raise ConfigurationError(f"{what}: wall_time_s must be >= 0, got {float(wall)}")
    known = {"betas", "loss_counts", "losses", "rng", "wall_time_s", "generator"}
    unknown = [k for k in arrays if k not in known and not k.startswith(("policy.", "optimizer."))]
    if unknown:
        raise ConfigurationError(f"{what}: unknown entries {sorted(unknown)}")
    load_module_arrays(policy, {k[7:]: v for k, v in arrays.items() if k.startswith("policy.")}, f"{what}: policy")
    set_numpy_generator_state(rng, arrays.get("rng", np.array(0)), f"{what}: rng")
    losses = np.split(flat, np.cumsum(counts)[:-1]) if len(counts) else []
    progress = DAggerProgress(
        betas=betas.tolist(),
        losses=[x.tolist() for x in losses],
        earlier_wall_time_s=float(wall),
        on_disk=n_rounds,
    )
    optimizer = {k[10:]: v for k, v in arrays.items() if k.startswith("optimizer.")}
    stopped = len(counts) == n_rounds and counts[-1] < bc.epochs
    if stopped != ("generator" in arrays) or (optimizer and not stopped):
        present = sorted(k for k in arrays if k == "generator" or k.startswith("optimizer."))
        raise ConfigurationError(
            f"{what}: generator and optimizer entries must be there exactly when a fit stopped between epochs "
            f"(loss_counts {counts.tolist()}, epochs {bc.epochs}), got {present}"
        )
    if stopped:
        load_optimizer_arrays(torch.optim.Adam(policy.parameters()), optimizer, f"{what}: optimizer")
        set_generator_array(torch.Generator(), arrays["generator"], f"{what}: generator")
        progress.fit = FitProgress(tuple(progress.losses.pop()), optimizer, arrays["generator"])
    n, D = venv.num_envs, venv.single_observation_space.shape[0]
    a = venv.single_action_space.shape[0]
    rows = bc.steps * n
    caps = {
        "observations": rows * D * 4 + _NPY_HEADER,
        "actions": rows * a * 4 + _NPY_HEADER,
        "expert_acted": rows + _NPY_HEADER,
        "applied": rows * a * 4 + _NPY_HEADER,
    }
    for index in range(n_rounds):
        round_file = round_path(folder, index)
        where = f"imitation round {round_file}"
        data = read_npz(round_file, "imitation round", caps, names=tuple(caps))
        m = data["observations"].shape[0] if data["observations"].ndim == 2 else -1
        if not 0 < m <= rows:
            raise ConfigurationError(
                f"{where}: observations must be (M, {D}) with 0 < M <= {rows}, got {data['observations'].shape}"
            )
        observations = _entry(data, "observations", where, (m, D), "f")
        actions = _entry(data, "actions", where, (m, a), "f")
        acted = _entry(data, "expert_acted", where, (m,), "b")
        applied = _entry(data, "applied", where, (bc.steps, n, a), "f")
        if any(x.dtype != np.float32 for x in (observations, actions, applied)):
            raise ConfigurationError(f"{where}: observations, actions and applied must be float32")
        progress.rounds.append(Demonstrations(observations, actions, acted))
        progress.applied.append(applied)
    return progress


def replay_collections(
    venv: gym.vector.VectorEnv, first_seeds: list[int], rounds: list[Demonstrations], applied: list[np.ndarray]
) -> None:
    """Put fresh envs where the collection of ``rounds`` left them: step each round's ``applied`` actions again.

    Round 0 resets with ``first_seeds``, later rounds continue the envs' generators, as
    :func:`train_dagger` does. Every observation the collection kept must come back bit for bit.

    Raises:
        ConfigurationError: when one does not (the envs are not deterministic, or the rounds
            belong to another run).
    """
    n = venv.num_envs
    for index, (data, actions) in enumerate(zip(rounds, applied, strict=True)):
        obs, _ = venv.reset(seed=first_seeds if index == 0 else None)
        ignored = np.zeros(n, dtype=bool)
        row = 0
        for batch in actions:
            kept = obs[~ignored].astype(np.float32)
            if not np.array_equal(kept, data.observations[row : row + len(kept)]):
                raise ConfigurationError(
                    f"replaying the applied actions of imitation round {index} did not reproduce its observations; "
                    "the envs are not deterministic, or the checkpoint belongs to another run"
                )
            row += len(kept)
            obs, _, terminated, truncated, _ = venv.step(batch)
            ignored = terminated | truncated
        if row != len(data):
            raise ConfigurationError(
                f"imitation round {index} holds {len(data)} observations, its applied actions reproduce {row}"
            )
