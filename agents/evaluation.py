"""Scoring suites: every controller and agent on the same scenarios, with the metrics of :mod:`pa10_gym.scoring`.

A suite is an env id with its settings (:class:`pa10_gym.suites.Suite`): :data:`SUITES` holds the v2
suites of :data:`pa10_gym.suites.V2_SUITES` under their names (``paper``, ``random``, ``moving`` and one
per handicap, e.g. ``model-error``) and the v1 ones as ``paper-v1``, ``random-v1``, ``moving-v1``.
Episode ``k`` of a suite evaluated with seed ``S`` resets with scenario seed ``S + k``, so the same
seeds give the same scenarios for every policy. The default ``S`` is
:data:`~agents.config.TEST_SEED`, disjoint from training and validation seeds.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.config import TEST_SEED
from agents.progress import progress
from agents.registry import make_named_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_text
from pa10_gym.scoring import METRICS, EpisodeMetrics, PredictPolicy, episode_metrics, run_episode, summarize
from pa10_gym.suites import V1_SUITES, V2_SUITES, Suite

__all__ = [
    "MAX_EPISODES",
    "SUITES",
    "SuiteResult",
    "evaluate_policy",
    "policy_label",
    "write_suite_result",
]

#: Most episodes of one evaluation: their metrics (13 numbers an episode, kept in memory and written
#: as a row of ``episodes.csv``) stay under 1 GB at the cap, and the run itself, 10^9 env steps, takes
#: days on a small machine.
MAX_EPISODES = 1_000_000

#: Suite name -> suite: the v2 suites by name (the default), the v1 ones as ``<name>-v1``.
SUITES: dict[str, Suite] = {**V2_SUITES, **{f"{name}-v1": suite for name, suite in V1_SUITES.items()}}


@dataclass(frozen=True)
class SuiteResult:
    """Scores of one policy on one suite.

    Attributes:
        policy: the policy's name (controller name or model path).
        suite: suite name.
        env_id: the suite's env id.
        seeds: scenario seed of each episode.
        episodes: per-episode metrics, one per seed.
        summary: :func:`~pa10_gym.scoring.summarize` of the episodes, plus ``collision_rate``.
    """

    policy: str
    suite: str
    env_id: str
    seeds: tuple[int, ...]
    episodes: tuple[EpisodeMetrics, ...]
    summary: dict[str, dict[str, float]]


def policy_label(name: str) -> str:
    """A short label: the controller name, the run folder's name of a model file, a configuration file's stem."""
    path = Path(name)
    if path.suffix == ".zip":
        return path.parent.name if path.name == "model.zip" else f"{path.parent.name}/{path.stem}"
    if path.suffix == ".json":
        return path.stem
    return name


def evaluate_policy(
    name: str, suite: str, episodes: int, seed: int = TEST_SEED, policy: PredictPolicy | None = None
) -> SuiteResult:
    """Score policy ``name`` on ``episodes`` scenarios of ``suite``, seeds ``seed .. seed + episodes - 1``.

    Args:
        name: policy name (see :mod:`agents.registry`).
        suite: a key of :data:`SUITES`.
        episodes: number of episodes, in [1, :data:`MAX_EPISODES`].
        seed: first scenario seed.
        policy: the policy itself, if already built (``name`` is then only its label).
    """
    if suite not in SUITES:
        raise ConfigurationError(f"suite must be one of {tuple(SUITES)}, got {suite!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ConfigurationError(f"episodes must be an integer >= 1, got {episodes!r}")
    if episodes > MAX_EPISODES:
        raise ConfigurationError(f"episodes must be at most {MAX_EPISODES} (cap), got {episodes}")
    env = SUITES[suite].make()
    policy = policy if policy is not None else make_named_policy(name, env, seed=0)
    seeds = tuple(seed + k for k in range(episodes))
    shown = progress(seeds, description=f"{policy_label(name)} on {suite}")
    metrics = tuple(episode_metrics(run_episode(env, policy, seed=s)[0]) for s in shown)
    env.close()
    summary = summarize(list(metrics))
    summary["collision_rate"] = dict(summary["collision"])
    return SuiteResult(name, suite, SUITES[suite].env_id, seeds, metrics, summary)


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not np.isfinite(value):
        return "inf" if value > 0 else ("-inf" if value < 0 else "nan")
    return value


def write_suite_result(result: SuiteResult, out: Path) -> tuple[Path, Path]:
    """Write ``episodes.csv`` (one row per episode) and ``summary.json`` into ``out`` (each atomically)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    episodes_path = out / "episodes.csv"
    table = io.StringIO()
    writer = csv.DictWriter(table, fieldnames=("episode", "seed", *METRICS), lineterminator="\r\n")
    writer.writeheader()
    for k, (seed, metrics) in enumerate(zip(result.seeds, result.episodes, strict=True)):
        writer.writerow({"episode": k, "seed": seed, **asdict(metrics)})
    write_text(episodes_path, table.getvalue())
    summary_path = out / "summary.json"
    data = {
        "policy": result.policy,
        "suite": result.suite,
        "env_id": result.env_id,
        "episodes": len(result.seeds),
        "first_seed": result.seeds[0],
        "summary": {k: {s: _finite(v) for s, v in stats.items()} for k, stats in result.summary.items()},
    }
    write_text(summary_path, json.dumps(data, indent=2) + "\n")
    return episodes_path, summary_path
