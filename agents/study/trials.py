"""The trials of a study: train a policy for one seed (if learned), score it on every suite, cache the result.

A trial's result is a small JSON file, ``<results>/<agent>/seed-<seed>-<key>.json`` (``key``: the
hash of everything that determines it, :class:`~agents.study.config.Trial`), holding the
per-episode metrics of every suite (columns of :class:`~pa10_gym.scoring.EpisodeMetrics`), the
learning curve (the run's ``evaluations.csv``), the wall times and, for the reference controller,
its scores on the learned agents' validation scenarios (``validation``). It is written atomically and
last, so a trial whose file exists is finished; nothing else is needed to rebuild the document.
Training runs (models, checkpoints) go to ``<runs>/<agent>/seed-<seed>-<key>/``; a killed
training resumes from its last checkpoint where its method allows it.

Scoring: episode ``k`` of a suite uses scenario seed ``test_seed + k`` for every policy, run in
batches of ``score_batch`` envs of the suite's native vector env
(:func:`~pa10_gym.scoring.run_vector_episodes`, which gives the records of single envs).
"""

from __future__ import annotations

import csv
import functools
import hashlib
import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from agents.agent_names import AGENTS
from agents.config import TrainConfig
from agents.evaluation import SUITES
from agents.study.config import StudyAgent, StudyConfig, Trial
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import write_json
from pa10_gym.scoring import METRICS, episode_metrics, run_vector_episodes

__all__ = [
    "code_hash",
    "load_result",
    "run_trial",
    "score_on_seeds",
    "score_policy",
    "study_trials",
    "train_config_of",
]

#: Version of the result files' layout (part of nothing's key; checked on reading).
RESULT_FORMAT = 1


def train_config_of(study: StudyConfig, agent: StudyAgent, seed: int) -> dict[str, Any]:
    """The :class:`~agents.config.TrainConfig` values of ``agent``'s trial with ``seed``, without ``out``.

    The agent's table values (:data:`agents.agent_names.AGENTS`), then the study's (training env
    and task, learning-curve spacing), then the agent's ``config`` table.

    Raises:
        ConfigurationError: for invalid values.
    """
    values = {
        "env_id": study.training_env,
        "training_task": study.training_task,
        "total_steps": agent.total_steps,
        "seed": seed,
        "eval_every": study.eval_every,
        "eval_episodes": study.eval_episodes,
        "progress_bar": False,
        "out": "unused",
        **agent.config,
    }
    data = TrainConfig.for_agent(agent.name, **values).to_dict()
    data.pop("out")
    return data


@functools.cache
def code_hash() -> str:
    """Hash of the source files that train and score a policy, part of every trial's key.

    Every ``.py`` file of ``pa10_gym``, ``baselines`` and ``agents`` but the study's own package and
    the command line (``agents/study/``, ``agents/cli.py``), so that a change of the env, a
    controller or a training method invalidates the cached results, and a change of the document
    does not.
    """
    root = Path(__file__).resolve().parents[2]
    digest = hashlib.sha256()
    for package in ("pa10_gym", "baselines", "agents"):
        for path in sorted((root / package).rglob("*.py")):
            relative = path.relative_to(root).as_posix()
            if relative.startswith("agents/study/") or relative == "agents/cli.py":
                continue
            digest.update(relative.encode() + b"\0" + path.read_bytes().replace(b"\r\n", b"\n") + b"\0")
    return digest.hexdigest()[:12]


def study_trials(study: StudyConfig) -> list[Trial]:
    """Every trial of ``study``, controllers first, in the file's order (training configurations resolved).

    The reference controller's trial also scores the learned agents' validation seeds (the union
    over their runs, :meth:`~agents.config.TrainConfig.validation_seeds`) on the training env, so
    that the learning curves show the reference on the same scenarios.
    """
    code = code_hash()
    configs = {
        (agent.name, seed): train_config_of(study, agent, seed) if agent.learned else None
        for agent in study.agents
        for seed in agent.seeds
    }
    validation = sorted(
        {
            seed
            for config in configs.values()
            if config is not None
            for seed in TrainConfig.from_dict({**config, "out": "unused"}).validation_seeds()
        }
    )
    out = []
    for agent in study.agents:
        reference = agent.name == study.reference and bool(validation)
        for seed in agent.seeds:
            out.append(
                Trial(
                    agent.name,
                    seed,
                    configs[(agent.name, seed)],
                    study.suites,
                    study.test_seed,
                    study.score_batch,
                    code,
                    agent.controller,
                    validation=tuple(validation) if reference else (),
                    validation_env=study.training_env if reference else "",
                )
            )
    return out


def _curve(path: Path) -> dict[str, list[float]]:
    """The columns of a run's ``evaluations.csv`` as numbers."""
    if not path.is_file():
        return {}
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {key: [float(row[key]) for row in rows] for key in (rows[0] if rows else {})}


