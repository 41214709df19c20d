"""Expert datasets in the Minari format (``pa10-gym dataset``), for offline RL and imitation.

:func:`write_dataset` runs a policy (a controller, a controller configuration or a saved agent,
:mod:`agents.registry`) for ``episodes`` episodes on the scenario seeds ``seed .. seed + N - 1``
through Minari's ``DataCollector`` and writes a Minari dataset into a datasets root folder:
observations, actions, rewards, terminations, truncations, every entry of the env's ``info``
(among them the safety cost ``cost``, ``collision``, ``clearance``, ``tracking_error`` and the
reward terms) and the env's spec, so that ``minari.load_dataset(ID)`` (with
``MINARI_DATASETS_PATH`` set to the root) loads it and ``dataset.recover_environment()`` makes the
env again. Each episode records its reset seed.

The stored action is the action the env applied: the policy's action clipped to the action space
(controllers are not clipped by their policy; the env clips and counts it in
``info["action_clipped"]``), so stepping a fresh env with the stored actions from the recorded
seed gives the recorded episode again.

The default seeds are the training range (:mod:`agents.config`): a policy trained on a dataset is
then scored by ``pa10-gym evaluate`` on scenarios it has not seen.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pa10_gym.errors import ConfigurationError

__all__ = ["MAX_DATASET_EPISODES", "DatasetConfig", "DatasetResult", "datasets_root", "write_dataset"]

#: Most episodes of one dataset: 10^4 episodes of 1000 steps hold 10^7 transitions, 5 GB of
#: observations and infos (about 0.5 kB a transition).
MAX_DATASET_EPISODES = 10_000

#: A dataset id: ``(namespace/)name-vN``, each part of letters, digits, ``_`` and ``-`` (no ``.``: the id is a
#: path under the datasets root and must stay inside it), and what Minari's own parser accepts.
_PART = r"[A-Za-z0-9_][A-Za-z0-9_-]*"
_DATASET_ID = re.compile(rf"(?:{_PART}/)*{_PART}-v[0-9]+")


def datasets_root(out: str | Path | None) -> Path:
    """The Minari datasets root: ``out``, else ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets`` (Minari's)."""
    if out is not None:
        return Path(out)
    return Path(os.environ.get("MINARI_DATASETS_PATH") or Path.home() / ".minari" / "datasets")


def _minari_id(dataset_id: str) -> bool:
    """Whether Minari's parser takes ``dataset_id`` (``True`` where Minari is not installed: checked on writing)."""
    try:
        from minari.dataset.minari_dataset import parse_dataset_id
    except ImportError:
        return True
    try:
        parse_dataset_id(dataset_id)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class DatasetConfig:
    """What :func:`write_dataset` writes.

    Attributes:
        policy: a policy name of :mod:`agents.registry`.
        env_id: a registered env id.
        episodes: number of episodes, in ``[1, MAX_DATASET_EPISODES]``.
        dataset_id: the Minari id, ``(namespace/)name-vN`` (e.g. ``pa10/random-dann-v0``).
        out: the datasets root folder (``None``: :func:`datasets_root`).
        seed: the first scenario seed (episode ``k`` is reset with ``seed + k``), >= 0.
        overwrite: replace a dataset of the same id in ``out``.
    """

    policy: str
    env_id: str
    episodes: int
    dataset_id: str
    out: str | None = None
    seed: int = 0
    overwrite: bool = False

    def __post_init__(self) -> None:
        import pa10_gym
        from agents.registry import check_policy_name

        check_policy_name(self.policy)
        if self.env_id not in pa10_gym.ENV_IDS:
            raise ConfigurationError(f"env_id must be one of {pa10_gym.ENV_IDS}, got {self.env_id!r}")
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int):
            raise ConfigurationError(f"episodes must be an integer, got {self.episodes!r}")
        if not 1 <= self.episodes <= MAX_DATASET_EPISODES:
            raise ConfigurationError(f"episodes must be in [1, {MAX_DATASET_EPISODES}] (cap), got {self.episodes}")
        if (
            not isinstance(self.dataset_id, str)
            or not _DATASET_ID.fullmatch(self.dataset_id)
            or not _minari_id(self.dataset_id)
        ):
            raise ConfigurationError(
                "dataset_id must be (namespace/)name-vN with parts of letters, digits, '_' and '-' (not starting "
                f"with '-'; a namespace of at least 2 characters), e.g. 'pa10/random-dann-v0', got {self.dataset_id!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**63 - 2**32:
            raise ConfigurationError(f"seed must be an integer in [0, 2^63 - 2^32), got {self.seed!r}")


@dataclass(frozen=True)
class DatasetResult:
    """What :func:`write_dataset` wrote.

    Attributes:
        path: the dataset's folder (``root/dataset_id``).
        root: the datasets root.
        episodes: episodes written.
        steps: transitions written.
        mean_return: the mean episode return.
        collisions: episodes that ended in a collision.
    """

    path: Path
    root: Path
    episodes: int
    steps: int
    mean_return: float
    collisions: int


@contextlib.contextmanager
def minari_root(root: Path) -> Iterator[None]:
    """Point Minari at the datasets root ``root`` (``MINARI_DATASETS_PATH``) inside the block, then restore it."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).absolute())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def _info_column(values: list[Any]) -> np.ndarray | list[Any]:
    """One info entry over an episode's steps as Minari's arrow storage keeps it: an array ``(steps, ...)`` of a
    fixed dtype for array entries, a list of Python numbers for scalar ones (the storage records no shape for
    those)."""
    column = np.stack([np.asarray(v) for v in values])
    if column.dtype != bool:
        column = column.astype(np.int64 if np.issubdtype(column.dtype, np.integer) else np.float64)
    return column.tolist() if column.ndim == 1 else column


#: Episodes collected before they are written to the dataset (bounds the memory of a long collection).
_CHUNK_EPISODES = 20


def _episode(env, policy, seed: int, episode_id: int, low: np.ndarray, high: np.ndarray):
    """One episode of ``policy`` from the reset seed ``seed`` as Minari's ``EpisodeBuffer`` (stepping as
    :func:`pa10_gym.scoring.run_episode` does), with its return and whether it ended in a collision."""
    from minari.data_collector.episode_buffer import EpisodeBuffer

    obs, info = env.reset(seed=seed)
    observations, infos = [obs], [info]
    actions, rewards, terminations, truncations = [], [], [], []
    state, start, done = None, np.ones(1, dtype=bool), False
    while not done:
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        actions.append(np.clip(np.asarray(action, dtype=np.float32), low, high))  # what the env applied
        observations.append(obs)
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
        infos.append(info)
        done = terminated or truncated
    buffer = EpisodeBuffer(
        id=episode_id,
        seed=seed,
        observations=np.stack(observations),
        actions=np.stack(actions),
        rewards=rewards,
        terminations=terminations,
        truncations=truncations,
        infos={key: _info_column([i[key] for i in infos]) for key in infos[0]},
    )
    return buffer, sum(rewards), bool(info.get("collision", False))


def write_dataset(
    config: DatasetConfig, command: str | None = None, progress: Callable[[range], Any] | None = None
) -> DatasetResult:
    """Run ``config.policy`` and write its episodes as the Minari dataset ``config.dataset_id``.

    Episodes are written in chunks of :data:`_CHUNK_EPISODES` (Minari's ``create_dataset_from_buffers``,
    then ``update_dataset_from_buffer``), so memory does not grow with ``episodes``. The datasets root is
    locked while it is written (:func:`pa10_gym.files.output_lock`); a dataset left by a failed or killed
    collection is replaced by the next one with the same id only with ``overwrite``.

    Args:
        config: what to write.
        command: the command line, for the lock's record.
        progress: wraps the range of episode indices (e.g. a progress bar); ``None``: plain.

    Returns:
        What was written.

    Raises:
        ConfigurationError: for a dataset id already in the root without ``overwrite``, or a bad policy.
        pa10_gym.files.OutputError: while another writer holds the root.
    """
    import gymnasium as gym
    import minari

    import pa10_gym
    from agents.registry import make_named_policy
    from pa10_gym import files

    root = datasets_root(config.out)
    with files.output_lock(root, "--out", command), minari_root(root):
        path = root / config.dataset_id
        if path.exists():
            if not config.overwrite:
                raise ConfigurationError(
                    f"dataset {config.dataset_id} already exists in {root}; pass --overwrite to replace it, "
                    "or choose another --dataset-id (or a new version -vN)"
                )
            shutil.rmtree(path)
        env = gym.make(config.env_id)
        low, high = env.action_space.low, env.action_space.high
        policy = make_named_policy(config.policy, env, seed=config.seed)
        returns, steps, collisions, chunk, dataset = [], 0, 0, [], None
        indices = range(config.episodes)
        for k in indices if progress is None else progress(indices):
            buffer, episode_return, collision = _episode(env, policy, config.seed + k, k, low, high)
            chunk.append(buffer)
            returns.append(episode_return)
            steps += len(buffer.rewards)
            collisions += collision
            if len(chunk) == _CHUNK_EPISODES or k == config.episodes - 1:
                if dataset is None:
                    dataset = _create(config, env, chunk, pa10_gym.__version__)
                else:
                    dataset.update_dataset_from_buffer(chunk)
                chunk = []
        env.close()
        minari.load_dataset(config.dataset_id)  # written completely: Minari reads it back
    return DatasetResult(
        path=path,
        root=root,
        episodes=config.episodes,
        steps=steps,
        mean_return=float(np.mean(returns)),
        collisions=collisions,
    )


def _create(config: DatasetConfig, env, buffers: list, version: str):
    """The dataset ``config.dataset_id`` created from its first episodes (Minari's metadata, the env spec)."""
    import minari

    with warnings.catch_warnings():
        # author e-mail and code link: none to give; the description says where the data comes from
        warnings.filterwarnings("ignore", message=r"`(author_email|code_permalink)` is set to None")
        return minari.create_dataset_from_buffers(
            config.dataset_id,
            buffers,
            env=env.spec,
            eval_env=env.spec,
            algorithm_name=config.policy,
            author="pa10-gym",
            description=(
                f"{config.episodes} episodes of {config.policy} on {config.env_id}, scenario seeds "
                f"{config.seed} to {config.seed + config.episodes - 1}; written by pa10-gym dataset. "
                "Actions are the applied (clipped) actions; infos hold the env's info of every step "
                "(cost, collision, clearance, tracking_error, reward terms, ...)."
            ),
            data_format="arrow",
            requirements=[f"pa10-gym=={version}"],
        )
