"""TD3+BC (Fujimoto & Gu, 2021) from a Minari dataset, with torchrl's ``TD3BCLoss`` (``pa10-gym offline``).

The dataset (``pa10-gym dataset``) is read with ``minari.load_dataset`` into transitions
``(observation, action, reward, next observation, terminated, done)``; a truncation at the time
limit is not terminal, so the critic bootstraps through it. Observations are normalised by the
dataset's mean and a floored scale (:func:`agents.envs.normalization.floored_moments` with the
floors of ``--normalization floor``). The transitions go into a torchrl replay buffer; each update
samples a batch, steps the twin critics, and every ``policy_delay`` updates the actor (the TD3
term weighted by ``alpha / mean |Q|`` plus the behaviour-cloning term) and the target networks.

torchrl's own Minari loader (``torchrl.data.datasets.MinariExperienceReplay``) is not used: it
downloads from Minari's remote store, or reads a local dataset only in the HDF5 format
(``main_data.hdf5``), and ``pa10-gym dataset`` writes Minari's arrow format.

The trained actor is saved as an offline agent file (:mod:`agents.offline.policy`): plain arrays
that ``pa10-gym evaluate --policy FILE.npz`` scores.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.dataset import datasets_root, minari_root
from pa10_gym.errors import ConfigurationError

__all__ = [
    "MAX_OFFLINE_STEPS",
    "MAX_TRANSITIONS",
    "OfflineConfig",
    "OfflineResult",
    "load_transitions",
    "train_offline",
]

#: Most gradient updates of one run.
MAX_OFFLINE_STEPS = 10**7
#: Most transitions read from a dataset (10^7: 9 GB of observations and next observations in float32).
MAX_TRANSITIONS = 10**7
#: The file names :func:`train_offline` writes into its folder.
OFFLINE_FILES = ("policy.npz", "training.json")


def _integer(name: str, value: Any, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigurationError(f"{name} must be an integer in [{low}, {high}], got {value!r}")


def _real(name: str, value: Any, low: float, high: float, open_low: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value > high or value < low or (open_low and value == low):
        bracket = "(" if open_low else "["
        raise ConfigurationError(f"{name} must be a number in {bracket}{low}, {high}], got {value!r}")


@dataclass(frozen=True)
class OfflineConfig:
    """A TD3+BC run.

    Attributes:
        dataset_id: the Minari dataset's id.
        datasets: its datasets root (``None``: :func:`agents.dataset.datasets_root`).
        out: the run folder (``policy.npz``, ``training.json``, ``manifest.json``).
        steps: gradient updates of the critics, in ``[1, MAX_OFFLINE_STEPS]``.
        batch_size: transitions per update.
        seed: seeds torch (initial weights, batches, target-policy noise).
        hidden: widths of the hidden layers of actor and critics.
        learning_rate: Adam's step size of actor and critics.
        gamma: discount factor in ``(0, 1]``.
        alpha: TD3+BC's weight of the Q term against behaviour cloning (2.5 in the paper).
        tau: Polyak factor of the target networks.
        policy_delay: critic updates per actor update.
        torch_threads: torch's CPU threads.
    """

    dataset_id: str
    datasets: str | None = None
    out: str = "runs/td3bc"
    steps: int = 20_000
    batch_size: int = 256
    seed: int = 0
    hidden: tuple[int, ...] = (256, 256)
    learning_rate: float = 3e-4
    gamma: float = 0.99
    alpha: float = 2.5
    tau: float = 0.005
    policy_delay: int = 2
    torch_threads: int = 1

    def __post_init__(self) -> None:
        from agents.offline.policy import MAX_LAYERS, MAX_WIDTH

        if not isinstance(self.dataset_id, str) or not self.dataset_id:
            raise ConfigurationError(f"dataset_id must be a Minari dataset id, got {self.dataset_id!r}")
        _integer("steps", self.steps, 1, MAX_OFFLINE_STEPS)
        _integer("batch_size", self.batch_size, 1, 65_536)
        _integer("seed", self.seed, 0, 2**32 - 1)
        _integer("policy_delay", self.policy_delay, 1, 1000)
        _integer("torch_threads", self.torch_threads, 1, 256)
        if not isinstance(self.hidden, tuple) or not 1 <= len(self.hidden) <= MAX_LAYERS - 1:
            raise ConfigurationError(f"hidden must be a tuple of 1 to {MAX_LAYERS - 1} widths, got {self.hidden!r}")
        for width in self.hidden:
            _integer("hidden width", width, 1, MAX_WIDTH)
        _real("learning_rate", self.learning_rate, 0.0, 1.0, open_low=True)
        _real("gamma", self.gamma, 0.0, 1.0, open_low=True)
        _real("alpha", self.alpha, 0.0, 1e6)
        _real("tau", self.tau, 0.0, 1.0, open_low=True)


@dataclass(frozen=True)
class OfflineResult:
    """What :func:`train_offline` wrote.

    Attributes:
        policy_path: the offline agent file.
        transitions: transitions in the dataset.
        steps: gradient updates made.
        wall_time_s: wall time [s].
        final_losses: the last logged critic, actor and behaviour-cloning losses.
    """

    policy_path: Path
    transitions: int
    steps: int
    wall_time_s: float
    final_losses: dict[str, float]


def load_transitions(dataset) -> dict[str, np.ndarray]:
    """The transitions of a Minari dataset: ``observation`` ``(M, D)``, ``action`` ``(M, A)``, ``reward``,
    ``terminated``, ``done`` ``(M,)`` and ``next_observation`` ``(M, D)``, over every episode in order.

    Raises:
        ConfigurationError: for more than :data:`MAX_TRANSITIONS` transitions, an observation or action
            space other than a flat box, or non-finite values.
    """
    import gymnasium as gym

    for name, space in (("observation", dataset.observation_space), ("action", dataset.action_space)):
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ConfigurationError(f"dataset {dataset.id}: the {name} space must be a flat Box, got {space}")
    if dataset.total_steps > MAX_TRANSITIONS:
        raise ConfigurationError(
            f"dataset {dataset.id} holds {dataset.total_steps} transitions, over the cap of {MAX_TRANSITIONS}"
        )
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("observation", "action", "reward", "terminated", "done",
                                                           "next_observation")}  # fmt: skip
    for episode in dataset.iterate_episodes():
        obs = np.asarray(episode.observations, dtype=np.float32)
        parts["observation"].append(obs[:-1])
        parts["next_observation"].append(obs[1:])
        parts["action"].append(np.asarray(episode.actions, dtype=np.float32))
        parts["reward"].append(np.asarray(episode.rewards, dtype=np.float32))
        terminated = np.asarray(episode.terminations, dtype=bool)
        parts["terminated"].append(terminated)
        parts["done"].append(terminated | np.asarray(episode.truncations, dtype=bool))
    data = {k: np.concatenate(v) for k, v in parts.items()}
    for key, value in data.items():
        if value.dtype != bool and not np.all(np.isfinite(value)):
            raise ConfigurationError(f"dataset {dataset.id}: {key} holds non-finite values")
    return data


def _networks(obs_size: int, action_size: int, hidden: tuple[int, ...]):
    """The actor (``tanh`` output) and one critic ``Q(s, a)`` as torchrl modules."""
    import torch
    from torch import nn
    from torchrl.data import Bounded
    from torchrl.modules import MLP, Actor, ValueOperator

    class Critic(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.mlp = MLP(in_features=obs_size + action_size, out_features=1, num_cells=list(hidden))

        def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
            return self.mlp(torch.cat([observation, action], dim=-1))

    body = MLP(in_features=obs_size, out_features=action_size, num_cells=list(hidden), activation_class=nn.ReLU)
    spec = Bounded(-torch.ones(action_size), torch.ones(action_size), (action_size,))
    actor = Actor(module=nn.Sequential(body, nn.Tanh()), spec=spec, in_keys=["observation"])
    critic = ValueOperator(module=Critic(), in_keys=["observation", "action"])
    return actor, critic, spec


def train_offline(
    config: OfflineConfig, command: str | None = None, progress: Callable[[range], Any] | None = None
) -> OfflineResult:
    """Train TD3+BC on the dataset of ``config`` and write the offline agent to ``config.out``.

    The run folder is locked while it is written; ``manifest.json`` says ``running`` until every file is
    written, then ``complete``.

    Args:
        config: the run.
        command: the command line (manifest, lock).
        progress: wraps the range of update indices (e.g. a progress bar); ``None``: plain.

    Returns:
        What was written.
    """
    import minari
    import torch
    from tensordict import TensorDict
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.objectives import SoftUpdate
    from torchrl.objectives.td3_bc import TD3BCLoss

    from agents.envs.normalization import floored_moments, std_floor_for
    from agents.offline.policy import load_offline_policy, save_offline_policy
    from pa10_gym import files

    start = time.perf_counter()
    root = datasets_root(config.datasets)
    with files.output_lock(config.out, "--out", command) as out:
        files.write_manifest(out, status="running", command=command, files=[])
        with minari_root(root):
            try:
                dataset = minari.load_dataset(config.dataset_id)
            except (FileNotFoundError, ValueError) as error:
                raise ConfigurationError(
                    f"dataset {config.dataset_id} cannot be loaded from {root}: {error}"
                ) from error
            data = load_transitions(dataset)
            env_id = dataset.spec.env_spec.id if dataset.spec.env_spec is not None else None
        obs_space = dataset.observation_space
        mean, var = floored_moments(data["observation"], std_floor_for(obs_space))
        scale = np.sqrt(var + 1e-8).astype(np.float32)
        mean = mean.astype(np.float32)
        torch.manual_seed(config.seed)
        torch.set_num_threads(config.torch_threads)
        m, d = data["observation"].shape
        a = data["action"].shape[1]
        transitions = TensorDict(
            {
                "observation": torch.from_numpy((data["observation"] - mean) / scale),
                "action": torch.from_numpy(data["action"]),
                "next": {
                    "observation": torch.from_numpy((data["next_observation"] - mean) / scale),
                    "reward": torch.from_numpy(data["reward"]).unsqueeze(-1),
                    "terminated": torch.from_numpy(data["terminated"]).unsqueeze(-1),
                    "done": torch.from_numpy(data["done"]).unsqueeze(-1),
                },
            },
            batch_size=[m],
        )
        buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(m), batch_size=config.batch_size)
        buffer.extend(transitions)
        actor, critic, spec = _networks(d, a, config.hidden)
        loss = TD3BCLoss(actor, critic, action_spec=spec, alpha=config.alpha)
        loss.make_value_estimator(gamma=config.gamma)
        critic_params = list(loss.qvalue_network_params.flatten_keys().values())
        actor_params = list(loss.actor_network_params.flatten_keys().values())
        critic_optimizer = torch.optim.Adam(critic_params, lr=config.learning_rate)
        actor_optimizer = torch.optim.Adam(actor_params, lr=config.learning_rate)
        targets = SoftUpdate(loss, tau=config.tau)
        log, last = [], {}
        every = max(1, config.steps // 100)
        indices = range(config.steps)
        for step in indices if progress is None else progress(indices):
            batch = buffer.sample()
            critic_loss, _ = loss.qvalue_loss(batch)
            critic_optimizer.zero_grad()
            critic_loss.backward()
            critic_optimizer.step()
            if step % config.policy_delay == 0:
                actor_loss, metadata = loss.actor_loss(batch)
                actor_optimizer.zero_grad()
                actor_loss.backward()
                actor_optimizer.step()
                targets.step()
                last = {"actor": actor_loss.item(), "bc": metadata["bc_loss"].item(), "critic": critic_loss.item()}
            if (step + 1) % every == 0 or step + 1 == config.steps:
                log.append({"step": step + 1, **last})
        with torch.no_grad(), loss.actor_network_params.to_module(loss.actor_network):
            linears = [layer for layer in actor.module.modules() if isinstance(layer, torch.nn.Linear)]
            weights = [layer.weight.detach().numpy().copy() for layer in linears]
            biases = [layer.bias.detach().numpy().copy() for layer in linears]
            probe = transitions[: min(m, 256)].clone()
            expected = actor(probe)["action"].numpy()
        meta = {
            "env_id": env_id or "unknown-v0",
            "observation_size": d,
            "action_size": a,
            "layers": len(weights),
            "algorithm": "td3+bc (torchrl TD3BCLoss)",
            "dataset_id": config.dataset_id,
            "steps": config.steps,
        }
        policy_path = save_offline_policy(out / "policy.npz", weights, biases, mean, scale, meta)
        saved = load_offline_policy(policy_path).action(data["observation"][: len(expected)])
        if not np.allclose(saved, expected, atol=1e-5):  # the file is the trained actor, layer by layer
            raise RuntimeError(f"the saved actor differs from the trained one by {np.abs(saved - expected).max()}")
        wall = time.perf_counter() - start
        record = {"config": {**asdict(config), "hidden": list(config.hidden)}, "transitions": m,
                  "wall_time_s": wall, "losses": log}  # fmt: skip
        files.write_json(out / "training.json", record)
        files.write_manifest(out, status="complete", command=command, files=list(OFFLINE_FILES))
    return OfflineResult(policy_path, m, config.steps, wall, last)
