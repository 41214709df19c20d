"""The computing part of ``pa10-gym compare``: train or load the agents, score every policy, gather the results.

Layout under ``runs``: one training run folder per agent (``runs/<agent>/``, see
:mod:`agents.training`) and the cached scores ``runs/scores/<policy>/<suite>/`` (``episodes.csv``,
``summary.json``). A second invocation loads finished models and cached scores; an interrupted
training resumes from its last checkpoint.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.comparison.config import AgentSpec, ComparisonConfig
from agents.evaluation import SuiteResult, evaluate_policy, write_suite_result
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_text

__all__ = ["ComparisonResults", "TrainingRecord", "compute", "episodes_text", "summary_value"]


@dataclass(frozen=True)
class TrainingRecord:
    """The training budget of one agent (from its ``training.json``).

    Attributes:
        agent: the agent's name.
        steps: env steps trained.
        wall_time_s: training wall time over all invocations [s].
    """

    agent: str
    steps: int
    wall_time_s: float


@dataclass(frozen=True)
class ComparisonResults:
    """Everything ``compare`` computed, for the figures and the document.

    Attributes:
        scores: policy label -> suite -> the suite's ``summary.json`` data (plus ``wall_time_s``
            where it was scored by this or an earlier invocation).
        references: controller -> its validation scores on the agents' validation seeds (the
            reference line of the learning curves), or ``None``.
        paired_returns: ``(agent, suite)`` -> per-episode return of the agent minus the DANN's, in
            seed order (only where ``dann`` was scored).
        training: the training budget of each agent that has a ``training.json``.
        curves: agent -> the rows of its ``evaluations.csv`` (empty if none).
        wall_time_s: wall time of this invocation's training and scoring [s].
    """

    scores: dict[str, dict[str, dict]]
    references: dict[str, dict[str, float] | None]
    paired_returns: dict[tuple[str, str], np.ndarray]
    training: tuple[TrainingRecord, ...]
    curves: dict[str, list[dict[str, float]]]
    wall_time_s: float


def summary_value(summary: dict, key: str, stat: str) -> float:
    """Statistic ``stat`` of metric ``key`` in a suite's ``summary.json`` data."""
    return float(summary["summary"][key][stat])


def episodes_text(count: int) -> str:
    """``1 episode`` / ``N episodes``."""
    return f"{count} episode" if count == 1 else f"{count} episodes"


def _trained_steps(out: Path) -> int:
    record = out / "training.json"
    return int(json.loads(record.read_text())["timesteps"]) if record.exists() else 0


def _ensure_agent(config: ComparisonConfig, spec: AgentSpec, log) -> Path:
    """Train, resume or load the agent of ``spec``; the path of its final model."""
    from agents.training import latest_checkpoint, train

    train_config = config.agent_config(spec)
    out = Path(train_config.out)
    model = out / "model.zip"
    if model.exists() and _trained_steps(out) >= spec.total_steps:
        log(f"{spec.name}: loading {model} ({_trained_steps(out)} steps)")
        return model
    if not config.train:
        raise ConfigurationError(f"{spec.name}: no finished model in {out} and training is off (--no-train)")
    resume = latest_checkpoint(out) is not None and (out / "config.json").exists()
    log(f"{spec.name}: {'resuming' if resume else 'training'} to {spec.total_steps} steps in {out}")
    result = train(train_config, resume=resume, overwrite=not resume)  # a run that never reached a checkpoint
    log(f"{spec.name}: {result.timesteps} steps in {result.wall_time_s:.0f} s")
    return result.model_path


def _score(config: ComparisonConfig, label: str, policy_name: str, suite: str, log) -> dict:
    """The cached or freshly computed summary of one policy on one suite."""
    folder = Path(config.runs) / "scores" / label / suite
    summary_path = folder / "summary.json"
    episodes = config.episodes_of(suite)
    if summary_path.exists() and not config.rescore:
        data = json.loads(summary_path.read_text())
        fresh = Path(policy_name).suffix != ".zip" or summary_path.stat().st_mtime >= Path(policy_name).stat().st_mtime
        if data["episodes"] == episodes and data["first_seed"] == config.test_seed and fresh:
            return data
    start = time.time()
    result: SuiteResult = evaluate_policy(policy_name, suite, episodes, config.test_seed)
    wall = time.time() - start
    write_suite_result(result, folder)
    data = json.loads(summary_path.read_text())
    data["wall_time_s"] = wall
    write_text(summary_path, json.dumps(data, indent=2) + "\n")
    log(f"scored {label} on {suite}: {episodes_text(episodes)} in {wall:.0f} s")
    return data


def _validation_reference(config: ComparisonConfig, spec: AgentSpec, controller: str) -> dict[str, float] | None:
    """``controller``'s score on the agents' validation seeds (a reference line in the learning curves)."""
    from agents.training import evaluate_agent

    cache = Path(config.runs) / "scores" / controller / "validation.json"
    seeds = config.agent_config(spec).validation_seeds()
    if cache.exists():
        data = json.loads(cache.read_text())
        if data.get("seeds") == seeds and data.get("env_id") == config.env_id:
            return data["scores"]
    import gymnasium as gym

    from agents.registry import make_named_policy

    env = gym.make(config.env_id)
    scores = evaluate_agent(make_named_policy(controller, env), config.env_id, seeds)
    write_text(cache, json.dumps({"seeds": seeds, "env_id": config.env_id, "scores": scores}, indent=2) + "\n")
    return scores


def _read_curve(path: Path) -> list[dict[str, float]]:
    if not path.exists():
        return []
    with path.open() as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def _episode_values(config: ComparisonConfig, label: str, suite: str, key: str) -> np.ndarray:
    """One metric per episode of a cached score, in seed order."""
    with (Path(config.runs) / "scores" / label / suite / "episodes.csv").open() as handle:
        return np.array([float(row[key]) for row in csv.DictReader(handle)])


def _training_records(config: ComparisonConfig) -> tuple[TrainingRecord, ...]:
    records = []
    for spec in config.agents:
        path = Path(config.runs) / spec.name / "training.json"
        if path.exists():
            record = json.loads(path.read_text())
            records.append(TrainingRecord(spec.name, int(record["timesteps"]), float(record["wall_time_s"])))
    return tuple(records)


def compute(config: ComparisonConfig, log=print) -> ComparisonResults:
    """Train or load the agents and score every policy on the suites (cached where possible)."""
    start = time.time()
    models = {spec.name: _ensure_agent(config, spec, log) for spec in config.agents}
    policies = {name: name for name in config.controllers} | {name: str(path) for name, path in models.items()}
    scores = {
        label: {suite: _score(config, label, name, suite, log) for suite in config.suites}
        for label, name in policies.items()
    }
    references = {}
    if config.agents and "dann" in config.controllers:
        references["dann"] = _validation_reference(config, config.agents[0], "dann")
    paired = {}
    if "dann" in scores:
        for spec in config.agents:
            for suite in config.suites:
                paired[spec.name, suite] = _episode_values(config, spec.name, suite, "episode_return") - (
                    _episode_values(config, "dann", suite, "episode_return")
                )
    curves = {spec.name: _read_curve(Path(config.runs) / spec.name / "evaluations.csv") for spec in config.agents}
    return ComparisonResults(scores, references, paired, _training_records(config), curves, time.time() - start)