def _train(trial: Trial, runs: Path, log) -> tuple[Path, dict[str, Any]]:
    """Train (or resume, or load) the trial's agent; the model's path and the training record."""
    from agents.training.checkpoints import latest_checkpoint
    from agents.training.loop import train

    out = runs / trial.agent / f"seed-{trial.seed}-{trial.key}"
    config = TrainConfig.from_dict({**trial.train_config, "out": str(out)})
    resumable = (out / "config.json").is_file() and latest_checkpoint(out) is not None
    if resumable:
        log(f"{trial.label}: resuming the training in {out}")
        try:
            train(config, resume=True)
        except ConfigurationError as error:  # a method that cannot resume: start again
            log(f"{trial.label}: cannot resume ({error}); training afresh")
            train(config, overwrite=True)
    else:
        log(f"{trial.label}: training {config.total_steps} steps in {out}")
        train(config, overwrite=True)
    record = json.loads((out / "training.json").read_text())
    return out / "model.zip", {
        "timesteps": int(record["timesteps"]),
        "wall_time_s": float(record["wall_time_s"]),
        "curve": _curve(out / "evaluations.csv"),
    }


def score_policy(policy: str | dict[str, Any], suite: str, episodes: int, test_seed: int, batch: int) -> dict[str, Any]:
    """Per-episode metrics of ``policy`` on scenarios ``test_seed .. test_seed + episodes - 1`` of ``suite``.

    Args:
        policy: a policy name of :mod:`agents.registry` (a controller, a saved model ``.zip``, a
            controller configuration file), or a controller configuration itself.
        suite: a key of :data:`~agents.evaluation.SUITES`.
        episodes: number of scenarios, >= 1.
        test_seed: first scenario seed.
        batch: envs per vector env, >= 1.

    Returns:
        ``{"env_id", "seeds": [episodes], "metrics": {metric: [episodes]}}``.
    """
    if suite not in SUITES:
        raise ConfigurationError(f"suite must be one of {tuple(SUITES)}, got {suite!r}")
    return score_on_seeds(policy, SUITES[suite], [test_seed + k for k in range(episodes)], batch)


def score_on_seeds(policy: str | dict[str, Any], env_id: str, seeds: list[int], batch: int) -> dict[str, Any]:
    """Per-episode metrics of ``policy`` (as :func:`score_policy`) on the scenarios ``seeds`` of ``env_id``.

    Returns:
        ``{"env_id", "seeds": [episodes], "metrics": {metric: [episodes]}}``.
    """
    import gymnasium as gym

    from agents.registry import make_configured_controller, make_named_policy

    rows: list[dict[str, Any]] = []
    for start in range(0, len(seeds), batch):
        chunk = seeds[start : start + batch]
        venv = gym.make_vec(env_id, num_envs=len(chunk), vectorization_mode="vector_entry_point")
        if isinstance(policy, dict):
            acting = make_configured_controller(policy, venv)
        else:
            acting = make_named_policy(policy, venv, seed=0)
        rows += [asdict(episode_metrics(record)) for record in run_vector_episodes(venv, acting, chunk)]
        venv.close()
    return {"env_id": env_id, "seeds": list(seeds), "metrics": {m: [row[m] for row in rows] for m in METRICS}}


def result_path(trial: Trial, results: Path) -> Path:
    """Where ``trial``'s result file lives under ``results``."""
    return Path(results) / trial.result_name()


def load_result(trial: Trial, results: Path) -> dict[str, Any] | None:
    """The cached result of ``trial``, or ``None`` if it has none (or one of another key or layout)."""
    path = result_path(trial, results)
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    if not isinstance(data, dict) or data.get("key") != trial.key or data.get("format") != RESULT_FORMAT:
        return None
    return data


def _summary(trial: Trial) -> str:
    """One line on what the trial's policy is (tables of the document)."""
    if trial.agent in AGENTS:
        return AGENTS[trial.agent].summary
    if trial.controller is not None:
        options = {**trial.controller["formulation"], **trial.controller["network"]}
        values = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in options.items())
        return f"{trial.controller['policy']} with tuned options: {values}"
    return ""


def run_trial(trial: Trial, results: Path, runs: Path, log=print) -> dict[str, Any]:
    """Train and score ``trial`` unless its result is cached; the result (see the module docstring)."""
    cached = load_result(trial, results)
    if cached is not None:
        log(f"{trial.label}: cached in {result_path(trial, results)}")
        return cached
    training = None
    name: str | dict[str, Any] = trial.agent if trial.controller is None else trial.controller
    if trial.train_config is not None:
        model, training = _train(trial, Path(runs), log)
        name = str(model)
    start = time.time()
    suites = {}
    for suite, episodes in trial.suites:
        suites[suite] = score_policy(name, suite, episodes, trial.test_seed, trial.score_batch)
        log(f"{trial.label}: scored {episodes} scenarios of {suite}")
    validation = None
    if trial.validation:
        validation = score_on_seeds(name, trial.validation_env, list(trial.validation), trial.score_batch)
        log(f"{trial.label}: scored {len(trial.validation)} validation scenarios of {trial.validation_env}")
    result = {
        "format": RESULT_FORMAT,
        "key": trial.key,
        "trial": trial.to_dict(),
        "kind": "learned" if trial.train_config is not None else "controller",
        "summary": _summary(trial),
        "training": training,
        "score_wall_time_s": time.time() - start,
        "suites": suites,
        "validation": validation,
    }
    write_json(result_path(trial, results), result)
    log(f"{trial.label}: done, wrote {result_path(trial, results)}")
    return json.loads(result_path(trial, results).read_text())
